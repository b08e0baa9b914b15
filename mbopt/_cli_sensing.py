"""The sensing commands of the command line: ``mbopt identify``, ``simulate-sensor``,
``design-experiment`` and ``reconstruct`` (registered on :data:`mbopt.cli.cli`)."""

from __future__ import annotations

import click

from mbopt._cli_common import _finite, _load, _plot_path, _print_table, _set_option, cli
from mbopt._cli_outputs import Outputs, emit, out_option
from mbopt._contract import JobContext
from mbopt._progress import solver_progress
from mbopt.errors import ConfigError

__all__: list[str] = []


@cli.command()
@click.argument("data", type=click.Path(dir_okay=False))
@click.option("--experiment", "experiment_path", type=click.Path(dir_okay=False),
              help="Experiment TOML (default: the thesis's chapter-6 settings).")
@click.option("--method", type=click.Choice(["ipopt", "nelder-mead", "least-squares"]),
              default="ipopt", show_default=True, help="Solver.")
@click.option("--profile/--no-profile", "do_profile", default=None,
              help="Profile-likelihood intervals (default: the experiment's setting).")
@click.option("--multistart", type=int,
              help="Extra space-filling starts (default 8; 0: the initial point only).")
@click.option("--level", type=float, callback=_finite,
              help="Confidence level of the intervals, in (0, 1) (default: the "
                   "experiment's identify.level, 0.95).")
@click.option("--estimate-initial-state/--no-estimate-initial-state", "estimate_x0",
              default=None,
              help="Estimate the initial modal state too, or start from rest "
                   "(default: the experiment's identify.estimate_initial_state).")
@_set_option
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@click.option("--plot", help="Write a figure of the fit (.png, .pdf or .svg).")
@out_option
def identify(data: str, experiment_path: str | None, method: str, do_profile: bool | None,
             multistart: int | None, level: float | None, estimate_x0: bool | None,
             sets: tuple[str, ...], as_json: bool, plot: str | None,
             outputs: Outputs | None) -> None:
    """Identify the substrate parameters (beta1, beta2, beta_mu) from sensor data."""
    from dataclasses import replace

    from mbopt.identification.data import read_measurements
    from mbopt.jobs.identify.scenario import load_experiment
    from mbopt.jobs.registry import job as registry_job

    with JobContext("identify", as_json=as_json) as job:
        plot_path = _plot_path(plot, data, experiment_path)
        ex = _load("identify", experiment_path, sets, default=lambda: load_experiment(None))
        if level is not None:
            ex = replace(ex, level=level)  # ConfigError unless 0 < level < 1
        meas = read_measurements(data, experiment=ex)
        if multistart is not None and not 0 <= multistart <= 100:
            raise ConfigError(f"--multistart must be in [0, 100], got {multistart}")
        job.accepted()
        with solver_progress(f"identify {ex.name}"):
            out = registry_job("identify").run(ex, data=meas, method=method,
                                               profile=do_profile, multistart=multistart,
                                               estimate_initial_state=estimate_x0)
        res, prob = out.result, out.problem
        if plot_path is not None:
            from mbopt.plotting import plot_identification

            plot_identification(prob, res, plot_path)
        if emit(job, out, out.to_dict(), outputs):
            return
        from rich.table import Table

        pct = f"{100 * res.level:g}%"
        table = Table(title=f"{ex.name}: {method} ({res.status}, {res.iterations} "
                            f"iterations, {res.wall_s:.3f} s)")
        kinds = set(res.interval_kind or ("linear",))
        gn = f"{pct} CI (Gauss-Newton, {kinds.pop()})" if len(kinds) == 1 else \
            f"{pct} CI (Gauss-Newton)"
        for col in ("parameter", "estimate", "std. error", gn):
            table.add_column(col, justify="right")
        if res.profile_ci is not None:
            table.add_column(f"{pct} CI (profile)", justify="right")
        for i, name in enumerate(res.names):
            row = [name, f"{res.theta[i]:.4g}", f"{res.stderr[i]:.2g}",
                   f"[{res.interval[i, 0]:.4g}, {res.interval[i, 1]:.4g}]"]
            if res.profile_ci is not None:
                lo, hi = res.profile_ci[i]
                # NaN: the profile stays below the threshold up to the bound
                los = f"<= {prob.lower[i]:.4g} (bound)" if lo != lo else f"{lo:.4g}"
                his = f">= {prob.upper[i]:.4g} (bound)" if hi != hi else f"{hi:.4g}"
                row.append(f"[{los}, {his}]")
            table.add_row(*row)
        _print_table(table)
        for name, side in res.at_bound.items():
            i = res.names.index(name)
            b = prob.lower[i] if side == "lower" else prob.upper[i]
            click.echo(f"warning: {name} sits on its {side} bound {b:.4g}: its interval is "
                       f"one-sided; the covariance of the others holds {name} fixed there")
        if res.physical is not None:
            ph = res.physical
            parts = []
            for k, v in ph["estimates"].items():
                lo, hi = ph["ci"][k]
                ci = "" if lo is None else f" [{lo:.4g}, {hi:.4g}]"
                parts.append(f"{k} = {v:.4g}{ci} {ph['units'][k]}")
            click.echo(f"physical ({pct} CI, tau = {ph['tau_s']:.4g} s): " + ", ".join(parts))
        if res.identifiable:
            click.echo(f"verdict: identified (residual RMS {res.residual_rms:.3g}, "
                       f"condition {res.condition:.2g})")
        else:
            click.echo("verdict: weakly identified: " + "; ".join(res.warnings))


