"""The command line's variants of two commands (internal): ``mbopt codesign`` of a
model-B file and ``mbopt follow --controller mpc``: run, write ``--out``, print."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
import numpy as np

from mbopt._cli_outputs import Outputs, emit
from mbopt._contract import JobContext
from mbopt._progress import solver_progress
from mbopt.errors import ConfigError

__all__: list[str] = []


def _codesign_b(job: JobContext, pb: Any, *, pareto: int, plot_path: Path | None,
                outputs: Outputs | None) -> None:
    from mbopt.jobs.codesign_locomotion.resume import CHECKPOINT_NAME
    from mbopt.jobs.registry import job as registry_job

    if pareto or plot_path is not None:
        raise ConfigError("--pareto and --plot apply to model-A co-design only; the model-B "
                          "file's [codesign] table sets its effort front")
    job.accepted()
    # with --out, each solved part is kept there and a rerun resumes from it
    ck = None if outputs is None else outputs.directory / CHECKPOINT_NAME
    with solver_progress("codesign model B"):
        res = registry_job("codesign").run(pb, checkpoint=ck)
    d = res.to_dict()
    if emit(job, res, d, outputs):
        return
    g = d["design"]

    def vec(v: Any) -> str:
        return "(" + ", ".join(f"{x:.3g}" for x in np.atleast_1d(v)) + ")"

    thesis = ", ".join(f"alpha3={t['design']['alpha3']:g}: {t['cost']:.6g}"
                       for t in d["thesis_designs"])
    click.echo(f"model B: alpha3={g['alpha3']:.4g}, Lambda={vec(g['Lambda'])}, "
               f"L={vec(g['L'])}: cost {d['cost']:.6g} (tracking {d['tracking_cost']:.6g}, "
               f"effort {d['effort_cost']:.6g}); thesis {thesis} ({d['solver_status']}, "
               f"{d['wall_s']:.1f} s)")


def _codesign_design(job: JobContext, pb: Any, *, pareto: int, plot_path: Path | None,
                     outputs: Outputs | None) -> None:
    from mbopt.jobs.registry import job as registry_job

    job.accepted()
    with solver_progress("codesign design"):
        res = registry_job("codesign").run(pb, pareto=pareto)
    if plot_path is not None:
        from mbopt.design.plot import plot_design

        plot_design(pb, res, plot_path)
    d = res.to_dict()
    if emit(job, res, d, outputs):
        return
    g, k = d["design"], d["segments"]
    if k == 1:
        what = f"alpha3={g['alpha3']:.6g}, alpha4={g['alpha4']:.6g}"
    else:
        ob = d["on_bound"]
        nb = sum(len(v) for f in ob.values() for v in f.values())
        what = (f"{k} segments: alpha3 in [{min(g['alpha3']):.4g}, {max(g['alpha3']):.4g}], "
                f"alpha4 in [{min(g['alpha4']):.4g}, {max(g['alpha4']):.4g}], "
                f"{nb} coefficients on a bound")
    gb = d["grid_best"]
    grid = "" if gb is None else (f"; best grid design alpha3={gb['design']['alpha3']:g}, "
                                  f"alpha4={gb['design']['alpha4']:g}: {gb['cost']:.6g}")
    if d.get("scenarios"):
        what += f" ({d['aggregate']} over {len(d['scenarios'])} scenarios)"
    click.echo(f"{what}: cost {d['cost']:.6g} (tracking {d['tracking_cost']:.6g}, "
               f"stiffness {d['stiffness_cost']:.6g}, smoothness "
               f"{d['smoothness_cost']:.3g}); spectral abscissa "
               f"{d['spectral_abscissa']:.4g} (certified){grid} ({d['solver_status']}, "
               f"{d['iterations']} iterations, {d['wall_s']:.2f} s)")
    front = d["pareto"] or []
    if front:
        ok = sum(bool(p["certified"]) for p in front)
        click.echo(f"front over rho_s {front[0]['price_weight']:.3g} .. "
                   f"{front[-1]['price_weight']:.3g}: tracking cost "
                   f"{front[0]['tracking_cost']:.4g} .. {front[-1]['tracking_cost']:.4g}, "
                   f"stiffness measure {front[0]['stiffness_measure']:.4g} .. "
                   f"{front[-1]['stiffness_measure']:.4g} ({ok} of {len(front)} certified)")


def _follow_mpc(job: JobContext, sc: Any, plot_path: Path | None,
                outputs: Outputs | None) -> None:
    from mbopt.jobs.registry import job as registry_job

    job.accepted()
    out = registry_job("follow").run(sc, controller="mpc")
    if plot_path is not None:
        from mbopt.plotting import plot_follow

        plot_follow(sc.controller, out.mpc.run, plot_path, baseline=out.passivity)
    d = out.to_dict()
    if emit(job, out, d, outputs):
        return
    h = "whole" if d["horizon"] is None else f"{d['horizon']:g}"
    click.echo(f"mpc H={h}: head error cost {d['head_error_cost']:.4g} (passivity "
               f"{d['passivity']['integrated_head_error']:.4g}), effort {d['effort']:.4g} "
               f"(passivity {d['passivity']['effort']:.4g}), {d['steps']} steps, "
               f"{d['failed_steps']} failed, median {d['per_step_median_s']:.2f} s/step, "
               f"max {d['per_step_max_s']:.2f} s")
