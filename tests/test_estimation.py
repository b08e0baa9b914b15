"""Kalman filter and moving-horizon estimator (mbopt.estimation.kalman, mbopt.estimation.mhe)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm, solve_discrete_are
from scipy.optimize import least_squares

from mbopt.errors import ConfigError
from mbopt.estimation.kalman import KalmanFilter, sensor_matrix
from mbopt.estimation.mhe import MovingHorizonEstimator
from mbopt.models.shape_tracking import ShapeTrackingModel


def _oscillator(dt: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    Ac = np.array([[0.0, 1.0], [-4.0, -0.4]])
    Bc = np.array([[0.0], [1.0]])
    E = expm(np.block([[Ac, Bc], [np.zeros((1, 3))]]) * dt)
    return E[:2, :2], E[:2, 2:]


def test_kalman_covariance_converges_to_riccati() -> None:
    # scalar: the DARE's positive root (a^2 - 1) P ... closed form; 1e-12 = round-off
    kf1 = KalmanFilter(A=[[0.9]], B=[[0.0]], C=[[1.0]], Q=[[1.0]], R=[[1.0]])
    assert kf1.steady_state().P_pred[0, 0] == pytest.approx((0.81 + np.sqrt(4.6561)) / 2,
                                                            rel=1e-12)
    A, B = _oscillator()
    C = np.array([[1.0, 0.0]])
    Q, R = np.diag([1e-4, 4e-4]), np.array([[1e-2]])
    kf = KalmanFilter(A=A, B=B, C=C, Q=Q, R=R)
    x, P = np.zeros(2), np.eye(2)
    for _ in range(400):  # the time-varying Riccati recursion converges geometrically
        x, P, _ = kf.update(x, P, [0.0])
        x, P = kf.predict(x, P)
    ss = kf.steady_state()
    # second method: scipy's DARE directly; 1e-9: the recursion's residual after
    # 400 steps (contraction ~0.9 per step) is far below, 1e-9 is round-off headroom
    P_ref = solve_discrete_are(A.T, C.T, Q, R)
    np.testing.assert_allclose(P, P_ref, rtol=1e-9)
    np.testing.assert_allclose(ss.P_pred, P_ref, rtol=1e-12)
    # filtered covariance = (I - K C) P_pred, and the gain formula
    K = P_ref @ C.T @ np.linalg.inv(C @ P_ref @ C.T + R)
    np.testing.assert_allclose(ss.gain, K, rtol=1e-10)
    np.testing.assert_allclose(ss.P_filt, (np.eye(2) - K @ C) @ P_ref, rtol=1e-10,
                               atol=1e-16)


def test_sensor_matrix_samples_mode_shapes() -> None:
    m = ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=3)
    xs = np.array([0.1, 0.45, 0.8])
    C = sensor_matrix(m, xs)
    x = np.random.default_rng(1).standard_normal(m.nx)
    w, _, psi, _ = m.fields(x[:m.nq], xs)  # second method: the field reconstruction
    np.testing.assert_allclose(C @ x, np.r_[w, psi], rtol=1e-12, atol=1e-14)


def test_kalman_beats_raw_measurements_on_model_a() -> None:
    m = ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=2)
    p = m.parameters(alpha3=10.0, alpha4=20.0, alpha_w=10.0, alpha_psi=10.0,
                     omega_star=0.5)
    Ac, Bc = m.state_space(p)
    dt = 0.1
    n, nu = m.nx, m.nq
    E = expm(np.block([[Ac, Bc], [np.zeros((nu, n + nu))]]) * dt)
    A, B = E[:n, :n], E[:n, n:]
    C = sensor_matrix(m, [0.1, 0.3, 0.5, 0.7, 0.9])
    rng = np.random.default_rng(0)
    q_std, r_std = 1e-4, 2e-3
    Q, R = q_std**2 * np.eye(n), r_std**2 * np.eye(C.shape[0])
    T = 300
    u = 0.01 * np.sin(0.5 * dt * np.arange(T))[:, None] * np.ones((1, nu))
    X = np.zeros((T, n))
    for k in range(T - 1):
        X[k + 1] = A @ X[k] + B @ u[k] + q_std * rng.standard_normal(n)
    Y = X @ C.T + r_std * rng.standard_normal((T, C.shape[0]))
    kf = KalmanFilter(A=A, B=B, C=C, Q=Q, R=R)
    for steady in (False, True):
        run = kf.filter(Y, x0=np.zeros(n), P0=Q, u=u, steady=steady)
        err_kf = np.sqrt(np.mean((run.x[50:] @ C.T - X[50:] @ C.T) ** 2))
        err_raw = np.sqrt(np.mean((Y[50:] - X[50:] @ C.T) ** 2))
        # the filter averages 10 outputs of an 8-state model through its dynamics:
        # its output error must be well below the raw noise (measured ratio ~0.3)
        assert err_kf < 0.6 * err_raw, (steady, err_kf, err_raw)


def _pendulum() -> tuple[ca.Function, ca.Function]:
    dt = 0.1
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 1)
    xn = ca.vertcat(x[0] + dt * x[1], x[1] + dt * (-p[0] * ca.sin(x[0]) - 0.2 * x[1] + u[0]))
    f = ca.Function("f", [x, u, p], [xn])
    h = ca.Function("h", [x, p], [x[0]])
    return f, h


def test_mhe_full_window_equals_batch_least_squares() -> None:
    f, h = _pendulum()
    T, p_true = 30, 4.0
    rng = np.random.default_rng(3)
    X = np.zeros((T + 1, 2))
    X[0] = [0.8, 0.0]
    U = 0.5 * np.sin(0.3 * np.arange(T))[:, None]
    for k in range(T):
        X[k + 1] = np.asarray(f(X[k], U[k], p_true)).ravel() + 1e-3 * rng.standard_normal(2)
    Y = X[:, :1] + 0.02 * rng.standard_normal((T + 1, 1))
    q, r, p0, pp = 1e-3, 0.02, 0.1, 1.0
    mhe = MovingHorizonEstimator(f, h, window=T, Q=q**2, R=r**2, P0=p0**2, Pp=pp**2)
    xbar, pbar = np.array([0.7, 0.0]), np.array([3.0])
    Xm, pm, status, _, _ = mhe.solve_window(Y, U, xbar=xbar, pbar=pbar)
    assert status == "Solve_Succeeded"

    def res(zv: np.ndarray) -> np.ndarray:  # second method: the same problem in numpy
        Xs, pv = zv[:-1].reshape(T + 1, 2), zv[-1]
        out = [(Xs[0] - xbar) / p0, [(pv - pbar[0]) / pp]]
        for k in range(T):
            xn = np.array([Xs[k, 0] + 0.1 * Xs[k, 1],
                           Xs[k, 1] + 0.1 * (-pv * np.sin(Xs[k, 0]) - 0.2 * Xs[k, 1] + U[k, 0])])
            out.append((Xs[k + 1] - xn) / q)
        out.append((Y[:, 0] - Xs[:, 0]) / r)
        return np.concatenate([np.atleast_1d(o) for o in out])

    z0 = np.r_[np.tile(xbar, T + 1), pbar]
    ref = least_squares(res, z0, xtol=1e-15, ftol=1e-15, gtol=1e-15, method="lm")
    # both solve the same smooth least-squares problem to their tolerances (Ipopt
    # tol 1e-10 on a cost of ~60): agreement to 1e-6 of the unit-size state
    np.testing.assert_allclose(Xm.ravel(), ref.x[:-1], atol=1e-6)
    assert pm[0] == pytest.approx(ref.x[-1], abs=1e-6)
    assert abs(pm[0] - p_true) < 0.5  # and the estimate is meaningful


def test_mhe_tracks_a_parameter_step() -> None:
    x, u, p = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("p")
    f = ca.Function("f", [x, u, p], [0.8 * x + p * u])
    h = ca.Function("h", [x, p], [x])
    T, k_step, N = 80, 30, 8
    p_true = np.where(np.arange(T) < k_step, 1.0, 1.5)
    rng = np.random.default_rng(5)
    Uv = np.sign(np.sin(0.7 * np.arange(T)))  # persistently exciting
    xs = np.zeros(T + 1)
    for k in range(T):
        xs[k + 1] = 0.8 * xs[k] + p_true[k] * Uv[k]
    Y = xs + 0.01 * rng.standard_normal(T + 1)
    mhe = MovingHorizonEstimator(f, h, window=N, Q=1e-6, R=1e-4, P0=1e-2, Pp=0.1)
    mhe.reset(x=[0.0], p=[1.0])
    est = [mhe.step(Y[0], None)]
    est += [mhe.step(Y[k + 1], Uv[k]) for k in range(T)]
    assert all(e.status == "ok" for e in est)
    ph = np.array([e.p[0] for e in est])  # ph[k + 1]: estimate with y_{k + 1}
    # y_{k+1} is the first measurement that sees p_k = 1.5 (k = k_step)
    after = ph[k_step + 1:]
    settled = np.flatnonzero(np.abs(after - 1.5) < 0.05)
    lag = int(settled[0])
    # the window then mixes both values until the old ones leave it: the lag is at
    # most the window length (measured: see docs/nmpc.md), and once settled the error
    # is at the noise level (0.01 measurement noise over ~N samples: ~5e-3)
    assert lag <= N, lag
    assert np.max(np.abs(after[N + 1:] - 1.5)) < 0.02
    assert np.max(np.abs(ph[N:k_step] - 1.0)) < 0.02
    print(f"MHE parameter step: lag {lag} samples, max error after {N + 1}: "
          f"{np.max(np.abs(after[N + 1:] - 1.5)):.2e}")


def test_discrete_model_rk4_matches_matrix_exponential() -> None:
    from mbopt.estimation.mhe import discrete_model

    x, u, q = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("q", 2)
    F = ca.Function("F", [x, u, q], [ca.vertcat(x[1], -q[0] * x[0] - q[1] * x[1] + u[0])])
    f = discrete_model(F, dt=0.1, p_nominal=[4.0, 0.4], estimate=(0,), steps=4)
    assert (f.size1_in(0), f.size1_in(1), f.size1_in(2)) == (2, 1, 1)
    A, B = _oscillator(0.1)  # second method: the exact zero-order-hold map (q = 4, 0.4)
    xn = np.asarray(f([0.3, -0.2], [0.5], [4.0])).ravel()
    # RK4's local error ~ (|lambda| dt / 4)^5 / 120 ~ 1e-8 per sample here
    np.testing.assert_allclose(xn, A @ [0.3, -0.2] + B @ [0.5], atol=1e-7)
    with pytest.raises(ConfigError, match="distinct indices"):
        discrete_model(F, dt=0.1, p_nominal=[4.0, 0.4], estimate=(2,))
