"""Benchmark: the model-A MPC step time against the horizon N and the mode count n.

Run ``python -m studies.benchmarks.bench_mpc_scaling [--horizons 10,20,50,100,200]
[--modes 1,2,4,8,16] [--steps 30] [--backends osqp,...] [--budget 60]
[--out docs/figures/mpc_scaling.png] [--table docs/reports/mpc_scaling.csv]``.

Each point ``(N, n)`` is the benchmark of ``problems/mpc/benchmark_n2.toml`` with
``mpc.horizon = N`` and ``beam.modes = n`` (a new validated scenario per point). At
every point the minimal hand-written OSQP QP of
:func:`studies.benchmarks.bench_mpc_a.minimal_osqp` (the peer) runs the same closed loop
first, then each backend of :data:`mbopt.mpc.backends.BACKENDS` (default: all of them)
runs ``--steps`` steps through :func:`mbopt.jobs.mpc.run.run_mpc`. The time of a step is the
median over the steps of the QP solve (setup excluded; the median makes the first,
cold steps irrelevant); the ratio is backend / peer measured at the same point in the
same run. The benchmark's condition is an equal closed-loop cost: a row whose cost
departs from the peer's by more than :data:`COST_RTOL` (relative) is flagged.

The grid is, by default (``--grid lines``), the horizon sweep at each ``n`` of
``--line-modes`` (2 and 8) and the mode sweep at ``N = --line-horizon`` (20), which is
what the figure draws; ``--grid full`` runs every pair of ``--horizons`` x ``--modes``.
The slope of ``log(time)`` against ``log(N)`` is fitted per backend and ``n``
(linear growth in N: slope ~ 1).

A backend is skipped at a point (a row with status ``skipped`` and a note) when its
run there would exceed ``--budget`` seconds: it is stopped once over the budget,
predicted over it from its last smaller point (wall time times the square of the QP
size ratio), or already over it at a smaller point. The table (CSV) is rewritten
atomically after every point and re-read on start, so an interrupted run resumes
(rows with the same backend, N, n and steps are kept; a skipped row is retried with a
larger budget). Progress goes to stderr; Ctrl-C exits with 130. The timings are
wall-clock on whatever machine runs this: on a shared machine they are noisy.
"""

from __future__ import annotations

import argparse
import csv
import io
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from mbopt.errors import ConfigError
from mbopt.io.atomic import atomic_write_text, check_output, save_figure
from mbopt.jobs.mpc.build import build
from mbopt.jobs.mpc.run import run_mpc, with_overrides
from mbopt.jobs.mpc.scenario import MpcScenario, load_mpc_scenario, mpc_scenario_from_dict
from mbopt.jobs.overrides import apply_overrides
from mbopt.mpc.backends import BACKENDS
from studies.benchmarks.bench_mpc_a import backend_overrides, minimal_osqp

__all__ = ["COST_RTOL", "FIELDS", "PEER", "fit_slopes", "grid_points", "main",
           "measure_backend", "measure_peer", "plot_scaling", "read_table", "scenario_for",
           "write_table"]

#: The benchmark problem whose horizon and mode count are varied.
BASE = Path("problems/mpc/benchmark_n2.toml")

#: Row name of the minimal OSQP QP (the peer of every ratio).
PEER = "minimal-osqp"

#: Relative closed-loop cost difference to the peer above which a row is flagged
#: (the solvers run at eps = 1e-9, so equal QP solutions agree far below this).
COST_RTOL = 1e-4

#: Columns of the table.
FIELDS = ("backend", "horizon", "modes", "steps", "status", "median_ms", "max_ms",
          "setup_s", "wall_s", "peer_median_ms", "ratio", "cost", "peer_cost",
          "cost_rel_diff", "failed_steps", "variables", "budget_s", "load", "note")

_INT = ("horizon", "modes", "steps", "failed_steps", "variables")
_FLOAT = ("median_ms", "max_ms", "setup_s", "wall_s", "peer_median_ms", "ratio", "cost",
          "peer_cost", "cost_rel_diff", "budget_s", "load")


