"""Path following with the passivity law (model B core, quasi-static morphing)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mbopt.control import PathFollowing
from mbopt.errors import ConfigError
from mbopt.geometry import PlanarCurve
from mbopt.models.floating import FloatingFrameModel

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def run():
    m = FloatingFrameModel(n=1, frame="fixed", alpha3=20.0)
    pf = PathFollowing(model=m, curve=PlanarCurve.thesis_path(), speed=0.03, alpha3=20.0)
    xi0 = pf.target(0.0)[0] + np.array([0.1, -0.2, 0.1])
    return pf, pf.simulate(30.0, samples=61, xi0=xi0)


def test_lyapunov_function_decreases(run):
    """Eq 5.77 is non-increasing along the closed loop (Proposition 1; BDF tolerance 1e-7)
    and the rigid-body error goes to zero: orientation error below 1e-5 after t = 10."""
    _, r = run
    assert np.all(np.diff(r.lyapunov) <= 1e-7 * r.lyapunov[0])
    assert r.lyapunov[-1] < 1e-8 * r.lyapunov[0]
    assert np.abs(r.orientation_error[r.t > 10]).max() < 1e-5


def test_head_error_is_the_static_deformation(run):
    """At t = 0 the head error is the initial offset |(0.1, -0.2)| (5 %: the deformation
    adds to it); once the rigid error has decayed what is left is the quasi-static
    deflection of the head, below 1e-2 on the parabola."""
    _, r = run
    late = r.t > 10
    assert r.head_error[late].max() < 1e-2
    assert r.head_error[0] == pytest.approx(np.hypot(0.1, 0.2), rel=0.05)


def test_json_contract(run):
    """The follow JSON keys, effort = int |F|^2 dt > 0."""
    _, r = run
    d = r.to_dict()
    assert {"max_head_error", "rms_head_error", "max_orientation_error", "effort",
            "t_end", "integrated_head_error"} <= set(d)
    assert d["effort"] > 0 and d["t_end"] == pytest.approx(30.0)
    assert d["controller"] == "passivity"


def test_integrals_match_dense_trapezoid(run):
    """Effort and integrated squared head error are integrated with the state; a second
    method (trapezoid on closed-loop samples of the same run, 2.5e-4 apart in the
    transient t < 0.5 where |F| decays at rates up to L3 / mu_M33 ~ 60, 0.015 after)
    agrees to 1e-4 (the trapezoid error h^2/12 |f''| at those spacings)."""
    pf, r = run
    xi0 = r.xi[0]
    tt = np.unique(np.r_[np.linspace(0, 0.5, 2001), np.linspace(0.5, 30, 2001)])
    dense = pf.simulate(30.0, t_eval=tt, xi0=xi0)
    E = np.trapezoid(np.sum(dense.force**2, axis=1), dense.t)
    ise = np.trapezoid(dense.head_error**2, dense.t)
    assert r.effort == pytest.approx(E, rel=1e-4)
    assert r.integrated_head_error == pytest.approx(ise, rel=1e-4)


def test_quasi_static_deformation_matches_substrate():
    """On a straight substrate at the body's height the desired deflection is zero, so the
    quasi-static deformation vanishes; 0.1 below it the body bends towards it."""
    m = FloatingFrameModel(n=1, frame="fixed", alpha3=20.0)
    pf = PathFollowing(model=m, curve=PlanarCurve.line(slope=0.0, s_max=5.0), speed=0.01)
    q0 = pf.deformation(np.array([2.0, 0.0, 0.0]))
    assert np.abs(q0).max() < 1e-12
    q1 = pf.deformation(np.array([2.0, 0.1, 0.0]))
    assert q1[1] != 0 and abs(q1[0]) < 1e-12


def test_validation():
    """Non-SPD gains and the body-frame variant are refused."""
    m = FloatingFrameModel(n=1, frame="fixed")
    with pytest.raises(ConfigError, match="positive definite"):
        PathFollowing(model=m, curve=PlanarCurve.line(), L=-np.eye(3))
    with pytest.raises(ConfigError, match="frame='fixed'"):
        PathFollowing(model=FloatingFrameModel(n=1, frame="body"), curve=PlanarCurve.line())


def test_cli_follow(tmp_path):
    """mbopt follow on a shortened thesis scenario: JSON contract; bad key exit 2."""
    sc = tmp_path / "f.toml"
    sc.write_text((ROOT / "problems/locomotion/a3_20_v0.03.toml").read_text()
                  .replace("samples = 301", "samples = 21\nt_end = 20.0"))
    r = subprocess.run([sys.executable, "-m", "mbopt", "follow", str(sc), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["status"] == "ok" and d["t_end"] == 20.0
    bad = tmp_path / "b.toml"
    bad.write_text("[legs]\nalpha9 = 1\n")
    r = subprocess.run([sys.executable, "-m", "mbopt", "follow", str(bad)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


def test_thesis_variant_loses_the_lyapunov_decrease():
    """The faithful variant (d in the body frame, target derivatives by eqs 5.73-5.74,
    which do not differentiate the rotating basis) against the consistent one on the
    parabola from s = 5, where |eta| ~ 5.5 and the dropped theta' e_perp terms are of
    size theta' |eta|: the consistent loop keeps eq 5.77 non-increasing (BDF tolerance)
    and leaves only the quasi-static head deflection (< 5e-3 after t = 15); the thesis
    loop's V increases somewhere and its late head error is more than 5x larger."""
    runs = {}
    for variant, frame in (("consistent", "fixed"), ("thesis", "body")):
        m = FloatingFrameModel(n=1, frame=frame, alpha3=20.0)
        pf = PathFollowing(model=m, curve=PlanarCurve.thesis_path(), speed=0.03,
                           alpha3=20.0, variant=variant, s0=5.0)
        runs[variant] = pf.simulate(30.0, samples=61,
                                    xi0=pf.target(0.0)[0] + np.array([0.1, -0.2, 0.1]))
    c, t = runs["consistent"], runs["thesis"]
    late = c.t > 15
    assert np.diff(c.lyapunov).max() <= 1e-7 * c.lyapunov[0]
    assert np.diff(t.lyapunov).max() > 1e-3
    assert c.head_error[late].max() < 5e-3
    assert t.head_error[late].max() > 5 * c.head_error[late].max()


