"""Model B with the leg stiffness per segment along the body (``[legs] alpha3 = [...]``).

The field's segment matrices against the whole-body ones, the uniform cases against
today's model (matrices and trajectories), an analytic leg moment of a non-uniform
field, the shipped K = 8 scenario end to end, and the CLI's refusals.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mbopt.control import PathFollowing
from mbopt.errors import ConfigError
from mbopt.geometry import PlanarCurve
from mbopt.io.toml import read_toml
from mbopt.jobs.follow.run import run_follow
from mbopt.jobs.follow.scenario import load_follow, scenario_from_dict
from mbopt.models.floating import FloatingFrameModel
from mbopt.models.legs import LegField

ROOT = Path(__file__).resolve().parents[1]
LOCO = ROOT / "problems" / "locomotion"
CURVE = PlanarCurve.thesis_path(s_max=17.0)


def whole_body_H(m: FloatingFrameModel) -> np.ndarray:
    """Today's ``H`` of eq 5.76, from the model's own quadrature."""
    n = m.n
    H = np.zeros((3 * n, 3 * n))
    for j, Phi in enumerate(m.shapes):
        H[j * n:(j + 1) * n, j * n:(j + 1) * n] = (Phi * m.weights) @ Phi.T
    return H


def follow(legs: LegField | None, *, n: int = 2, a3: float = 20.0) -> PathFollowing:
    m = FloatingFrameModel(alpha3=a3, n=n, legs=legs)
    return PathFollowing(model=m, curve=CURVE, speed=0.03, alpha3=a3)


def simulate(pf: PathFollowing, t_end: float = 10.0, rtol: float = 1e-10):
    xi0 = pf.target(0.0)[0] + np.array([0.1, -0.2, 0.1])
    return pf.simulate(t_end, samples=21, xi0=xi0, rtol=rtol)


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(np.asarray(b)).max())


@pytest.mark.timeout(120)
@pytest.mark.parametrize("n", [1, 2, 3])
def test_segment_matrices_sum_to_whole_body(n: int) -> None:
    """Sum over the basis of H^(k) and of the frame moments = the whole-body integrals,
    for indicators and B-splines (both sum to 1)."""
    m = FloatingFrameModel(alpha3=20.0, n=n)
    H = whole_body_H(m)
    d = m.delta
    moments = np.array([1.0, 0.5 - d, 1 / 3 - d + d**2])  # int (X1 - delta)^p, p = 0, 1, 2
    for legs in (LegField.uniform(1.0, segments=8, allow_unresolved=True),
                 LegField.uniform(1.0, segments=8, parametrisation="bspline",
                                  allow_unresolved=True),
                 LegField.uniform(1.0, segments=32, allow_unresolved=True)):
        lm = FloatingFrameModel(alpha3=20.0, n=n, legs=legs).leg_matrices
        assert lm is not None and lm.H.shape == (legs.segments, 3 * n, 3 * n)
        assert rel(lm.H.sum(axis=0), H) < 1e-12
        assert rel(lm.frame.sum(axis=0), moments) < 1e-12
        assert lm.quadrature_error < 1e-11


@pytest.mark.timeout(120)
def test_k1_equals_todays_model() -> None:
    """K = 1 with the uniform stiffness: the matrices of eq 5.76 and a short closed-loop
    trajectory equal today's to 1e-12 relative."""
    today, seg = follow(None), follow(LegField((20.0,)))
    assert np.array_equal(seg.projection["x"], today.projection["x"])
    assert np.array_equal(seg.projection["w"], today.projection["w"])
    assert rel(seg.projection["A"], today.projection["A"]) < 1e-12
    assert seg.model.leg_matrices is not None
    assert rel(seg.model.leg_matrices.stiffness(), 20.0 * whole_body_H(today.model)) < 1e-12
    r0, r1 = simulate(today), simulate(seg)
    assert rel(r1.xi, r0.xi) < 1e-12
    assert abs(r1.effort - r0.effort) / r0.effort < 1e-10


@pytest.mark.timeout(120)
def test_k8_all_equal_equals_uniform() -> None:
    """Eight equal segments: ``H(c) = alpha3 H`` and the projection weights are the plain
    Gauss weights; on the same projection nodes the trajectory is the uniform one."""
    seg, uni = follow(LegField.uniform(20.0, segments=8)), follow(None)
    assert rel(seg.projection["A"], uni.projection["A"]) < 1e-12
    x, w = seg.projection["x"], seg.projection["w"]
    assert x.size == 8 * 4  # max(4, ceil(8 / 8)) Gauss points on each of the 8 pieces
    assert abs(w.sum() - 1.0) < 1e-14
    for k in ("x", "w", "W"):  # the uniform model on the same nodes
        uni._aux[k] = np.array(seg._aux[k])
    r8, ru = simulate(seg), simulate(uni)
    assert rel(r8.xi, ru.xi) < 1e-12
    assert abs(r8.effort - ru.effort) / ru.effort < 1e-10