class _OverBudgetError(Exception):
    """Raised from the step callback when a run passes its time budget."""

    def __init__(self, steps: int, elapsed: float) -> None:
        super().__init__(f"{steps} steps in {elapsed:.1f} s")
        self.steps = steps
        self.elapsed = elapsed


def scenario_for(base: MpcScenario, *, horizon: int, modes: int, steps: int) -> MpcScenario:
    """The base scenario with another horizon, mode count and step count.

    Parameters
    ----------
    base : MpcScenario
        The benchmark scenario (not modified).
    horizon : int
        ``mpc.horizon`` (N).
    modes : int
        ``beam.modes`` (n).
    steps : int
        ``mpc.steps``.

    Returns
    -------
    MpcScenario
        A new validated scenario named ``<base>_N<horizon>_n<modes>``.
    """
    return mpc_scenario_from_dict(
        apply_overrides(base.document(), {"beam.modes": modes, "mpc.horizon": horizon,
                                          "mpc.steps": steps}),
        name=f"{base.name}_N{horizon}_n{modes}")


def grid_points(horizons: list[int], modes: list[int], *, grid: str,
                line_modes: list[int], line_horizon: int) -> list[tuple[int, int]]:
    """The ``(N, n)`` points to run, sorted by N then n (smaller problems first).

    Parameters
    ----------
    horizons, modes : list of int
        The values of N and n.
    grid : {"lines", "full"}
        ``"full"``: every pair; ``"lines"``: every N at each n of ``line_modes`` and
        every n at ``N = line_horizon``.
    line_modes : list of int
        Mode counts of the horizon sweeps (``"lines"``).
    line_horizon : int
        Horizon of the mode sweep (``"lines"``).

    Returns
    -------
    list of (int, int)
        Distinct points.
    """
    if grid == "full":
        pts = {(N, n) for N in horizons for n in modes}
    elif grid == "lines":
        pts = {(N, n) for N in horizons for n in line_modes}
        pts |= {(line_horizon, n) for n in modes}
    else:
        raise ConfigError(f"grid must be 'lines' or 'full', got {grid!r}")
    return sorted(pts)


def _load() -> float | None:
    """The 1-minute load average (``None`` where the system has none)."""
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else None


def _row(**kw: Any) -> dict[str, Any]:
    row: dict[str, Any] = dict.fromkeys(FIELDS)
    row["load"] = _load()
    row.update(kw)
    return row


def measure_peer(sc: MpcScenario) -> dict[str, Any]:
    """Run the minimal OSQP QP's closed loop on a scenario.

    Parameters
    ----------
    sc : MpcScenario
        The point (its horizon, modes, steps, bound and tolerance are used).

    Returns
    -------
    dict
        A table row (:data:`FIELDS`) for :data:`PEER`.
    """
    mp = sc.mpc
    t0 = time.perf_counter()
    b = build(with_overrides(sc, backend_overrides("osqp")))
    d, c = b.controller.plant, b.controller
    r = minimal_osqp(d.A, d.B, c.Q, c.R, b.model.initial_state(), N=mp.horizon,
                     umax=sc.input_bound(), steps=mp.steps, eps=mp.eps)
    wall = time.perf_counter() - t0
    nz, nu = d.B.shape
    med = 1e3 * r["median_s"]
    return _row(backend=PEER, horizon=mp.horizon, modes=sc.beam.modes,
                steps=mp.steps, status="ok", median_ms=med, max_ms=1e3 * r["max_s"],
                wall_s=wall, peer_median_ms=med, ratio=1.0, cost=r["cost"],
                peer_cost=r["cost"], cost_rel_diff=0.0, failed_steps=0,
                variables=(mp.horizon + 1) * nz + mp.horizon * nu, note="")


