"""Co-design extensions: designed damping, several scenarios, the exact transcription,
deviations around the designed gains, sensitivities to the margin and omega_star."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from mbopt.errors import ConfigError
from mbopt.jobs.codesign.costs import aggregate_cost, scenario_costs, simulated_cost
from mbopt.jobs.codesign.nlp import CodesignNlp
from mbopt.jobs.codesign.run import solve_codesign
from mbopt.jobs.codesign.scenario import (
    CodesignProblem,
    CodesignScenario,
    StiffnessSchedule,
    load_codesign,
)
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.profiles.profile import Profile

ROOT = Path(__file__).resolve().parents[1]
DESIGN = ROOT / "problems" / "design"


@pytest.fixture(scope="module")
def model() -> ShapeTrackingModel:
    return ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=2)


@pytest.fixture(scope="module")
def short(model: ShapeTrackingModel) -> CodesignProblem:
    """The valley step of Table 4.2 on a short horizon (t = 5, 10 intervals)."""
    return CodesignProblem(model=model, omega_star=0.5, t_end=5.0, intervals=10,
                           weight_stiffness=1e-9, margin=0.5)


@pytest.fixture(scope="module")
def fixed(short: CodesignProblem):
    return solve_codesign(short)


def _check_schema(r) -> None:
    """The result's JSON, in the CLI's envelope, against docs/schemas/codesign.schema.json."""
    schema = json.loads((ROOT / "docs/schemas/codesign.schema.json").read_text())
    doc = {**json.loads(json.dumps(r.to_dict())), "mbopt_version": "0.0.0",
           "command": "codesign", "status": "ok"}
    jsonschema.validate(doc, schema, cls=jsonschema.Draft202012Validator)


def _nlp_cost(r) -> float:
    """The NLP's objective at the optimum (aggregate + stiffness + damping costs)."""
    return r.nlp_tracking_cost + r.stiffness_cost + r.damping_cost


def test_free_damping_is_no_worse_and_a_brute_force_grid_agrees(short, fixed):
    pb = replace(short, design_damping=True, weight_damping=1e-9)
    r = solve_codesign(pb)
    d = r.to_dict()["design"]
    assert set(d) == {"alpha3", "alpha4", "alpha_w", "alpha_psi"}
    _check_schema(r)
    assert fixed.to_dict()["design"]["alpha_w"] == 10.0
    # the fixed damping is a feasible point of the free problem: its optimum is no
    # worse, to Ipopt's relative tol 1e-10 (and the simulated costs agree with the
    # NLP's to ~1e-5 relative on this mesh)
    assert _nlp_cost(r) <= _nlp_cost(fixed) * (1 + 1e-8)
    assert r.cost <= fixed.cost * (1 + 1e-4)
    assert pb.alpha_w_bounds[0] <= r.alpha_w <= pb.alpha_w_bounds[1]
    assert r.spectral_abscissa <= -pb.margin
    # brute force: alpha_w on a 0.25-spaced grid at the optimum's other gains, each
    # design simulated (exact discretisation, Simpson): no grid point is better than
    # the optimum beyond the NLP-vs-simulation difference (1e-4), and the best grid
    # point lies within one spacing of the optimum
    aw = np.arange(pb.alpha_w_bounds[0], 12.0 + 1e-9, 0.25)
    costs = np.array([simulated_cost(pb, r.alpha3, r.alpha4, alpha_w=a,
                                     alpha_psi=r.alpha_psi, steps=1000)
                      + pb.damping_cost(a, r.alpha_psi) for a in aw])
    best = r.tracking_cost + r.damping_cost
    assert costs.min() >= best * (1 - 1e-4)
    assert abs(aw[np.argmin(costs)] - r.alpha_w) <= 0.25


def _scenarios() -> tuple[CodesignScenario, ...]:
    return (CodesignScenario(Profile.valley(amplitude=0.1), name="step"),
            CodesignScenario(Profile.valley_sin(amplitude=0.1, frequency=0.5), name="moving",
                             weight=3.0),
            CodesignScenario(Profile.valley(amplitude=0.2), name="steep", weight=0.2))


@pytest.fixture(scope="module")
def multi_sum(short: CodesignProblem):
    return solve_codesign(replace(short, scenarios=_scenarios()))


