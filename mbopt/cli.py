"""Command-line interface: ``mbopt modes``, ``track``, ``identify``, ``simulate-sensor``,
``schedule``, ``codesign``, ``follow``, ``mpc``, ``design-experiment``, ``reconstruct``,
``study run``, ``study report``.

The CLI only parses arguments and prints: each command loads its job's scenario
through the jobs registry (:mod:`mbopt.jobs.registry`, with ``--set`` overrides), runs
it and prints the result; the sensing commands are in :mod:`mbopt._cli_sensing`. The
contract other tools rely on (:mod:`mbopt._contract`): exit 0 on success (an
unstable design is an answer, ``"stable": false``); 2 for bad input, with one line
on stderr, before any computation; 3 for a solver failure, with its status; 130 on
Ctrl-C. With ``--json`` stdout holds one strict-JSON object with ``mbopt_version``,
``command`` and ``status`` (``ok``, ``failed``, ``interrupted``) whatever happens
after the input was accepted.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import click

from mbopt import (
    _cli_sensing,  # noqa: F401  (registers identify, ... on the group)
)
from mbopt._cli_common import _finite, _load, _plot_path, _print_table, _set_option, cli
from mbopt._cli_outputs import Outputs, emit, out_option
from mbopt._cli_variants import _codesign_b, _codesign_design, _follow_mpc
from mbopt._contract import JobContext, run_cli
from mbopt._progress import solver_progress
from mbopt.errors import ConfigError

__all__ = ["cli", "main"]

log = logging.getLogger(__name__)

@cli.command()
@click.option("--alpha1", type=float, default=0.1, show_default=True, callback=_finite,
              help="kG/E.")
@click.option("--alpha2", type=float, default=1000.0, show_default=True, callback=_finite,
              help="A l^2 / I.")
@click.option("--alpha3", type=float, default=0.0, show_default=True, callback=_finite,
              help="Distributed spring stiffness of the beam.")
@click.option("-n", "--modes", "n", type=int, default=7, show_default=True,
              help="Number of elastic modes.")
@click.option("--all", "show_all", is_flag=True,
              help="List every root, rigid-like ones too, with its rigid-body share.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def modes(alpha1: float, alpha2: float, alpha3: float, n: int, show_all: bool,
          as_json: bool) -> None:
    """Natural frequencies of the free-free Timoshenko beam (elastic modes)."""
    from mbopt.jobs.modes.run import run_modes
    from mbopt.jobs.modes.scenario import ModesScenario

    with JobContext("modes", as_json=as_json) as job:
        sc = ModesScenario(alpha1=alpha1, alpha2=alpha2, alpha3=alpha3, n=n,
                           show_all=show_all)
        job.accepted()
        res = run_modes(sc)
        if job.emit(res.to_dict()):
            return
        from rich.table import Table

        table = Table(title=f"Modes, alpha1={alpha1:g}, alpha2={alpha2:g}, "
                            f"alpha3={alpha3:g}")
        if show_all and res.roots:
            for col in ("root", "omega", "symmetric about x=1/2", "rigid share", "kind"):
                table.add_column(col, justify="right")
            for i, r in enumerate(res.roots, start=1):
                table.add_row(str(i), f"{r['omega']:.6f}", "yes" if r["symmetric"] else "no",
                              f"{r['rigid_share']:.4f}", str(r["kind"]))
        else:
            table.add_column("n", justify="right")
            table.add_column("omega", justify="right")
            table.add_column("symmetric about x=1/2", justify="center")
            for i, (w, s) in enumerate(zip(res.omega, res.symmetric, strict=True), start=1):
                table.add_row(str(i), f"{w:.6f}", "yes" if s else "no")
        _print_table(table)


@cli.command()
@click.argument("scenario", required=False, type=click.Path(dir_okay=False))
@click.option("--profile", type=click.Choice(["valley", "valley_sin", "expression"]),
              help="Profile kind (overrides the scenario).")
@click.option("--expression", help="Profile eta(x, t) for --profile expression.")
@click.option("--alpha3", type=float, callback=_finite, help="Linear leg stiffness.")
@click.option("--alpha4", type=float, callback=_finite, help="Rotational leg stiffness.")
@click.option("--damping", type=float, callback=_finite,
              help="Sets alpha_w = alpha_psi = DAMPING.")
@click.option("--omega-star", type=float, callback=_finite,
              help="Damping frequency (default: omega_1 of the free beam).")
@click.option("--modes", type=int, help="Number of modes.")
@click.option("--t-end", type=float, callback=_finite, help="Horizon.")
@_set_option
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@click.option("--plot", help="Write a figure (.png, .pdf or .svg).")
@out_option
def track(scenario: str | None, profile: str | None, expression: str | None,
          alpha3: float | None, alpha4: float | None, damping: float | None,
          omega_star: float | None, modes: int | None, t_end: float | None,
          sets: tuple[str, ...], as_json: bool, plot: str | None,
          outputs: Outputs | None) -> None:
    """Shape tracking (model A): errors at the end of the horizon and stability."""
    from mbopt.jobs.registry import job as registry_job
    from mbopt.jobs.track.scenario import TrackScenario

    with JobContext("track", as_json=as_json) as job:
        plot_path = _plot_path(plot, scenario)
        sc = _load("track", scenario, sets, default=lambda: TrackScenario(name="flags"))
        sc = sc.with_overrides(profile_kind=profile, expression=expression, alpha3=alpha3,
                               alpha4=alpha4, alpha_w=damping, alpha_psi=damping,
                               omega_star=omega_star, modes=modes, t_end=t_end)
        job.accepted()
        outcome = registry_job("track").run(sc)
        if plot_path is not None:
            from mbopt.plotting import plot_tracking

            plot_tracking(outcome, plot_path)
        d = outcome.to_dict()
        if emit(job, outcome, d, outputs):
            return
        if not outcome.stable:
            click.echo(f"unstable: largest eigenvalue real part "
                       f"{d['max_real_eigenvalue']:.4g}; no result")
            return
        click.echo(f"{sc.name}: eps_w = {d['eps_w']:.4e}, eps_psi = {d['eps_psi']:.4e} at "
                   f"t = {d['t_end']:g} (stable, max Re = {d['max_real_eigenvalue']:.3g})")


@cli.command()
@click.argument("scenario", type=click.Path(dir_okay=False))
@click.option("--transcription", type=click.Choice(["collocation", "exact"]),
              default="collocation", show_default=True,
              help="Radau collocation, or shooting on the exact discretisation (same "
                   "optimum to 3e-5, about 14x slower).")
@_set_option
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@click.option("--plot", help="Write a figure of the schedules (.png, .pdf or .svg).")
def schedule(scenario: str, transcription: str, sets: tuple[str, ...], as_json: bool,
             plot: str | None) -> None:
    """Optimise leg-stiffness schedules alpha3(t), alpha4(t) for model A (Ipopt)."""
    from mbopt.jobs.registry import job as registry_job

    with JobContext("schedule", as_json=as_json) as job:
        plot_path = _plot_path(plot, scenario)
        pb = _load("schedule", scenario, sets)
        job.accepted()
        with solver_progress("schedule"):
            res = registry_job("schedule").run(pb, method=transcription)
        if plot_path is not None:
            from mbopt.plotting import plot_schedule

            plot_schedule(res, plot_path)
        d = res.to_dict()
        if job.emit(d):
            return
        click.echo(f"tracking cost {d['tracking_cost']:.6g} against "
                   f"{d['baseline_tracking_cost']:.6g} for the best constant gains "
                   f"alpha3={d['baseline_gains']['alpha3']:g}, "
                   f"alpha4={d['baseline_gains']['alpha4']:g} "
                   f"({100 * d['improvement']:.1f}% lower; {d['solver_status']}, "
                   f"{d['iterations']} iterations, {d['wall_s']:.1f} s)")


@cli.command()
@click.argument("scenario", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@click.option("--plot", help="Write a figure (.png, .pdf or .svg): the cost over the design "
                             "box, or for a design file the designed fields, the front and "
                             "the bound sensitivities.")
@click.option("--pareto", type=click.IntRange(0, 50), default=0, show_default=True,
              help="Points of the tracking-stiffness Pareto front (epsilon-constraint; for "
                   "a design file, a sweep of the price weight rho_s).")
@_set_option
@out_option
def codesign(scenario: str, as_json: bool, plot: str | None, pareto: int,
             sets: tuple[str, ...], outputs: Outputs | None) -> None:
    """Co-design the legs: model A's stiffnesses (uniform or on segments along the body,
    and the damping) under a certified margin, or, for a file with ``[codesign] model =
    "B"``, model B's leg stiffness and path-following gains with the head-force
    trajectory."""
    from mbopt.design.problem import DesignProblem
    from mbopt.design.robust import RobustDesignProblem
    from mbopt.jobs.codesign.scenario import CodesignProblem
    from mbopt.jobs.registry import job as registry_job

    with JobContext("codesign", as_json=as_json) as job:
        plot_path = _plot_path(plot, scenario)
        pb = _load("codesign", scenario, sets)
        if isinstance(pb, (DesignProblem, RobustDesignProblem)):
            _codesign_design(job, pb, pareto=pareto, plot_path=plot_path, outputs=outputs)
            return
        if not isinstance(pb, CodesignProblem):
            _codesign_b(job, pb, pareto=pareto, plot_path=plot_path, outputs=outputs)
            return
        job.accepted()
        with solver_progress("codesign model A"):
            res = registry_job("codesign").run(pb, pareto=pareto)
        if plot_path is not None:
            from mbopt.jobs.codesign.plot import plot_codesign

            plot_codesign(pb, res, plot_path)
        d = res.to_dict()
        if emit(job, res, d, outputs):
            return
        gb = d["grid_best"]
        grid = ("no grid design meets the margin" if gb is None else
                f"best grid design alpha3={gb['design']['alpha3']:g}, "
                f"alpha4={gb['design']['alpha4']:g}: cost {gb['cost']:.6g}")
        damping = (f", alpha_w={d['design']['alpha_w']:.4g}, "
                   f"alpha_psi={d['design']['alpha_psi']:.4g}" if d.get("design_damping")
                   else "")
        scen = d.get("scenarios") or []
        agg = f"; {d['aggregate']} over {len(scen)} scenarios" if len(scen) > 1 else ""
        click.echo(f"alpha3={d['design']['alpha3']:.6g}, alpha4={d['design']['alpha4']:.6g}"
                   f"{damping}: cost {d['cost']:.6g} (tracking {d['tracking_cost']:.6g}, "
                   f"stiffness {d['stiffness_cost']:.6g}){agg}; spectral abscissa "
                   f"{d['spectral_abscissa']:.4g}; {grid} ({d['solver_status']}, "
                   f"{d['wall_s']:.1f} s)")


@cli.command()
@click.argument("scenario", type=click.Path(dir_okay=False))
@click.option("--controller", type=click.Choice(["passivity", "optimal", "mpc"]),
              default="passivity", show_default=True,
              help="Passivity law (eq 5.72), Ipopt-optimised head forces, or the "
                   "receding-horizon head-force MPC ([mpc] table).")
@click.option("--transcription", type=click.Choice(["multiple-shooting", "collocation"]),
              default=None, help="OCP transcription (default: the scenario's [optimal]).")
@_set_option
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@click.option("--plot", help="Write a figure (.png, .pdf or .svg).")
@out_option
def follow(scenario: str, controller: str, transcription: str | None, sets: tuple[str, ...],
           as_json: bool, plot: str | None, outputs: Outputs | None) -> None:
    """Path following (model B core, quasi-static morphing): passivity law or optimal forces.

    With --controller optimal the head forces are optimised over the horizon
    (tracking error + effort, effort at most the passivity law's), warm-started
    from the passivity run, and executed on the same plant: by default as a
    feedforward tracked by the passivity law (``[optimal] execution =
    "tracking"``), or open loop (``execution = "open-loop"``). Both runs' numbers
    are reported.
    """
    from mbopt.jobs._adapters import check_follow_options
    from mbopt.jobs.registry import job as registry_job

    with JobContext("follow", as_json=as_json) as job:
        plot_path = _plot_path(plot, scenario)
        sc = _load("follow", scenario, sets)
        check_follow_options(controller, transcription)
        if controller == "mpc":
            _follow_mpc(job, sc, plot_path, outputs)
            return
        job.accepted()
        from mbopt._progress import progress

        with progress(f"follow {sc.name} ({controller})") as update:
            out = registry_job("follow").run(sc, controller=controller,
                                             transcription=transcription, progress=update)
        if plot_path is not None:
            from mbopt.plotting import plot_follow

            plot_follow(sc.controller, out.result, plot_path, baseline=out.baseline)
        d = out.to_dict()
        if emit(job, out, d, outputs, solver_status=out.solver_status):
            return
        click.echo(f"{d['controller']}: max head error {d['max_head_error']:.4g}, rms "
                   f"{d['rms_head_error']:.4g}, int |e|^2 dt "
                   f"{d['integrated_head_error']:.4g}, max orientation error "
                   f"{d['max_orientation_error']:.4g}, effort {d['effort']:.4g}, t_end "
                   f"{d['t_end']:g}")
        if "passivity" in d:
            b = d["passivity"]
            click.echo(f"passivity: max head error {b['max_head_error']:.4g}, rms "
                       f"{b['rms_head_error']:.4g}, int |e|^2 dt "
                       f"{b['integrated_head_error']:.4g}, effort {b['effort']:.4g} "
                       f"({out.solver_status}, {d['iterations']} iterations, "
                       f"{d['solve_s']:.1f} s)")


@cli.command()
@click.argument("scenario", type=click.Path(dir_okay=False))
@click.option("--steps", type=click.IntRange(min=1, max=1_000_000),
              help="Closed-loop steps (default: the scenario's mpc.steps).")
@click.option("--formulation", help="Linear MPC's QP (default: mpc.formulation): sparse, "
                                    "condensed, auto (the fastest measured).")
@click.option("--solver", help="Its solver (default: mpc.solver): sparse: osqp, casadi-osqp, "
                               "qpoases, daqp, proxqp; condensed: daqp, qpoases, pdas; auto.")
@_set_option
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@click.option("--plot", help="Write a figure of the closed loop (.png, .pdf or .svg).")
@out_option
def mpc(scenario: str, steps: int | None, formulation: str | None, solver: str | None,
        sets: tuple[str, ...], as_json: bool, plot: str | None,
        outputs: Outputs | None) -> None:
    """Model-A MPC of a scenario: linear MPC with actuators, or NMPC/RTI of the leg
    stiffnesses ([controller] kind)."""
    from mbopt._progress import progress
    from mbopt.jobs.overrides import parse_set
    from mbopt.jobs.registry import job as registry_job

    with JobContext("mpc", as_json=as_json) as job:
        plot_path = _plot_path(plot, scenario)
        opts = {"mpc.steps": steps, "mpc.formulation": formulation, "mpc.solver": solver}
        sc = registry_job("mpc").load(scenario, overrides={  # options after --set
            **parse_set(sets), **{k: v for k, v in opts.items() if v is not None}})
        job.accepted()
        with progress("MPC", total=float(sc.mpc.steps)) as advance:
            res = registry_job("mpc").run(sc, callback=lambda k: advance(k + 1))
        if plot_path is not None:
            res.plot(plot_path)
        d = res.to_dict()
        if emit(job, res, d, outputs):
            return
        click.echo(f"{sc.name}: J = {d['closed_loop_cost']:.6g} over {d['steps']} steps, "
                   f"{d['backend']} {1e3 * d['per_step_median_s']:.2f} ms median / "
                   f"{1e3 * d['per_step_max_s']:.2f} ms max per step, "
                   f"{d['failed_steps']} failed, max violation "
                   f"{d['max_constraint_violation']:.2e}"
                   + ("" if d.get("estimator", "state") == "state" or
                      d.get("estimation_rms") is None else
                      f", {d['estimator']} estimate RMS {d['estimation_rms']:.2e}"))


@cli.group()
def study() -> None:
    """Design studies: one problem, one job, many points (grid, random, Latin hypercube)."""


@study.command("run")
@click.argument("study_file", metavar="STUDY.toml", type=click.Path(dir_okay=False))
@click.option("--workers", type=int, default=1, show_default=True,
              help="Local worker processes (1: run the points in this process).")
@click.option("--scheduler", help="Dask scheduler address (tcp://host:8786): run there.")
@click.option("--out", "out_dir", help="Output folder (default: out/<study name>).")
@click.option("--restart", is_flag=True,
              help="Discard results written for another definition of the study.")
@_set_option
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def study_run(study_file: str, workers: int, scheduler: str | None, out_dir: str | None,
              restart: bool, sets: tuple[str, ...], as_json: bool) -> None:
    """Run the points of a study not yet in its results table (resumable; ``--set``:
    keys of the study file, e.g. ``--set study.name='"b"'``)."""
    from mbopt.jobs.study.run import run_study

    with JobContext("study", as_json=as_json) as job:
        st = _load("study", study_file, sets)
        if not 1 <= workers <= 1024:
            raise ConfigError(f"--workers must be in [1, 1024], got {workers}")
        out = Path(out_dir) if out_dir else Path("out") / st.name
        job.accepted()
        from mbopt._progress import progress

        with progress(f"study {st.name}", total=float(len(st.points))) as update:
            res = run_study(st, out, workers=workers, scheduler=scheduler, restart=restart,
                            progress=update)
        d = res.to_dict()
        if job.emit(d):
            return
        from rich.table import Table

        table = Table(title=f"study {st.name} ({st.job}): {d['points']} points, "
                            f"{d['ran']} run now, {d['skipped']} already done")
        for col in ("status", "rows"):
            table.add_column(col, justify="right")
        for status, n in sorted(res.counts.items()):
            table.add_row(status, str(n))
        _print_table(table)
        rate = "" if d["points_per_s"] is None else f", {d['points_per_s']:.3g} points/s"
        click.echo(f"{d['ran']} points in {d['wall_s']:.1f} s{rate} ({d['executor']}, "
                   f"{d['workers']} workers); table {d['results']}")
        failed = [r for r in res.rows if r["status"] != "ok"]
        for r in failed[:5]:
            click.echo(f"failed {r['point']}: {r['error']}")
        if len(failed) > 5:
            click.echo(f"... and {len(failed) - 5} more failed points (see the table)")
        if d.get("retried"):
            click.echo(f"{d['retried']} tasks resubmitted after lost workers")
        if d.get("lost"):
            click.echo(f"{d['lost']} points lost with their Dask workers; run again to "
                       f"compute them")


@study.command("report")
@click.argument("study_dir", metavar="DIR")
@click.option("--out", "out_file", help="The Markdown report (default: DIR/report.md); "
                                        "the figures are written beside it.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def study_report(study_dir: str, out_file: str | None, as_json: bool) -> None:
    """Write a study's report: tables and figures chosen by its shape."""
    from mbopt.jobs.study.report import write_report

    with JobContext("study", as_json=as_json) as job:
        rep = write_report(study_dir, out_file)
        job.accepted()
        if job.emit(rep.to_dict()):
            return
        click.echo(f"report {rep.path} ({rep.shape}, {rep.rows} rows, "
                   f"{len(rep.figures)} figures)")




def main(argv: Sequence[str] | None = None) -> None:
    """Entry point: run the CLI with mbopt's exit-code contract.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (default: ``sys.argv[1:]``).
    """
    run_cli(cli, argv)


if __name__ == "__main__":  # pragma: no cover
    main()