def measure_backend(sc: MpcScenario, backend: str, peer: dict[str, Any], *,
                    budget: float) -> dict[str, Any]:
    """Run one backend's closed loop on a scenario, stopped once over the budget.

    Parameters
    ----------
    sc : MpcScenario
        The point.
    backend : str
        A combination's label of :data:`mbopt.mpc.backends.BACKENDS`
        (:func:`backend_overrides`).
    peer : dict
        The peer's row at the same point (:func:`measure_peer`).
    budget : float
        Seconds (set-up included) after which the run is stopped and the row skipped.

    Returns
    -------
    dict
        A table row (:data:`FIELDS`).
    """
    mp = sc.mpc
    base = {"backend": backend, "horizon": mp.horizon, "modes": sc.beam.modes,
            "steps": mp.steps, "variables": peer["variables"], "budget_s": budget,
            "peer_median_ms": peer["median_ms"], "peer_cost": peer["cost"]}
    t0 = time.perf_counter()

    def check(k: int) -> None:
        el = time.perf_counter() - t0
        if el > budget:
            raise _OverBudgetError(k + 1, el)

    try:
        res = run_mpc(sc, overrides=backend_overrides(backend), callback=check)
    except _OverBudgetError as exc:
        return _row(**base, status="skipped", wall_s=exc.elapsed,
                    note=f"over the {budget:g} s budget after {exc.steps} of "
                         f"{mp.steps} steps")
    wall = time.perf_counter() - t0
    r = res.to_dict()
    med = 1e3 * r["per_step_median_s"]
    J = r["closed_loop_cost"]
    rel = abs(J - peer["cost"]) / max(abs(peer["cost"]), 1e-300)
    note = f"cost differs from the peer's by {rel:.1e}" if rel > COST_RTOL else ""
    return _row(**base, status="ok" if r["failed_steps"] == 0 else "failed",
                median_ms=med, max_ms=1e3 * r["per_step_max_s"], setup_s=r["setup_s"],
                wall_s=wall, ratio=med / peer["median_ms"], cost=J, cost_rel_diff=rel,
                failed_steps=r["failed_steps"], note=note)


