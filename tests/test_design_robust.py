"""Robust distributed design (mbopt.design.robust, mbopt.design.scenarios): several
scenarios sharing one leg design, expected cost or worst case, every scenario's margin."""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mbopt.design.problem import DesignProblem
from mbopt.design.robust import RobustDesignProblem
from mbopt.design.scenario import design_from_dict
from mbopt.errors import ConfigError
from mbopt.jobs.codesign.formulation import choose_formulation

ROOT = Path(__file__).resolve().parents[1]

NOMINAL = {
    "beam": {"alpha1": 0.1, "alpha2": 1000.0, "modes": 2},
    "gains": {"alpha_w": 10.0, "alpha_psi": 10.0, "omega_star": 0.5},
    "profile": {"kind": "valley", "amplitude": 0.1},
    "codesign": {"t_end": 8.0, "alpha3_bounds": [1.0, 100.0], "alpha4_bounds": [0.0, 50.0],
                 "weight_stiffness": 1e-9, "margin": 0.5},
    "design": {"segments": 4, "start": "middle"},
}
#: Three scenarios: the nominal, a deeper valley on a softer beam, weaker damping and a
#: shorter horizon.
SCENARIOS = [{"name": "nominal"},
             {"name": "deep", "amplitude": 0.2, "alpha2": 800.0, "weight": 2.0},
             {"name": "soft", "alpha_w": 5.0, "alpha_psi": 7.0, "t_end": 6.0}]


def _doc(scenarios: list[dict], **design: object) -> dict:
    d = copy.deepcopy(NOMINAL)
    d["design"].update(design)
    d["scenario"] = copy.deepcopy(scenarios)
    return d


@pytest.fixture(scope="module")
def solved() -> dict:
    """The expected and the worst-case optimum of the three scenarios."""
    out = {}
    for agg in ("expected", "worst"):
        pb = design_from_dict(_doc(SCENARIOS, aggregate=agg))
        out[agg] = (pb, pb.solve())
    return out


@pytest.mark.timeout(120)
def test_one_scenario_is_the_design_problem() -> None:
    nominal = copy.deepcopy(NOMINAL)
    single = design_from_dict(nominal)
    robust = design_from_dict(_doc([{"name": "only"}]))
    assert isinstance(single, DesignProblem) and isinstance(robust, RobustDesignProblem)
    np.testing.assert_array_equal(robust.start, single.start)
    x = single.start + 0.1
    assert robust.evaluate(x) == pytest.approx(single.evaluate(x), rel=1e-14)
    rs, rr = single.solve(), robust.solve()
    assert rs.status == rr.status == "Solve_Succeeded"
    # Both solve the same NLP (the objective divided by its start value s) to a scaled
    # KKT error below tol = 1e-10: the unscaled gradient on the free coordinates is below
    # tol * s (times Ipopt's own gradient scaling, at most 10 here), so each solution is
    # within 10 tol s / mu of the optimum in x (mu the smallest curvature of the objective
    # on the free coordinates) and, the objective being quadratic to first order there,
    # far within 1e-9 s of it in the objective.
    s = single.evaluate(single.start)
    assert abs(rr.objective - rs.objective) <= 1e-9 * s
    free = (rs.x > single.lower + 1e-6) & (rs.x < single.upper - 1e-6)
    # the objective's Hessian alone (no margin constraint), at p = (scale 1, the price)
    H = np.array(single._hess_lag(0, None)(rs.x, [1.0, single.design.price], 1.0, []))
    H = np.triu(H) + np.triu(H, 1).T
    mu = float(np.linalg.eigvalsh(H[np.ix_(free, free)]).min())
    assert mu > 0
    bound = 2 * 10 * 1e-10 * s / mu      # both solutions, Ipopt's internal scaling x10
    np.testing.assert_allclose(rr.x, rs.x, rtol=0, atol=max(bound, 1e-12))
    assert rr.scenarios is not None and rr.scenarios[0]["name"] == "only"
    assert rr.scenarios[0]["tracking_cost"] == pytest.approx(rs.tracking_cost, rel=1e-8)