def test_a_shared_design_beats_every_single_scenario_design_on_the_aggregate(short,
                                                                           fixed,
                                                                           multi_sum):
    multi = replace(short, scenarios=_scenarios())
    r = multi_sum
    assert [s["name"] for s in r.scenarios] == ["step", "moving", "steep"]
    _check_schema(r)
    agg = aggregate_cost(multi, [s["tracking_cost"] for s in r.scenarios])
    assert r.tracking_cost == pytest.approx(agg, rel=1e-12)
    # each scenario alone: its optimum evaluated on all three (simulated). The step
    # scenario is the short problem's own profile, so its single-scenario optimum is the
    # module's `fixed` solve (the same deterministic NLP, not solved twice)
    def same(a: Profile, b: Profile) -> bool:  # the same eta(x, t) expression
        return (a.name, str(a.expression)) == (b.name, str(b.expression))

    assert same(_scenarios()[0].profile, short.profile)
    for sc in _scenarios():
        single = fixed if same(sc.profile, short.profile) else \
            solve_codesign(replace(short, profile=sc.profile))
        other = aggregate_cost(multi, scenario_costs(multi, [single.alpha3, single.alpha4]))
        # the shared optimum minimises the NLP's aggregate; the NLP and the simulation
        # agree to ~1e-5 relative here, hence 1e-4
        assert r.cost <= (other + single.stiffness_cost) * (1 + 1e-4)
    # model A is linear and starts at rest: the 0.2 valley costs 4 times the 0.1 one
    c = {s["name"]: s["tracking_cost"] for s in r.scenarios}
    assert c["steep"] == pytest.approx(4 * c["step"], rel=1e-9)


def test_the_worst_case_is_balanced_or_at_a_bound(short, multi_sum):
    pb = replace(short, scenarios=_scenarios(), aggregate="worst")
    r = solve_codesign(pb)
    w = np.array([s["weight"] * s["cost"] for s in r.scenarios])
    top = np.sort(w)[::-1]
    lo3, hi3 = pb.alpha3_bounds
    at_bound = min(abs(r.alpha3 - lo3), abs(r.alpha3 - hi3)) <= 1e-6 * hi3
    # balanced: the two largest weighted costs agree to the NLP-vs-simulation
    # difference (1e-4 relative)
    assert at_bound or top[1] == pytest.approx(top[0], rel=1e-4)
    assert r.aggregate_cost == pytest.approx(top[0], rel=1e-12)
    # the worst case of the sum's design is no better than the worst-case optimum
    s = multi_sum
    ws = max(x["weight"] * x["cost"] for x in s.scenarios)
    assert r.cost <= ws + s.stiffness_cost + 1e-4 * ws


@pytest.mark.timeout(200)
def test_exact_and_collocation_transcriptions_agree(short, fixed):
    r = solve_codesign(replace(short, transcription="exact", substeps=8))
    assert r.transcription == "exact"
    # the exact map is exact in the state (the step load is constant); both differ
    # from the simulated cost by their quadrature error: Radau 3 on the refined mesh
    # ~1e-5 relative, Simpson on h/8 = 0.0625 against the |Im lambda| ~ 30 transient
    # ~1e-3 relative; the optimal designs agree to 1e-3 relative
    assert r.alpha3 == pytest.approx(fixed.alpha3, rel=1e-3)
    assert r.alpha4 == pytest.approx(fixed.alpha4, abs=1e-3)
    assert r.cost == pytest.approx(fixed.cost, rel=1e-6)
    assert r.nlp_tracking_cost == pytest.approx(fixed.nlp_tracking_cost, rel=5e-3)


def test_zero_deviations_give_the_constant_design_and_deviations_help(short, fixed):
    r0 = solve_codesign(replace(short, schedule=StiffnessSchedule()))
    # no deviation allowed: the same NLP up to zero controls (Ipopt's tol 1e-10)
    assert r0.alpha3 == pytest.approx(fixed.alpha3, rel=1e-6)
    assert r0.cost == pytest.approx(fixed.cost, rel=1e-6)
    r = solve_codesign(replace(short, schedule=StiffnessSchedule(
        alpha3_deviation=20.0, alpha4_deviation=10.0, weight=1e-9)))
    assert _nlp_cost(r) <= _nlp_cost(fixed) * (1 + 1e-8)
    assert r.cost <= fixed.cost * (1 + 1e-4)  # simulated, interval by interval
    _check_schema(r)
    sched = r.to_dict()["schedule"]["scenarios"][0]
    d3 = np.asarray(sched["delta3"])
    assert np.all(np.abs(d3) <= 20.0) and np.ptp(d3) > 1.0  # the schedule is used
    g = r.alpha3 + d3
    assert np.all(g >= short.alpha3_bounds[0] - 1e-6)
    assert np.all(g <= short.alpha3_bounds[1] + 1e-6)