@cli.command("simulate-sensor")
@click.option("--experiment", "experiment_path", type=click.Path(dir_okay=False),
              help="Experiment TOML (default: the thesis's chapter-6 settings).")
@click.option("--beta1", type=float, required=True, callback=_finite)
@click.option("--beta2", type=float, required=True, callback=_finite)
@click.option("--beta-mu", "beta_mu", type=float, required=True, callback=_finite)
@click.option("--noise", type=float, callback=_finite,
              help="Noise std as a fraction of each quantity's max |signal| (default: the "
                   "experiment's [measurement], else 0.04).")
@click.option("--seed", type=int, default=1, show_default=True, help="In [0, 2^32 - 1].")
@click.option("--t-end", type=float, callback=_finite,
              help="Last sample time (default: the experiment's [measurement], else 100).")
@click.option("--rate", type=float, callback=_finite,
              help="Samples per unit time (default: the experiment's [measurement], else 1).")
@click.option("--sensors",
              help="Comma-separated sensor positions in [0, 1] (default: the experiment's "
                   "[measurement], else the thesis's 0.5,0.75).")
@click.option("--psi/--no-psi", "with_psi", default=None,
              help="Measure psi too, or w only (default: the experiment's [measurement], "
                   "else both).")
@click.option("-o", "--output", required=True, help="CSV file to write (t,x,w,psi).")
@_set_option
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def simulate_sensor(experiment_path: str | None, beta1: float, beta2: float, beta_mu: float,
                    noise: float | None, seed: int, t_end: float | None, rate: float | None,
                    sensors: str | None, with_psi: bool | None, output: str,
                    sets: tuple[str, ...], as_json: bool) -> None:
    """Write synthetic sensor measurements for an experiment (``--set``: its keys).

    Sampling settings not given on the command line are the experiment file's
    ``[measurement]`` table (``mbopt design-experiment -o`` writes one), else the
    thesis's.
    """
    from mbopt.io.atomic import check_output
    from mbopt.jobs.identify.scenario import load_experiment
    from mbopt.jobs.registry import job as registry_job
    from mbopt.jobs.simulate_sensor.scenario import planned_simulation

    with JobContext("simulate-sensor", as_json=as_json) as job:
        out = check_output(output, option="--output", inputs=(experiment_path,))
        xs = None
        if sensors is not None:
            try:
                xs = tuple(float(s) for s in sensors.split(",") if s.strip())
            except ValueError:
                raise ConfigError(f"--sensors must be comma-separated numbers, got "
                                  f"{sensors!r}") from None
        ex = _load("identify", experiment_path, sets, default=lambda: load_experiment(None))
        sim = planned_simulation(ex.measurement, beta1=beta1, beta2=beta2, beta_mu=beta_mu,
                                 seed=seed, noise=noise, t_end=t_end, rate=rate,
                                 sensors=xs, with_psi=with_psi)
        job.accepted()
        res = registry_job("simulate-sensor").run(sim, experiment=ex, output=out)
        if job.emit(res.to_dict()):
            return
        click.echo(f"wrote {res.data.t.size} rows to {res.path}")