def _parse(row: dict[str, str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k in FIELDS:
        v = row.get(k, "")
        if v in ("", None):
            out[k] = "" if k in ("note", "status", "backend") else None
        elif k in _INT:
            out[k] = int(v)
        elif k in _FLOAT:
            out[k] = float(v)
        else:
            out[k] = v
    return out


def read_table(path: str | Path) -> list[dict[str, Any]]:
    """Rows of an existing table (empty when the file does not exist).

    Parameters
    ----------
    path : str or Path
        CSV written by :func:`write_table`.

    Returns
    -------
    list of dict
        Rows with numbers parsed.

    Raises
    ------
    ConfigError
        If the file's header is not :data:`FIELDS`.
    """
    p = Path(path)
    if not p.exists():
        return []
    with p.open(newline="", encoding="utf-8") as fh:
        rd = csv.DictReader(fh)
        if tuple(rd.fieldnames or ()) != FIELDS:
            raise ConfigError(f"{str(p)!r} is not a scaling table: header "
                              f"{rd.fieldnames}, expected {list(FIELDS)}")
        return [_parse(r) for r in rd]


def _fmt(k: str, v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.12g}" if k in ("cost", "peer_cost") else f"{v:.6g}"
    return str(v)


def write_table(path: str | Path, rows: list[dict[str, Any]]) -> Path:
    """Write the rows as CSV, atomically.

    Parameters
    ----------
    path : str or Path
        Destination.
    rows : list of dict
        Rows with the keys :data:`FIELDS`.

    Returns
    -------
    Path
        The destination.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(FIELDS)
    for r in sorted(rows, key=lambda r: (r["modes"], r["horizon"], r["backend"] != PEER,
                                         r["backend"])):
        w.writerow([_fmt(k, r[k]) for k in FIELDS])
    return atomic_write_text(path, buf.getvalue())


def fit_slopes(rows: list[dict[str, Any]]) -> dict[str, dict[int, float]]:
    """Least-squares slope of ``log(median time)`` against ``log(N)``.

    Parameters
    ----------
    rows : list of dict
        Table rows; only ``ok`` rows count.

    Returns
    -------
    dict
        ``backend -> n -> slope`` for every ``(backend, n)`` with at least three
        horizons (1: time linear in N).
    """
    groups: dict[tuple[str, int], list[tuple[int, float]]] = {}
    for r in rows:
        if r["status"] == "ok" and r["median_ms"]:
            groups.setdefault((r["backend"], r["modes"]), []).append(
                (r["horizon"], r["median_ms"]))
    out: dict[str, dict[int, float]] = {}
    for (be, n), pts in sorted(groups.items()):
        if len({N for N, _ in pts}) >= 3:
            x = np.log([N for N, _ in pts])
            y = np.log([t for _, t in pts])
            out.setdefault(be, {})[n] = float(np.polyfit(x, y, 1)[0])
    return out


def _label(backend: str, slopes: dict[str, dict[int, float]]) -> str:
    per = slopes.get(backend, {})
    if not per:
        return backend
    return f"{backend} (slope " + " / ".join(f"{v:.2f}" for v in per.values()) + ")"


def plot_scaling(rows: list[dict[str, Any]], path: str | Path, *, line_modes: list[int],
                 line_horizon: int, note: str = "") -> Path:
    """Two log-log panels: time against N (at each ``line_modes``), against n.

    Parameters
    ----------
    rows : list of dict
        Table rows (``ok`` rows are drawn).
    path : str or Path
        Figure file, written atomically.
    line_modes : list of int
        Mode counts drawn in the left panel (one line style each).
    line_horizon : int
        Horizon of the right panel.
    note : str
        Subtitle (machine load).

    Returns
    -------
    Path
        The file written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["status"] == "ok" and r["median_ms"]]
    names = [PEER, *sorted({r["backend"] for r in ok} - {PEER})]
    colors = {b: ("k" if b == PEER else f"C{i}") for i, b in enumerate(names)}
    styles = ["-", "--", ":", "-."]
    slopes = {b: {n: v for n, v in per.items() if n in line_modes}
              for b, per in fit_slopes(ok).items()}
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.6))
    for j, n in enumerate(line_modes):
        for b in names:
            pts = sorted((r["horizon"], r["median_ms"]) for r in ok
                         if r["backend"] == b and r["modes"] == n)
            if pts:
                ax[0].loglog(*zip(*pts, strict=True), styles[j % 4], marker="o", ms=3,
                             color=colors[b], label=_label(b, slopes) if j == 0 else None)
    for b in names:
        pts = sorted((r["modes"], r["median_ms"]) for r in ok
                     if r["backend"] == b and r["horizon"] == line_horizon)
        if pts:
            ax[1].loglog(*zip(*pts, strict=True), "-", marker="o", ms=3, color=colors[b],
                         label=b)
    hs = sorted({r["horizon"] for r in ok})
    peer0 = [r["median_ms"] for r in ok if r["backend"] == PEER and r["modes"] == line_modes[0]
             and r["horizon"] == (hs[0] if hs else None)]
    if len(hs) >= 2 and peer0:
        g = np.array([hs[0], hs[-1]], dtype=float)
        ax[0].loglog(g, 0.5 * peer0[0] * g / g[0], color="0.6", lw=1,
                     label="slope 1 (guide)")
    ls = ", ".join(f"n = {n} {styles[j % 4]!r}" for j, n in enumerate(line_modes))
    ax[0].set(xlabel="horizon N", ylabel="median QP time per step [ms]",
              title=f"time against N ({ls})")
    ax[1].set(xlabel="elastic modes n", ylabel="median QP time per step [ms]",
              title=f"time against n (N = {line_horizon})")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
    for a in ax:
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7, loc="upper left")
    fig.suptitle("model-A MPC step time (benchmark_n2 with N and n varied)"
                 + (f"\n{note}" if note else ""), fontsize=9)
    fig.tight_layout()
    try:
        return save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)


def _ints(text: str, option: str) -> list[int]:
    try:
        vals = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise ConfigError(f"{option} must be comma-separated integers, got {text!r}") from None
    if not vals or min(vals) < 1:
        raise ConfigError(f"{option} must be integers >= 1, got {text!r}")
    return sorted(set(vals))


