"""Output feedback of the linear model-A MPC: Kalman filter and moving-horizon estimator
(mbopt.estimation.output_feedback.LinearOutputFeedback / ModalEstimator,
mbopt.estimation.mhe_linear.LinearMhe)."""

from __future__ import annotations

import json
from pathlib import Path

import casadi as ca
import jsonschema
import numpy as np
import pytest
from scipy.linalg import expm

from mbopt.errors import ConfigError
from mbopt.estimation.mhe import MovingHorizonEstimator
from mbopt.estimation.mhe_linear import LinearMhe
from mbopt.estimation.output_feedback import LinearOutputFeedback as OutputFeedback
from mbopt.estimation.output_feedback import ModalEstimator, modal_estimator, state_scale
from mbopt.jobs.mpc.build import MpcBuild, build
from mbopt.jobs.mpc.run import run_mpc
from mbopt.jobs.mpc.scenario import load_mpc_scenario, mpc_scenario_from_dict
from mbopt.mpc.closed_loop import ClosedLoopResult, run_closed_loop

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems" / "mpc"
STEPS = 80  # closed-loop steps of the benchmark runs here (the file has 200)


@pytest.fixture(scope="module")
def bench() -> MpcBuild:
    return build(load_mpc_scenario(PROBLEMS / "benchmark_n2.toml"))


@pytest.fixture(scope="module")
def state_run(bench: MpcBuild) -> ClosedLoopResult:
    return run_closed_loop(bench.controller, bench.model, cost=bench.cost, steps=STEPS)


def _loop(b: MpcBuild, fb: OutputFeedback, est: ModalEstimator | None = None,
          steps: int = STEPS) -> ClosedLoopResult:
    return run_closed_loop(b.controller, b.model, cost=b.cost, steps=steps, feedback=fb,
                           estimator=est)


