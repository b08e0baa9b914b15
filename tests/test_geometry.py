"""Substrate curves and gait (chapter 5 groundwork) against known answers."""

import numpy as np
import pytest

from mbopt.errors import ConfigError
from mbopt.geometry import Gait, PlanarCurve


def test_circle_geometry_and_projection():
    """Circle of radius 2: curvature 1/2, tangent angle s/R + pi/2, and the closest point of
    any P is the radial projection (atan2), including points across the centre, where a
    local method started from the wrong side would converge to the far point."""
    c = PlanarCurve.circle(radius=2.0)
    s = np.array([0.3, 2.0, 5.0])
    np.testing.assert_allclose(c.curvature(s), 0.5, rtol=1e-12)
    np.testing.assert_allclose(np.unwrap(c.tangent_angle(s)), s / 2 + np.pi / 2, atol=1e-12)
    rng = np.random.default_rng(0)
    for _ in range(20):
        P = rng.uniform(-3, 3, 2)
        phi = np.arctan2(P[1], P[0]) % (2 * np.pi)
        assert c.closest(P) == pytest.approx(2 * phi, abs=1e-9)


def test_line_projection_is_orthogonal():
    """Line Z = 0.5 X, s = X: the projection of P is (P . d) / |d|^2 with d = (1, 0.5)."""
    c = PlanarCurve.line(slope=0.5, s_max=10.0)
    P = np.array([3.0, 4.0])
    assert c.closest(P) == pytest.approx(P @ [1, 0.5] / 1.25, abs=1e-12)
    assert c.closest([-5.0, 0.0]) == 0.0  # clamped at the end of the range
    np.testing.assert_allclose(c.curvature([1.0, 5.0]), 0.0, atol=1e-15)


def test_parabola_projection_solves_the_cubic():
    """Z = X^2: the closest point of P = (0, 2) solves 2 s^3 + (1 - 2 Z_P) s - X_P = 0,
    giving s = +-sqrt(3/2); the global scan picks one of the two equal minima (a genuine
    wrong-branch case for local methods)."""
    c = PlanarCurve.from_expression("s", "s**2", s_min=-3.0, s_max=3.0, name="parabola")
    s = c.closest([0.0, 2.0])
    assert abs(s) == pytest.approx(np.sqrt(1.5), abs=1e-10)
    s2 = c.closest([1.0, 0.5])
    roots = np.roots([2, 0, 1 - 2 * 0.5, -1.0])
    assert s2 == pytest.approx(float(roots[np.isreal(roots)].real[0]), abs=1e-10)
    assert c.curvature([0.0])[0] == pytest.approx(2.0, rel=1e-12)


def test_thesis_path_eq_5_80():
    """Eq 5.80 is C1 at s = 10 (value 0, slope 0) with curvature 0.2/(1+...)^1.5 -> 0.2 at
    the joint from the left, 0 on the line."""
    c = PlanarCurve.thesis_path()
    ev = c.evaluate([0.0, 9.999999, 10.0, 15.0])
    np.testing.assert_allclose(ev["eta"][:, 1], [10.0, 1e-13, 0.0, 0.0], atol=1e-11)
    np.testing.assert_allclose(ev["theta"][[2, 3]], 0.0, atol=1e-15)
    assert ev["kappa"][1] == pytest.approx(0.2, rel=1e-6) and ev["kappa"][3] == 0.0
    # head projection of a point above the line part
    assert c.closest([12.0, 0.3]) == pytest.approx(12.0, abs=1e-10)


def test_sampled_curve_is_arclength_parametrised():
    """A spline through points of a circle: speed 1 (arclength) and curvature 1/R to the
    spline's accuracy (100 points on a quarter circle: 1e-4)."""
    th = np.linspace(0, np.pi / 2, 100)
    c = PlanarCurve.from_points(np.c_[np.cos(th), np.sin(th)])
    assert c.s_max == pytest.approx(np.pi / 2, rel=1e-6)
    s = np.linspace(0.2, 1.3, 7)
    ev = c.evaluate(s)
    np.testing.assert_allclose(ev["speed"], 1.0, atol=1e-4)
    np.testing.assert_allclose(ev["kappa"], 1.0, atol=1e-3)
    assert c.closest([2.0, 2.0]) == pytest.approx(np.pi / 4, abs=1e-4)


def test_curve_validation():
    """Irregular curves and bad input are refused."""
    with pytest.raises(ConfigError, match="regular"):
        PlanarCurve.from_expression("0", "0", s_min=0.0, s_max=1.0)
    with pytest.raises(ConfigError, match="s_max must be >"):
        PlanarCurve.line(s_max=-1.0)
    with pytest.raises(ConfigError, match="point must be"):
        PlanarCurve.line().closest([1.0])


def test_gait_kinematics():
    """Eqs 2.2-2.4: v = omega r, phase 2 pi / n, s*(t) = s0 + v t; the tip wave moves one
    wavelength per leg period 2 pi / omega."""
    g = Gait(omega=0.3, radius=0.1, legs_per_wave=4, wavelength=0.5, s0=1.0)
    assert g.speed == pytest.approx(0.03) and g.phase == pytest.approx(np.pi / 2)
    np.testing.assert_allclose(g.target([0.0, 10.0]), [1.0, 1.3])
    period = 2 * np.pi / g.omega
    np.testing.assert_allclose(g.leg_tips([0.1, 0.2], 0.0), g.leg_tips([0.6, 0.7], period),
                               atol=1e-12)
    with pytest.raises(ConfigError, match="legs_per_wave"):
        Gait(omega=1.0, radius=1.0, legs_per_wave=1)


def test_vectorised_warm_started_projection_matches_the_scalar_one():
    """closest_many (one mapped Newton for all points) gives the scalar closest's answer
    to 1e-12 on the thesis path and on a circle, from good warm starts and from starts
    on the wrong branch or out of range, which fall back to the global scan."""
    rng = np.random.default_rng(3)
    path = PlanarCurve.thesis_path()
    P = np.c_[rng.uniform(0.5, 15.0, 40), rng.uniform(-0.3, 0.3, 40)]
    P[:, 1] += np.where(P[:, 0] < 10, 0.1 * (P[:, 0] - 10) ** 2, 0.0)
    exact = np.array([path.closest(p) for p in P])
    good = path.closest_many(P, start=exact + 0.05)
    assert good == pytest.approx(exact, abs=1e-12)
    far = path.closest_many(P, start=np.full(40, 19.5))  # beyond 0.1 of the range
    assert far == pytest.approx(exact, abs=1e-12)
    circ = PlanarCurve.circle(radius=1.0)
    Q = np.array([[2.0, 0.1], [0.0, -3.0], [-0.5, 0.5]])
    s_exact = np.array([circ.closest(q) for q in Q])
    assert circ.closest_many(Q, start=s_exact - 0.02) == pytest.approx(s_exact, abs=1e-12)
    with pytest.raises(ConfigError, match="one start per point"):
        path.closest_many(P, start=[1.0])
