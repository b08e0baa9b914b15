# Study runner: the four path-following scenarios are studies/ch5_scenarios.toml (one
# list of [[case]] tables over follow; the summary numbers per scenario). This script
# stays a script for its figures (path, error histories, passivity against optimal
# forces) and the quasi-static morphing convergence in n, which is not a follow job.
# See docs/studies.md.
"""Chapter 5: path-following scenarios and the convergence of the morphing in n.

Run ``python -m studies.ch5_figures [OUTDIR] [--fast] [--optimal]`` (default ``out/ch5``).

* For the four scenarios of ``problems/locomotion/`` (alpha3 in {20, 0.5},
  v in {0.005, 0.03}; head from s = 0 to 15 on eq 5.80): a figure of the path and
  the head and orientation errors (the analogues of Figs 5.5-5.12), and a summary
  table; each finished scenario is logged to ``runs.jsonl`` (a rerun resumes).
* The quasi-static morphing error ``||eta . e2 - w*||_L2`` (eq 5.81) at several points
  of the path for n = 1, 3, 5, 7 modes (the thesis's convergence study).

* With ``--optimal``, the head forces optimised by Ipopt (``[optimal]`` of each
  scenario; effort at most the passivity law's) against the passivity law: integrated
  squared head error and effort of both, and a figure with both error histories.

``--fast`` shortens every horizon to 40 time units (for tests).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from mbopt._progress import steps, wrote
from mbopt.beam.groups import Groups
from mbopt.beam.modes import ModalBasis
from mbopt.beam.quadrature import gauss_legendre
from mbopt.control.passivity import PathFollowing
from mbopt.geometry import PlanarCurve
from mbopt.io.atomic import atomic_write_text, save_figure
from mbopt.io.checkpoint import Checkpoint
from mbopt.jobs.follow import load_follow, run_follow
from mbopt.models.floating import FloatingFrameModel

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ["a3_20_v0.03", "a3_20_v0.005", "a3_0.5_v0.03", "a3_0.5_v0.005"]


def morphing_error(m: FloatingFrameModel, alpha3: float, s_head: float) -> float:
    """``||eta . e2 - w*||_L2`` over the body (eq 5.81) with the body on the target.

    Parameters
    ----------
    m : FloatingFrameModel
        Model B core (its ``n`` modes; built once per ``n`` by the caller).
    alpha3 : float
        Leg stiffness.
    s_head : float
        Head position on eq 5.80.

    Returns
    -------
    float
        The L2 distance between the substrate (in the body frame) and the deflection.
    """
    n = m.n
    pf = PathFollowing(model=m, curve=PlanarCurve.thesis_path(s_max=20.0), speed=0.01,
                       alpha3=alpha3, s0=s_head, nodes=16)
    xi = pf.target(0.0)[0]
    q = pf.deformation(xi)
    g4 = Groups.from_chapter5(m.alpha1, m.alpha2)
    basis = ModalBasis(alpha1=g4.alpha1, alpha2=g4.alpha2, alpha3=alpha3, n=n,
                       normalization="max")
    x, w = gauss_legendre(panels=4, order=16)
    th = xi[2]
    e1 = np.array([np.cos(th), np.sin(th)])
    e2 = np.array([-np.sin(th), np.cos(th)])
    P = xi[:2][None, :] + (x - m.delta)[:, None] * e1[None, :]
    s_bar = np.array([pf.curve.closest(p) for p in P])
    target = (pf.curve.point(s_bar) - P) @ e2
    wstar = q[n:2 * n] @ basis.W(x)
    return float(np.sqrt(w @ (target - wstar) ** 2))


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the scenarios (resumably), write the figures and tables.

    Parameters
    ----------
    argv : list of str, optional
        ``[OUTDIR] [--fast] [--modes 1,3,5,7]``.

    Returns
    -------
    dict
        Scenario summaries and the convergence table.
    """
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("outdir", nargs="?", default="out/ch5")
    ap.add_argument("--fast", action="store_true")
    ap.add_argument("--modes", default="1,3,5,7", help="mode counts of the convergence study")
    ap.add_argument("--optimal", action="store_true", help="also optimise the head forces")
    args = ap.parse_args(argv)
    out = Path(args.outdir)
    ck = Checkpoint(out / "runs.jsonl")
    summaries: dict[str, Any] = {}
    optimal: dict[str, Any] = {}
    for name in steps(SCENARIOS, "chapter-5 scenarios"):
        sc = load_follow(ROOT / "problems/locomotion" / f"{name}.toml")
        if args.fast:
            sc = dataclasses.replace(sc, t_end=40.0, samples=81)
        ctl, t_end, samples, xi0 = sc.controller, sc.t_end, sc.samples, sc.xi0
        key = f"{name}|t_end={t_end}"
        if not ck.done(key):
            r = ctl.simulate(t_end, samples=samples, xi0=xi0)
            fig, ax = plt.subplots(1, 2, figsize=(11, 4))
            s = np.linspace(0, 17, 300)
            P = ctl.curve.point(s)
            ax[0].plot(P[:, 0], P[:, 1], "k--", label="substrate")
            ax[0].plot(r.xi[:, 0], r.xi[:, 1], label="head (rigid)")
            ax[0].legend()
            ax[0].set(xlabel="X", ylabel="Z", title=name)
            ax[1].semilogy(r.t, np.maximum(r.head_error, 1e-12), label="head error")
            ax[1].semilogy(r.t, np.maximum(np.abs(r.orientation_error), 1e-12),
                           label="orientation error")
            ax[1].set(xlabel="t")
            ax[1].legend()
            fig.tight_layout()
            out.mkdir(parents=True, exist_ok=True)
            save_figure(fig, out / f"follow_{name}.png", dpi=100)
            plt.close(fig)
            ck.record(key, r.to_dict())
        summaries[name] = ck.get(key)
        if args.optimal:
            okey = f"{name}|optimal|t_end={t_end}"
            if not ck.done(okey):
                from mbopt.plotting import plot_follow

                res = run_follow(sc, controller="optimal")
                plot_follow(ctl, res.result, out / f"optimal_{name}.png",
                            baseline=res.baseline)
                ck.record(okey, {**res.to_dict(), "solver_status": res.solver_status})
            optimal[name] = ck.get(okey)
    conv = {}
    for n in (int(k) for k in args.modes.split(",")):
        m = FloatingFrameModel(n=n, frame="fixed", alpha3=20.0)
        conv[n] = [morphing_error(m, 20.0, sh) for sh in (2.0, 5.0, 8.0)]
    lines = ["| scenario | max head error | rms head error | max orientation error | effort |"
             " t_end |", "|---|---|---|---|---|---|"]
    for name, d in summaries.items():
        lines.append(f"| {name} | {d['max_head_error']:.3g} | {d['rms_head_error']:.3g} | "
                     f"{d['max_orientation_error']:.3g} | {d['effort']:.3g} | "
                     f"{d['t_end']:g} |")
    if optimal:
        lines += ["", "| scenario | controller | int e^2 dt | rms head error | max orientation "
                      "error | effort | solve s |", "|---|---|---|---|---|---|---|"]
        for name, d in optimal.items():
            b = d["passivity"]
            lines.append(f"| {name} | passivity | {b['integrated_head_error']:.4g} | "
                         f"{b['rms_head_error']:.4g} | {b['max_orientation_error']:.3g} | "
                         f"{b['effort']:.4g} | |")
            lines.append(f"| {name} | optimal ({d['transcription']}, {d['intervals']} "
                         f"intervals) | {d['integrated_head_error']:.4g} | "
                         f"{d['rms_head_error']:.4g} | {d['max_orientation_error']:.3g} | "
                         f"{d['effort']:.4g} | {d['solve_s']:.1f} |")
    lines += ["", "| n | L2 morphing error, head at s = 2, 5, 8 (alpha3 = 20) |", "|---|---|"]
    for n, vals in conv.items():
        lines.append(f"| {n} | {', '.join(f'{v:.3e}' for v in vals)} |")
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "ch5.md", "\n".join(lines) + "\n")
    ck.close()
    wrote(out / "ch5.md", ck.path)
    return {"scenarios": summaries, "optimal": optimal, "convergence": conv}


if __name__ == "__main__":
    from mbopt._contract import run_main

    run_main(main)
