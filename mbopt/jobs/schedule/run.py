"""Leg-stiffness schedules for model A: alpha3(t), alpha4(t) as controls (Ipopt).

The legs' stiffness is actuated (for example by shape-memory polymer layers), so the
proportional gains of chapter 4 can vary in time. For a time-varying substrate
(eq 4.14) the optimal control problem is::

    minimise   int_0^T ||F_w - M1 a||^2 + rho ||F_psi - K3 b||^2 dt
    over       alpha3(t), alpha4(t) piecewise constant on N intervals
    subject to model A (eq 4.8), rest at t = 0,
               alpha_lo <= alpha(t) <= alpha_hi, |alpha_{k+1} - alpha_k| <= rate h

transcribed by default by direct multiple shooting on the exact discretisation
(:mod:`mbopt.jobs.schedule.exact`); ``method=Collocation()`` (or any generic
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
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt.errors import ConfigError, SolverError
from mbopt.jobs.report import ShortRepr
from mbopt.jobs.schedule.exact import interval_function, rollout
from mbopt.jobs.schedule.scenario import ScheduleProblem
from mbopt.ocp.bounds import check_bounds
from mbopt.ocp.ipopt import (
    IPOPT_SUCCESS,
    Ipopt,
    Transcription,
    make_nlpsol,
    run_nlpsol,
    solve_ocp,
)
from mbopt.ocp.nlp import expand_if_possible
from mbopt.ocp.problem import OptimalControlProblem

__all__ = ["ScheduleResult", "as_ocp", "solve_schedule"]

log = logging.getLogger(__name__)

GRID_ALPHA3 = (1.0, 10.0, 100.0)
GRID_ALPHA4 = (0.0, 20.0, 50.0)


@dataclass(frozen=True, repr=False)
class ScheduleResult(ShortRepr):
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
    transcription : str, optional
        The transcription's name (``"collocation"``, ``"exact"``), reported by
        :meth:`to_dict` when set.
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
    transcription: str | None = None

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
                "solver_status": self.status, "iterations": self.iterations,
                "wall_s": self.wall_s,
                "alpha3": self.alpha3.tolist(), "alpha4": self.alpha4.tolist(),
                "t": self.t.tolist(),
                **({} if self.transcription is None else
                   {"transcription": self.transcription})}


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
                   method: Transcription | str = "collocation") -> ScheduleResult:
    """Solve the scheduling OCP, warm-started from the best constant gains.

    Parameters
    ----------
    problem : ScheduleProblem
        The OCP.
    max_iter : int
        Ipopt iteration limit.
    method : Transcription or str
        ``"collocation"`` (the default: Radau collocation of :func:`as_ocp`, which
        reaches the exact-discretisation optimum to 3e-5 about 14 times faster),
        ``"exact"`` (direct multiple shooting on the exact discretisation,
        :mod:`mbopt.jobs.schedule.exact`), or any generic transcription
        (``Collocation(degree=...)``, ``MultipleShooting(...)``).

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
    # the grid projected onto the bounds: the baseline is a feasible schedule, so the
    # optimum (started from it) can only be better or equal
    pairs = sorted({(float(np.clip(a3, lo3, hi3)), float(np.clip(a4, lo4, hi4)))
                    for a3, a4 in itertools.product(GRID_ALPHA3, GRID_ALPHA4)})
    for a3, a4 in pairs:
        ctrl = np.tile([a3, a4], (N, 1))
        X, cost = rollout(step, x_init, ctrl, loads)
        if np.all(np.isfinite(X)) and (best is None or cost < best[0]):
            best = (cost, (a3, a4), X)
    if best is None:  # pragma: no cover - every grid point diverged
        raise SolverError("no constant gains of the grid give a finite cost",
                          status="baseline_failed")
    base_cost, base_gains, _ = best
    g3, g4 = base_gains
    # the cost is ~1e-5: scale Ipopt's objective to O(1) so that tol means what it says
    ipopt = Ipopt(max_iter=max_iter, tol=1e-10, objective_scale=1.0 / base_cost)
    ctrl0 = np.tile([g3, g4], (N, 1))
    X0, _ = rollout(step, x_init, ctrl0, loads)
    if method == "collocation":
        from mbopt.ocp.collocation import Collocation

        method = Collocation()
    if not isinstance(method, str):
        res = solve_ocp(as_ocp(problem), method, guess=(X0, ctrl0), solver=ipopt)
        X, cost_val = rollout(step, x_init, res.u, loads)
        return ScheduleResult(t=res.t, alpha3=res.u[:, 0], alpha4=res.u[:, 1],
                              tracking_cost=cost_val, baseline_tracking_cost=base_cost,
                              baseline_gains=base_gains, status=res.status,
                              iterations=res.iterations, wall_s=res.wall_s, states=X)
    if method != "exact":
        raise ConfigError(f"method must be 'collocation', 'exact' or a transcription, "
                          f"got {method!r}")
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
    solver = make_nlpsol("schedule", nlp, ipopt.options())
    ng = gap.shape[0]
    r = np.tile([problem.alpha3_rate * h, problem.alpha4_rate * h], max(N - 1, 0))
    lbg = np.r_[np.zeros(ng), -r]
    ubg = np.r_[np.zeros(ng), r]
    lbx = np.r_[np.full(m.nx * N, -np.inf), np.tile([lo3, lo4], N)]
    ubx = np.r_[np.full(m.nx * N, np.inf), np.tile([hi3, hi4], N)]
    z0 = np.r_[X0[1:].T.ravel(order="F"), ctrl0.T.ravel(order="F")]
    sol, st, status, wall = run_nlpsol(solver, x0=z0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    zs = np.asarray(sol["x"]).ravel()
    # Ipopt relaxes bounds by 1e-8 relative (bound_relax_factor): project back
    ctrl = np.clip(zs[m.nx * N:].reshape(N, 2), [lo3, lo4], [hi3, hi4])
    g = np.asarray(sol["g"]).ravel()
    viol = float(np.max(np.maximum(lbg - g, g - ubg), initial=0.0))
    if status not in IPOPT_SUCCESS:
        raise SolverError(f"schedule OCP failed: {status}; largest constraint violation "
                          f"{viol:.2e}; try more intervals or looser rate limits",
                          status=status)
    check_bounds(g, lbg, ubg, tol=ipopt.tol, what="schedule OCP",
                 groups={"continuity": slice(0, ng), "rate limit": slice(ng, g.size)})
    X, cost_val = rollout(step, x_init, ctrl, loads)  # re-simulate the optimum
    return ScheduleResult(t=np.r_[t0, problem.t_end], alpha3=ctrl[:, 0], alpha4=ctrl[:, 1],
                          tracking_cost=cost_val, baseline_tracking_cost=base_cost,
                          baseline_gains=base_gains, status=status,
                          iterations=int(st.get("iter_count", -1)), wall_s=wall, states=X)