@pytest.mark.timeout(180)
def test_worst_case_epigraph_is_tight_and_ordered(solved: dict) -> None:
    pe, re = solved["expected"]
    pw, rw = solved["worst"]
    assert re.status == rw.status == "Solve_Succeeded"
    assert re.certified and rw.certified
    jw, je = pw.tracking_costs(rw.x), pw.tracking_costs(re.x)
    reg_w, reg_e = pw.regularisation(rw.x), pw.regularisation(re.x)
    # the objective is max_i J_i + R at the worst-case optimum
    assert rw.objective == pytest.approx(float(jw.max()) + reg_w, rel=1e-12)
    assert rw.tracking_cost == pytest.approx(float(jw.max()), rel=1e-12)
    # epigraph tight: the multipliers of J_i <= t sum to 1 (stationarity in t) and are
    # zero for scenarios strictly below the worst case (complementarity)
    mult = np.array([s["multiplier"] for s in rw.scenarios])
    assert mult.sum() == pytest.approx(1.0, abs=1e-6)
    assert np.all(jw[mult > 1e-6] >= jw.max() * (1 - 1e-6))
    # the worst-case design has the smaller worst case, the expected one the smaller mean
    tol = 1e-8 * rw.objective
    assert jw.max() + reg_w <= je.max() + reg_e + tol
    assert pe.evaluate(re.x) <= pe.evaluate(rw.x) + 1e-8 * re.objective
    # and max >= mean, so the worst-case optimum is above the expected optimum
    assert rw.objective >= re.objective - tol
    table = rw.tables()["scenarios"]
    assert list(table["name"]) == ["nominal", "deep", "soft"]
    np.testing.assert_allclose(table["tracking_cost"], jw, rtol=1e-12)
    # every scenario keeps the margin at both designs
    for r in (re, rw):
        assert all(s["certified"] and s["spectral_abscissa"] <= -0.5 + 1e-9
                   for s in r.scenarios)


@pytest.mark.timeout(180)
def test_evaluate_agrees_with_simulation(solved: dict) -> None:
    # the scenarios' simulations once (the costly part), combined by each aggregate
    pb, res = solved["expected"]
    x = 0.5 * (res.x + pb.start)
    sims = pb.simulated_costs(x)  # simulate_objective(x) is combine(sims) + regularisation
    for agg in ("expected", "worst"):
        p = solved[agg][0]
        ev = p.evaluate(x)
        assert np.isfinite(ev)
        assert p.combine(sims) + p.regularisation(x) == pytest.approx(ev, rel=1e-8)


@pytest.mark.timeout(60)
def test_bad_input_is_a_config_error() -> None:
    a = design_from_dict(copy.deepcopy(NOMINAL))
    other = copy.deepcopy(NOMINAL)
    other["codesign"]["alpha3_bounds"] = [1.0, 90.0]
    b = design_from_dict(other)
    with pytest.raises(ConfigError, match="upper bound alpha3\\[0\\] = 100, got 90"):
        RobustDesignProblem(problems=(a, b))
    k5 = copy.deepcopy(NOMINAL)
    k5["design"]["segments"] = 5
    k5["design"]["smoothness"] = 1e-9
    with pytest.raises(ConfigError, match="share one design"):
        RobustDesignProblem(problems=(a, design_from_dict(k5)))
    with pytest.raises(ConfigError, match="weights must be finite and > 0"):
        RobustDesignProblem(problems=(a, a), weights=(1.0, -1.0))
    with pytest.raises(ConfigError, match="aggregate must be one of"):
        RobustDesignProblem(problems=(a,), aggregate="mean")
    with pytest.raises(ConfigError):
        RobustDesignProblem(problems=())
    with pytest.raises(ConfigError, match="weight"):
        design_from_dict(_doc([{"name": "x", "weight": -1.0}]))
    with pytest.raises(ConfigError, match="aggregate"):
        design_from_dict(_doc([{"name": "x"}], aggregate="mean"))
    with pytest.raises(ConfigError, match="distinct"):
        design_from_dict(_doc([{"name": "x"}, {"name": "x"}]))
    with pytest.raises(ConfigError):
        design_from_dict(_doc([{"name": "x", "margin": 1.0}]))  # not a scenario key