@pytest.mark.timeout(60)
def test_front_half_legs_turn_the_body() -> None:
    """Stiffness only on the front half (X1 in [1/2, 1], the head at X1 = 1): for a body
    offset by h from a parallel substrate the lateral leg force is a h / 2 and its
    moment about the centre is int_{1/2}^1 (X1 - 1/2) a h = a h / 8 > 0 (counter-
    clockwise: the legs pull the head's half onto the substrate); uniform legs give
    a h and no moment."""
    a, h = 20.0, 0.1
    front = LegField((0.0,) * 4 + (a,) * 4)
    uni = LegField.uniform(a, segments=8)
    lf = FloatingFrameModel(alpha3=front.mean, n=2, legs=front).leg_matrices
    lu = FloatingFrameModel(alpha3=a, n=2, legs=uni).leg_matrices
    assert lf is not None and lu is not None
    F, M = lf.frame_resultant(h)
    assert pytest.approx(a * h / 2, rel=1e-12) == F
    assert pytest.approx(a * h / 8, rel=1e-12) == M and M > 0
    Fu, Mu = lu.frame_resultant(h)
    assert Fu == pytest.approx(a * h, rel=1e-12) and abs(Mu) < 1e-13
    # a turn of the substrate by phi about the frame origin (the head), w_d = phi (X1 - 1):
    # int_0^1 (X1 - 1/2) a phi (X1 - 1) dX1 = a phi / 12
    phi = 0.01
    _, Mt = lu.frame_resultant(0.0, phi)
    assert Mt == pytest.approx(a * phi / 12, rel=1e-12)
    # and the front-half legs bend the body differently from uniform ones
    assert front.mean == pytest.approx(a / 2)
    pf, pu = follow(front, a3=a / 2), follow(LegField.uniform(a / 2, segments=8), a3=a / 2)
    xi = pu.target(3.0)[0] + np.array([0.05, -0.1, 0.05])
    assert rel(pf.deformation(xi), pu.deformation(xi)) > 1e-2


@pytest.mark.timeout(60)
def test_field_validation() -> None:
    with pytest.raises(ConfigError, match="1 to 4096 values"):
        LegField(())
    with pytest.raises(ConfigError, match=r"legs.alpha3\[1\] must be finite"):
        LegField((1.0, float("nan")))
    with pytest.raises(ConfigError, match=r"legs.alpha3\[0\] must be >= 0"):
        LegField((-1.0, 2.0))
    with pytest.raises(ConfigError, match="positive somewhere"):
        LegField((0.0, 0.0))
    with pytest.raises(ConfigError, match="degree \\+ 1 = 4"):
        LegField((1.0, 2.0), parametrisation="bspline")
    with pytest.raises(ConfigError, match="legs must be a LegField"):
        FloatingFrameModel(legs=(1.0, 2.0))  # type: ignore[arg-type]
    # more coefficients than one mode per field resolves (rank 5 of 8), unless allowed
    with pytest.raises(ConfigError, match=r"8 coefficients are more than the 1-mode basis "
                                          r"resolves.*5 independent"):
        FloatingFrameModel(alpha3=1.0, n=1, legs=LegField.uniform(1.0, segments=8))
    m = FloatingFrameModel(alpha3=1.0, n=1, legs=LegField.uniform(
        1.0, segments=32, allow_unresolved=True))
    assert m.leg_matrices is not None and m.leg_matrices.rank == 6
    with pytest.raises(ConfigError, match="mean"):
        PathFollowing(model=FloatingFrameModel(alpha3=20.0, n=2, legs=LegField(
            (10.0,) * 4 + (30.0,) * 4)), curve=CURVE, alpha3=25.0)