def test_cvodes_agrees_with_the_scipy_reference(run):
    """The fused symbolic plant under CVODES (the default) against the numerical plant
    (scan-and-polish closest points) under SciPy's BDF at rtol 1e-10, an independent
    reference: on the 30-unit run from 0.2 off the path, at the default rtol 1e-7, they
    agree to 2e-8 in the state, head and orientation errors, 5e-8 in the forces, 2e-9
    in V and 4e-7 relative in the integrals (measured 1.6e-9, 7.7e-10, 1e-10, 4.7e-9,
    1.5e-10, 3.9e-8 and 1.8e-8: ten times below; SciPy's BDF at rtol 1e-7 is off by
    1.2e-8 in the state and 1.9e-6 in the effort)."""
    pf, r = run
    ref = pf.simulate(30.0, samples=61, xi0=r.xi[0], rtol=1e-10, integrator="scipy")
    np.testing.assert_array_equal(r.t, ref.t)
    for k in ("xi", "head_error", "orientation_error"):
        assert np.abs(getattr(r, k) - getattr(ref, k)).max() < 2e-8, k
    assert np.abs(r.force - ref.force).max() < 5e-8
    assert np.abs(r.lyapunov - ref.lyapunov).max() < 2e-9
    assert r.effort == pytest.approx(ref.effort, rel=4e-7)
    assert r.integrated_head_error == pytest.approx(ref.integrated_head_error, rel=4e-7)


@pytest.fixture(scope="module")
def schedule(run):
    """A force schedule on a 10-interval mesh over the transient [0, 2] of the passivity
    run: the interval means of its forces and its states at the mesh points."""
    from mbopt.control.optimal import passivity_guess
    from mbopt.ocp.problem import geometric_mesh

    pf, r = run
    mesh = geometric_mesh(2.0, dt_max=0.5, dt_min=0.05, growth=1.3)
    base = pf.simulate(2.0, xi0=r.xi[0], t_eval=mesh)
    X, U = passivity_guess(base, mesh)
    return mesh, X, U


