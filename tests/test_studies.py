"""The design-study scripts are importable, cheap, resumable, and their numbers asserted."""

import json

import numpy as np
import pytest
from conftest import truncated_match

from studies import ch4_figures, ch4_tables


def test_ch4_tables_study(tmp_path):
    """Tables 4.2 row alpha4 = 0 at printed digits; instability claim of section 4.7;
    Table 4.4's L2 column (printed 1.7, one decimal: +-0.05); the log makes it resumable."""
    res = ch4_tables.main(tmp_path)
    g = res["grid_end"]
    for j, printed in enumerate((4.91, 1.85, 0.25)):
        assert truncated_match(g["eps_w"][0, j] * 1e3, printed, 2)
    # t = 50 is the steady state: simulation equals the exact equilibrium
    np.testing.assert_allclose(g["eps_w"], g["eps_w_steady"], rtol=1e-8)
    g3 = res["grid_damping3"]
    assert np.all(g3["max_real"][2, :2] > 0) and np.all(g3["max_real"][:2] < 0)
    assert np.all(np.isnan(g3["eps_w"][2, :2]))  # unstable: no numbers
    for n, (l2, _, _) in res["table_4_4"].items():
        assert abs(l2 - 1.7) < 0.05, n
    lines = (tmp_path / "grid.jsonl").read_text().splitlines()
    assert len(lines) == 27
    # resume: a second run computes nothing new, and a torn last line is tolerated
    with (tmp_path / "grid.jsonl").open("a") as fh:
        fh.write('{"key": "torn')
    res2 = ch4_tables.main(tmp_path)
    assert len((tmp_path / "grid.jsonl").read_text().splitlines()) == 28
    np.testing.assert_array_equal(res2["grid_end"]["eps_w"], g["eps_w"])
    assert json.loads(lines[0])["key"].startswith("d=10.0")


def test_ch4_figures_study(tmp_path):
    """All five figures are written and are real images."""
    files = ch4_figures.main(tmp_path)
    assert [f.name for f in files] == ["fig_4_9.png", "fig_4_11.png", "fig_4_10.png",
                                       "fig_4_12.png", "fig_4_13.png"]
    for f in files:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f.stat().st_size > 20_000


def test_benchmarks_run_and_are_accurate():
    """Benchmarks are not timed here (no wall-clock assertions); they must run and the
    methods they compare must agree: mbopt vs a degree-5 FE reference to 1e-7."""
    from studies.benchmarks import bench_modes, bench_simulate

    r = bench_modes.main(["--n", "6", "--repeat", "1", "--ref-elements", "60"])
    assert r["err_mbopt"] < 1e-7 and r["ratio"] > 0
    s = bench_simulate.main()
    assert set(s) == {"cvodes_over_expm", "scipy_over_expm"}


def test_identification_benchmark_quick():
    """The identification benchmark runs (quick mode: the PH76 4 % case, shared-residual
    peers) and returns the ratios it prints (no wall-clock assertion); every peer reaches
    the default's minimum: Ipopt with multiple shooting, scipy's least squares and
    Nelder-Mead on the same residual agree on the objective to 1e-8 relative (measured
    1e-14; Nelder-Mead's simplex tolerance is the loosest of the three)."""
    from studies.benchmarks import bench_identify

    out = bench_identify.main(["--quick"])
    names = {"ipopt (multiple shooting)", "least-squares (shared residual)",
             "nelder-mead (shared residual)"}
    assert set(out["ratios"]) == names and set(out["gaps"]) == names
    assert all(v > 0 for v in out["ratios"].values())
    assert all(abs(g) < 1e-8 for g in out["gaps"].values()), out["gaps"]


def test_ch6_tables_study_first_row(tmp_path):
    """The chapter-6 study runs and logs resumably (first row, 3 replicates)."""
    from studies import ch6_tables

    recs = ch6_tables.main([str(tmp_path), "--replicates", "3", "--rows", "1"])
    assert len(recs) == 1 and recs[0]["table"] == "6.2"
    assert (tmp_path / "table_6.md").read_text().count("\n") == 3
    again = ch6_tables.main([str(tmp_path), "--replicates", "3", "--rows", "1"])
    assert again == recs


def test_ch5_study_fast(tmp_path):
    """The chapter-5 study runs (short horizons) and logs resumably; every scenario's
    orientation error is bounded by its initial offset (0.1) and the effort is finite."""
    from studies import ch5_figures

    res = ch5_figures.main([str(tmp_path), "--fast", "--modes", "1,3"])
    assert len(res["scenarios"]) == 4
    for d in res["scenarios"].values():
        assert d["max_orientation_error"] == pytest.approx(0.1, rel=1e-6)
        assert 0 < d["effort"] < 1e3
    assert len((tmp_path / "runs.jsonl").read_text().splitlines()) == 4
    assert set(res["convergence"]) == {1, 3}
    # the elastic-only basis cannot reach the substrate's offset: no convergence to 0
    # (docs/reproduction.md); the error changes by less than 1 % from n = 1 to 3
    e1, e3 = np.array(res["convergence"][1]), np.array(res["convergence"][3])
    np.testing.assert_allclose(e3, e1, rtol=1e-2)


def test_ocp_benchmark_quick():
    """The OCP benchmark runs (0.35 time units, a smaller NLP than --quick's half unit
    with 276 variables, for the dense SLSQP peer's sake) and the peer is a second method:
    SciPy's SLSQP (an active-set SQP) on the same NLP reaches Ipopt's local optimum.

    Tolerance from the solvers' own: an interior-point solution stops with every slack
    positive, so its objective lies above the local optimum by its complementarity
    (duality) gap, sum |lambda| x slack, to first order; SLSQP's gap is zero (active
    set) and its ftol 1e-12 relative. So two rows differ by at most the sum of their
    gaps plus 1e-9 |f| (the constraint violations, <= 1e-8, times multipliers of order
    1e-1, and roundoff). Measured at 0.35: Ipopt's gap 3.1e-8, its objective 1.5e-8
    above SLSQP's (1.07e-6 relative: why a fixed rel 1e-6 failed on some machines)."""
    from studies.benchmarks import bench_ocp

    # one Ipopt run per formulation: --repeat only sets how many timings are medianed,
    # and no timing is asserted here
    rows = bench_ocp.main(["--t-end", "0.35", "--repeat", "1"])
    ref = rows["ipopt, exact Hessian"]
    assert ref["status"] == "Solve_Succeeded"
    assert 0.0 <= ref["duality_gap"] < 1e-6  # Ipopt tol 1e-8 x ~100 inequalities
    peer = rows["scipy SLSQP (peer)"]
    assert peer["objective"] <= ref["objective"] + 1e-9 * abs(ref["objective"])
    for r in rows.values():
        bound = r["duality_gap"] + ref["duality_gap"] + 1e-9 * abs(ref["objective"])
        assert abs(r["objective"] - ref["objective"]) <= bound, (r, bound)
        assert r["violation"] < 1e-7


def test_mpc_benchmark_quick():
    """The MPC benchmark runs; the hand-built OSQP QP and the parametrised cvxpy QP apply
    the same inputs (1e-6, both solvers' tolerances) along the closed loop."""
    from studies.benchmarks import bench_mpc

    out = bench_mpc.main(["--steps", "5", "--horizon", "20"])
    assert out["max_input_difference"] < 1e-6
    assert out["osqp_ms"] > 0 and out["cvxpy_ms"] > 0
