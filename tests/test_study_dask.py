"""The study runner on a Dask cluster that loses a worker: killing one worker process of a
``LocalCluster`` mid-run still ends with exactly the full set of rows and the values of
an uninterrupted run; tasks that Dask gives up on (``KilledWorker``) are submitted
again, and a point that never gets an answer is left for the next run, not written."""

from __future__ import annotations

import json
import logging
import os
import signal
import sys
from pathlib import Path

import pytest

from mbopt.jobs.study import load_study, read_results, run_study
from mbopt.jobs.study.run import _results_dask, _tasks, run_point

distributed = pytest.importorskip("distributed")
dask = pytest.importorskip("dask")

ROOT = Path(__file__).resolve().parents[1]
VALLEY = str(ROOT / "problems/shape_tracking/valley.toml")
METRICS = ("eps_w", "eps_psi", "stable")


def _study(tmp_path: Path, n: int) -> Path:
    # cheap points (about 25 ms each): a track run of model A over a line of alpha3
    lines = ["[study]", f"problem = {json.dumps(VALLEY)}", 'job = "track"',
             f"record = {json.dumps(list(METRICS))}", "[vary]",
             f'"gains.alpha3" = {json.dumps([1.0 + 2.5 * i for i in range(n)])}']
    p = tmp_path / "dask.toml"
    p.write_text("\n".join(lines) + "\n")
    return p


def _values(rows: list[dict]) -> dict[str, tuple]:
    return {r["point"]: (*(r[m] for m in METRICS), r["status"]) for r in rows}


def _suicide_once(task: dict) -> dict:
    """Kill this worker process the first time a point runs (the marker file says so)."""
    marker = Path(task["name"])
    if not marker.exists():
        marker.write_text("killed")
        os.kill(os.getpid(), signal.SIGKILL)
    return run_point({**task, "name": "valley"})


def _always_dies(task: dict) -> dict:
    os.kill(os.getpid(), signal.SIGKILL)
    raise AssertionError("unreachable")


@pytest.mark.timeout(240)
def test_killing_one_dask_worker_loses_and_duplicates_no_row(tmp_path: Path,
                                                               caplog) -> None:
    import cloudpickle

    n = 30
    path = _study(tmp_path, n)
    ref = run_study(load_study(path), tmp_path / "ref")  # uninterrupted, in-process
    assert ref.counts == {"ok": n}
    # allowed-failures = 0: the task running on a killed worker is given up at once with
    # KilledWorker (the default, 3, lets Dask rerun it), so the runner's own retry is
    # what brings its row back
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                     dashboard_address=":0") as cluster, \
            distributed.Client(cluster) as client:
        pids = client.run(os.getpid)
        assert len(pids) == 2
        victim = sorted(pids.values())[0]
        killed: list[int] = []

        def kill_one(done: float) -> None:  # called after each row is appended
            if done >= 4 and not killed:
                os.kill(victim, signal.SIGKILL)
                killed.append(victim)

        with caplog.at_level(logging.WARNING, logger="mbopt.jobs.study.run"):
            res = run_study(load_study(path), tmp_path / "dask", scheduler=client,
                            progress=kill_one)
        assert killed == [victim]
        assert res.executor == "dask" and res.lost == 0
        rows = read_results(tmp_path / "dask")
        assert len(rows) == n and len({r["point"] for r in rows}) == n  # none lost, none twice
        assert (tmp_path / "dask" / "results.csv").read_text().count("\n") == n + 1
        # same job, same inputs, deterministic integrator: identical values
        assert _values(rows) == _values(ref.rows)

        # a worker dying inside a point (deterministically, the first point to run):
        # KilledWorker, submitted again, answered
        st = load_study(path)
        tasks = _tasks(st, list(st.points[:3]))
        marker = tmp_path / "marker"
        for t in tasks:
            t["name"] = str(marker)
        cloudpickle.register_pickle_by_value(sys.modules[__name__])
        try:
            stats: dict[str, int] = {}
            got = list(_results_dask(tasks, client, stats=stats, fn=_suicide_once))
            assert marker.read_text() == "killed"
            assert stats["retried"] >= 1 and stats["lost"] == 0  # 1, or 2 if a second task
            # was already queued on the worker that died
            assert sorted(r["point"] for r in got) == sorted(p.key for p in st.points[:3])
            want = _values(ref.rows)
            assert all(_values([r])[r["point"]] == want[r["point"]] for r in got)

            # a point that kills every worker it lands on: retried, then left without a
            # row (the next run computes it) instead of a made-up one
            stats = {}
            got = list(_results_dask(tasks[:1], client, stats=stats, fn=_always_dies,
                                     retries=1))
            assert got == [] and stats == {"retried": 1, "lost": 1}
        finally:
            cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


@pytest.mark.timeout(120)
def test_threaded_dask_workers_are_warned_about(tmp_path: Path, caplog) -> None:
    path = _study(tmp_path, 2)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=True,
                                  dashboard_address=":0") as cluster, \
            caplog.at_level(logging.WARNING, logger="mbopt.jobs.study.run"):
        res = run_study(load_study(path), tmp_path / "o", scheduler=cluster)
    assert res.counts == {"ok": 2}
    assert "--nthreads 1" in caplog.text and "(2 threads)" in caplog.text
