"""Leg damping along the body in the design formulation (``[design] damping = true``):
the per-segment dashpots of mbopt.design.matrices, the design's four fields, the
formulation router, the CLI's contract and its JSON."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mbopt
from mbopt.design import load
from mbopt.design.matrices import DesignSystem, resolved_rank, segment_matrices
from mbopt.design.problem import DesignProblem
from mbopt.design.segments import FieldDesign, SegmentDesign
from mbopt.errors import ConfigError
from mbopt.jobs.codesign.formulation import choose_formulation
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.profiles.profile import Profile

ROOT = Path(__file__).resolve().parents[1]
VALLEY = ROOT / "problems/design/valley.toml"
DAMPED = {"design.damping": True, "codesign.weight_damping": 1e-8}
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "MBOPT_PROGRESS": "off"}


def _design(k: int, damped: bool = True, par: str = "constant") -> SegmentDesign:
    extra = {"alpha_w": FieldDesign("alpha_w", k, 1.0, 30.0),
             "alpha_psi": FieldDesign("alpha_psi", k, 1.0, 30.0)} if damped else {}
    return SegmentDesign(segments=k, alpha3=FieldDesign("alpha3", k, 1.0, 100.0),
                         alpha4=FieldDesign("alpha4", k, 0.0, 50.0), parametrisation=par,
                         **extra)


@pytest.mark.timeout(60)
@pytest.mark.parametrize("variant", ["consistent", "compact"])
@pytest.mark.parametrize(("k", "par"), [(1, "constant"), (5, "constant"), (6, "bspline")])
def test_uniform_damping_fields_are_model_a(variant: str, k: int, par: str) -> None:
    """sum_k M2^(k) = M2, and uniform damping fields give ShapeTrackingModel.state_space's
    A (a wrong inertia factor or sign of a dashpot column would not), both to 1e-12."""
    model = ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=3, variant=variant)  # type: ignore[arg-type]
    d = _design(k, par=par)
    sm = segment_matrices(model, d)
    M2 = model.matrices.M2
    assert np.abs(sm.M2.sum(axis=0) - M2).max() <= 1e-12 * np.abs(M2).max()
    system = DesignSystem(sm, (10.0, 10.0, 0.5))
    assert system.LA.shape[1] == 4 * k
    for gains in ((37.0, 12.0, 7.0, 13.0), (1.0, 0.0, 30.0, 1.0)):
        Am, _ = model.state_space([*gains, 0.5])
        A = system.A(d.uniform(*gains))
        assert np.abs(A - Am).max() <= 1e-12 * np.abs(Am).max()
    # the dashpots add no load: the forcing of the damped design is the undamped one's
    prof = Profile.valley(amplitude=0.1)
    undamped = DesignSystem(segment_matrices(model, _design(k, damped=False, par=par)),
                            (10.0, 10.0, 0.5))
    Lf, Lf0 = system.forcing_map(prof, 0.0), undamped.forcing_map(prof, 0.0)
    assert np.array_equal(Lf[:, :2 * k], Lf0) and not np.any(Lf[:, 2 * k:])
    assert len(resolved_rank(sm, prof)) == 4


@pytest.mark.timeout(60)
def test_uniform_damping_evaluates_as_fixed_damping() -> None:
    """evaluate() of a damped design at uniform damping 10 is the fixed-damping file's
    objective plus the damping price, to 1e-12 relative (K = 3: with 2 modes the
    dashpot maps M1^(k), M2^(k) resolve 3 segments)."""
    over = {"design.segments": 3, "codesign.t_end": 8.0}
    fixed, damped = load(VALLEY, over), load(VALLEY, {**over, **DAMPED})
    assert isinstance(fixed, DesignProblem) and isinstance(damped, DesignProblem)
    assert damped.names[6:] == tuple(f"alpha_w[{i}]" for i in range(3)) + tuple(
        f"alpha_psi[{i}]" for i in range(3))
    assert damped.resolved[2:] == (3, 3)
    rng = np.random.default_rng(3)
    for _ in range(3):
        x = rng.uniform(fixed.lower, fixed.upper)
        xd = np.r_[x, np.full(6, 10.0)]
        price = damped.damping_cost(xd)
        assert price == pytest.approx(1e-8 * 200.0, rel=1e-12)  # int 10^2 + 10^2 dx
        a, b = fixed.evaluate(x), damped.evaluate(xd)
        assert np.isfinite(a) and abs(b - price - a) <= 1e-12 * a


@pytest.mark.timeout(120)
def test_nonuniform_damping_evaluate_matches_simulation() -> None:
    """The exact cost and the independent Radau simulation (dashpots from the fields on
    the quadrature nodes) of a non-uniform damped design agree to 1e-8 relative."""
    pb = load(VALLEY, {**DAMPED, "design.segments": 3, "codesign.t_end": 6.0,
                       "codesign.weight_psi": 0.3, "design.weight_terminal": 0.7})
    assert isinstance(pb, DesignProblem)
    x = np.array([60.0, 20.0, 80.0, 2.0, 10.0, 4.0, 3.0, 20.0, 8.0, 12.0, 2.0, 25.0])
    ev, sim = pb.evaluate(x), pb.simulate_objective(x)
    assert np.isfinite(ev) and abs(ev - sim) <= 1e-8 * ev


def _trajectory_cost(intervals: int, t_end: float) -> tuple[float, dict]:
    sc = mbopt.load(VALLEY, {"codesign.formulation": "trajectory",
                             "codesign.design_damping": True,
                             "codesign.weight_damping": 1e-8, "codesign.t_end": t_end,
                             "codesign.transcription": "exact",
                             "codesign.intervals": intervals}, job="codesign")
    d = mbopt.run(sc).to_dict()
    return float(d["cost"]), d["design"]


@pytest.mark.timeout(240)
def test_k1_damped_optimum_is_the_trajectory_formulations() -> None:
    """K = 1 with designed damping: the design formulation's optimum is the trajectory
    formulation's ``design_damping = true`` optimum within the latter's discretisation
    error. The exact transcription converges as the intervals are refined, so with
    J_n, J_2n its error at 2n is at most |J_n - J_2n| (any order p >= 1: the error at
    2n is |J_n - J_2n| / (2^p - 1)); measured on t_end = 10: |J_20 - J_40| = 2e-12,
    |J_40 - J_design| = 4e-14. The test uses n = 10 and asks for twice the bound."""
    t_end = 10.0
    pb = load(VALLEY, {**DAMPED, "codesign.t_end": t_end})
    assert isinstance(pb, DesignProblem) and pb.names == ("alpha3", "alpha4", "alpha_w",
                                                          "alpha_psi")
    res = pb.solve()
    assert res.certified and res.status == "Solve_Succeeded"
    j10, _ = _trajectory_cost(10, t_end)
    j20, d20 = _trajectory_cost(20, t_end)
    err = abs(j10 - j20)
    assert err > 0
    assert abs(res.cost - j20) <= 2.0 * err + 1e-9 * res.cost
    # the damping is interior (about 1.7 and 3.9), so the optimum is a designed one
    assert 1.0 < res.x[2] < 30.0 and 1.0 < res.x[3] < 30.0
    assert res.x[2] == pytest.approx(d20["alpha_w"], rel=2e-2)
    # and below the fixed-damping optimum (damping 10)
    fixed = load(VALLEY, {"codesign.t_end": t_end})
    assert isinstance(fixed, DesignProblem)
    assert res.cost < fixed.solve().cost


@pytest.mark.timeout(30)
def test_router_sends_design_damping_to_the_design_formulation() -> None:
    base = {"beam": {}, "codesign": {"weight_damping": 1e-8}, "design": {"damping": True}}
    assert choose_formulation(base) == "design"
    assert choose_formulation({"codesign": {"design_damping": True,
                                            "alpha_w_bounds": [1.0, 5.0]},
                               "design": {"damping": True}}) == "design"
    # codesign.design_damping without [design] keeps the trajectory formulation
    assert choose_formulation({"codesign": {"design_damping": True}}) == "trajectory"
    # with [design] but no damping = true, the damping keys stay the trajectory's
    with pytest.raises(ConfigError, match="design_damping"):
        choose_formulation({"codesign": {"design_damping": True}, "design": {}})


@pytest.mark.timeout(60)
def test_bounds_and_start_from_the_file() -> None:
    pb = load(VALLEY, {**DAMPED, "design.segments": 2, "codesign.alpha_w_bounds": [2.0, 8.0],
                       "design.alpha_psi_upper": [20.0, 25.0]})
    assert isinstance(pb, DesignProblem)
    assert pb.lower[4:].tolist() == [2.0, 2.0, 1.0, 1.0]
    assert pb.upper[4:].tolist() == [8.0, 8.0, 20.0, 25.0]
    # the start's damping is the [gains] damping (10) moved into the bounds
    assert pb.design.alpha_w is not None
    assert np.asarray(pb.design.alpha_w.start).tolist() == [8.0, 8.0]
    assert pb.design.alpha_psi is not None
    assert np.asarray(pb.design.alpha_psi.start).tolist() == [10.0, 10.0]
    with pytest.raises(ConfigError, match="alpha_w"):
        SegmentDesign(segments=1, alpha3=FieldDesign("alpha3", 1),
                      alpha4=FieldDesign("alpha4", 1), alpha_w=FieldDesign("alpha_w", 1))


@pytest.mark.timeout(60)
@pytest.mark.parametrize(("key", "value", "match"), [
    ("codesign.alpha_w_bounds", "[30.0, 1.0]", "lower <= upper"),
    ("design.alpha_psi_lower", "-1.0", "alpha_psi_lower"),
    ("codesign.alpha_psi_bounds", "[-2.0, 5.0]", "alpha_psi_bounds"),
])
def test_bad_damping_bounds_exit_2_one_line(key: str, value: str, match: str) -> None:
    p = subprocess.run([sys.executable, "-m", "mbopt", "codesign", str(VALLEY), "--set",
                        "design.damping=true", "--set", f"{key}={value}"],
                       capture_output=True, text=True, env=ENV, timeout=50, check=False)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and match in lines[0] and "Traceback" not in p.stderr


@pytest.mark.timeout(240)
def test_cli_json_validates_against_the_schema(tmp_path: Path) -> None:
    import jsonschema

    p = subprocess.run([sys.executable, "-m", "mbopt", "codesign", str(VALLEY), "--set",
                        "design.damping=true", "--set", "design.segments=2", "--set",
                        "codesign.t_end=6.0", "--set", "codesign.weight_damping=1e-8",
                        "--json", "--plot", str(tmp_path / "d.png")],
                       capture_output=True, text=True, env=ENV, timeout=220, check=False)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["formulation"] == "design" and d["certified"]
    assert len(d["design"]["alpha_w"]) == 2 and len(d["design"]["alpha_psi"]) == 2
    assert set(d["on_bound"]) == {"alpha3", "alpha4", "alpha_w", "alpha_psi"}
    assert d["damping_cost"] > 0 and "alpha_w" in d["grid_best"]["design"]
    assert (tmp_path / "d.png").stat().st_size > 0
    schema = json.loads((ROOT / "docs/schemas/codesign.schema.json").read_text())
    jsonschema.validate(d, schema, cls=jsonschema.Draft202012Validator)
