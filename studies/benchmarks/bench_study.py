"""Benchmark: the study runner's points per second against workers, and its overhead.

Every number is measured in this one run on the identification coverage study
(``studies/ch6_coverage.toml``, cut to ``--replicates`` replicates): each point simulates
one noisy PH76 data set and identifies it (about 0.15 s alone).

* **Overhead**, measured serially in this process, warm, ``--repeat`` times: the runner
  (loading the study with its validation of every point, then ``run_study``
  in-process: tasks, rows, hashes, the table appended and synced per point) against
  the points' own time. Two ways: the runner's wall time beyond the sum of its rows'
  ``wall_s`` (the same run, so load on the machine cancels; the median over the
  runs), and the fastest runner run against the fastest bare loop over the same
  points (the study's function for one point's work, with no table, no row and no
  study file; alternated with the runner runs). The issue asks for below 10 %.
* **Points per second** for 1 and 2 workers, on the local runner (1: in-process;
  2: a pool of spawned processes, started inside the timed run, as ``mbopt study run``
  does) and on a Dask ``LocalCluster`` (``processes=True``, one thread per worker,
  workers warmed by a first study before the timed one). Each rate is also printed
  as a ratio to the in-process rate.

Run ``python -m studies.benchmarks.bench_study [--replicates 40] [--repeat 3] [--quick]``.
On a machine with other load the parallel rates are below ``workers x`` the serial
one; the overhead ratio is measured serially and does not depend on it.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import tomllib

from mbopt.jobs.study.run import _run_job, _tasks, run_study
from mbopt.jobs.study.scenario import Study, study_from_dict

ROOT = Path(__file__).resolve().parents[2]
STUDY = ROOT / "studies" / "ch6_coverage.toml"


def _study(replicates: int, seed: int = 1) -> Study:
    doc = tomllib.loads(STUDY.read_text(encoding="utf-8"))
    doc["replicates"] = {"n": replicates, "seed": seed}
    return study_from_dict(doc, base=STUDY.parent, name=f"bench_{replicates}_{seed}")


def _bare(study: Study) -> float:
    """The points' work alone: the job on each resolved problem, no runner."""
    tasks = _tasks(study, list(study.points))
    t0 = time.perf_counter()
    for t in tasks:
        _run_job(t["job"], t["problem"], t["options"], t["data"], t["simulate"], t["seed"],
                 t["name"])
    return time.perf_counter() - t0


def _runner(replicates: int, out: Path) -> tuple[float, float]:
    """Load and validate the study, run it in-process into a fresh table: the wall
    time, and the sum of the points' own times (their rows' ``wall_s``)."""
    t0 = time.perf_counter()
    st = _study(replicates)
    res = run_study(st, out, restart=True)
    wall = time.perf_counter() - t0
    if res.counts.get("ok", 0) != replicates:
        raise RuntimeError(f"benchmark study failed: {res.counts}")
    return wall, sum(r["wall_s"] for r in res.rows)


def _rate(study: Study, out: Path, **kw: Any) -> float:
    t0 = time.perf_counter()
    res = run_study(study, out, restart=True, **kw)
    wall = time.perf_counter() - t0
    if res.counts.get("ok", 0) != len(study.points):
        raise RuntimeError(f"benchmark study failed: {res.counts}")
    return len(study.points) / wall


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the benchmark and print its tables.

    Parameters
    ----------
    argv : list of str, optional
        ``[--replicates N] [--repeat K] [--quick]``; ``--quick`` is 4 replicates, one
        repetition, and Dask with 2 workers only.

    Returns
    -------
    dict
        ``overhead`` (``ratio``: wall time beyond the rows' own time; ``bare_ratio``:
        the fastest runner run over the fastest bare loop, minus 1; ``bare_s``,
        ``runner_s``, ``own_s``, ``points``) and ``rates``
        (``label -> {"workers", "points_per_s", "ratio"}``, the ratio to in-process).
    """
    ap = argparse.ArgumentParser(prog="bench_study")
    ap.add_argument("--replicates", type=int, default=40)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    n = 4 if args.quick else args.replicates
    repeat = 1 if args.quick else args.repeat
    st = _study(n)
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        _bare(_study(1, seed=10_000))  # warm: imports and the first CasADi build
        bare, runner, own = [], [], []
        for k in range(repeat):
            bare.append(_bare(st))
            wall, points = _runner(n, tmp / f"overhead{k}")
            runner.append(wall)
            own.append(points)
        b, r = min(bare), min(runner)
        overhead = {"points": n, "bare_s": b, "runner_s": r, "bare_ratio": r / b - 1.0,
                    "ratio": statistics.median((w - p) / p
                                               for w, p in zip(runner, own, strict=True)),
                    "own_s": statistics.median(own)}

        rates: dict[str, dict[str, Any]] = {}
        serial = _rate(st, tmp / "serial")
        rates["local, in-process"] = {"workers": 1, "points_per_s": serial}
        rates["local, process pool"] = {"workers": 2,
                                        "points_per_s": _rate(st, tmp / "pool", workers=2)}
        from distributed import LocalCluster

        for w in ((2,) if args.quick else (1, 2)):
            with LocalCluster(n_workers=w, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster:
                _rate(_study(w, seed=20_000), tmp / f"warm{w}", scheduler=cluster)
                rates[f"dask LocalCluster, {w}"] = {
                    "workers": w, "points_per_s": _rate(st, tmp / f"dask{w}",
                                                        scheduler=cluster)}
        for d in rates.values():
            d["ratio"] = d["points_per_s"] / serial

    print(f"runner overhead on {n} identification points ({repeat} runs):")
    print(f"  runner wall time beyond the points' own time (rows' wall_s, median): "
          f"{100 * overhead['ratio']:+.1f} %")
    print(f"  fastest runner run {r:.3f} s against the fastest bare loop {b:.3f} s "
          f"({b / n * 1e3:.1f} ms/point): {100 * overhead['bare_ratio']:+.1f} %")
    print(f"points per second ({n} points each):")
    print(f"  {'executor':<24} {'workers':>7} {'points/s':>9} {'vs in-process':>14}")
    for label, d in rates.items():
        print(f"  {label:<24} {d['workers']:>7} {d['points_per_s']:>9.2f} "
              f"{d['ratio']:>14.2f}")
    return {"overhead": overhead, "rates": rates}


if __name__ == "__main__":  # pragma: no cover
    main()