@pytest.mark.timeout(60)
def test_scenario_tables_route_by_design_table() -> None:
    from mbopt.jobs import registry

    doc = _doc(SCENARIOS)
    assert choose_formulation(doc) == "design"
    pb = registry.job("codesign").from_dict(doc)
    assert isinstance(pb, RobustDesignProblem) and registry._job_of(pb).name == "codesign"
    del doc["design"]
    assert choose_formulation(doc) == "trajectory"


@pytest.mark.timeout(60)
def test_scenario_overrides_reach_each_problem() -> None:
    pb = design_from_dict(_doc([*SCENARIOS, {"name": "moving", "kind": "valley_sin",
                                             "frequency": 0.5, "amplitude": 0.05}],
                               samples=40))
    assert isinstance(pb, RobustDesignProblem)
    deep, soft, moving = pb.problems[1], pb.problems[2], pb.problems[3]
    assert deep.model.alpha2 == 800.0 and pb.weights[1] == 2.0
    assert soft.damping[:2] == (5.0, 7.0) and soft.t_end == 6.0
    assert pb.problems[0].t_end == 8.0 and pb.problems[0].damping[:2] == (10.0, 10.0)
    assert moving.profile.name != pb.problems[0].profile.name
    assert np.isfinite(pb.evaluate(pb.start))


@pytest.mark.timeout(240)
def test_cli_json_has_scenarios(tmp_path: Path) -> None:
    lines = ['[beam]\nalpha1 = 0.1\nalpha2 = 1000.0\nmodes = 2\n',
             '[gains]\nalpha_w = 10.0\nalpha_psi = 10.0\nomega_star = 0.5\n',
             '[profile]\nkind = "valley"\namplitude = 0.1\n',
             '[codesign]\nt_end = 5.0\nweight_stiffness = 1e-9\nmargin = 0.5\n',
             '[design]\nsegments = 4\naggregate = "worst"\n',
             '[[scenario]]\nname = "a"\n',
             '[[scenario]]\nname = "b"\namplitude = 0.15\nalpha_w = 6.0\n']
    f = tmp_path / "robust.toml"
    f.write_text("\n".join(lines))
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MBOPT_PROGRESS": "off"}
    p = subprocess.run([sys.executable, "-m", "mbopt", "codesign", str(f), "--json"],
                       capture_output=True, text=True, env=env, timeout=220, check=False)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["formulation"] == "design" and d["aggregate"] == "worst"
    assert [s["name"] for s in d["scenarios"]] == ["a", "b"]
    assert d["certified"] and d["simulated_tracking_cost"] is not None
    import jsonschema

    schema = json.loads((ROOT / "docs/schemas/codesign.schema.json").read_text())
    jsonschema.validate(d, schema, cls=jsonschema.Draft202012Validator)


@pytest.mark.timeout(30)
def test_shipped_scenarios_are_the_stated_draws() -> None:
    from studies.design_robust import HELDOUT, TRAIN, _check_files

    _check_files()      # raises SystemExit if a file differs from its seed's draws
    for path in (TRAIN, HELDOUT):
        assert choose_formulation(__import__("tomllib").loads(path.read_text())) == "design"


@pytest.mark.timeout(180)
def test_study_writes_its_table(tmp_path: Path) -> None:
    import csv

    from studies.design_robust import main

    assert main([str(tmp_path), "--segments", "4", "--scenarios", "2"]) == 0
    rows = list(csv.DictReader((tmp_path / "design_robust.csv").open()))
    assert [r["kind"] for r in rows] == ["single", "expected", "worst", "worst"]
    assert all(r["heldout_margin_met"] == "True" for r in rows)
    # each design is best at what it minimises, on the training scenarios
    obj = {r["design"]: float(r["regularisation"]) for r in rows}
    mean = {r["design"]: float(r["train_mean"]) + obj[r["design"]] for r in rows}
    worst = {r["design"]: float(r["train_worst"]) + obj[r["design"]] for r in rows}
    e, w = "expected (exact Hessian)", "worst (exact Hessian)"
    assert mean[e] <= min(mean.values()) * (1 + 1e-8)
    assert worst[w] <= min(worst.values()) * (1 + 1e-8)
    assert "uptime" in (tmp_path / "design_robust.md").read_text()
