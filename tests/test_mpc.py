"""The MPC of mbopt.mpc on generic linear models (the sparse QP on OSQP, cvxpy as a second
method) and a closed loop on model B's rigid body."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import solve_discrete_are

from mbopt.errors import ConfigError
from mbopt.models.floating import FloatingFrameModel
from mbopt.mpc.cvxpy_qp import CvxpyMpc
from mbopt.mpc.plant import DiscretePlant
from mbopt.mpc.qp import ModelAMpc, MpcSettings
from mbopt.mpc.tracking import track, zoh_plant

DI = {"Ac": [[0, 1], [0, 0]], "Bc": [[0], [1]]}
OSQP = {"formulation": "sparse", "solver": "osqp", "eps": 1e-9}


def test_zoh_plant_is_the_exact_step():
    """The zero-order hold of the double integrator is known in closed form:
    A = [[1, dt], [0, 1]], B = [dt^2 / 2, dt] (to round-off, 1e-14)."""
    pl = zoh_plant(DI["Ac"], DI["Bc"], dt=0.1)
    assert np.abs(pl.A - [[1, 0.1], [0, 1]]).max() < 1e-14
    assert np.abs(pl.B.ravel() - [0.005, 0.1]).max() < 1e-14
    assert (pl.nx, pl.nz, pl.nu, pl.dt) == (2, 2, 1, 0.1)


def test_unconstrained_mpc_with_dare_terminal_cost_is_lqr():
    """With the DARE solution as terminal weight (terminal = "dare"), the unconstrained
    finite-horizon MPC's first input equals the infinite-horizon LQR law -K x0 (scipy's
    DARE, independent of the QP), for any horizon; agreement to OSQP's tolerance (1e-9,
    1e-6 asserted)."""
    pl = zoh_plant(DI["Ac"], DI["Bc"], dt=0.1)
    Q, R = np.eye(2), np.array([[0.1]])
    Pd = solve_discrete_are(pl.A, pl.B, Q, R)
    K = np.linalg.solve(R + pl.B.T @ Pd @ pl.B, pl.B.T @ Pd @ pl.A)
    x0 = np.array([1.0, -0.5])
    for N in (1, 5, 30):
        mpc = ModelAMpc(pl, Q, R, MpcSettings(horizon=N, terminal="dare"), **OSQP)
        assert np.abs(mpc.P - Pd).max() < 1e-9 * np.abs(Pd).max()
        assert mpc.plan(x0).u[0] == pytest.approx(-K @ x0, abs=1e-6)


def test_constrained_osqp_matches_cvxpy():
    """With active input bounds the sparse QP on OSQP and the same QP stated in cvxpy
    from the model (Clarabel, an interior-point method) agree to 1e-7 relative in cost
    and to 1e-6 in the applied first input. The input at the bang-bang switch and the
    last inputs of the horizon barely change the cost, so the two solvers may differ
    there, by up to 2e-3. The bounds hold to OSQP's tolerance; a constant reference
    (an exosystem with S = 1) is tracked."""
    pl = zoh_plant(DI["Ac"], DI["Bc"], dt=0.1)
    Q = np.diag([10.0, 1.0])
    s = MpcSettings(horizon=25, u_lower=-1.0, u_upper=0.5)
    ref_pl, Qz = track(pl, Q, S=[[1.0]], C=[[1.0], [0.0]])  # r = (sigma, 0)
    for plant, W, z0 in ((pl, Q, [1.0, 0.0]), (ref_pl, Qz, [0.0, 0.0, 2.0])):
        mpc = ModelAMpc(plant, W, [[0.01]], s, **OSQP)
        a, b = mpc.plan(z0), CvxpyMpc(mpc).plan(z0)
        assert a.ok and b.ok, (a.status, b.status)
        assert np.abs(a.u[0] - b.u[0]).max() < 1e-6
        assert np.abs(a.u - b.u).max() < 2e-3
        assert a.objective == pytest.approx(b.objective, rel=1e-7)
        assert a.u.min() >= -1.0 - 1e-7 and a.u.max() <= 0.5 + 1e-7
        # the bounds are active (the case is constrained, not a disguised LQR)
        assert a.u.min() == pytest.approx(-1.0, abs=1e-7) or \
            a.u.max() == pytest.approx(0.5, abs=1e-7)


def test_receding_horizon_on_the_floating_frame():
    """Model B's rigid body (compact blocks mu_Mx, mu_Cx of FloatingFrameModel at q = 0,
    nonlinear in theta) follows a target moving at v = 0.03 along a line from the
    thesis's initial offset (0.1, -0.2, 0.1), under MPC on the exact ZOH discretisation of
    the linearisation at theta = 0 with the ramp as exosystem (preview), applied every
    0.2 s with |F_i| <= 0.5: the error falls below 1e-4 by t = 15 and the bound holds
    throughout."""
    m = FloatingFrameModel(n=1, frame="fixed", alpha3=20.0)
    blocks = m.rigid_blocks()
    Minv = np.linalg.inv(np.asarray(blocks(np.zeros(6), np.zeros(3))[0]))
    Ac = np.block([[np.zeros((3, 3)), np.eye(3)], [np.zeros((3, 6))]])
    Bc = np.vstack([np.zeros((3, 3)), Minv])
    dt, v = 0.2, 0.03
    C = np.zeros((6, 2))
    C[0, 0] = C[3, 1] = 1.0  # r = (v t, 0, 0, v, 0, 0) from sigma = (v t, v)
    plant, Qz = track(zoh_plant(Ac, Bc, dt=dt), np.diag([10, 10, 10, 1, 1, 1.0]),
                      S=[[1.0, dt], [0.0, 1.0]], C=C)
    mpc = ModelAMpc(plant, Qz, 0.01 * np.eye(3),
                    MpcSettings(horizon=40, u_lower=-0.5, u_upper=0.5), **OSQP)

    def body(t, y, F):
        z = np.r_[y[:3], 0.0, 0.0, 0.0]
        Mx, Cx = (np.asarray(a) for a in blocks(z, y[3:]))
        return np.r_[y[3:], np.linalg.solve(Mx, F - Cx @ y[3:])]

    y = np.array([0.1, -0.2, 0.1, 0.0, 0.0, 0.0])
    errs, forces = [], []
    for k in range(100):
        t = k * dt
        p = mpc.plan(np.r_[y, v * t, v])
        assert p.ok, p.status
        F = p.u[0]
        forces.append(F)
        y = solve_ivp(body, (t, t + dt), y, args=(F,), rtol=1e-10, atol=1e-12).y[:, -1]
        errs.append(np.abs(y[:3] - np.array([v * (t + dt), 0, 0])).max())
    assert np.abs(forces).max() <= 0.5 + 1e-6
    assert max(errs[75:]) < 1e-4
    assert errs[0] > 0.05


def test_validation():
    """Shapes, definiteness and bounds are checked at construction."""
    pl = DiscretePlant(A=np.eye(2), B=np.ones((2, 1)), dt=0.1, nx=2)
    with pytest.raises(ConfigError, match="Ac must be square"):
        zoh_plant(np.ones((2, 3)), np.ones((2, 1)), dt=0.1)
    with pytest.raises(ConfigError, match="dt"):
        zoh_plant(np.eye(2), np.ones((2, 1)), dt=0.0)
    with pytest.raises(ConfigError, match="Q must be 2x2 and R 1x1"):
        ModelAMpc(pl, np.eye(3), np.eye(1), **OSQP)
    with pytest.raises(ConfigError, match="R must be positive definite"):
        ModelAMpc(pl, np.eye(2), [[0.0]], **OSQP)
    with pytest.raises(ConfigError, match="u_lower must be <= u_upper"):
        ModelAMpc(pl, np.eye(2), [[1.0]], MpcSettings(horizon=3, u_lower=1, u_upper=0), **OSQP)
    with pytest.raises(ConfigError, match="S square"):
        track(pl, np.eye(2), S=np.ones((1, 2)), C=np.ones((2, 1)))
    mpc = ModelAMpc(pl, np.eye(2), [[1.0]], MpcSettings(horizon=3), **OSQP)
    with pytest.raises(ConfigError, match="z0"):
        mpc.plan([0, 0, 0])
    with pytest.raises(ConfigError, match="z0"):
        CvxpyMpc(mpc).plan([0, 0, 0])
