"""Leg-stiffness schedules for model A: alpha3(t), alpha4(t) as controls (Ipopt).

The legs' stiffness is actuated (for example by shape-memory polymer layers), so the
proportional gains of chapter 4 can vary in time. For a time-varying substrate
(eq 4.14) the optimal control problem is::

    minimise   int_0^T ||F_w - M1 a||^2 + rho ||F_psi - K3 b||^2 dt
    over       alpha3(t), alpha4(t) piecewise constant on N intervals
    subject to model A (eq 4.8), rest at t = 0,
               alpha_lo <= alpha(t) <= alpha_hi, |alpha_{k+1} - alpha_k| <= rate h

transcribed by default by direct multiple shooting on the exact discretisation
(:mod:`mbopt.ocp.multiple_shooting`); ``method=Collocation()`` (or any generic
transcription of :mod:`mbopt.ocp`) solves the same problem declared as an
:class:`mbopt.ocp.problem.OptimalControlProblem` instead, a second method for the same
optimum. In both cases the reported cost is that of the optimum re-simulated with the
exact discretisation, as for the baseline. The baseline is the best constant pair of
the chapter-4 grid (alpha3 in {1, 10, 100}, alpha4 in {0, 20, 50}), evaluated with
the same integrator, and the solver starts from it, so the schedule can only be better
or equal; a failure is raised with Ipopt's status and the violated constraints, never
returned as a result.
"""

from __future__ import annotations

import itertools
import logging
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt._validate import count, nonnegative, positive
from mbopt.errors import ConfigError, SolverError
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.ocp.ipopt import Ipopt, Transcription, solve_ocp
from mbopt.ocp.multiple_shooting import interval_function, rollout
from mbopt.ocp.nlp import expand_if_possible
from mbopt.ocp.problem import OptimalControlProblem
from mbopt.profiles.profile import Profile

__all__ = ["ScheduleProblem", "ScheduleResult", "as_ocp", "load_schedule", "solve_schedule"]

log = logging.getLogger(__name__)

GRID_ALPHA3 = (1.0, 10.0, 100.0)
GRID_ALPHA4 = (0.0, 20.0, 50.0)


@dataclass(frozen=True)
class ScheduleProblem:
    """The leg-stiffness scheduling OCP.

    Parameters
    ----------
    model : ShapeTrackingModel
        Model A.
    profile : Profile
        Substrate profile (eq 4.14 by default).
    t_end : float
        Horizon (default two periods of ``sin(t/2)``).
    intervals : int
        Number of control intervals.
    alpha3_bounds, alpha4_bounds : (float, float)
        Control bounds (default: the range of the chapter-4 grid).
    alpha3_rate, alpha4_rate : float
        Largest ``|d alpha / dt|``.
    alpha_w, alpha_psi, omega_star : float
        Damping (thesis: 10, 10, 1/2 for eq 4.14).
    weight_psi : float
        Weight ``rho`` of the curvature error.
    substeps : int
        Even number of exact sub-steps per interval (load interpolation and Simpson).
    """

    model: ShapeTrackingModel
    profile: Profile = field(default_factory=lambda: Profile.valley_sin(amplitude=0.1,
                                                                        frequency=0.5))
    t_end: float = 8 * np.pi
    intervals: int = 40
    alpha3_bounds: tuple[float, float] = (1.0, 100.0)
    alpha4_bounds: tuple[float, float] = (0.0, 50.0)
    alpha3_rate: float = 100.0
    alpha4_rate: float = 50.0
    alpha_w: float = 10.0
    alpha_psi: float = 10.0
    omega_star: float = 0.5
    weight_psi: float = 0.0
    substeps: int = 8

    def __post_init__(self) -> None:
        positive("t_end", self.t_end)
        count("intervals", self.intervals, minimum=1, maximum=2000)
        for name in ("alpha3_bounds", "alpha4_bounds"):
            lo, hi = getattr(self, name)
            nonnegative(f"{name}[0]", lo)
            if not hi > lo:
                raise ConfigError(f"{name} is inverted or empty: [{lo}, {hi}]")
        for name in ("alpha3_rate", "alpha4_rate", "alpha_w", "alpha_psi", "weight_psi"):
            nonnegative(name, getattr(self, name))
        positive("omega_star", self.omega_star)
        count("substeps", self.substeps, minimum=2, maximum=200)
        if self.substeps % 2:
            raise ConfigError(f"substeps must be even (Simpson's rule), got {self.substeps}")

    @property
    def h(self) -> float:
        """Interval length."""
        return self.t_end / self.intervals