def test_schedules_agree_with_the_scipy_reference(run, schedule):
    """Open-loop replay and tracking execute a schedule as the SciPy path does (one
    solve per mesh interval, DOP853 and BDF). Replay against DOP853 at rtol 1e-11: to
    1e-9 in the state and head error (measured 8e-11). Tracking against BDF at its
    default rtol 1e-8 (a tight BDF reference costs 5 s here), whose own error against
    rtol 1e-10 (3e-10 in the state, 3e-8 in the forces, 1.5e-7 relative in the effort;
    CVODES: 6e-11, 9e-10, 3e-9) sets the tolerances 3e-9, 1e-7 and 5e-7, and 1e-8
    for the integrated head error (measured 1e-9)."""
    pf, r = run
    mesh, X, U = schedule
    a = pf.replay(mesh, U, xi0=r.xi[0], samples=21)
    b = pf.replay(mesh, U, xi0=r.xi[0], samples=21, rtol=1e-11, integrator="scipy")
    assert np.abs(a.xi - b.xi).max() < 1e-9 and np.abs(a.head_error - b.head_error).max() < 1e-9
    assert a.effort == pytest.approx(b.effort, rel=1e-12)  # piecewise constant: exact
    assert a.integrated_head_error == pytest.approx(b.integrated_head_error, rel=1e-8)
    a = pf.track(mesh, X, U, xi0=r.xi[0], samples=21)
    b = pf.track(mesh, X, U, xi0=r.xi[0], samples=21, integrator="scipy")
    assert a.controller == b.controller == "optimal"
    assert np.abs(a.xi - b.xi).max() < 3e-9 and np.abs(a.force - b.force).max() < 1e-7
    assert a.effort == pytest.approx(b.effort, rel=5e-7)
    assert a.integrated_head_error == pytest.approx(b.integrated_head_error, rel=1e-8)


def test_projection_check_falls_back_to_the_numerical_plant(run, monkeypatch, caplog):
    """Should the symbolic closest points leave the closest branch, the run is repeated
    on the numerical plant with SciPy (a warning says so): the result is SciPy's."""
    pf, r = run
    monkeypatch.setattr(PathFollowing, "_projection_defect", lambda self, xi, s: 3)
    with caplog.at_level("WARNING", logger="mbopt.control.follow_plant"):
        a = pf.simulate(0.5, samples=6, xi0=r.xi[0])
    assert "closest branch" in caplog.text
    monkeypatch.undo()
    b = pf.simulate(0.5, samples=6, xi0=r.xi[0], integrator="scipy")
    np.testing.assert_array_equal(a.xi, b.xi)


def test_projection_check_finds_wrong_closest_points():
    """The check behind the fallback: on a U-shaped curve ``(s, s^2)`` a body at height
    2 has a second local minimum on the other arm for every node (flagged by the scan)
    and nothing stationary at the bottom (flagged by the Newton polish); the true
    closest points pass."""
    m = FloatingFrameModel(n=1, frame="fixed", alpha3=20.0)
    pf = PathFollowing(model=m, curve=PlanarCurve.from_expression(
        PlanarCurve.s, PlanarCurve.s**2, s_min=-2.0, s_max=2.0), speed=0.01)
    xi = np.array([[0.6, 2.0, 0.0]])  # nodes at x in (-0.4, 0.6), height 2
    X = pf.projection["x"] - 1.0 + 0.6
    s_true = np.array([pf.curve.closest([x, 2.0]) for x in X])
    assert pf._projection_defect(xi, s_true[None, :]) is None
    other = np.array([pf.curve.closest([x, 2.0], start=-s)
                      for x, s in zip(X, s_true, strict=True)])
    assert np.all(np.sign(other) == -np.sign(s_true))
    assert pf._projection_defect(xi, other[None, :]) == 0
    assert pf._projection_defect(xi, np.zeros((1, X.size))) == 0


def test_progress_hooks(run, schedule):
    """simulate, replay and track report the fraction done: increasing, ending at 1."""
    pf, r = run
    mesh, X, U = schedule
    for call in (lambda p: pf.simulate(6.0, samples=31, xi0=r.xi[0], progress=p),
                 lambda p: pf.replay(mesh, U, xi0=r.xi[0], samples=21, progress=p),
                 lambda p: pf.track(mesh, X, U, xi0=r.xi[0], samples=21, progress=p),
                 lambda p: pf.simulate(1.0, samples=5, xi0=r.xi[0], integrator="scipy",
                                       progress=p)):
        seen: list[float] = []
        call(seen.append)
        assert len(seen) >= 3 and seen[-1] == 1.0
        assert np.all(np.diff(seen) > 0) and seen[0] >= 0.0