def test_sensitivities_to_the_margin_and_omega_star_match_finite_differences(short):
    pb = replace(short, margin=2.8)  # the margin is active (the optimum's is ~-2.4)
    r = solve_codesign(pb)
    sens = r.sensitivity
    # the certificate is active (certified sigma + 1e-3; the trace bound on P makes it
    # somewhat conservative), and a larger margin costs
    assert -2.9 < r.spectral_abscissa <= -2.8 - 1e-3
    assert sens["margin"] > 0
    nlp = CodesignNlp(pb, [r.alpha3, r.alpha4], r.cost, max_iter=300)
    base = nlp.solve(1.0, pb.weight_stiffness)

    def fd(name: str, x0: float, h: float) -> float:
        f = [float(nlp.solve(1.0, pb.weight_stiffness, warm=base, **{name: x0 + e})["f"][0])
             for e in (h, -h)]
        return (f[0] - f[1]) / (2 * h)

    # central differences of re-solved optima: the truncation error is O(h^2) of the
    # optimum's curvature (~1e-4 relative for these steps); Ipopt's relative tol 1e-10
    # contributes ~1e-10 f / h; 1e-3 covers both
    assert sens["margin"] == pytest.approx(fd("margin", 2.8, 1e-3), rel=1e-3)
    assert sens["omega_star"] == pytest.approx(fd("omega_star", 0.5, 1e-3), rel=1e-3)


def test_problem_files_and_bad_input(tmp_path, model):
    pb = load_codesign(DESIGN / "multi.toml")
    assert [s.name for s in pb.scenarios] == ["step", "moving", "steep"]
    assert pb.aggregate == "worst" and pb.scenarios[1].profile.time_varying
    pb = load_codesign(DESIGN / "valley_extended.toml")
    assert pb.design_damping and pb.schedule is not None
    p = tmp_path / "bad.toml"
    p.write_text("[codesign]\naggregate = 'mean'\n")
    with pytest.raises(ConfigError):
        load_codesign(p)
    p.write_text("[[scenario]]\nkind = 'valley'\nweight = 0.0\n")
    with pytest.raises(ConfigError):
        load_codesign(p)
    with pytest.raises(ConfigError):
        CodesignProblem(model=model, substeps=3)
    with pytest.raises(ConfigError):
        StiffnessSchedule(alpha3_deviation=-1.0)


@pytest.mark.timeout(300)
def test_a_fixed_base_is_the_schedule_ocp(model):
    """Base fixed (design bounds collapsed), gains free in the schedule's box, no
    certificate, no prices, exact transcription: the schedule OCP without rate limits."""
    from mbopt.jobs.schedule.run import solve_schedule
    from mbopt.jobs.schedule.scenario import ScheduleProblem

    prof = Profile.valley_sin(amplitude=0.1, frequency=0.5)
    n, m_, t_end = 4, 4, 2 * np.pi
    sp = ScheduleProblem(model=model, profile=prof, t_end=t_end, intervals=n,
                         alpha3_rate=1e8, alpha4_rate=1e8, substeps=m_, omega_star=0.5)
    rs = solve_schedule(sp, method="exact")
    a3, a4 = rs.baseline_gains  # both start from the best grid pair
    cp = CodesignProblem(
        model=model, profile=prof, t_end=t_end, intervals=n, substeps=m_,
        transcription="exact", omega_star=0.5, margin=None, weight_stiffness=0.0,
        alpha3_bounds=(a3, a3), alpha4_bounds=(a4, a4),
        schedule=StiffnessSchedule(alpha3_deviation=100.0, alpha4_deviation=50.0,
                                   alpha3_bounds=(1.0, 100.0), alpha4_bounds=(0.0, 50.0)))
    rc = solve_codesign(cp)
    s = rc.schedule["scenarios"][0]
    # the same NLP in another variable order: the same optimum to Ipopt's tolerance
    # (relative 1e-10 of the cost; the gains to 1e-5 of their range)
    assert rc.nlp_tracking_cost == pytest.approx(rs.tracking_cost, rel=1e-6)
    assert np.allclose(a3 + np.asarray(s["delta3"]), rs.alpha3, atol=1e-3)
    assert np.allclose(a4 + np.asarray(s["delta4"]), rs.alpha4, atol=5e-4)


def test_a_profile_table_beside_scenario_tables_is_refused(tmp_path):
    """[profile] would be ignored beside [[scenario]] (each scenario has its own
    profile keys): refused, not silently dropped."""
    p = tmp_path / "both.toml"
    p.write_text("[profile]\nkind = 'valley'\namplitude = 0.2\n\n"
                 "[[scenario]]\nkind = 'valley'\nweight = 1.0\n")
    with pytest.raises(ConfigError, match=r"\[profile\] and \[\[scenario\]\]"):
        load_codesign(p)
