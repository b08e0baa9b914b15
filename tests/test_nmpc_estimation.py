"""Output feedback of the nonlinear MPC / RTI loop of model A through the moving-horizon
estimator (mbopt.estimation.mhe_linear.TimeVaryingMhe,
mbopt.mpc.nonlinear_loop.MheLoopEstimator)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import casadi as ca
import jsonschema
import numpy as np
import pytest
from scipy.linalg import lstsq, sqrtm

from mbopt.errors import ConfigError
from mbopt.estimation.kalman import KalmanFilter, sensor_matrix
from mbopt.estimation.mhe import MovingHorizonEstimator
from mbopt.estimation.mhe_linear import TimeVaryingMhe
from mbopt.jobs.mpc.build import build_nonlinear
from mbopt.jobs.mpc.result import NonlinearMpcResult
from mbopt.jobs.mpc.run import run_mpc
from mbopt.jobs.mpc.scenario import MpcScenario, load_mpc_scenario, mpc_scenario_from_dict
from mbopt.jobs.report import envelope
from mbopt.mpc.nonlinear_loop import (
    OutputFeedback,
    controller_state_indices,
    loop_estimator,
    simulate_closed_loop,
)

ROOT = Path(__file__).resolve().parents[1]
RTI = ROOT / "problems" / "mpc" / "rti_stiffness.toml"


def _scenario(**tables: dict[str, Any]) -> MpcScenario:
    sc = load_mpc_scenario(RTI)
    raw = sc.document()
    for name, keys in tables.items():
        raw[name].update(keys)
    return mpc_scenario_from_dict(raw, name=sc.name)


def _run(sc: MpcScenario) -> NonlinearMpcResult:
    r = run_mpc(sc)
    assert isinstance(r, NonlinearMpcResult)
    return r


def _ltv_data(T: int, seed: int = 3) -> dict[str, Any]:
    """A random stable time-varying system, noisy outputs (nx = 4, ny = 2)."""
    rng = np.random.default_rng(seed)
    nx, ny = 4, 2
    C = rng.standard_normal((ny, nx))
    A = [0.9 * np.linalg.qr(rng.standard_normal((nx, nx)))[0] for _ in range(T)]
    b = [0.1 * rng.standard_normal(nx) for _ in range(T)]
    Q, R = np.diag([0.01, 0.02, 0.01, 0.03]), 0.05 * np.eye(ny)
    P0 = 0.5 * np.eye(nx)
    x = rng.standard_normal(nx) * np.sqrt(0.5)
    Y = []
    for k in range(T + 1):
        Y.append(C @ x + rng.standard_normal(ny) * np.sqrt(0.05))
        if k < T:
            x = A[k] @ x + b[k] + rng.multivariate_normal(np.zeros(nx), Q)
    return {"C": C, "A": A, "b": b, "Q": Q, "R": R, "P0": P0, "Y": np.array(Y)}


def _lstsq_window(d: dict[str, Any], k0: int, k1: int, xbar: np.ndarray,
                  Pa: np.ndarray) -> np.ndarray:
    """The window k0 .. k1 as one stacked weighted least-squares problem (scipy)."""
    nx = d["C"].shape[1]
    n = k1 - k0
    iw = [np.linalg.inv(np.real(sqrtm(M))) for M in (Pa, d["Q"], d["R"])]
    rows, rhs = [], []

    def block(j: int, M: np.ndarray) -> np.ndarray:
        z = np.zeros((M.shape[0], nx * (n + 1)))
        z[:, nx * j:nx * (j + 1)] = M
        return z

    rows.append(block(0, iw[0]))
    rhs.append(iw[0] @ xbar)
    for j in range(n):
        rows.append(block(j + 1, iw[1]) - block(j, iw[1] @ d["A"][k0 + j]))
        rhs.append(iw[1] @ d["b"][k0 + j])
    for j in range(n + 1):
        rows.append(block(j, iw[2] @ d["C"]))
        rhs.append(iw[2] @ d["Y"][k0 + j])
    z = lstsq(np.vstack(rows), np.concatenate(rhs))[0]
    return np.asarray(z.reshape(n + 1, nx))


def test_full_window_equals_kalman_filter_and_least_squares() -> None:
    T = 8
    d = _ltv_data(T)
    mhe = TimeVaryingMhe(C=d["C"], window=T, Q=d["Q"], R=d["R"], P0=d["P0"])
    kf = KalmanFilter(A=np.eye(4), B=np.zeros((4, 1)), C=d["C"], Q=d["Q"], R=d["R"])
    mhe.reset(x=np.zeros(4))
    x, P = np.zeros(4), d["P0"].copy()
    for k in range(T + 1):
        if k:
            x, P = kf.predict(x, P, A=d["A"][k - 1], offset=d["b"][k - 1])
        x, P, _ = kf.update(x, P, d["Y"][k])
        est = mhe.step(d["Y"][k], A=d["A"][k - 1] if k else None,
                       offset=d["b"][k - 1] if k else None)
        # full information with Gaussian weights: the last state is the filter's
        # estimate (a theorem); both are direct solves of O(1) well-conditioned
        # problems, so they agree to round-off (1e-10 relative, 1e-12 absolute)
        np.testing.assert_allclose(est.x, x, rtol=1e-10, atol=1e-12)
    assert est.solver_status == "closed_form" and est.iterations == 0
    # second method: the whole window by scipy's dense least squares (same round-off)
    Z = _lstsq_window(d, 0, T, np.zeros(4), d["P0"])
    np.testing.assert_allclose(est.window, Z, rtol=1e-10, atol=1e-12)
    # third: the generic Ipopt MHE with (vec(A_k), b_k) as its known input u_k
    xs, u, p = ca.SX.sym("x", 4), ca.SX.sym("u", 20), ca.SX.sym("p", 0)
    f = ca.Function("f", [xs, u, p], [ca.mtimes(ca.reshape(u[:16], 4, 4), xs) + u[16:]])
    h = ca.Function("h", [xs, p], [ca.mtimes(ca.DM(d["C"]), xs)])
    ipopt = MovingHorizonEstimator(f, h, window=T, Q=d["Q"], R=d["R"], P0=d["P0"])
    U = [np.r_[d["A"][k].T.ravel(), d["b"][k]] for k in range(T)]  # casadi: column-major
    Xi, _, status, _, _ = ipopt.solve_window(d["Y"], np.array(U), xbar=np.zeros(4))
    assert status == "Solve_Succeeded"
    # Ipopt's tol 1e-10 on a convex quadratic of O(1) data: 1e-7 absolute is ample
    np.testing.assert_allclose(Xi, est.window, rtol=0, atol=1e-7)


def test_sliding_window_equals_least_squares_with_its_arrival_cost() -> None:
    T, N = 9, 3
    d = _ltv_data(T, seed=5)
    mhe = TimeVaryingMhe(C=d["C"], window=N, Q=d["Q"], R=d["R"], P0=d["P0"])
    kf = KalmanFilter(A=np.eye(4), B=np.zeros((4, 1)), C=d["C"], Q=d["Q"], R=d["R"])
    mhe.reset(x=np.zeros(4))
    x, P = np.zeros(4), d["P0"].copy()
    P_pred = [P.copy()]  # the filter's predicted covariances P_{k|k-1}
    prev = None
    for k in range(T + 1):
        if k:
            x, P = kf.predict(x, P, A=d["A"][k - 1], offset=d["b"][k - 1])
            P_pred.append(P.copy())
        x, P, _ = kf.update(x, P, d["Y"][k])
        est = mhe.step(d["Y"][k], A=d["A"][k - 1] if k else None,
                       offset=d["b"][k - 1] if k else None)
        k0 = max(0, k - N)
        if k0 == 0:
            xbar, Pa = np.zeros(4), d["P0"]
        else:  # the documented arrival cost: previous window's x_1, the filter's P_{k0|k0-1}
            assert prev is not None
            xbar, Pa = prev[1], P_pred[k0]
        # scipy's dense least squares on the same window: round-off (1e-9 relative)
        np.testing.assert_allclose(est.window, _lstsq_window(d, k0, k, xbar, Pa),
                                   rtol=1e-9, atol=1e-11)
        prev = est.window
    # an unconstrained MHE with the filter's covariance stays close to the filter (not
    # equal: the prior mean is the smoothed one); measured 0.04 - 0.09 of |x| here
    assert np.linalg.norm(est.x - x) < 0.2 * np.linalg.norm(x)


def test_closed_loop_full_window_mhe_equals_kalman_filter() -> None:
    # the plant is the controller's model (no unmodelled modes: zero process noise), the
    # window holds every measurement: the MHE's estimates are the Kalman filter's, and
    # so is the whole closed loop
    steps = 5
    runs = {kind: _run(_scenario(plant={"modes": 0}, mpc={"steps": steps},
                                 estimator={"kind": kind, "window": steps}))
            for kind in ("kalman", "mhe")}
    ek, em = (runs[k].loop.estimates for k in ("kalman", "mhe"))
    scale = runs["kalman"].build.controller.nlp.x_scale
    # both are exact solves of the same quadratic problem; R = 1e-8 against Q ~ 2.5e-3
    # of the state scale makes the normal matrices ill-conditioned (~1e6), so round-off
    # could reach 1e-10 of the state scale (measured 1e-15): bound 1e-6, the
    # tolerance one would allow an iterative solver on the same window
    np.testing.assert_allclose(em / scale, ek / scale, rtol=0, atol=1e-6)
    assert runs["mhe"].loop.cost == pytest.approx(runs["kalman"].loop.cost, rel=1e-6)


def test_rti_scenario_with_mhe_runs_like_the_kalman_filter() -> None:
    # problems/mpc/rti_stiffness.toml: plant with three modes, two-mode controller, 6
    # steps; window 3, so the window slides from the fifth measurement on
    res = {kind: _run(_scenario(estimator={"kind": kind, "window": 3}))
           for kind in ("kalman", "mhe")}
    dk, dm = res["kalman"].to_dict(), res["mhe"].to_dict()
    assert dm["estimator"] == "mhe" and dm["status"] == "ok" and dm["failed_steps"] == 0
    assert res["mhe"].loop.estimator == "mhe"
    assert dm["estimator_median_s"] is not None and dm["estimator_median_s"] > 0
    # measured: KF 8.39046e-5, MHE (window 3) 8.39047e-5 (the unmodelled third mode
    # and noise 1e-4 dominate, not the estimator); "same order" bounded at a factor 2
    assert 0.5 * dk["estimation_rms"] < dm["estimation_rms"] < 2.0 * dk["estimation_rms"]
    # relative to the state scale (x_scale: the quasi-static response's size) the error
    # is small: measured 0.018 for both; the linear loop's bound is 0.2 per entry
    lp = res["mhe"].loop
    idx = controller_state_indices(res["mhe"].build.plant, res["mhe"].build.problem.model)
    err = (lp.estimates - lp.states[:-1, idx]) / res["mhe"].build.controller.nlp.x_scale
    assert float(np.sqrt(np.mean(np.sum(err ** 2, axis=1)))) < 0.1
    # the closed loops agree to the estimators' difference (measured rel 1e-10)
    assert dm["closed_loop_cost"] == pytest.approx(dk["closed_loop_cost"], rel=1e-3)
    schema = json.loads((ROOT / "docs" / "schemas" / "mpc.schema.json").read_text("utf-8"))
    jsonschema.validate(json.loads(json.dumps(envelope("mpc", dm))), schema)


def test_sign_flipped_measurement_model_makes_the_error_large() -> None:
    b = build_nonlinear(_scenario(estimator={"kind": "mhe", "window": 3}))
    nlp, fb = b.controller.nlp, b.feedback
    assert fb is not None and fb.kind == "mhe"
    C = sensor_matrix(b.problem.model, fb.positions)
    idx = controller_state_indices(b.plant, b.problem.model)

    def run(est: Any) -> tuple[float, float]:
        lp = simulate_closed_loop(b.controller, steps=12, plant=b.plant, feedback=fb,
                                  estimator=est)
        err = lp.estimates - lp.states[:-1, idx]
        x = lp.states[:-1, idx]
        return (float(np.sqrt(np.mean(np.sum(err ** 2, axis=1)))),
                float(np.sqrt(np.mean(np.sum(x ** 2, axis=1)))))

    good, x_rms = run(loop_estimator(fb, nlp))
    bad, _ = run(loop_estimator(fb, nlp, C=-C))
    # 12 steps from rest (the state grows to ~2e-3). The mutated estimator sees -w,
    # -psi and estimates about -x: measured error 2.0 x_rms; the right one's 0.06
    # x_rms (noise 1e-4 and the unmodelled third mode), 32 times smaller
    assert good < 0.2 * x_rms
    assert bad > 1.0 * x_rms
    assert bad > 10 * good


def test_feedback_validation() -> None:
    with pytest.raises(ConfigError, match=r"kind must be one of.*got 'ekf'"):
        OutputFeedback(kind="ekf")
    with pytest.raises(ConfigError, match="window"):
        OutputFeedback(kind="mhe", window=0)
    b = build_nonlinear(_scenario(estimator={"kind": "mhe"}))
    assert b.feedback is not None and b.feedback.window == 10
    est = loop_estimator(b.feedback, b.controller.nlp)
    with pytest.raises(ConfigError, match="needs feedback"):
        simulate_closed_loop(b.controller, steps=1, estimator=est)
    mhe = TimeVaryingMhe(C=np.eye(2), window=2, Q=1.0, R=1.0, P0=1.0)
    mhe.step(np.zeros(2))
    with pytest.raises(ConfigError, match=r"A .* is required"):
        mhe.step(np.zeros(2))
    with pytest.raises(ConfigError, match=r"A must be 2x2.*got \(3, 3\)"):
        mhe.step(np.zeros(2), A=np.eye(3))
