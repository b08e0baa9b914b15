"""Command-line interface: ``mbopt modes``, ``track``, ``identify``, ``simulate-sensor``,
``schedule``, ``follow``.

Exit codes (the contract other tools rely on): 0 success (an unstable design
is a successful answer, ``"stable": false``); 2 bad input, with one line on
stderr; 3 a solver failure, with its status.
"""

from __future__ import annotations

import json
import logging
import math
import sys
from collections.abc import Callable, Sequence
from typing import Any

import click

from mbopt import __version__
from mbopt.errors import ConfigError, SolverError

__all__ = ["cli", "main"]

log = logging.getLogger(__name__)


def _fail(code: int, message: str) -> None:
    click.echo(f"mbopt: error: {message}", err=True)
    sys.exit(code)


def _finite(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        raise click.BadParameter(f"must be finite, got {value}")
    return value


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="mbopt")
@click.option("-v", "--verbose", count=True, help="Log progress (-v info, -vv debug).")
def cli(verbose: int) -> None:
    """mbopt: models of a millipede-inspired Timoshenko-beam robot."""
    level = logging.WARNING - 10 * min(verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")


@cli.command()
@click.option("--alpha1", type=float, default=0.1, show_default=True, callback=_finite,
              help="kG/E.")
@click.option("--alpha2", type=float, default=1000.0, show_default=True, callback=_finite,
              help="A l^2 / I.")
@click.option("--alpha3", type=float, default=0.0, show_default=True, callback=_finite,
              help="Distributed spring stiffness of the beam.")
@click.option("-n", "--modes", "n", type=int, default=7, show_default=True,
              help="Number of elastic modes.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def modes(alpha1: float, alpha2: float, alpha3: float, n: int, as_json: bool) -> None:
    """Natural frequencies of the free-free Timoshenko beam (elastic modes)."""
    from mbopt.beam.modes import ModalBasis

    basis = ModalBasis(alpha1=alpha1, alpha2=alpha2, alpha3=alpha3, n=n)
    om = [float(w) for w in basis.elastic()]
    if as_json:
        click.echo(json.dumps({"omega": om, "alpha1": alpha1, "alpha2": alpha2,
                               "alpha3": alpha3}))
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"Elastic modes, alpha1={alpha1:g}, alpha2={alpha2:g}, "
                        f"alpha3={alpha3:g}")
    table.add_column("n", justify="right")
    table.add_column("omega", justify="right")
    table.add_column("symmetric about x=1/2", justify="center")
    sym = basis.symmetric[~basis.is_rigid]
    for i, (w, s) in enumerate(zip(om, sym, strict=True), start=1):
        table.add_row(str(i), f"{w:.6f}", "yes" if s else "no")
    Console().print(table)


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
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@click.option("--plot", type=click.Path(dir_okay=False), help="Write a PNG figure.")
def track(scenario: str | None, profile: str | None, expression: str | None,
          alpha3: float | None, alpha4: float | None, damping: float | None,
          omega_star: float | None, modes: int | None, t_end: float | None,
          as_json: bool, plot: str | None) -> None:
    """Shape tracking (model A): errors at the end of the horizon and stability."""
    from mbopt.scenario import TrackScenario, load_scenario
    from mbopt.track import run_tracking

    sc = load_scenario(scenario) if scenario else TrackScenario(name="flags")
    sc = sc.with_overrides(profile_kind=profile, expression=expression, alpha3=alpha3,
                           alpha4=alpha4, alpha_w=damping, alpha_psi=damping,
                           omega_star=omega_star, modes=modes, t_end=t_end)
    outcome = run_tracking(sc)
    if plot:
        from mbopt.plotting import plot_tracking

        plot_tracking(outcome, plot)
    d = outcome.to_dict()
    if as_json:
        click.echo(json.dumps(d))
        return
    from rich.console import Console

    con = Console()
    if not outcome.stable:
        con.print(f"[bold red]unstable[/]: largest eigenvalue real part "
                  f"{d['max_real_eigenvalue']:.4g}; no result")
        return
    con.print(f"{sc.name}: eps_w = {d['eps_w']:.4e}, eps_psi = {d['eps_psi']:.4e} at "
              f"t = {d['t_end']:g} (stable, max Re = {d['max_real_eigenvalue']:.3g})")


@cli.command()
@click.argument("data", type=click.Path(dir_okay=False))
@click.option("--experiment", "experiment_path", type=click.Path(dir_okay=False),
              help="Experiment TOML (default: the thesis's chapter-6 settings).")
@click.option("--method", type=click.Choice(["ipopt", "nelder-mead", "least-squares"]),
              default="ipopt", show_default=True, help="Solver.")
@click.option("--profile/--no-profile", "do_profile", default=None,
              help="Profile-likelihood intervals (default: the experiment's setting).")
@click.option("--multistart", type=int, help="Extra random starts.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@click.option("--plot", type=click.Path(dir_okay=False), help="Write a PNG of the fit.")
def identify(data: str, experiment_path: str | None, method: str, do_profile: bool | None,
             multistart: int | None, as_json: bool, plot: str | None) -> None:
    """Identify the substrate parameters (beta1, beta2, beta_mu) from sensor data."""
    from dataclasses import replace

    from mbopt.identification.data import read_measurements
    from mbopt.identification.experiment import load_experiment
    from mbopt.identification.identify import identify as run_identify
    from mbopt.identification.problem import SensorProblem

    ex = load_experiment(experiment_path)
    if multistart is not None:
        ex = replace(ex, multistart=multistart)
    meas = read_measurements(data)
    prob = SensorProblem(ex, meas)
    res = run_identify(ex, meas, method=method, problem=prob, profile=do_profile)
    if plot:
        from mbopt.plotting import plot_identification

        plot_identification(prob, res, plot)
    if as_json:
        click.echo(json.dumps(res.to_dict()))
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{ex.name}: {method} ({res.status}, {res.iterations} iterations, "
                        f"{res.wall_s:.3f} s)")
    for col in ("parameter", "estimate", "std. error", "95% CI (Gauss-Newton)"):
        table.add_column(col, justify="right")
    if res.profile_ci95 is not None:
        table.add_column("95% CI (profile)", justify="right")
    for i, name in enumerate(res.names):
        row = [name, f"{res.theta[i]:.4g}", f"{res.stderr[i]:.2g}",
               f"[{res.ci95[i, 0]:.4g}, {res.ci95[i, 1]:.4g}]"]
        if res.profile_ci95 is not None:
            lo, hi = res.profile_ci95[i]
            # NaN: the profile stays below the threshold up to the bound
            los = f"<= {prob.lower[i]:.4g} (bound)" if lo != lo else f"{lo:.4g}"
            his = f">= {prob.upper[i]:.4g} (bound)" if hi != hi else f"{hi:.4g}"
            row.append(f"[{los}, {his}]")
        table.add_row(*row)
    con = Console()
    con.print(table)
    if res.identifiable:
        con.print(f"verdict: identified (residual RMS {res.residual_rms:.3g}, "
                  f"condition {res.condition:.2g})")
    else:
        con.print("verdict: [bold yellow]weakly identified[/]: " + "; ".join(res.warnings))


@cli.command("simulate-sensor")
@click.option("--experiment", "experiment_path", type=click.Path(dir_okay=False),
              help="Experiment TOML (default: the thesis's chapter-6 settings).")
@click.option("--beta1", type=float, required=True, callback=_finite)
@click.option("--beta2", type=float, required=True, callback=_finite)
@click.option("--beta-mu", "beta_mu", type=float, required=True, callback=_finite)
@click.option("--noise", type=float, default=0.04, show_default=True, callback=_finite,
              help="Noise std as a fraction of each quantity's max |signal|.")
@click.option("--seed", type=int, default=1, show_default=True)
@click.option("--t-end", type=float, default=100.0, show_default=True, callback=_finite)
@click.option("--rate", type=float, default=1.0, show_default=True, callback=_finite,
              help="Samples per unit time.")
@click.option("--sensors", default="0.5,0.75", show_default=True,
              help="Comma-separated sensor positions in [0, 1].")
@click.option("--no-psi", is_flag=True, help="Measure w only.")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="CSV file to write (t,x,w,psi).")
def simulate_sensor(experiment_path: str | None, beta1: float, beta2: float, beta_mu: float,
                    noise: float, seed: int, t_end: float, rate: float, sensors: str,
                    no_psi: bool, output: str) -> None:
    """Write synthetic sensor measurements for an experiment."""
    from mbopt.identification.data import simulate_measurements
    from mbopt.identification.experiment import load_experiment

    try:
        xs = [float(s) for s in sensors.split(",") if s.strip()]
    except ValueError:
        raise ConfigError(f"--sensors must be comma-separated numbers, got {sensors!r}") from None
    ex = load_experiment(experiment_path)
    meas = simulate_measurements(ex, beta1=beta1, beta2=beta2, beta_mu=beta_mu, t_end=t_end,
                                 rate=rate, sensors=xs, noise=noise, seed=seed,
                                 with_psi=not no_psi)
    path = meas.write_csv(output)
    click.echo(f"wrote {meas.t.size} rows to {path}")


@cli.command()
@click.argument("scenario", type=click.Path(dir_okay=False))
@click.option("--transcription", type=click.Choice(["exact", "collocation"]),
              default="exact", show_default=True,
              help="Shooting on the exact discretisation, or Radau collocation.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def schedule(scenario: str, transcription: str, as_json: bool) -> None:
    """Optimise leg-stiffness schedules alpha3(t), alpha4(t) for model A (Ipopt)."""
    from mbopt.ocp.schedule import load_schedule, solve_schedule

    if transcription == "collocation":
        from mbopt.ocp import Collocation

        res = solve_schedule(load_schedule(scenario), method=Collocation())
    else:
        res = solve_schedule(load_schedule(scenario))
    d = res.to_dict()
    if as_json:
        click.echo(json.dumps(d))
        return
    click.echo(f"tracking cost {d['tracking_cost']:.6g} against {d['baseline_tracking_cost']:.6g}"
               f" for the best constant gains alpha3={d['baseline_gains']['alpha3']:g}, "
               f"alpha4={d['baseline_gains']['alpha4']:g} ({100 * d['improvement']:.1f}% lower;"
               f" {d['status']}, {d['iterations']} iterations, {d['wall_s']:.1f} s)")


@cli.command()
@click.argument("scenario", type=click.Path(dir_okay=False))
@click.option("--controller", type=click.Choice(["passivity", "optimal"]),
              default="passivity", show_default=True,
              help="Passivity law (eq 5.72) or Ipopt-optimised head forces.")
@click.option("--transcription", type=click.Choice(["multiple-shooting", "collocation"]),
              default=None, help="OCP transcription (default: the scenario's [optimal]).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@click.option("--plot", type=click.Path(dir_okay=False), help="Write a PNG figure.")
def follow(scenario: str, controller: str, transcription: str | None, as_json: bool,
           plot: str | None) -> None:
    """Path following (model B core, quasi-static morphing): passivity law or optimal forces.

    With --controller optimal the head forces are optimised over the horizon
    (tracking error + effort, effort at most the passivity law's), warm-started
    from the passivity run, and replayed open loop on the same plant; both runs'
    numbers are reported.
    """
    from mbopt.control.passivity import load_follow

    ctl, t_end, samples, xi0 = load_follow(scenario)
    if controller == "passivity":
        res = ctl.simulate(t_end, samples=samples, xi0=xi0)
        base = None
        d = res.to_dict()
    else:
        from mbopt.control.optimal import load_optimal
        from mbopt.ocp import Collocation, MultipleShooting

        ocp, method, solver = load_optimal(scenario, ctl, t_end)
        if transcription == "collocation" and not isinstance(method, Collocation):
            method = Collocation()
        elif transcription == "multiple-shooting" and not isinstance(method,
                                                                      MultipleShooting):
            method = MultipleShooting()
        out = ocp.solve(xi0, method=method, solver=solver, samples=samples)
        res, base = out.replay, out.passivity
        d = out.to_dict()
    if plot:
        from mbopt.plotting import plot_follow

        plot_follow(ctl, res, plot, baseline=base)
    if as_json:
        click.echo(json.dumps(d))
        return
    click.echo(f"{d['controller']}: max head error {d['max_head_error']:.4g}, rms "
               f"{d['rms_head_error']:.4g}, int |e|^2 dt {d['integrated_head_error']:.4g}, "
               f"max orientation error {d['max_orientation_error']:.4g}, effort "
               f"{d['effort']:.4g}, t_end {d['t_end']:g}")
    if "passivity" in d:
        b = d["passivity"]
        click.echo(f"passivity: max head error {b['max_head_error']:.4g}, rms "
                   f"{b['rms_head_error']:.4g}, int |e|^2 dt "
                   f"{b['integrated_head_error']:.4g}, effort {b['effort']:.4g} "
                   f"({d['status']}, {d['iterations']} iterations, {d['solve_s']:.1f} s)")


def main(argv: Sequence[str] | None = None) -> None:
    """Entry point: run the CLI with mbopt's exit-code contract.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (default: ``sys.argv[1:]``).
    """
    runner: Callable[..., Any] = cli.main
    try:
        runner(args=list(argv) if argv is not None else None, prog_name="mbopt",
               standalone_mode=False)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except click.exceptions.Abort:
        _fail(2, "aborted")
    except click.ClickException as exc:
        _fail(2, exc.format_message().replace("\n", " "))
    except ConfigError as exc:
        _fail(2, str(exc).replace("\n", " "))
    except SolverError as exc:
        _fail(3, f"solver failed (status {exc.status}): {str(exc).splitlines()[0]}")
    except OSError as exc:
        _fail(2, f"{exc.strerror or exc}: {getattr(exc, 'filename', '')}")
    except KeyboardInterrupt:  # pragma: no cover
        _fail(130, "interrupted")


if __name__ == "__main__":  # pragma: no cover
    main()
