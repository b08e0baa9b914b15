"""The ``mpc`` job of the study runner: sweeps of an MPC scenario's keys (linear, NMPC)."""

from __future__ import annotations

from pathlib import Path

import pytest

from mbopt.errors import ConfigError
from mbopt.jobs.mpc.run import run_mpc
from mbopt.jobs.mpc.scenario import load_mpc_scenario, mpc_scenario_from_dict
from mbopt.jobs.study import load_study, read_results, run_study
from mbopt.jobs.study.scenario import OPTIONS, study_from_dict
from mbopt.mpc.formulation import FORMULATIONS, all_solvers

ROOT = Path(__file__).resolve().parents[1]
N2 = ROOT / "problems/mpc/benchmark_n2.toml"


def _direct(path: Path, table: str, key: str, value: object, steps: int) -> dict:
    """The same point run without the study runner (second method)."""
    v = load_mpc_scenario(path).document()
    v[table][key] = value
    return run_mpc(mpc_scenario_from_dict(v), overrides={"mpc.steps": steps}).to_dict()


@pytest.mark.timeout(120)
def test_shipped_horizon_study_matches_direct_runs(tmp_path: Path) -> None:
    st = load_study(ROOT / "studies/mpc_horizon.toml")
    assert st.job == "mpc" and len(st.points) == 5
    assert st.options == {"steps": 40}
    out = run_study(st, tmp_path / "h")
    assert out.counts == {"ok": 5}
    rows = read_results(tmp_path / "h")
    assert [r["mpc.horizon"] for r in rows] == [2, 5, 10, 20, 40]
    for r in rows[::2]:  # N = 2, 10, 40 against the job run directly
        d = _direct(N2, "mpc", "horizon", r["mpc.horizon"], 40)
        # the same deterministic closed loop (OSQP from the same warm starts): the
        # table's value is the job's, written with repr (exact round trip); 1e-12
        # leaves room for the CSV's float formatting only
        assert r["closed_loop_cost"] == pytest.approx(d["closed_loop_cost"], rel=1e-12)
        assert r["failed_steps"] == 0 and r["max_constraint_violation"] == 0.0
        assert r["per_step_median_s"] > 0.0


@pytest.mark.timeout(120)
def test_nmpc_scenario_in_a_study(tmp_path: Path) -> None:
    nm = ROOT / "problems/mpc/nmpc_stiffness.toml"
    st = study_from_dict({"study": {"problem": str(nm), "job": "mpc",
                                    "record": ["closed_loop_cost", "backend"],
                                    "options": {"steps": 2}},
                          "vary": {"controller.weight_u": [1e-3, 1e-1]}}, name="w")
    rows = run_study(st, tmp_path / "w").rows
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert {r["backend"] for r in rows} == {"ipopt"}
    d = _direct(nm, "controller", "weight_u", 1e-1, 2)
    # deterministic Ipopt run (tol 1e-8 on a unit-size objective): same cost, 1e-9
    assert rows[1]["closed_loop_cost"] == pytest.approx(d["closed_loop_cost"], rel=1e-9)
    # the heavier regularisation pulls the gains towards alpha_nominal: the closed-loop
    # cost (which contains it) differs, a sign that the override reached the NLP
    assert abs(rows[1]["closed_loop_cost"] - rows[0]["closed_loop_cost"]) > 1e-6


def test_bad_mpc_study_is_refused_before_running(tmp_path: Path) -> None:
    base = {"problem": str(N2), "job": "mpc", "record": ["closed_loop_cost"]}
    with pytest.raises(ConfigError, match="horizn"):
        study_from_dict({"study": base, "vary": {"mpc.horizn": [2, 4]}})
    with pytest.raises(ConfigError, match="horizon"):
        study_from_dict({"study": base, "vary": {"mpc.horizon": [2, 0]}})
    with pytest.raises(ConfigError, match="solver"):
        study_from_dict({"study": {**base, "options": {"solver": "gurobi"}},
                         "vary": {"mpc.horizon": [2]}})
    with pytest.raises(ConfigError, match="backend"):  # the former one-name option
        study_from_dict({"study": {**base, "options": {"backend": "osqp"}},
                         "vary": {"mpc.horizon": [2]}})
    # the study's choices are the scenario's keys'
    assert set(OPTIONS["mpc"]["solver"].choices or ()) == set(all_solvers())
    assert set(OPTIONS["mpc"]["formulation"].choices or ()) == set(FORMULATIONS)
