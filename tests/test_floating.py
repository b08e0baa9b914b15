"""Model B core: the floating-frame Lagrangian derived from the kinetic energy."""

import casadi as ca
import numpy as np
import pytest

from mbopt.errors import ConfigError
from mbopt.models.floating import FloatingFrameModel


@pytest.fixture(scope="module")
def body():
    return FloatingFrameModel(n=2, frame="body")


def _eq_5_30(z, X1, alpha2=1e-3, delta=1.0, m33="corrected"):
    """Eq 5.30 with epsilon = 1, typed from the thesis (the reference being checked)."""
    d1, d2, _, u, w, p = z
    L = d1 + u + X1 - delta
    M = np.zeros((6, 6))
    M[0, 0] = M[1, 1] = 1.0
    M[0, 3] = M[3, 0] = M[1, 4] = M[4, 1] = 1.0
    M[3, 3] = M[4, 4] = 1.0
    M[5, 5] = alpha2
    M[2, 5] = M[5, 2] = alpha2
    M[0, 2] = M[2, 0] = M[2, 3] = M[3, 2] = -(d2 + w)
    M[1, 2] = M[2, 1] = M[2, 4] = M[4, 2] = L
    rot = (1 + p**2) if m33 == "corrected" else (1 + p) ** 2
    M[2, 2] = alpha2 * rot + L**2 + (d2 + w) ** 2
    return M


def test_pointwise_mass_reproduces_eq_5_30(body):
    """With d in the rotating basis the symbolic mass density equals eq 5.30 entry by entry
    (to round-off), except M33: eq 5.30j prints alpha2 (1 + psi)^2, while the kinetic energy
    eq 5.21 (I ((psi theta')^2 + (theta' + psi')^2)) gives alpha2 (1 + psi^2); the printed
    form is off by 2 alpha2 psi."""
    rng = np.random.default_rng(1)
    for _ in range(5):
        z = rng.normal(scale=0.3, size=6)
        X1 = rng.uniform()
        M = np.asarray(body.pointwise_mass(z, X1))
        np.testing.assert_allclose(M, _eq_5_30(z, X1), atol=1e-14)
        printed = _eq_5_30(z, X1, m33="printed")
        assert abs(M[2, 2] - printed[2, 2]) == pytest.approx(abs(2e-3 * z[5]), rel=1e-9)


def test_skew_symmetry_along_trajectory(body):
    """d(mu_M)/dt - 2 mu_C is skew-symmetric along a simulated free trajectory (the
    Christoffel construction; round-off level 1e-12 relative)."""
    x0 = np.r_[0.1, -0.05, 0.2, 0.01, 0.02, -0.01, 0.0, 0.01, 0.0,
               0.3, 0.1, 0.5, 0.02, -0.05, 0.04, 0.01, 0.0, -0.02]
    xs = ca.SX.sym("x", 18)
    F = ca.integrator("free", "cvodes", {"x": xs, "ode": body.dynamics(xs, np.zeros(9))},
                      0.0, [0.5, 1.0, 2.0], {"reltol": 1e-10, "abstol": 1e-12})
    X = np.asarray(F(x0=x0)["xf"]).T
    for x in X:
        assert body.skew_defect(x[:9], x[9:], None) < 1e-12


@pytest.mark.parametrize("frame", ["body", "fixed"])
def test_free_motion_conserves_energy(frame):
    """Without forces the total energy K + V is conserved (integrator tolerance 1e-10 ->
    1e-7 relative), an independent check that mu_M, mu_C and the strain energy fit."""
    m = FloatingFrameModel(n=2, frame=frame)
    x0 = np.r_[0.1, -0.05, 0.2, 0.01, 0.02, -0.01, 0.0, 0.01, 0.0,
               0.3, 0.1, 0.5, 0.02, -0.05, 0.04, 0.01, 0.0, -0.02]
    xs = ca.SX.sym("x", 18)
    F = ca.integrator("free", "cvodes", {"x": xs, "ode": m.dynamics(xs, np.zeros(9))},
                      0.0, list(np.linspace(0.5, 5.0, 10)), {"reltol": 1e-11, "abstol": 1e-13})
    X = np.vstack([x0, np.asarray(F(x0=x0)["xf"]).T])
    E = np.array([sum(float(e) for e in m.energy(x[:9], x[9:])) for x in X])
    assert np.abs(E - E[0]).max() < 1e-7 * E[0]


def test_frames_agree_on_energy_for_the_same_motion():
    """Body- and fixed-frame coordinates describe the same motion: with d_body = R^T d_fixed
    (and the matching velocities) the kinetic energies agree."""
    mb, mf = FloatingFrameModel(n=1, frame="body"), FloatingFrameModel(n=1, frame="fixed")
    th, thd = 0.7, 0.3
    D, Dd = np.array([0.4, -0.2]), np.array([0.1, 0.25])
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    Wm = np.array([[0, -1], [1, 0]])
    db = R.T @ D
    dbd = R.T @ Dd - thd * (R.T @ Wm @ D)  # d/dt (R^T D)
    q, qd = np.array([0.01, 0.02, -0.03]), np.array([0.1, -0.2, 0.05])
    Kf = float(mf.energy(np.r_[D, th, q], np.r_[Dd, thd, qd])[0])
    Kb = float(mb.energy(np.r_[db, th, q], np.r_[dbd, thd, qd])[0])
    assert Kb == pytest.approx(Kf, rel=1e-12)


def test_validation():
    """Bad groups are refused."""
    with pytest.raises(ConfigError, match="frame must be one of"):
        FloatingFrameModel(frame="world")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="alpha2 must be > 0"):
        FloatingFrameModel(alpha2=0.0)
