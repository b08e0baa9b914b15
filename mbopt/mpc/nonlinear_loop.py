"""The closed loop of the nonlinear MPC of model A: a controller against a model-A plant.

:func:`simulate_closed_loop` runs a :class:`Controller` (the fully converged
:class:`mbopt.mpc.nmpc.NonlinearMpc` or the real-time iteration
:class:`mbopt.mpc.rti.RealTimeIteration`) against a model-A plant, possibly with more
modes than the controller's model (:func:`controller_state_indices` maps the plant's
state to the controller's), with state feedback or output feedback
(:class:`OutputFeedback`): ``w`` and ``psi`` measured at sensors with noise, the
controller's state estimated by a :class:`LoopEstimator` (:func:`loop_estimator`): the
time-varying Kalman filter (:class:`KalmanLoopEstimator`, :mod:`mbopt.estimation.kalman`) or
the moving-horizon estimator (:class:`MheLoopEstimator`,
:class:`mbopt.estimation.mhe_linear.TimeVaryingMhe`). Both use the model
``x+ = Phi(alpha_k) x + b_k``, the controller model's exact interval for the applied
gains (known to the controller) and the reference's loads, which is affine in the
state. The loop records per-step solve times, iterations, statuses, the estimator's
time and the closed-loop cost (:class:`ClosedLoopResult`). These names (but the
estimators) are also importable from :mod:`mbopt.mpc.rti`.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._progress import warn_failed_steps
from mbopt._validate import count
from mbopt.errors import ConfigError
from mbopt.estimation.kalman import sensor_matrix
from mbopt.estimation.loop import (
    LOOP_ESTIMATORS,
    KalmanLoopEstimator,
    LoopEstimator,
    MheLoopEstimator,
    OutputFeedback,
    loop_estimator,
)
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.mpc.nmpc import ControlStep, HorizonNlp, NonlinearMpc
from mbopt.ocp._watch import raise_if_interrupted, sigint_seen

__all__ = ["LOOP_ESTIMATORS", "ClosedLoopResult", "Controller", "KalmanLoopEstimator",
           "LoopEstimator", "MheLoopEstimator", "OutputFeedback", "controller_state_indices",
           "loop_estimator", "simulate_closed_loop"]

log = logging.getLogger(__name__)

class Controller(Protocol):
    """What :func:`simulate_closed_loop` needs: :class:`NonlinearMpc` or an RTI."""

    nlp: HorizonNlp

    def reset(self, alpha: ArrayLike | None = None) -> None:
        """Forget the warm start.

        Parameters
        ----------
        alpha : array_like, optional
            Control applied before the first step.
        """

    def step(self, x0: ArrayLike, t0: float) -> ControlStep:
        """One step.

        Parameters
        ----------
        x0 : array_like
            State estimate.
        t0 : float
            Time.

        Returns
        -------
        ControlStep
            The control to apply.
        """


@dataclass(frozen=True)
class ClosedLoopResult:
    """A closed-loop run of an NMPC or RTI controller on a model-A plant.

    Parameters
    ----------
    controller : str
        ``"nmpc"`` or ``"rti"`` (with the QP solver, e.g. ``"rti-osqp"``).
    t : ndarray, shape (K + 1,)
        Sample times.
    states : ndarray, shape (K + 1, nx_plant)
        Plant states.
    estimates : ndarray, shape (K, nx)
        The controller-model states the controller was given.
    controls : ndarray, shape (K, 2)
        Applied ``(alpha3, alpha4)``.
    stage_cost : ndarray, shape (K,)
        Scaled tracking cost of each interval on the plant plus the regularisation
        of the applied gains (the NLP's stage cost).
    tracking_cost : float
        Integrated (unscaled) tracking cost on the plant.
    solve_s : ndarray, shape (K,)
        Solve time of each step.
    iterations : ndarray, shape (K,)
        Solver iterations of each step.
    statuses : tuple of str
        ``"ok"`` / ``"failed"`` per step.
    solver_statuses : tuple of str
        The solvers' own statuses.
    estimator : str
        ``"state"``, ``"kalman"`` or ``"mhe"``.
    estimator_s : ndarray, shape (K,)
        Seconds in the estimator per step (measurement update, the interval's affine
        model, time update; empty under state feedback).
    """

    controller: str
    t: NDArray[np.float64]
    states: NDArray[np.float64]
    estimates: NDArray[np.float64]
    controls: NDArray[np.float64]
    stage_cost: NDArray[np.float64]
    tracking_cost: float
    solve_s: NDArray[np.float64]
    iterations: NDArray[np.int_]
    statuses: tuple[str, ...]
    solver_statuses: tuple[str, ...]
    estimator: str = "state"
    estimator_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))

    @property
    def cost(self) -> float:
        """Closed-loop cost: the sum of :attr:`stage_cost`."""
        return float(np.sum(self.stage_cost))

    @property
    def n_failed(self) -> int:
        """Number of failed steps (each applied the previous plan, shifted)."""
        return sum(s != "ok" for s in self.statuses)

    @property
    def status(self) -> str:
        """``"ok"`` if no step failed, else ``"failed"``."""
        return "ok" if self.n_failed == 0 else "failed"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary.

        Returns
        -------
        dict
            ``status``, ``cost``, ``tracking_cost``, timing statistics and trajectories,
            ``estimator`` and ``estimator_median_s`` (``None`` under state feedback).
        """
        es = self.estimator_s
        return {"estimator": self.estimator,
                "estimator_median_s": float(np.median(es)) if es.size else None,
                "status": self.status, "controller": self.controller, "cost": self.cost,
                "tracking_cost": self.tracking_cost, "steps": len(self.statuses),
                "n_failed": self.n_failed,
                "solve_s_median": float(np.median(self.solve_s)),
                "solve_s_max": float(np.max(self.solve_s)),
                "iterations": self.iterations.tolist(), "statuses": list(self.statuses),
                "solver_statuses": list(self.solver_statuses),
                "t": self.t.tolist(), "alpha3": self.controls[:, 0].tolist(),
                "alpha4": self.controls[:, 1].tolist(),
                "stage_cost": self.stage_cost.tolist()}


def controller_state_indices(plant: ShapeTrackingModel,
                             model: ShapeTrackingModel) -> NDArray[np.int_]:
    """Indices of the controller model's states in the plant's state.

    The plant is model A of the same beam with at least the controller's modes; its
    leading modes must be the controller's (checked on the fields at 7 points).

    Parameters
    ----------
    plant : ShapeTrackingModel
        The plant.
    model : ShapeTrackingModel
        The controller's model.

    Returns
    -------
    ndarray of int, shape (model.nx,)
        ``x_plant[idx]`` is the controller-model state of the same motion.

    Raises
    ------
    ConfigError
        If the beams differ, the plant has fewer modes, or its leading modes are not
        the controller's (other normalisation options).
    """
    if (plant.alpha1, plant.alpha2, plant.rigid) != (model.alpha1, model.alpha2, model.rigid):
        raise ConfigError("the plant must be model A of the same beam as the controller")
    if plant.nw < model.nw or plant.npsi < model.npsi:
        raise ConfigError(f"the plant needs at least the controller's modes, got "
                          f"{plant.nw} < {model.nw} or {plant.npsi} < {model.npsi}")
    xs = np.linspace(0.0, 1.0, 7)
    fp = plant.fields(np.eye(plant.nq), xs)
    fm = model.fields(np.eye(model.nq), xs)
    idx_q = np.r_[np.arange(model.nw), plant.nw + np.arange(model.npsi)]
    for a, b in zip(fp, fm, strict=True):
        if not np.allclose(a[idx_q], b, atol=1e-8):
            raise ConfigError("the plant's leading modes differ from the controller's "
                              "(use the same normalisation options)")
    return np.r_[idx_q, plant.nq + idx_q]


def simulate_closed_loop(controller: Controller, *, steps: int,
                         plant: ShapeTrackingModel | None = None, plant_substeps: int = 8,
                         feedback: OutputFeedback | None = None,
                         estimator: LoopEstimator | None = None,
                         name: str | None = None) -> ClosedLoopResult:
    """Run a controller against model A from rest at ``t = 0``.

    Parameters
    ----------
    controller : NonlinearMpc or RealTimeIteration
        The controller (reset here).
    steps : int
        Number of sampling intervals.
    plant : ShapeTrackingModel, optional
        The plant (default the controller's model); it may have more modes.
    plant_substeps : int
        Exact sub-steps of the plant's simulation per interval.
    feedback : OutputFeedback, optional
        Measure ``w, psi`` at sensors with noise and estimate the controller's state
        with the time-varying Kalman filter or the MHE (``feedback.kind``) on the model
        ``x+ = Phi(alpha) x + b``, the exact interval of the controller model; default:
        state feedback (the plant's leading modes).
    estimator : LoopEstimator, optional
        The estimator (default :func:`loop_estimator` of ``feedback``; reset here);
        requires ``feedback`` (the sensors and the noise).
    name : str, optional
        Controller name in the result (default from its class).

    Returns
    -------
    ClosedLoopResult
        Trajectories, per-step times, iterations and statuses, the closed-loop cost.

    Raises
    ------
    ConfigError
        If ``estimator`` is given without ``feedback``.
    """
    nlp = controller.nlp
    pb = nlp.problem
    model = pb.model
    plant_m = plant or model
    idx = controller_state_indices(plant_m, model)
    count("steps", steps)
    if estimator is not None and feedback is None:
        raise ConfigError("an estimator needs feedback (the sensors and the noise), got "
                          "feedback=None")
    step_p = pb.interval(plant_m, substeps=plant_substeps)
    M = plant_substeps
    x = np.zeros(plant_m.nx)
    controller.reset()
    alpha_prev = np.asarray(pb.alpha_nominal, dtype=float)
    span = pb.upper - pb.lower
    est: LoopEstimator | None = None
    if feedback is not None:
        rng = np.random.default_rng(feedback.seed)
        lin = pb.interval(model)
        xs_, a_, u_ = (ca.MX.sym("x", model.nx), ca.MX.sym("a", 2),
                       ca.MX.sym("U", model.nq, pb.substeps + 1))
        xf = lin(xs_, a_, u_)[0]
        affine = ca.Function("affine", [xs_, a_, u_], [ca.jacobian(xf, xs_), xf])
        Cp = sensor_matrix(plant_m, feedback.positions)
        est = estimator if estimator is not None else loop_estimator(feedback, nlp)
        est.reset()
    X, E, A, J, S, its, st, sst, ES = [x.copy()], [], [], [], [], [], [], [], []
    track = 0.0
    for k in range(steps):
        t0 = k * pb.h
        if est is not None:
            y = Cp @ x + feedback.noise_std * rng.standard_normal(Cp.shape[0])  # type: ignore[union-attr]
            te = time.perf_counter()
            xc = est.update(y)
            te = time.perf_counter() - te
        else:
            xc = x[idx]
        with sigint_seen() as seen:  # a Ctrl-C ends the run, not just this step
            c = controller.step(xc, t0)
        raise_if_interrupted(c.solver_status, seen)
        U = plant_m.loads(pb.profile, t0 + (pb.h / M) * np.arange(M + 1)).T
        xf_, r = step_p(x, c.alpha, U)
        x = np.asarray(xf_).ravel()
        tr = float(ca.sumsqr(r))
        track += tr
        J.append(tr / nlp.scale
                 + pb.weight_u * float(np.sum(((c.alpha - pb.alpha_nominal) / span) ** 2))
                 + pb.weight_du * float(np.sum(((c.alpha - alpha_prev) / span) ** 2)))
        alpha_prev = c.alpha
        if est is not None:
            tp = time.perf_counter()
            Uc = model.loads(pb.profile, t0 + (pb.h / pb.substeps)
                             * np.arange(pb.substeps + 1)).T
            Phi, b = affine(np.zeros(model.nx), c.alpha, Uc)
            est.predict(np.asarray(Phi), np.asarray(b).ravel())
            ES.append(te + time.perf_counter() - tp)
        X.append(x.copy())
        E.append(np.asarray(xc, dtype=float).copy())
        A.append(c.alpha)
        S.append(c.wall_s)
        its.append(c.iterations)
        st.append(c.status)
        sst.append(c.solver_status)
    label = name or ("nmpc" if isinstance(controller, NonlinearMpc)
                     else f"rti-{getattr(controller, 'qp', '')}")
    warn_failed_steps(log, label, steps, [ss for s, ss in zip(st, sst, strict=True)
                                          if s != "ok"])
    return ClosedLoopResult(controller=label, t=pb.h * np.arange(steps + 1.0), states=np.array(X),
                            estimates=np.array(E), controls=np.array(A),
                            stage_cost=np.array(J), tracking_cost=track,
                            solve_s=np.array(S), iterations=np.array(its, dtype=int),
                            statuses=tuple(st), solver_statuses=tuple(sst),
                            estimator="state" if est is None else est.kind,
                            estimator_s=np.array(ES, dtype=float))