@pytest.mark.timeout(120)
def test_follow_job_list_of_one_is_todays_scenario() -> None:
    """``[legs] alpha3 = [20]`` is ``alpha3 = 20``: the same model and trajectory."""
    data = read_toml(LOCO / "a3_20_v0.03.toml", "scenario")
    data["simulation"] = {**data["simulation"], "t_end": 5.0, "samples": 11}
    base = run_follow(scenario_from_dict(data))
    data["legs"] = {"alpha3": [20.0]}
    listed = scenario_from_dict(data)
    assert listed.controller.model.legs is None
    out = run_follow(listed)
    assert np.array_equal(out.result.xi, base.result.xi)
    assert out.to_dict() == base.to_dict()
    data["legs"] = {"alpha3": 20.0, "segments": 8}  # shared value on 8 segments
    data["beam"] = {**data["beam"], "modes": 2}
    eight = scenario_from_dict(data)
    legs = eight.controller.model.legs
    assert legs is not None and legs.values == (20.0,) * 8


@pytest.mark.timeout(180)
def test_shipped_k8_scenario_runs(tmp_path: Path) -> None:
    """segments_K8_v0.03: stiffer legs at the head; ``mbopt follow`` runs it end to end,
    and the head follows better than with the reversed field (stiff tail)."""
    sc = load_follow(LOCO / "segments_K8_v0.03.toml")
    legs = sc.controller.model.legs
    assert legs is not None and legs.segments == 8 and legs.mean == pytest.approx(20.0)
    assert legs.values[-1] > legs.values[0]  # the last segment is at the head
    r = subprocess.run([sys.executable, "-m", "mbopt", "follow",
                        str(LOCO / "segments_K8_v0.03.toml"), "--json"],
                       capture_output=True, text=True, timeout=150, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["status"] == "ok" and d["t_end"] == 500.0
    # measured: 0.0288 (stiff head), 0.0308 (uniform 20), 0.0503 (stiff tail)
    rev = read_toml(LOCO / "segments_K8_v0.03.toml", "scenario")
    rev["legs"]["alpha3"] = list(reversed(rev["legs"]["alpha3"]))
    d_rev = run_follow(scenario_from_dict(rev)).to_dict()
    assert d["integrated_head_error"] < 0.7 * d_rev["integrated_head_error"]


BAD = {
    "no segments": ("alpha3 = []", "legs.alpha3 must have 1 to 4096 values"),
    "nan": ("alpha3 = [1.0, nan, 2.0]", "legs.alpha3[1] must be finite"),
    "negative": ("alpha3 = [1.0, -2.0, 3.0]", "legs.alpha3[1] must be in [0, 10000]"),
    "zero uniform": ("alpha3 = 0.0", "legs.alpha3 must be > 0"),
    "all zero": ("alpha3 = [0.0, 0.0]", "positive somewhere"),
    "length": ("alpha3 = [1.0, 2.0, 3.0, 4.0, 5.0]\nsegments = 8",
               "legs.alpha3 must have legs.segments = 8 values"),
    "zero segments": ("alpha3 = 1.0\nsegments = 0", "legs.segments must be in [1"),
    "unresolved": ("alpha3 = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]",
                   "more than the 1-mode basis resolves"),
}


@pytest.mark.timeout(120)
@pytest.mark.parametrize("case", sorted(BAD))
def test_cli_refuses_bad_legs(tmp_path: Path, case: str) -> None:
    """Bad ``[legs]``: exit 2 and one line on stderr naming the key."""
    legs, msg = BAD[case]
    text = (LOCO / "a3_20_v0.03.toml").read_text().replace("[legs]\nalpha3 = 20",
                                                            f"[legs]\n{legs}")
    assert f"[legs]\n{legs}" in text
    f = tmp_path / "bad.toml"
    f.write_text(text)
    r = subprocess.run([sys.executable, "-m", "mbopt", "follow", str(f)],
                       capture_output=True, text=True, timeout=100, cwd=ROOT)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert msg in lines[0], lines[0]


@pytest.mark.timeout(60)
def test_uniform_only_jobs_refuse_segments() -> None:
    """The model-B co-design (one uniform alpha3) and the MPC's ``plant_alpha3`` (a
    uniform plant stiffness) refuse per-segment legs with a ConfigError."""
    from mbopt.jobs.codesign_locomotion.scenario import locomotion_from_dict
    from mbopt.jobs.follow.mpc import run_follow_mpc

    sc = load_follow(LOCO / "segments_K8_v0.03.toml")
    doc = read_toml(ROOT / "problems" / "design" / "locomotion.toml", "co-design file")
    with pytest.raises(ConfigError, match="8 leg segments"):
        locomotion_from_dict(doc, scenario=sc)
    with pytest.raises(ConfigError, match=r"mpc\.plant_alpha3 replaces uniform legs"):
        run_follow_mpc(sc, {"plant_alpha3": 10.0})
