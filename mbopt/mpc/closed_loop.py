"""Closed-loop harness of the model-A MPC: the controller against a plant.

The plant may differ from the controller's model: more modes or other gains (its state
is projected on the controller's basis, :meth:`ModelAPlant.projection_to`), measurement
noise on the modal state, a constant input disturbance, and a delay of whole steps
between the computed and the applied input. Each step records the solve time, the
backend's status and iterations, the stage cost on the plant (true field norms), and
the violation of the input and output bounds. A failed QP applies the previous plan
shifted by one step (the last input once the plan is used up) and is recorded.

Output feedback (:class:`~mbopt.estimation.output_feedback.LinearOutputFeedback`):
instead of the modal state, the loop measures the plant's deflection ``w`` and rotation
``psi`` at sensor points with Gaussian noise, and an estimator on the controller's model
(:class:`~mbopt.estimation.output_feedback.ModalEstimator`,
:mod:`mbopt.estimation.output_feedback`) gives the controller its modal state. Each step
records the estimate, its error against the plant's state projected on the controller's
model, and the estimator's time. The estimation names (``ESTIMATORS``,
``LinearOutputFeedback``, ``ModalEstimator``,
``modal_estimator``, ``state_scale``) are re-exported here.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._progress import warn_failed_steps
from mbopt._validate import count, nonnegative, positive
from mbopt.errors import ConfigError
from mbopt.estimation.kalman import sensor_matrix
from mbopt.estimation.output_feedback import (
    ESTIMATORS,
    LinearOutputFeedback,
    ModalEstimator,
    modal_estimator,
    state_scale,
)
from mbopt.mpc.cost import FieldCost, point_outputs
from mbopt.mpc.plant import ModelAPlant
from mbopt.mpc.qp import ModelAMpc

__all__ = ["ESTIMATORS", "ClosedLoopResult", "LinearOutputFeedback", "ModalEstimator",
           "modal_estimator", "plot_closed_loop", "run_closed_loop", "state_scale"]

log = logging.getLogger(__name__)

#: Violations below this are solver tolerance, not violations.
VIOLATION_FLOOR = 1e-7

@dataclass(frozen=True)
class ClosedLoopResult:
    """Per-step records of a closed-loop run.

    Parameters
    ----------
    t : ndarray, shape (K + 1,)
        Times.
    z : ndarray, shape (K + 1, nz)
        Plant states (augmented).
    u : ndarray, shape (K, nu)
        Applied inputs (after the delay, without the disturbance).
    stage_cost : ndarray, shape (K,)
        Tracking term at ``z_k`` plus ``r |u_k|^2``.
    solve_time : ndarray, shape (K,)
        Seconds in the QP backend.
    status : tuple of str
        Backend status of each step.
    iterations : ndarray of int, shape (K,)
        Backend iterations.
    ok : ndarray of bool, shape (K,)
        Whether each step's QP succeeded.
    violation : ndarray, shape (K,)
        Largest bound violation (inputs at step ``k``, outputs at ``z_{k+1}``).
    outputs : ndarray, shape (K + 1, nc)
        Plant deflection at the output points.
    backend : str
        Backend name.
    estimator : str
        ``"state"`` (state feedback), ``"kalman"`` or ``"mhe"``.
    estimation_error : ndarray, shape (K, nx)
        The controller's modal state minus the plant's state projected on the
        controller's model, per step (the measurement noise under state feedback).
    estimator_time : ndarray, shape (K,)
        Seconds in the estimator per step (empty under state feedback).
    """

    t: NDArray[np.float64]
    z: NDArray[np.float64]
    u: NDArray[np.float64]
    stage_cost: NDArray[np.float64]
    solve_time: NDArray[np.float64]
    status: tuple[str, ...]
    iterations: NDArray[np.int_]
    ok: NDArray[np.bool_]
    violation: NDArray[np.float64]
    outputs: NDArray[np.float64]
    backend: str
    estimator: str = "state"
    estimation_error: NDArray[np.float64] = field(
        default_factory=lambda: np.zeros((0, 0)))
    estimator_time: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))

    @property
    def closed_loop_cost(self) -> float:
        """``J = sum_k stage_cost_k``."""
        return float(self.stage_cost.sum())

    @property
    def failed_steps(self) -> int:
        """Number of steps whose QP failed."""
        return int((~self.ok).sum())

    @property
    def estimation_rms(self) -> float:
        """``sqrt(mean_k |e_k|^2)`` of the modal state's estimation error (0 if none)."""
        e = self.estimation_error
        return float(np.sqrt(np.mean(np.sum(e ** 2, axis=1)))) if e.size else 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary.

        Returns
        -------
        dict
            Cost, timings, violations, failures, and the estimator: ``estimator``,
            ``estimation_rms`` (:attr:`estimation_rms`), ``estimator_median_s``
            (``None`` under state feedback).
        """
        st = self.solve_time
        et = self.estimator_time
        return {
            "steps": int(self.u.shape[0]),
            "closed_loop_cost": self.closed_loop_cost,
            "per_step_median_s": float(np.median(st)) if st.size else None,
            "per_step_max_s": float(st.max()) if st.size else None,
            "max_constraint_violation": float(self.violation.max()) if st.size else 0.0,
            "failed_steps": self.failed_steps,
            "iterations_median": float(np.median(self.iterations)) if st.size else None,
            "backend": self.backend,
            "estimator": self.estimator,
            "estimation_rms": self.estimation_rms,
            "estimator_median_s": float(np.median(et)) if et.size else None,
        }


def run_closed_loop(controller: ModelAMpc, model: ModelAPlant, *, cost: FieldCost,
                    steps: int, plant: ModelAPlant | None = None, t0: float = 0.0,
                    noise_std: float = 0.0, input_disturbance: ArrayLike | None = None,
                    delay: int = 0, seed: int = 0,
                    output_positions: ArrayLike | None = None,
                    y_lower: float | None = None, y_upper: float | None = None,
                    feedback: LinearOutputFeedback | None = None,
                    estimator: ModalEstimator | None = None,
                    callback: Any = None) -> ClosedLoopResult:
    """Run the MPC in closed loop.

    Parameters
    ----------
    controller : ModelAMpc
        The controller (built on ``model.discretise(dt)``).
    model : ModelAPlant
        The controller's model (for the projection of the plant's state).
    cost : FieldCost
        Stage cost evaluated on the plant (built on ``plant``).
    steps : int
        Closed-loop steps.
    plant : ModelAPlant, optional
        The true plant (default ``model``: no mismatch).
    t0 : float
        Start time (the plant starts at rest).
    noise_std : float
        Standard deviation of Gaussian noise on the measured modal state.
    input_disturbance : array_like, optional
        Constant input added to the applied input.
    delay : int
        Whole steps between computing and applying an input (zero input before).
    seed : int
        Noise seed (``feedback.seed`` under output feedback).
    output_positions : array_like, optional
        Points whose plant deflection is recorded and checked against
        ``y_lower``/``y_upper``.
    y_lower, y_upper : float, optional
        Output bounds for the violation record.
    feedback : LinearOutputFeedback, optional
        Output feedback: the plant's ``w`` and ``psi`` at ``feedback.sensors`` plus
        noise, the modal state estimated on the controller's model (``noise_std`` must
        then be 0); default state feedback.
    estimator : ModalEstimator, optional
        The estimator (default :func:`modal_estimator` of ``feedback``, built here
        once); it is reset to the zero prior. Requires ``feedback`` (the sensors and
        the noise of the measurement).
    callback : callable, optional
        Called with the step index after each step (progress).

    Returns
    -------
    ClosedLoopResult
        Per-step records.
    """
    K = count("steps", steps, minimum=1, maximum=10_000_000)
    dt = controller.plant.dt
    pl = model if plant is None else plant
    if cost.plant is not pl:
        raise ConfigError("cost must be built on the plant that is simulated")
    nonnegative("noise_std", noise_std)
    d = count("delay", delay, minimum=0, maximum=1000)
    positive("dt", dt)
    true = pl.discretise(dt)
    T = np.eye(pl.nz) if pl is model else pl.projection_to(model)
    nu = controller.plant.nu
    dist = np.zeros(nu) if input_disturbance is None else np.array(
        input_disturbance, dtype=float).ravel()
    if dist.shape != (nu,):
        raise ConfigError(f"input_disturbance must have {nu} entries, got {dist.shape}")
    C = np.zeros((0, pl.nz)) if output_positions is None else point_outputs(pl,
                                                                           output_positions)
    ylo = -np.inf if y_lower is None else float(y_lower)
    yhi = np.inf if y_upper is None else float(y_upper)
    nxm = model.nx
    est = estimator
    if feedback is None:
        if estimator is not None:
            raise ConfigError("an estimator needs the feedback's sensors and noise: give "
                              "feedback as well")
        Cy = np.zeros((0, pl.nz))
    else:
        if noise_std > 0:
            raise ConfigError(f"noise_std is the state-feedback noise; with output "
                              f"feedback use feedback.noise_std (expected noise_std = 0, "
                              f"got {noise_std})")
        Cy = sensor_matrix(pl.model, feedback.sensors)
        Cy = np.hstack([Cy, np.zeros((Cy.shape[0], pl.nz - pl.nx))])
        if est is None:
            est = modal_estimator(feedback, model, controller.plant)
        if est.ny != Cy.shape[0] or est.kf.nx != nxm:
            raise ConfigError(f"the estimator must measure {Cy.shape[0]} outputs of "
                              f"{nxm} states, got {est.ny} of {est.kf.nx}")
        est.reset()
    q = controller.qp_data()
    ulo, uhi = q["ulo"], q["uhi"]
    rng = np.random.default_rng(seed if feedback is None else feedback.seed)
    Z = np.empty((K + 1, pl.nz))
    Z[0] = pl.initial_state(t0)
    U = np.empty((K, nu))
    cost_k, times, viol = np.empty(K), np.empty(K), np.zeros(K)
    iters = np.empty(K, dtype=int)
    oks = np.empty(K, dtype=bool)
    status: list[str] = []
    pipe: deque[NDArray[np.float64]] = deque([np.zeros(nu)] * d)
    fallback: list[NDArray[np.float64]] = []
    u_cmd = np.zeros(nu)
    err = np.empty((K, nxm))
    etime = np.empty(K if est is not None else 0)
    known: NDArray[np.float64] | None = None  # the estimator's input since the last step
    for k in range(K):
        zt = T @ Z[k]
        zc = zt.copy()
        if est is not None and feedback is not None:
            y = Cy @ Z[k]
            if feedback.noise_std > 0:
                y = y + rng.normal(0.0, feedback.noise_std, y.shape[0])
            te = time.perf_counter()
            zc[:nxm] = est.estimate(y, known)
            etime[k] = time.perf_counter() - te
        elif noise_std > 0:
            zc[:nxm] += rng.normal(0.0, noise_std, nxm)
        err[k] = zc[:nxm] - zt[:nxm]
        plan = controller.plan(zc, u_cmd)
        times[k], iters[k], oks[k] = plan.solve_time, plan.iterations, plan.ok
        status.append(plan.status)
        if plan.ok:
            u_cmd = plan.u[0].copy()
            fallback = [r.copy() for r in plan.u[1:]]
        else:
            # per step at info (-v); one summary warning at the end of the run
            log.info("MPC step %d: QP failed (%s); applying the previous plan", k,
                     plan.status)
            if fallback:
                u_cmd = fallback.pop(0)
        pipe.append(u_cmd)
        u_app = pipe.popleft()
        U[k] = u_app
        known = np.r_[u_app, zt[nxm:]]
        cost_k[k] = float(cost.stage(Z[k], u_app))
        Z[k + 1] = true.A @ Z[k] + true.B @ (u_app + dist)
        vi = max(0.0, float(np.max(u_app - uhi)), float(np.max(ulo - u_app)))
        if C.shape[0]:
            y = C @ Z[k + 1]
            vi = max(vi, float(np.max(y - yhi)), float(np.max(ylo - y)))
        viol[k] = vi if vi > VIOLATION_FLOOR else 0.0
        if callback is not None:
            callback(k)
    Y = Z @ C.T
    tt = np.asarray(t0 + dt * np.arange(K + 1), dtype=np.float64)
    warn_failed_steps(log, "MPC", K, [s for s, ok in zip(status, oks, strict=True)
                                      if not ok])
    return ClosedLoopResult(t=tt, z=Z, u=U, stage_cost=cost_k,
                            solve_time=times, status=tuple(status), iterations=iters,
                            ok=oks, violation=viol, outputs=Y, backend=controller.name,
                            estimator="state" if est is None else est.kind,
                            estimation_error=err, estimator_time=etime)


def plot_closed_loop(result: ClosedLoopResult, path: str | Path, *,
                     cost: FieldCost | None = None,
                     input_labels: Sequence[str] | None = None) -> Path:
    """Inputs, tracking term, outputs and solve times over the run.

    Parameters
    ----------
    result : ClosedLoopResult
        The run.
    path : str or Path
        Figure file (``.png``, ``.pdf``, ``.svg``), written atomically.
    cost : FieldCost, optional
        To draw the tracking term ``z' Q z`` (default: the stage cost).
    input_labels : sequence of str, optional
        Legend entries of the inputs (default ``u1, u2, ...``).

    Returns
    -------
    Path
        The file written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mbopt.io.atomic import save_figure

    fig, ax = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    t = result.t
    tk = t[:-1]
    track = result.stage_cost if cost is None else cost.tracking(result.z[:-1])
    ax[0, 0].plot(tk, track)
    ax[0, 0].set_ylabel("tracking term")
    nu = result.u.shape[1]
    labels = [f"u{j + 1}" for j in range(nu)] if input_labels is None else list(input_labels)
    if len(labels) != nu:
        raise ConfigError(f"input_labels must have {nu} entries, got {len(labels)}")
    ax[0, 1].step(tk, result.u, where="post", label=labels)
    ax[0, 1].legend(fontsize="small")
    ax[0, 1].set_ylabel("inputs u")
    if result.outputs.shape[1]:
        ax[1, 0].plot(t, result.outputs)
        ax[1, 0].set_ylabel("deflection at output points")
    else:  # no [constraints] points: the panel shows the worst violation instead
        ax[1, 0].plot(tk, result.violation)
        ax[1, 0].set_ylabel("input-bound violation")
        ax[1, 0].text(0.02, 0.9, "no output points", transform=ax[1, 0].transAxes,
                      fontsize="small")
    ax[1, 1].semilogy(tk, np.maximum(result.solve_time, 1e-7) * 1e3)
    bad = ~result.ok
    if bad.any():
        ax[1, 1].plot(tk[bad], result.solve_time[bad] * 1e3, "rx", label="failed")
        ax[1, 1].legend()
    ax[1, 1].set_ylabel(f"{result.backend} step time [ms]")
    for a in ax[1]:
        a.set_xlabel("t")
    try:
        fig.tight_layout()
        return save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)
