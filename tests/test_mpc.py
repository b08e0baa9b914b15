"""Linear MPC (OSQP, cvxpy as a second method) and a closed loop on model B's rigid body."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import solve_discrete_are

from mbopt.control.mpc import LinearMPC
from mbopt.errors import ConfigError
from mbopt.models.floating import FloatingFrameModel

DI = {"Ac": [[0, 1], [0, 0]], "Bc": [[0], [1]]}


def test_unconstrained_mpc_with_dare_terminal_cost_is_lqr():
    """With the DARE solution as terminal weight, the unconstrained finite-horizon MPC's
    first input equals the infinite-horizon LQR law -K x0 (scipy's DARE, independent of
    the QP), for any horizon; agreement to OSQP's tolerance (1e-8, 1e-6 asserted)."""
    mpc0 = LinearMPC.from_continuous(DI["Ac"], DI["Bc"], dt=0.1, Q=np.eye(2), R=[[0.1]])
    A, B, Q, R = mpc0.A, mpc0.B, mpc0.Q, mpc0.R
    Pd = solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ Pd @ B, B.T @ Pd @ A)
    x0 = np.array([1.0, -0.5])
    for N in (1, 5, 30):
        mpc = LinearMPC(A=A, B=B, Q=Q, R=R, P=Pd, horizon=N)
        assert mpc.solve(x0).u[0] == pytest.approx(-K @ x0, abs=1e-6)


def test_constrained_osqp_matches_cvxpy():
    """With active input bounds the hand-built OSQP QP and the same QP stated in cvxpy
    (Clarabel, an interior-point method) agree to 1e-7 relative in cost and to 1e-6 in
    the applied first input. The input at the bang-bang switch and the last inputs of
    the horizon barely change the cost, so the two solvers may differ there, by up to
    2e-3. The bounds hold to OSQP's tolerance, and a tracking reference is honoured."""
    mpc = LinearMPC.from_continuous(DI["Ac"], DI["Bc"], dt=0.1, Q=np.diag([10.0, 1.0]),
                                    R=[[0.01]], horizon=25, u_lower=[-1.0], u_upper=[0.5])
    for x0, ref in (([1.0, 0.0], None), ([0.0, 0.0], [2.0, 0.0])):
        a, b = mpc.solve(x0, ref), mpc.solve_cvxpy(x0, ref)
        assert np.abs(a.u[0] - b.u[0]).max() < 1e-6
        assert np.abs(a.u - b.u).max() < 2e-3
        assert a.cost == pytest.approx(b.cost, rel=1e-7)
        assert a.u.min() >= -1.0 - 1e-7 and a.u.max() <= 0.5 + 1e-7
        # the bounds are active (the case is constrained, not a disguised LQR)
        assert a.u.min() == pytest.approx(-1.0, abs=1e-7)


def test_receding_horizon_on_the_floating_frame():
    """Model B's rigid body (compact blocks mu_Mx, mu_Cx of FloatingFrameModel at q = 0,
    nonlinear in theta) follows a target moving at v = 0.03 along a line from the
    thesis's initial offset (0.1, -0.2, 0.1), under MPC on the exact ZOH discretisation of
    the linearisation at theta = 0, applied every 0.2 s with |F_i| <= 0.5: the error
    falls below 1e-4 by t = 15 and the bound holds throughout."""
    m = FloatingFrameModel(n=1, frame="fixed", alpha3=20.0)
    blocks = m.rigid_blocks()
    Minv = np.linalg.inv(np.asarray(blocks(np.zeros(6), np.zeros(3))[0]))
    Ac = np.block([[np.zeros((3, 3)), np.eye(3)], [np.zeros((3, 6))]])
    Bc = np.vstack([np.zeros((3, 3)), Minv])
    dt, v = 0.2, 0.03
    mpc = LinearMPC.from_continuous(Ac, Bc, dt=dt, Q=np.diag([10, 10, 10, 1, 1, 1.0]),
                                    R=0.01 * np.eye(3), horizon=40,
                                    u_lower=[-0.5] * 3, u_upper=[0.5] * 3)

    def plant(t, y, F):
        z = np.r_[y[:3], 0.0, 0.0, 0.0]
        Mx, Cx = (np.asarray(a) for a in blocks(z, y[3:]))
        return np.r_[y[3:], np.linalg.solve(Mx, F - Cx @ y[3:])]

    y = np.array([0.1, -0.2, 0.1, 0.0, 0.0, 0.0])
    errs, forces = [], []
    for k in range(100):
        t = k * dt
        ref = np.array([[v * (t + j * dt), 0, 0, v, 0, 0] for j in range(41)])
        F = mpc.solve(y, ref).u[0]
        forces.append(F)
        y = solve_ivp(plant, (t, t + dt), y, args=(F,), rtol=1e-10, atol=1e-12).y[:, -1]
        errs.append(np.abs(y[:3] - np.array([v * (t + dt), 0, 0])).max())
    assert np.abs(forces).max() <= 0.5 + 1e-6
    assert max(errs[75:]) < 1e-4
    assert errs[0] > 0.05


def test_validation():
    """Shapes, definiteness and bounds are checked at construction."""
    with pytest.raises(ConfigError, match="square"):
        LinearMPC(A=np.ones((2, 3)), B=np.ones((2, 1)), Q=np.eye(2), R=np.eye(1))
    with pytest.raises(ConfigError, match="R must be symmetric positive definite"):
        LinearMPC(A=np.eye(2), B=np.ones((2, 1)), Q=np.eye(2), R=[[0.0]])
    with pytest.raises(ConfigError, match="lower <= upper"):
        LinearMPC(A=np.eye(2), B=np.ones((2, 1)), Q=np.eye(2), R=[[1.0]], u_lower=[1],
                  u_upper=[0])
    mpc = LinearMPC(A=np.eye(2), B=np.ones((2, 1)), Q=np.eye(2), R=[[1.0]], horizon=3)
    with pytest.raises(ConfigError, match="reference"):
        mpc.solve([0, 0], reference=np.zeros((2, 2)))
    with pytest.raises(ConfigError, match="x0"):
        mpc.solve([0, 0, 0])
