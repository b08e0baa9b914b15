"""The closed loop of the nonlinear MPC of model A: a controller against a model-A plant.

:func:`simulate_closed_loop` runs a :class:`Controller` (the fully converged
:class:`mbopt.mpc.nmpc.NonlinearMpc` or the real-time iteration
:class:`mbopt.mpc.rti.RealTimeIteration`) against a model-A plant, possibly with more
modes than the controller's model (:func:`controller_state_indices` maps the plant's
state to the controller's), with state feedback or output feedback through a Kalman
filter (:class:`OutputFeedback`, :mod:`mbopt.mpc.kalman`), and records per-step solve
times, iterations, statuses and the closed-loop cost (:class:`ClosedLoopResult`).
These names are also importable from :mod:`mbopt.mpc.rti`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import count, positive
from mbopt.errors import ConfigError
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.mpc.nmpc import ControlStep, HorizonNlp, NonlinearMpc

__all__ = ["ClosedLoopResult", "Controller", "OutputFeedback", "controller_state_indices",
           "simulate_closed_loop"]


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
class OutputFeedback:
    """Output feedback: sensors, noise and the Kalman filter's tuning.

    Parameters
    ----------
    positions : tuple of float
        Sensor positions (``w`` and ``psi`` measured at each).
    noise_std : float
        Standard deviation of the measurement noise (also the filter's ``R``).
    process_std : float
        The filter's process noise, relative to the states' scale
        (:attr:`HorizonNlp.x_scale`): it covers the modes the controller lacks.
    seed : int
        Noise seed.
    """

    positions: tuple[float, ...] = (0.1, 0.3, 0.5, 0.7, 0.9)
    noise_std: float = 1e-4
    process_std: float = 0.05
    seed: int = 0

    def __post_init__(self) -> None:
        pos = tuple(float(x) for x in self.positions)
        if not pos or any(not 0.0 <= x <= 1.0 for x in pos):
            raise ConfigError(f"positions must be a non-empty list in [0, 1], got {pos}")
        object.__setattr__(self, "positions", pos)
        positive("noise_std", self.noise_std)
        positive("process_std", self.process_std)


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
            ``status``, ``cost``, ``tracking_cost``, timing statistics and trajectories.
        """
        return {"status": self.status, "controller": self.controller, "cost": self.cost,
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
        with a time-varying Kalman filter (model ``x+ = Phi(alpha) x + b``, the
        exact interval of the controller model); default: state feedback (the plant's
        leading modes).
    name : str, optional
        Controller name in the result (default from its class).

    Returns
    -------
    ClosedLoopResult
        Trajectories, per-step times, iterations and statuses, the closed-loop cost.
    """
    from mbopt.mpc.kalman import KalmanFilter, sensor_matrix

    nlp = controller.nlp
    pb = nlp.problem
    model = pb.model
    plant_m = plant or model
    idx = controller_state_indices(plant_m, model)
    count("steps", steps)
    step_p = pb.interval(plant_m, substeps=plant_substeps)
    M = plant_substeps
    x = np.zeros(plant_m.nx)
    controller.reset()
    alpha_prev = np.asarray(pb.alpha_nominal, dtype=float)
    span = pb.upper - pb.lower
    kf = None
    if feedback is not None:
        rng = np.random.default_rng(feedback.seed)
        lin = pb.interval(model)
        xs_, a_, u_ = (ca.MX.sym("x", model.nx), ca.MX.sym("a", 2),
                       ca.MX.sym("U", model.nq, pb.substeps + 1))
        xf = lin(xs_, a_, u_)[0]
        affine = ca.Function("affine", [xs_, a_, u_], [ca.jacobian(xf, xs_), xf])
        Cm = sensor_matrix(model, feedback.positions)
        Cp = sensor_matrix(plant_m, feedback.positions)
        Q = np.diag((feedback.process_std * nlp.x_scale) ** 2)
        kf = KalmanFilter(A=np.eye(model.nx), B=np.zeros((model.nx, 1)), C=Cm, Q=Q,
                          R=feedback.noise_std ** 2 * np.eye(Cm.shape[0]))
        xe, Pe = np.zeros(model.nx), Q.copy()
    X, E, A, J, S, its, st, sst = [x.copy()], [], [], [], [], [], [], []
    track = 0.0
    for k in range(steps):
        t0 = k * pb.h
        if kf is not None:
            y = Cp @ x + feedback.noise_std * rng.standard_normal(Cp.shape[0])  # type: ignore[union-attr]
            xe, Pe, _ = kf.update(xe, Pe, y)
            xc = xe
        else:
            xc = x[idx]
        c = controller.step(xc, t0)
        U = plant_m.loads(pb.profile, t0 + (pb.h / M) * np.arange(M + 1)).T
        xf_, r = step_p(x, c.alpha, U)
        x = np.asarray(xf_).ravel()
        tr = float(ca.sumsqr(r))
        track += tr
        J.append(tr / nlp.scale
                 + pb.weight_u * float(np.sum(((c.alpha - pb.alpha_nominal) / span) ** 2))
                 + pb.weight_du * float(np.sum(((c.alpha - alpha_prev) / span) ** 2)))
        alpha_prev = c.alpha
        if kf is not None:
            Uc = model.loads(pb.profile, t0 + (pb.h / pb.substeps)
                             * np.arange(pb.substeps + 1)).T
            Phi, b = affine(np.zeros(model.nx), c.alpha, Uc)
            xe, Pe = kf.predict(xe, Pe, A=np.asarray(Phi), offset=np.asarray(b).ravel())
        X.append(x.copy())
        E.append(np.asarray(xc, dtype=float).copy())
        A.append(c.alpha)
        S.append(c.wall_s)
        its.append(c.iterations)
        st.append(c.status)
        sst.append(c.solver_status)
    label = name or ("nmpc" if isinstance(controller, NonlinearMpc)
                     else f"rti-{getattr(controller, 'qp', '')}")
    return ClosedLoopResult(controller=label, t=pb.h * np.arange(steps + 1.0), states=np.array(X),
                            estimates=np.array(E), controls=np.array(A),
                            stage_cost=np.array(J), tracking_cost=track,
                            solve_s=np.array(S), iterations=np.array(its, dtype=int),
                            statuses=tuple(st), solver_statuses=tuple(sst))