def _predict_skip(rows: dict[tuple[str, int, int, int], dict[str, Any]], backend: str,
                  N: int, n: int, steps: int, variables: int, budget: float) -> str | None:
    """A note when a smaller point says this one will be over the budget, else None."""
    smaller = [r for (b, N2, n2, s), r in rows.items()
               if b == backend and s == steps and N2 <= N and n2 <= n and (N2, n2) != (N, n)]
    over = [r for r in smaller if r["status"] == "skipped"
            and (r["budget_s"] or 0.0) >= budget]
    if over:
        r = over[-1]
        return f"over the budget at the smaller point N = {r['horizon']}, n = {r['modes']}"
    done = [r for r in smaller if r["status"] in ("ok", "failed") and r["wall_s"]]
    if not done:
        return None
    r = max(done, key=lambda r: r["variables"])
    pred = r["wall_s"] * (variables / r["variables"]) ** 2
    if pred > budget:
        return (f"predicted {pred:.0f} s > {budget:g} s budget from N = {r['horizon']}, "
                f"n = {r['modes']} ({r['wall_s']:.1f} s)")
    return None


def _print_table(rows: list[dict[str, Any]], slopes: dict[str, dict[int, float]],
                 note: str) -> None:
    print(f"model-A MPC step time against N and n ({note})")
    print(f"{'n':>3s} {'N':>4s} {'backend':22s} {'median ms':>10s} {'max ms':>9s} "
          f"{'ratio':>7s} {'J':>12s} {'dJ rel':>8s}  note")
    for r in sorted(rows, key=lambda r: (r["modes"], r["horizon"], r["backend"] != PEER,
                                         r["backend"])):
        if r["status"] == "skipped":
            print(f"{r['modes']:3d} {r['horizon']:4d} {r['backend']:22s} {'-':>10s} "
                  f"{'-':>9s} {'-':>7s} {'-':>12s} {'-':>8s}  skipped: {r['note']}")
            continue
        flag = "" if (r["cost_rel_diff"] or 0.0) <= COST_RTOL else " COST MISMATCH"
        print(f"{r['modes']:3d} {r['horizon']:4d} {r['backend']:22s} {r['median_ms']:10.3f} "
              f"{r['max_ms']:9.3f} {r['ratio']:7.2f} {r['cost']:12.7g} "
              f"{r['cost_rel_diff']:8.1e}  {r['status'] if r['status'] != 'ok' else ''}"
              f"{r['note']}{flag}")
    if slopes:
        print("slope of log(time) against log(N) (1 = linear in N):")
        for be, per in slopes.items():
            print(f"  {be:22s} " + ", ".join(f"n = {n}: {s:.2f}" for n, s in per.items()))


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the grid (resuming from the table), print the table and slopes, plot.

    Parameters
    ----------
    argv : list of str, optional
        Command-line options (see the module docstring).

    Returns
    -------
    dict
        ``rows`` (the table), ``slopes`` (:func:`fit_slopes`), ``computed`` and
        ``resumed`` (row counts of this run), ``table`` and ``figure`` paths.
    """
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--horizons", default="10,20,50,100,200")
    ap.add_argument("--modes", default="1,2,4,8,16")
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--backends", default=None,
                    help=f"comma-separated (default: all of {', '.join(BACKENDS)})")
    ap.add_argument("--grid", default="lines", choices=("lines", "full"))
    ap.add_argument("--line-modes", default="2,8")
    ap.add_argument("--line-horizon", type=int, default=20)
    ap.add_argument("--budget", type=float, default=60.0, help="seconds per backend and point")
    ap.add_argument("--base", default=str(BASE))
    ap.add_argument("--out", default="docs/figures/mpc_scaling.png")
    ap.add_argument("--table", default="docs/reports/mpc_scaling.csv")
    args = ap.parse_args(argv)
    horizons = _ints(args.horizons, "--horizons")
    modes = _ints(args.modes, "--modes")
    line_modes = _ints(args.line_modes, "--line-modes")
    if args.steps < 1:
        raise ConfigError(f"--steps must be >= 1, got {args.steps}")
    if not args.budget > 0:
        raise ConfigError(f"--budget must be > 0 seconds, got {args.budget}")
    names = list(BACKENDS) if args.backends is None else \
        [s.strip() for s in args.backends.split(",") if s.strip()]
    for name in names:
        if name not in BACKENDS:
            raise ConfigError(f"--backends: unknown backend {name!r}; choose from "
                              f"{', '.join(BACKENDS)}")
    fig_path = check_output(args.out, option="--out", suffixes=(".png", ".pdf", ".svg"))
    table = check_output(args.table, option="--table", suffixes=(".csv",))
    base = load_mpc_scenario(args.base)
    points = grid_points(horizons, modes, grid=args.grid, line_modes=line_modes,
                         line_horizon=args.line_horizon)
    rows = {(r["backend"], r["horizon"], r["modes"], r["steps"]): r
            for r in read_table(table)}
    computed = resumed = 0
    t_start = time.perf_counter()
    for i, (N, n) in enumerate(points):

        def todo(b: str, N: int = N, n: int = n) -> bool:
            r = rows.get((b, N, n, args.steps))
            return r is None or (r["status"] == "skipped"
                                 and (r["budget_s"] or 0.0) < args.budget)

        pending = [b for b in names if todo(b)]
        peer_key = (PEER, N, n, args.steps)
        if not pending and peer_key in rows:
            resumed += len(names) + 1
            continue
        resumed += len(names) - len(pending)
        sc = scenario_for(base, horizon=N, modes=n, steps=args.steps)
        peer = measure_peer(sc)
        rows[peer_key] = peer
        computed += 1
        write_table(table, list(rows.values()))
        print(f"[{i + 1}/{len(points)}] N = {N}, n = {n}: {PEER} {peer['median_ms']:.3f} ms "
              f"({peer['variables']} variables)", file=sys.stderr, flush=True)
        for b in pending:
            skip = _predict_skip(rows, b, N, n, args.steps, peer["variables"], args.budget)
            if skip is not None:
                r = _row(backend=b, horizon=N, modes=n, steps=args.steps, status="skipped",
                         variables=peer["variables"], budget_s=args.budget,
                         peer_median_ms=peer["median_ms"], peer_cost=peer["cost"],
                         note=skip)
            else:
                r = measure_backend(sc, b, peer, budget=args.budget)
            rows[(b, N, n, args.steps)] = r
            computed += 1
            write_table(table, list(rows.values()))
            what = (f"skipped ({r['note']})" if r["status"] == "skipped" else
                    f"{r['median_ms']:.3f} ms, ratio {r['ratio']:.2f}")
            el = time.perf_counter() - t_start
            print(f"[{i + 1}/{len(points)}]   {b}: {what}  [elapsed {el:.0f} s]",
                  file=sys.stderr, flush=True)
    wanted = set(names) | {PEER}
    sel = [r for (b, N, n, s), r in rows.items()
           if b in wanted and s == args.steps and (N, n) in set(points)]
    slopes = fit_slopes(sel)
    loads = [r["load"] for r in sel if r["load"] is not None]
    lt = f"load average {min(loads):.1f} to {max(loads):.1f}" if loads else "load unknown"
    note = (f"{args.steps} steps per point, median of the QP solve per step; shared "
            f"machine ({lt} on {os.cpu_count()} cores while measuring): timings noisy")
    _print_table(sel, slopes, note)
    fig = plot_scaling(sel, fig_path, line_modes=line_modes, line_horizon=args.line_horizon,
                       note=note)
    print(f"wrote {table}", file=sys.stderr)
    print(f"wrote {fig}", file=sys.stderr)
    return {"rows": sel, "slopes": slopes, "computed": computed, "resumed": resumed,
            "table": str(table), "figure": str(fig), "note": note}


if __name__ == "__main__":
    from mbopt._contract import run_main

    run_main(main)