@cli.command("design-experiment")
@click.option("--experiment", "experiment_path", type=click.Path(dir_okay=False),
              help="Baseline experiment TOML (default: the thesis's force experiment).")
@click.option("--sensors", type=click.IntRange(1, 20), default=2, show_default=True,
              help="Number of sensors to place.")
@click.option("--criterion", type=click.Choice(["D", "A", "E"]), default="D",
              show_default=True, help="D: max log det F; A: min sum of squared relative "
                                      "standard errors; E: max smallest eigenvalue.")
@click.option("-o", "--output", help="Write the designed experiment (TOML, read by "
                                     "identify --experiment and simulate-sensor).")
@_set_option
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def design_experiment(experiment_path: str | None, sensors: int, criterion: str,
                      output: str | None, sets: tuple[str, ...], as_json: bool) -> None:
    """Place sensors for identifying the substrate (optimal experiment design)."""
    from mbopt.io.atomic import check_output
    from mbopt.jobs.design_experiment import DesignSettings, write_designed_experiment
    from mbopt.jobs.registry import job as registry_job

    with JobContext("design-experiment", as_json=as_json) as job:
        out = (check_output(output, option="--output", suffixes=(".toml",),
                            inputs=(experiment_path,)) if output else None)
        DesignSettings(sensors=sensors, criterion=criterion)  # ConfigError before the run
        if experiment_path is None and sets:
            raise ConfigError("--set needs --experiment (without it the thesis's force "
                              "experiment is designed)")
        ex = _load("design-experiment", experiment_path, sets) if experiment_path else None
        job.accepted()
        with solver_progress("design-experiment"):
            res = registry_job("design-experiment").run(ex, sensors=sensors,
                                                        criterion=criterion)
        if out is not None:
            write_designed_experiment(res, out)
        if job.emit(res.to_dict()):
            return
        click.echo(res.summary())
        if out is not None:
            click.echo(f"wrote {out}")


@cli.command()
@click.argument("data", type=click.Path(dir_okay=False))
@click.option("--scenario", "scenario_path", required=True, type=click.Path(dir_okay=False),
              help="Model-A scenario with a [reconstruct] table (TOML).")
@_set_option
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@click.option("--plot", help="Write a figure of the estimate and its band "
                             "(.png, .pdf or .svg).")
def reconstruct(data: str, scenario_path: str, sets: tuple[str, ...], as_json: bool,
                plot: str | None) -> None:
    """Reconstruct the substrate profile eta(x) or eta(x, t) from measured w and psi."""
    from mbopt.jobs.reconstruct import plot_reconstruction
    from mbopt.jobs.registry import job as registry_job

    with JobContext("reconstruct", as_json=as_json) as job:
        plot_path = _plot_path(plot, data, scenario_path)
        sc = _load("reconstruct", scenario_path, sets)
        job.accepted()
        out = registry_job("reconstruct").run(sc, data=data)
        if plot_path is not None:
            plot_reconstruction(out.result, plot_path)
        d = out.to_dict()
        if job.emit(d):
            return
        r = out.result
        k = r.eta.shape[0] - 1
        click.echo(f"{d['mode']} reconstruction from {d['readings']} readings at "
                   f"{len(d['sensors'])} sensors: eta in [{r.eta[k].min():.4g}, "
                   f"{r.eta[k].max():.4g}], mean band +-{float(r.band[k].mean()):.3g} at "
                   f"{100 * r.level:g} %, residual RMS {r.residual_rms:.3g}, "
                   f"{r.observable_rank} observable directions ({d['solver_status']})")
