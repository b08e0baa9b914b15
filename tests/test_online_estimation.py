"""Online (moving-horizon) estimation of a changing substrate (model C)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from mbopt.errors import ConfigError
from mbopt.estimation.online import (
    OnlineResult,
    WindowEstimator,
    discrete_sensing,
    track_substrate,
)
from mbopt.identification.experiment import Experiment

SENSORS = (0.5, 0.75)


@pytest.fixture(scope="module")
def setup() -> tuple:
    ex = Experiment()
    model = ex.model()
    fixed = {"alpha3": ex.alpha3, "alpha4": ex.alpha4, "alpha_w": ex.alpha_w,
             "alpha_psi": ex.alpha_psi, "omega_star": ex.omega_star}
    mats, C = discrete_sensing(model, dt=1.0, sensors=SENSORS, fixed=fixed)
    return ex, model, fixed, mats, C


def test_discrete_sensing_matches_scipy_expm(setup: tuple) -> None:
    _ex, model, fixed, mats, C = setup
    theta = np.array([1.2, 0.5, 3.0])
    Phi, Gam = (np.asarray(m) for m in mats(np.log(theta)))
    A, B = model.state_space(model.parameters(beta1=1.2, beta2=0.5, beta_mu=3.0,
                                              **fixed))
    nx, nu = B.shape
    Z = np.zeros((nx + nu, nx + nu))
    Z[:nx, :nx], Z[:nx, nx:] = A, B
    E = scipy.linalg.expm(Z)  # second method: scipy's Pade exponential
    # tolerance: Taylor degree 16 after scaling is exact to ~1e-20; roundoff of the
    # squarings (norm ~ 1e2) leaves ~1e-12
    np.testing.assert_allclose(Phi, E[:nx, :nx], rtol=0, atol=1e-10)
    np.testing.assert_allclose(Gam, E[:nx, nx:], rtol=0, atol=1e-10)
    assert C.shape == (2 * len(SENSORS), nx)


def test_noise_free_no_change_stays_at_truth() -> None:
    res = track_substrate(beta_before=(0.8, 1.0, 1.0), beta_after=(0.8, 1.0, 1.0),
                          change_time=20.0, t_end=40.0, noise=0.0, window=10,
                          noise_floor=1e-6)
    err = np.abs(res.estimate / res.truth - 1.0)
    # the truth fits noise-free data exactly (same discretisation): only roundoff
    assert float(err.max()) < 1e-6
    assert res.to_dict()["failed_steps"] == 0


def test_noise_free_change_converges_within_two_windows() -> None:
    window, change = 10, 20.0
    res = track_substrate(beta_before=(0.8, 1.0, 1.0), beta_after=(1.2, 1.0, 1.0),
                          change_time=change, t_end=change + 3 * window, noise=0.0,
                          window=window, noise_floor=1e-6)
    err = np.abs(res.estimate / res.truth - 1.0)
    late = res.t >= change + 2 * window
    # brief: the new truth to 1e-3 within about two windows (exact-fit data)
    assert float(err[late].max()) < 1e-3
    assert float(err[res.t < change].max()) < 1e-6
    d = res.to_dict()
    assert d["failed_steps"] == 0
    assert d["lag"]["beta1"] is not None and d["lag"]["beta1"] <= 2 * window


def test_window_matches_scipy_least_squares(setup: tuple) -> None:
    ex, model, _fixed, mats, C = setup
    N, K = 12, 30
    theta = np.log([1.1, 0.9, 1.3])
    Phi, Gam = (np.asarray(m) for m in mats(theta))
    t = np.arange(K, dtype=float)
    U = ((np.floor(t / 10.0) % 2 == 0).astype(float)[:, None]
         * ex.load_vector(model)[None, :])
    X = np.zeros((K, model.nx))
    for k in range(K - 1):
        X[k + 1] = Phi @ X[k] + Gam @ U[k]
    Y = X @ C.T
    sc = np.maximum(np.sqrt(np.mean(Y**2, axis=0)), 1e-3)
    Y = Y + 0.01 * sc * np.random.default_rng(3).standard_normal(Y.shape)
    est = WindowEstimator(mats, C, window=N, R=(0.01 * sc) ** 2, P0=1e-2, Pp=0.05**2,
                          p_bounds=(np.log(1e-2), np.log(1e2)))
    est.reset(x=np.zeros(model.nx), p=np.log([1.0, 1.0, 1.0]))
    for k in range(K):
        est.step(Y[k], U[k - 1] if k else None)
    d = est.data()
    z0 = np.r_[np.zeros(model.nx), np.log([1.0, 1.0, 1.0])]
    z, ok, _ = est.solve(d, z0)
    assert ok

    def fun(zz: np.ndarray) -> np.ndarray:
        return np.asarray(est.residual(zz, d)).ravel()

    def jac(zz: np.ndarray) -> np.ndarray:
        return np.asarray(est._rj(zz, d)[1])

    # second method: MINPACK's Levenberg-Marquardt on the same residuals, given the
    # exact Jacobian. (With MINPACK's finite-difference Jacobian the reference itself
    # stops ~4e-6 from the optimum in the weakly identified log beta1: its gradient
    # error sqrt(eps) |J| |r| ~ 1e-3 divided by the small curvature; so a fixed atol
    # on that comparison held on one BLAS build and failed on another.)
    ref = scipy.optimize.least_squares(fun, z0, jac=jac, method="lm", xtol=1e-15,
                                       ftol=1e-15, gtol=1e-15, max_nfev=20000)

    def newton_step(zz: np.ndarray) -> np.ndarray:
        r, J = fun(zz), jac(zz)
        return np.abs(np.linalg.solve(J.T @ J, J.T @ r))

    # tolerance from the solvers' own stopping: near a regular minimum (J full rank)
    # a point's distance to the optimum is its Gauss-Newton step |(J'J)^-1 J'r| to
    # first order, so two converged points differ by at most the sum of their steps
    # (a factor 2 for the second-order term); our LM stops at steps below
    # tol (1 + |z|), tol = 1e-10: under a linear convergence rate rho <= 0.99 the
    # distance left is at most rho / (1 - rho) <= 100 such steps
    s_ours, s_ref = newton_step(z), newton_step(ref.x)
    assert np.all(s_ours <= 100 * 1e-10 * (1.0 + np.linalg.norm(z)))
    bound = 2.0 * (s_ours + s_ref) + 1e-12 * (1.0 + np.abs(z))
    assert np.all(np.abs(z - ref.x) <= bound), (np.abs(z - ref.x), bound)
    # and the cost is the reference's to its relative stopping tolerance (ftol 1e-15
    # and our tol**2 = 1e-20) plus roundoff of |r|^2 (~1e-13 relative)
    assert float(fun(z) @ fun(z)) == pytest.approx(float(2.0 * ref.cost), rel=1e-12)


def test_noisy_run_summary() -> None:
    res = track_substrate(beta_before=(0.8, 1.0, 1.0), beta_after=(1.2, 1.0, 1.0),
                          change_time=15.0, t_end=45.0, noise=0.01, window=10, seed=1)
    assert isinstance(res, OnlineResult)
    d = res.to_dict()
    assert d["failed_steps"] == 0 and d["steps"] == 46
    # to_dict's numbers are the methods' (exact arithmetic identity)
    assert d["settled_error"]["beta1"] == pytest.approx(
        res.settled_error(parameter=0, after=res.settle_after), rel=1e-12)
    assert np.all(np.isfinite(res.estimate)) and np.all(res.estimate > 0)


def test_tiny_walk_keeps_the_prior() -> None:
    res = track_substrate(beta_before=(0.8, 1.0, 1.0), beta_after=(1.2, 1.0, 1.0),
                          change_time=5.0, t_end=20.0, noise=0.01, window=5, walk=1e-7)
    # limit walk -> 0: the prior pins the estimate to its start (weight 1e7 against
    # data weights ~1e2: moves of order 1e-5 at most)
    np.testing.assert_allclose(res.estimate, np.tile([0.8, 1.0, 1.0], (res.t.size, 1)),
                               rtol=1e-4)


@pytest.mark.parametrize("kw", [{"noise": 1.5}, {"window": 1}, {"walk": 0.0},
                                {"beta_after": (1.0, -1.0, 1.0)}])
def test_bad_input(kw: dict) -> None:
    args = {"beta_before": (0.8, 1.0, 1.0), "beta_after": (1.2, 1.0, 1.0),
            "change_time": 5.0, "t_end": 10.0, **kw}
    with pytest.raises(ConfigError):
        track_substrate(**args)
