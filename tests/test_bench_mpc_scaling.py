"""The MPC scaling benchmark on a tiny grid: rows, equal cost to the peer, resume."""

from __future__ import annotations

import csv

import pytest

from studies.benchmarks import bench_mpc_scaling as bench

ARGS = ["--horizons", "5,10", "--modes", "1,2", "--grid", "full", "--steps", "3",
        "--backends", "osqp"]


@pytest.mark.timeout(120)
def test_tiny_grid_rows_costs_and_resume(tmp_path, monkeypatch):
    table, fig = tmp_path / "scaling.csv", tmp_path / "scaling.png"
    argv = [*ARGS, "--table", str(table), "--out", str(fig)]
    out = bench.main(argv)
    with table.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    points = {(N, n) for N in (5, 10) for n in (1, 2)}
    got = {(r["backend"], int(r["horizon"]), int(r["modes"])) for r in rows}
    assert got == {(b, N, n) for b in ("osqp", bench.PEER) for N, n in points}
    assert out["computed"] == 8 and out["resumed"] == 0
    assert fig.stat().st_size > 0
    peer = {(int(r["horizon"]), int(r["modes"])): r for r in rows if r["backend"] == bench.PEER}
    for r in rows:
        assert r["status"] == "ok" and int(r["steps"]) == 3
        # the benchmark's condition, checked against an independent second
        # implementation (the peer: a hand-stacked OSQP QP): the same QP solved to
        # eps = 1e-9 gives the same closed loop, so the costs agree far below 1e-4
        ref = float(peer[int(r["horizon"]), int(r["modes"])]["cost"])
        assert float(r["cost"]) == pytest.approx(ref, rel=1e-4)
        assert float(r["ratio"]) > 0
    # the QP size of the minimal formulation: (N + 1) nz + N nu with nz = 4 n + 2
    # (w and psi modal coordinates and velocities, the reference's 2-state exosystem)
    assert int(peer[5, 1]["variables"]) == 6 * 6 + 5 * 3

    # a re-run resumes: nothing is measured again, the table is unchanged
    def boom(*a, **k):
        raise AssertionError("a finished row was recomputed")

    monkeypatch.setattr(bench, "measure_peer", boom)
    monkeypatch.setattr(bench, "measure_backend", boom)
    before = table.read_text()
    again = bench.main(argv)
    assert again["computed"] == 0 and again["resumed"] == 8
    assert table.read_text() == before


def test_budget_skip_is_recorded(tmp_path):
    table = tmp_path / "t.csv"
    out = bench.main(["--horizons", "5", "--modes", "1", "--grid", "full", "--steps", "2",
                      "--backends", "osqp", "--budget", "1e-9", "--table", str(table),
                      "--out", str(tmp_path / "f.png")])
    rows = {r["backend"]: r for r in out["rows"]}
    assert rows["osqp"]["status"] == "skipped"
    assert "budget" in rows["osqp"]["note"]
    assert rows[bench.PEER]["status"] == "ok"


def test_slope_fit_against_exact_power_law():
    # t = 0.3 N^1.5 exactly: the least-squares slope is 1.5 to rounding (1e-12)
    rows = [dict.fromkeys(bench.FIELDS) | {"backend": "x", "modes": 2, "horizon": N,
                                           "status": "ok", "median_ms": 0.3 * N ** 1.5}
            for N in (10, 20, 50, 100)]
    assert bench.fit_slopes(rows)["x"][2] == pytest.approx(1.5, abs=1e-12)


def test_scenario_for_validates_and_keeps_the_base():
    base = bench.load_mpc_scenario(bench.BASE)
    sc = bench.scenario_for(base, horizon=7, modes=3, steps=4)
    assert (sc.mpc.horizon, sc.beam.modes, sc.mpc.steps) == (7, 3, 4)
    assert (base.mpc.horizon, base.beam.modes) == (20, 2)
    with pytest.raises(bench.ConfigError, match="horizon"):
        bench.scenario_for(base, horizon=0, modes=2, steps=3)