def _open_loop_data(b: MpcBuild, est: ModalEstimator, T: int, noise: float, seed: int
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Plant driven by random admissible inputs: measurements, known inputs, states."""
    rng = np.random.default_rng(seed)
    d, nx = b.controller.plant, b.model.nx
    z = b.model.initial_state(0.0)
    Y, U, X = [], [], []
    for _ in range(T):
        X.append(z[:nx].copy())
        Y.append(est.kf.C @ z[:nx] + noise * rng.standard_normal(est.ny))
        u = rng.uniform(-0.02, 0.02, d.nu)
        U.append(np.r_[u, z[nx:]])
        z = d.A @ z + d.B @ u
    return np.array(Y), np.array(U), np.array(X)


def test_full_information_mhe_equals_kalman_filter(bench: MpcBuild) -> None:
    # Theorem (linear-Gaussian, unconstrained): the last state of the full-information
    # least-squares problem with weights P0^-1, Q^-1, R^-1 is the conditional mean
    # E[x_k | y_0..y_k], which the Kalman filter with the same P0, Q, R computes
    # recursively. Window = all steps so far (window >= T: it never slides).
    est = modal_estimator(OutputFeedback(kind="kalman"), bench.model, bench.controller.plant)
    kf, T = est.kf, 30
    Y, U, _ = _open_loop_data(bench, est, T, 1e-4, seed=3)
    run = kf.filter(Y, x0=np.zeros(kf.nx), P0=est.P0, u=U)
    mhe = LinearMhe(A=kf.A, B=kf.B, C=kf.C, window=T, Q=kf.Q, R=kf.R, P0=est.P0)
    mhe.reset(x=np.zeros(kf.nx))
    X = np.array([mhe.step(Y[k], U[k - 1] if k else None).x for k in range(T)])
    # 1e-8 of each state's scale (the theorem is exact; measured 4e-11: round-off of
    # the banded Cholesky of the window's normal equations against the Joseph-form
    # recursion)
    s = state_scale(bench.model)
    assert np.max(np.abs(X - run.x) / s) < 1e-8
    # the same through the closed loop's estimator object (growing window: k < N)
    est_m = modal_estimator(OutputFeedback(kind="mhe", window=T), bench.model,
                            bench.controller.plant)
    est_m.reset()
    Xm = np.array([est_m.estimate(Y[k], U[k - 1] if k else None) for k in range(T)])
    assert np.max(np.abs(Xm - run.x) / s) < 1e-8


def test_linear_mhe_matches_the_ipopt_mhe_once_sliding() -> None:
    # second method for the sliding window (smoothed arrival prior, weight P0): the
    # generic MHE solves the same least-squares windows with Ipopt
    dt = 0.1
    Ac = np.array([[0.0, 1.0], [-4.0, -0.4]])
    E = expm(np.block([[Ac, np.array([[0.0], [1.0]])], [np.zeros((1, 3))]]) * dt)
    A, B, C = E[:2, :2], E[:2, 2:], np.array([[1.0, 0.0]])
    Q, R, P0 = np.diag([1e-4, 4e-4]), np.array([[1e-2]]), np.diag([1e-2, 1e-2])
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 0)
    f = ca.Function("f", [x, u, p], [ca.mtimes(ca.DM(A), x) + ca.mtimes(ca.DM(B), u)])
    h = ca.Function("h", [x, p], [ca.mtimes(ca.DM(C), x)])
    N, T = 4, 14
    ipopt = MovingHorizonEstimator(f, h, window=N, Q=Q, R=R, P0=P0)
    lin = LinearMhe(A=A, B=B, C=C, window=N, Q=Q, R=R, P0=P0)
    rng = np.random.default_rng(0)
    xt = np.array([0.3, -0.2])
    ipopt.reset(x=np.zeros(2))
    lin.reset(x=np.zeros(2))
    ui = None
    worst = 0.0
    for _ in range(T):
        y = C @ xt + 0.1 * rng.standard_normal(1)
        a, b = ipopt.step(y, ui), lin.step(y, ui)
        assert a.status == "ok"
        worst = max(worst, float(np.max(np.abs(a.window - b.window))))
        ui = rng.uniform(-1, 1, 1)
        xt = A @ xt + B @ ui
    # Ipopt's tol = 1e-10 on a problem with O(1e2) weights: 1e-7 on states of O(0.3)
    assert worst < 1e-7


def test_zero_noise_output_feedback_equals_state_feedback(
        bench: MpcBuild, state_run: ClosedLoopResult) -> None:
    # no noise, no mismatch, the correct initial estimate (the plant starts at rest and
    # the estimators at zero): every innovation is zero, the estimate is the state
    for kind in ("kalman", "mhe"):
        fb = OutputFeedback(kind=kind, noise_std=0.0, filter_noise_std=1e-4)
        r = _loop(bench, fb)
        # estimate error: round-off of the filter's arithmetic on states of O(1e-2)
        assert r.estimation_rms < 1e-14
        # the same QPs up to that round-off: OSQP's eps = 1e-9 bounds the difference
        assert r.closed_loop_cost == pytest.approx(state_run.closed_loop_cost, rel=1e-9)
        d = r.to_dict()
        assert d["estimator"] == kind and d["estimator_median_s"] > 0


def test_small_noise_cost_approaches_state_feedback(
        bench: MpcBuild, state_run: ClosedLoopResult) -> None:
    J0 = state_run.closed_loop_cost
    x_rms = float(np.sqrt(np.mean(np.sum(state_run.z[:-1, :bench.model.nx] ** 2, axis=1))))
    losses, rms = {}, {}
    for kind in ("kalman", "mhe"):
        for noise in (1e-5, 1e-4):
            r = _loop(bench, OutputFeedback(kind=kind, noise_std=noise))
            losses[kind, noise] = abs(r.closed_loop_cost / J0 - 1.0)
            rms[kind, noise] = r.estimation_rms
            # the cost is quadratic in the state and the controller acts on the
            # estimate: the relative loss is of the order of the squared relative
            # estimation error (measured over 80 steps: 3e-7 and 4e-5, bounds 3e-5 and 2e-3)
            assert losses[kind, noise] < (r.estimation_rms / x_rms) ** 2
    for kind in ("kalman", "mhe"):
        # ten times less noise, at least ten times less loss (second order: 100)
        assert losses[kind, 1e-5] < 0.1 * losses[kind, 1e-4]
        assert rms[kind, 1e-5] < 0.3 * rms[kind, 1e-4]
    # MHE (smoothed arrival prior, window 10) and KF see the same data: close errors
    assert rms["mhe", 1e-4] == pytest.approx(rms["kalman", 1e-4], rel=0.2)


def test_sign_flip_in_measurement_model_is_detected(bench: MpcBuild) -> None:
    # mutation: y = -C x in the estimator's model; the right model must track the
    # state to the noise level, the flipped one must not
    fb = OutputFeedback(kind="kalman", noise_std=1e-4)
    good = modal_estimator(fb, bench.model, bench.controller.plant)
    kf = good.kf
    bad = ModalEstimator("kalman", A=kf.A, B=kf.B, C=-kf.C, Q=kf.Q, R=kf.R, P0=good.P0)
    steps = 40
    r_good = _loop(bench, fb, good, steps=steps)
    r_bad = _loop(bench, fb, bad, steps=steps)
    x_rms = float(np.sqrt(np.mean(np.sum(r_good.z[:-1, :bench.model.nx] ** 2, axis=1))))
    # the flipped filter's error is of the size of the state itself (it sees -w, -psi);
    # the right one's is ten times smaller than the state (noise 1e-4, state O(1e-2))
    assert r_good.estimation_rms < 0.1 * x_rms
    assert r_bad.estimation_rms > 0.5 * x_rms
    assert r_bad.estimation_rms > 10 * r_good.estimation_rms


def test_bad_estimator_input_is_config_error() -> None:
    with pytest.raises(ConfigError, match=r"estimator\.sensors must not be empty.*"
                                          r"expected at least one position.*got \[\]"):
        mpc_scenario_from_dict({"estimator": {"kind": "mhe", "sensors": []}})
    with pytest.raises(ConfigError, match=r"sensors must be a non-empty list.*got \[\]"):
        OutputFeedback(kind="mhe", sensors=())
    # the MHE is an option of the NMPC / RTI loop too (tests/test_nmpc_estimation.py)
    assert mpc_scenario_from_dict({"controller": {"kind": "rti"}, "estimator": {
        "kind": "mhe"}}).estimator.kind == "mhe"
    with pytest.raises(ConfigError, match=r"expected plant\.noise_std = 0\.0, got 0\.001"):
        mpc_scenario_from_dict({"plant": {"noise_std": 1e-3},
                                "estimator": {"kind": "kalman"}})
    with pytest.raises(ConfigError, match="filter_noise_std"):
        OutputFeedback(kind="kalman", noise_std=0.0)
    with pytest.raises(ConfigError, match="window"):
        mpc_scenario_from_dict({"estimator": {"kind": "mhe", "window": 0}})


def test_scenario_file_runs_and_matches_the_schema() -> None:
    sc = load_mpc_scenario(PROBLEMS / "output_feedback.toml")
    assert sc.estimator.kind == "kalman"
    res = run_mpc(sc, overrides={"mpc.steps": 10})
    d = res.to_dict()
    assert d["estimator"] == "kalman" and d["estimator_median_s"] > 0
    # 10 steps of noise 1e-4 on 10 outputs: the error is the noise's size, well
    # below the state's O(1e-2)
    assert 0 < d["estimation_rms"] < 5e-3
    doc = {"mbopt_version": "0.0.0", "command": "mpc", **d}
    schema = json.loads((ROOT / "docs" / "schemas" / "mpc.schema.json").read_text())
    jsonschema.validate(json.loads(json.dumps(doc)), schema,
                        cls=jsonschema.Draft202012Validator)
    # the MHE variant through the scenario
    mh = run_mpc(sc, overrides={"estimator.kind": "mhe", "estimator.window": 5,
                                "mpc.steps": 10})
    assert mh.to_dict()["estimator"] == "mhe"
    assert mh.to_dict()["estimation_rms"] == pytest.approx(d["estimation_rms"], rel=0.3)