@dataclass(frozen=True)
class ScheduleResult:
    """An optimised stiffness schedule and its baseline.

    Parameters
    ----------
    t : ndarray
        Interval boundaries.
    alpha3, alpha4 : ndarray
        Piecewise-constant schedules (one value per interval).
    tracking_cost : float
        Integrated tracking cost of the schedule.
    baseline_tracking_cost : float
        Cost of the best constant gains of the chapter-4 grid.
    baseline_gains : (float, float)
        Those gains.
    status : str
        Ipopt's status.
    iterations : int
        Ipopt iterations.
    wall_s : float
        Solve time.
    states : ndarray
        Node states of the schedule.
    """

    t: NDArray[np.float64]
    alpha3: NDArray[np.float64]
    alpha4: NDArray[np.float64]
    tracking_cost: float
    baseline_tracking_cost: float
    baseline_gains: tuple[float, float]
    status: str
    iterations: int
    wall_s: float
    states: NDArray[np.float64]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the ``mbopt schedule --json`` contract).

        Returns
        -------
        dict
            ``tracking_cost``, ``baseline_tracking_cost``, ``status`` and more.
        """
        return {"tracking_cost": self.tracking_cost,
                "baseline_tracking_cost": self.baseline_tracking_cost,
                "improvement": 1.0 - self.tracking_cost / self.baseline_tracking_cost,
                "baseline_gains": {"alpha3": self.baseline_gains[0],
                                   "alpha4": self.baseline_gains[1]},
                "status": self.status, "iterations": self.iterations, "wall_s": self.wall_s,
                "alpha3": self.alpha3.tolist(), "alpha4": self.alpha4.tolist(),
                "t": self.t.tolist()}


def as_ocp(problem: ScheduleProblem) -> OptimalControlProblem:
    """The scheduling problem as a generic :class:`OptimalControlProblem`.

    Parameters
    ----------
    problem : ScheduleProblem
        The OCP.

    Returns
    -------
    OptimalControlProblem
        State: model A's; controls ``(alpha3, alpha4)``; the profile's load enters
        through :meth:`ShapeTrackingModel.input_function` of time.
    """
    m = problem.model
    x = ca.MX.sym("x", m.nx)
    a = ca.MX.sym("alpha", 2)
    t = ca.MX.sym("t")
    u = m.input_function(problem.profile)(t)
    p = ca.vertcat(a, problem.alpha_w, problem.alpha_psi, problem.omega_star)
    M1, K3 = ca.DM(m.matrices.M1), ca.DM(m.matrices.K3)
    nw, nq = m.nw, m.nq
    cost = (ca.sumsqr(u[:nw] - ca.mtimes(M1, x[:nw]))
            + problem.weight_psi * ca.sumsqr(u[nw:nq] - ca.mtimes(K3, x[nw:nq])))
    f = expand_if_possible(ca.Function("model_a", [x, a, t], [m.dynamics(x, u, p)]))
    lf = expand_if_possible(ca.Function("tracking", [x, a, t], [cost]))
    lo = [problem.alpha3_bounds[0], problem.alpha4_bounds[0]]
    hi = [problem.alpha3_bounds[1], problem.alpha4_bounds[1]]
    return OptimalControlProblem(
        dynamics=f, running_cost=lf, mesh=np.linspace(0.0, problem.t_end,
                                                      problem.intervals + 1),
        x0=np.zeros(m.nx), u_lower=lo, u_upper=hi,
        u_rate=[problem.alpha3_rate, problem.alpha4_rate],
        name="schedule")


def solve_schedule(problem: ScheduleProblem, *, max_iter: int = 200,
                   method: Transcription | None = None) -> ScheduleResult:
    """Solve the scheduling OCP, warm-started from the best constant gains.

    Parameters
    ----------
    problem : ScheduleProblem
        The OCP.
    max_iter : int
        Ipopt iteration limit.
    method : Transcription, optional
        A generic transcription (``Collocation()``, ``MultipleShooting(...)``) of
        :func:`as_ocp` instead of the default exact-discretisation shooting.

    Returns
    -------
    ScheduleResult
        The schedule, its cost and the baseline's.

    Raises
    ------
    SolverError
        If Ipopt fails (status and the largest constraint violation in the message).
    """
    m, N, h = problem.model, problem.intervals, problem.h
    M = problem.substeps
    lo3, hi3 = problem.alpha3_bounds
    lo4, hi4 = problem.alpha4_bounds
    step = interval_function(m, h=h, substeps=M, damping=(problem.alpha_w, problem.alpha_psi),
                             omega_star=problem.omega_star, weight_psi=problem.weight_psi,
                             max_gain=max(hi3, hi4, max(GRID_ALPHA3), max(GRID_ALPHA4)))
    mapped = step.map(N)
    t0 = h * np.arange(N)
    tt = (t0[:, None] + (h / M) * np.arange(M + 1)[None, :]).ravel()
    loads = m.loads(problem.profile, tt).reshape(N, M + 1, m.nq).transpose(0, 2, 1)
    x_init = np.zeros(m.nx)
    # baseline: best constant pair of the grid, with the same discretisation
    best = None
    for a3, a4 in itertools.product(GRID_ALPHA3, GRID_ALPHA4):
        ctrl = np.tile([a3, a4], (N, 1))
        X, cost = rollout(step, x_init, ctrl, loads)
        if np.all(np.isfinite(X)) and (best is None or cost < best[0]):
            best = (cost, (a3, a4), X)
    if best is None:  # pragma: no cover - every grid point diverged
        raise SolverError("no constant gains of the grid give a finite cost",
                          status="baseline_failed")
    base_cost, base_gains, _ = best
    g3 = float(np.clip(base_gains[0], lo3, hi3))
    g4 = float(np.clip(base_gains[1], lo4, hi4))
    # the cost is ~1e-5: scale Ipopt's objective to O(1) so that tol means what it says
    ipopt = Ipopt(max_iter=max_iter, tol=1e-10, objective_scale=1.0 / base_cost)
    ctrl0 = np.tile([g3, g4], (N, 1))
    X0, _ = rollout(step, x_init, ctrl0, loads)
    if method is not None:
        res = solve_ocp(as_ocp(problem), method, guess=(X0, ctrl0), solver=ipopt)
        X, cost_val = rollout(step, x_init, res.u, loads)
        return ScheduleResult(t=res.t, alpha3=res.u[:, 0], alpha4=res.u[:, 1],
                              tracking_cost=cost_val, baseline_tracking_cost=base_cost,
                              baseline_gains=base_gains, status=res.status,
                              iterations=res.iterations, wall_s=res.wall_s, states=X)
    # NLP
    S = ca.MX.sym("S", m.nx, N)  # states at the ends of the intervals
    A = ca.MX.sym("A", 2, N)  # controls
    Xs = ca.horzcat(ca.DM(x_init), S[:, :-1])
    Ucat = ca.DM(loads.transpose(1, 2, 0).reshape(m.nq, (M + 1) * N, order="F"))
    out = mapped(Xs, A, Ucat)
    gap = ca.vec(out[0] - S)
    rate = ca.vec(A[:, 1:] - A[:, :-1]) if N > 1 else ca.MX(0, 1)
    objective = ca.sum2(out[1])
    z = ca.vertcat(ca.vec(S), ca.vec(A))
    nlp = {"x": z, "f": objective, "g": ca.vertcat(gap, rate)}
    solver = ca.nlpsol("schedule", "ipopt", nlp, ipopt.options())  # type: ignore[arg-type]
    ng = gap.shape[0]
    r = np.tile([problem.alpha3_rate * h, problem.alpha4_rate * h], max(N - 1, 0))
    lbg = np.r_[np.zeros(ng), -r]
    ubg = np.r_[np.zeros(ng), r]
    lbx = np.r_[np.full(m.nx * N, -np.inf), np.tile([lo3, lo4], N)]
    ubx = np.r_[np.full(m.nx * N, np.inf), np.tile([hi3, hi4], N)]
    z0 = np.r_[X0[1:].T.ravel(order="F"), ctrl0.T.ravel(order="F")]
    t_start = time.perf_counter()
    sol = solver(x0=z0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    wall = time.perf_counter() - t_start
    st = solver.stats()
    status = str(st.get("return_status", "unknown"))
    zs = np.asarray(sol["x"]).ravel()
    # Ipopt relaxes bounds by 1e-8 relative (bound_relax_factor): project back
    ctrl = np.clip(zs[m.nx * N:].reshape(N, 2), [lo3, lo4], [hi3, hi4])
    g = np.asarray(sol["g"]).ravel()
    viol = float(np.max(np.maximum(lbg - g, g - ubg), initial=0.0))
    if status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
        raise SolverError(f"schedule OCP failed: {status}; largest constraint violation "
                          f"{viol:.2e}; try more intervals or looser rate limits",
                          status=status)
    X, cost_val = rollout(step, x_init, ctrl, loads)  # re-simulate the optimum
    return ScheduleResult(t=np.r_[t0, problem.t_end], alpha3=ctrl[:, 0], alpha4=ctrl[:, 1],
                          tracking_cost=cost_val, baseline_tracking_cost=base_cost,
                          baseline_gains=base_gains, status=status,
                          iterations=int(st.get("iter_count", -1)), wall_s=wall, states=X)


_SCHEDULE_KEYS = ("t_end", "intervals", "substeps", "alpha3_bounds", "alpha4_bounds",
                  "alpha3_rate", "alpha4_rate", "weight_psi")


def load_schedule(path: str) -> ScheduleProblem:
    """Read a scheduling scenario: the model-A tables plus ``[schedule]``.

    ``[beam]``, ``[gains]`` (only ``alpha_w``, ``alpha_psi``, ``omega_star`` are
    used: the leg stiffnesses are the controls) and ``[profile]`` are as for
    ``mbopt track``; ``[schedule]`` holds ``t_end, intervals, substeps,
    alpha3_bounds, alpha4_bounds, alpha3_rate, alpha4_rate, weight_psi``.

    Parameters
    ----------
    path : str
        The TOML file.

    Returns
    -------
    ScheduleProblem
        The OCP.
    """
    from pathlib import Path

    from mbopt._toml import check_tables, read_toml
    from mbopt.scenario import scenario_from_dict

    p = Path(path)
    data = read_toml(p, "scenario")
    sched = data.pop("schedule", {})
    check_tables({"schedule": sched}, {"schedule": _SCHEDULE_KEYS})
    data.setdefault("profile", {"kind": "valley_sin"})
    sc = scenario_from_dict(data, name=p.stem)
    g = sc.groups
    model = ShapeTrackingModel(alpha1=g.alpha1, alpha2=g.alpha2, n=sc.modes,
                               normalization=sc.normalization,
                               antisymmetric=sc.antisymmetric,
                               variant=sc.variant)  # type: ignore[arg-type]
    kw: dict[str, Any] = {}
    for k, v in sched.items():
        kw[k] = tuple(v) if k.endswith("_bounds") and isinstance(v, list) else v
        if k.endswith("_bounds") and (not isinstance(v, list) or len(v) != 2):
            raise ConfigError(f"schedule.{k} must be [lo, hi], got {v!r}")
    return ScheduleProblem(model=model, profile=sc.profile(), alpha_w=g.alpha_w,
                           alpha_psi=g.alpha_psi,
                           omega_star=model.omega1 if g.omega_star is None else g.omega_star,
                           **kw)
