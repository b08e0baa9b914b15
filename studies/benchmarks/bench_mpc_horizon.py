"""Benchmark: the structured (Riccati) MPC step against the condensed and sparse QPs over
the horizon.

Run ``python -m studies.benchmarks.bench_mpc_horizon [--horizons 20,50,100,200,500]
[--modes 2,8] [--steps 30] [--budget 60] [--table docs/reports/mpc_horizon.csv]``.

Each point ``(N, n)`` is ``problems/mpc/benchmark_n2.toml`` with ``mpc.horizon = N``
and ``beam.modes = n``. At each point every backend of :data:`BACKENDS` runs the same
``--steps`` closed-loop steps through :func:`mbopt.jobs.mpc.run.run_mpc` in this one
process: ``riccati`` (:mod:`mbopt.mpc.riccati`), ``condensed-pdas``,
``condensed-daqp`` and ``osqp`` (the sparse QP, warm-started, at the scenario's
``eps = 1e-9``, polished). The time of a step is the median over the steps of the
whole controller step (``q25_ms``: the lower quartile, less sensitive to the
preemption of a loaded machine, which adds whole scheduler slices of a few ms to a
step). The benchmark's condition is an equal closed-loop cost: the
largest relative difference to ``riccati``'s cost at the point is printed and stored.

A backend is skipped at a point when its run there is predicted over ``--budget``
seconds from its previous horizon (median step time times the cube of the horizon
ratio for the condensed QP, the horizon ratio for the others, times the steps). The
load average (``os.getloadavg``) is recorded per row: the timings are wall-clock on
whatever machine runs this.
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

# one BLAS thread (set before numpy is imported; a value set outside is kept): on a
# shared 2-core machine OpenBLAS's threads contend with the other processes, and the
# condensed QP's dense solves then vary by two orders of magnitude between runs
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from mbopt.io.atomic import atomic_write_text  # noqa: E402
from mbopt.jobs.mpc.result import MpcResult  # noqa: E402
from mbopt.jobs.mpc.run import run_mpc  # noqa: E402
from studies.benchmarks.bench_mpc_a import backend_overrides  # noqa: E402

__all__ = ["BACKENDS", "FIELDS", "main", "measure", "ratios"]

#: The benchmark problem whose horizon and mode count are varied.
BASE = Path("problems/mpc/benchmark_n2.toml")

#: Backends compared, the structured one first (the reference of the cost check).
BACKENDS: tuple[str, ...] = ("riccati", "condensed-pdas", "condensed-daqp", "osqp")

#: Columns of the table.
FIELDS = ("backend", "horizon", "modes", "steps", "status", "median_ms", "q25_ms", "max_ms",
          "setup_s", "cost", "cost_rel_diff", "failed_steps", "iterations_median",
          "load")


def measure(backend: str, *, horizon: int, modes: int, steps: int) -> dict[str, Any]:
    """One closed-loop run of a backend.

    Parameters
    ----------
    backend : str
        A label of :data:`BACKENDS`.
    horizon, modes, steps : int
        ``N``, ``n`` and the closed-loop steps.

    Returns
    -------
    dict
        A row of :data:`FIELDS` (``cost_rel_diff`` filled in by :func:`main`).
    """
    ov: dict[str, Any] = {"mpc.horizon": horizon, "beam.modes": modes, "mpc.steps": steps,
                          **backend_overrides(backend)}
    res = run_mpc(BASE, overrides=ov)
    if not isinstance(res, MpcResult):
        raise TypeError(f"expected a linear MPC result, got {type(res).__name__}")
    d = res.to_dict()
    q25 = 1e3 * float(np.percentile(np.asarray(res.loop.solve_time), 25))
    return {"backend": backend, "horizon": horizon, "modes": modes, "steps": steps,
            "status": d["status"], "median_ms": 1e3 * d["per_step_median_s"],
            "q25_ms": q25,
            "max_ms": 1e3 * d["per_step_max_s"], "setup_s": d["setup_s"],
            "cost": d["closed_loop_cost"], "cost_rel_diff": 0.0,
            "failed_steps": d["failed_steps"], "iterations_median": d["iterations_median"],
            "load": os.getloadavg()[0]}


def _predict(backend: str, prev: dict[str, Any] | None, horizon: int, steps: int) -> float:
    if prev is None:
        return 0.0
    power = 3.0 if backend.startswith("condensed") else 1.0
    return float(prev["median_ms"]) * 1e-3 * (horizon / prev["horizon"]) ** power * steps


def ratios(rows: list[dict[str, Any]]) -> list[str]:
    """Lines of the ratios the goals name (per ``n``).

    Parameters
    ----------
    rows : list of dict
        Rows of :func:`measure`.

    Returns
    -------
    list of str
        ``riccati`` at each ``N`` over ``riccati`` at the smallest ``N``, and each
        backend over ``riccati`` at the same point.
    """
    out = []
    for n in sorted({r["modes"] for r in rows}):
        ric = {r["horizon"]: r["median_ms"] for r in rows
               if r["modes"] == n and r["backend"] == "riccati"}
        if not ric:
            continue
        n0 = min(ric)
        for N in sorted(ric):
            others = ", ".join(f"{r['backend']} {r['median_ms'] / ric[N]:.2f}x" for r in rows
                               if r["modes"] == n and r["horizon"] == N
                               and r["backend"] != "riccati" and r["status"] == "ok")
            out.append(f"n = {n}, N = {N}: riccati {ric[N]:.3g} ms = "
                       f"{ric[N] / ric[n0]:.2f} x its N = {n0}; others / riccati: {others}")
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the table and the ratios, write the CSV.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments.

    Returns
    -------
    int
        Exit code (0).
    """
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizons", default="20,50,100,200,500")
    ap.add_argument("--modes", default="2,8")
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--budget", type=float, default=60.0)
    ap.add_argument("--backends", default=",".join(BACKENDS))
    ap.add_argument("--table", type=Path, default=Path("docs/reports/mpc_horizon.csv"))
    a = ap.parse_args(argv)
    horizons = [int(x) for x in a.horizons.split(",")]
    modes = [int(x) for x in a.modes.split(",")]
    backends = a.backends.split(",")
    rows: list[dict[str, Any]] = []
    print(f"load average at start: {os.getloadavg()}", file=sys.stderr)
    for n in modes:
        prev: dict[str, dict[str, Any]] = {}
        for N in horizons:
            point = []
            for be in backends:
                pred = _predict(be, prev.get(be), N, a.steps)
                if pred > a.budget or prev.get(be, {}).get("status") == "skipped":
                    row = {"backend": be, "horizon": N, "modes": n, "steps": a.steps,
                           "status": "skipped", "load": os.getloadavg()[0]}
                else:
                    t0 = time.perf_counter()
                    row = measure(be, horizon=N, modes=n, steps=a.steps)
                    prev[be] = row
                    print(f"n={n} N={N} {be}: {row['median_ms']:.3g} ms "
                          f"({time.perf_counter() - t0:.1f} s)", file=sys.stderr)
                point.append(row)
            ref = next((r for r in point if r["backend"] == backends[0] and "cost" in r), None)
            for r in point:
                if ref is not None and "cost" in r:
                    r["cost_rel_diff"] = abs(r["cost"] - ref["cost"]) / abs(ref["cost"])
            rows += point
            buf = io.StringIO()
            w = csv.DictWriter(buf, fieldnames=FIELDS, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)
            a.table.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_text(a.table, buf.getvalue())
    print(f"{'backend':16s} {'N':>4s} {'n':>2s} {'median ms':>10s} {'q25 ms':>9s} "
          f"{'max ms':>9s} "
          f"{'cost rel diff':>13s} {'failed':>6s} {'load':>5s}")
    for r in rows:
        if r["status"] == "skipped":
            print(f"{r['backend']:16s} {r['horizon']:4d} {r['modes']:2d} {'skipped':>10s}")
            continue
        print(f"{r['backend']:16s} {r['horizon']:4d} {r['modes']:2d} {r['median_ms']:10.3f} "
              f"{r['q25_ms']:9.3f} {r['max_ms']:9.2f} {r['cost_rel_diff']:13.1e} "
              f"{r['failed_steps']:6d} {r['load']:5.2f}")
    worst = max((r["cost_rel_diff"] for r in rows if "cost" in r), default=0.0)
    print(f"max relative closed-loop cost difference to riccati: {worst:.1e}")
    for line in ratios(rows):
        print(line)
    print(f"load average at end: {os.getloadavg()}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
