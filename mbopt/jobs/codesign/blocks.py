"""One scenario's trajectory in the co-design NLP, by either transcription.

A :class:`TrajectoryBlock` is a scenario's trajectory variables ``Y``, their bounds
and initial guess, and one ``casadi.Function`` ``(Y, D, W) -> (J, R, g)``: its
tracking cost ``J``, its schedule cost ``R`` and its constraints ``g``, for the
design ``D`` (``alpha3, alpha4`` and, with ``design_damping``, ``alpha_w,
alpha_psi``) and the parameters ``W = (alpha_w, alpha_psi, omega_star)``. Two
transcriptions build it:

* :func:`collocation_block`: Radau collocation of the generic layer
  (:class:`mbopt.ocp.collocation.Collocation`) on :func:`mbopt.jobs.codesign.mesh.codesign_mesh`;
* :func:`exact_block`: multiple shooting on the exact interval map of model A
  (:func:`mbopt.jobs.schedule.exact.gain_interval_function`, the one the schedule OCP
  uses) on ``intervals`` uniform intervals of ``substeps`` sub-steps.

With a :class:`mbopt.jobs.codesign.scenario.StiffnessSchedule` the gains are
``alpha(t) = alpha_base + delta(t)``: the controls are the deviations ``delta``
(piecewise constant on the block's intervals, ``|delta| <= deviation``), ``g`` keeps
``alpha_base + delta`` inside the schedule's gain bounds (default: the design bounds)
and ``R = weight * int |delta|^2 dt``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt.jobs.codesign.mesh import codesign_mesh
from mbopt.jobs.codesign.scenario import CodesignProblem, CodesignScenario
from mbopt.jobs.schedule.exact import gain_interval_function, rollout
from mbopt.ocp.collocation import Collocation
from mbopt.ocp.design import DesignVariables
from mbopt.ocp.nlp import expand_if_possible
from mbopt.ocp.parameters import Parameters
from mbopt.ocp.problem import OptimalControlProblem
from mbopt.sim.simulate import simulate

__all__ = ["PARAMETER_NAMES", "TrajectoryBlock", "collocation_block", "design_bounds",
           "design_names", "exact_block", "gains_expr"]

#: Model parameters of every block, the first three entries of the NLP's ``p``.
PARAMETER_NAMES = ("alpha_w", "alpha_psi", "omega_star")


def design_names(problem: CodesignProblem) -> tuple[str, ...]:
    """Names of the design variables.

    Parameters
    ----------
    problem : CodesignProblem
        The problem.

    Returns
    -------
    tuple of str
        ``alpha3, alpha4`` and, with ``design_damping``, ``alpha_w, alpha_psi``.
    """
    return ("alpha3", "alpha4") + (("alpha_w", "alpha_psi") if problem.design_damping
                                   else ())


def design_bounds(problem: CodesignProblem) -> tuple[NDArray[np.float64],
                                                      NDArray[np.float64]]:
    """Lower and upper bounds of the design variables.

    Parameters
    ----------
    problem : CodesignProblem
        The problem.

    Returns
    -------
    lower, upper : ndarray
        In the order of :func:`design_names`.
    """
    b = [getattr(problem, f"{n}_bounds") for n in design_names(problem)]
    return np.array([x[0] for x in b], float), np.array([x[1] for x in b], float)


def gains_expr(problem: CodesignProblem, D: ca.MX, W: ca.MX) -> ca.MX:
    """Model A's gains ``(alpha3, alpha4, alpha_w, alpha_psi, omega_star)``.

    Parameters
    ----------
    problem : CodesignProblem
        The problem.
    D : casadi.MX
        Design variables (:func:`design_names`).
    W : casadi.MX
        Parameters :data:`PARAMETER_NAMES`.

    Returns
    -------
    casadi.MX
        Five gains; the damping from ``D`` when it is designed, else from ``W``.
    """
    damp = D[2:4] if problem.design_damping else W[0:2]
    return ca.vertcat(D[0], D[1], damp, W[2])


@dataclass(frozen=True)
class TrajectoryBlock:
    """A scenario's trajectory variables and equations.

    Parameters
    ----------
    scenario : CodesignScenario
        The scenario.
    n : int
        Number of trajectory variables ``Y``.
    lbx, ubx : ndarray
        Their bounds.
    y0 : ndarray
        Initial guess (the start design's trajectory).
    lbg, ubg : ndarray
        Bounds of ``g``.
    groups : dict
        Constraint group -> slice of ``g``.
    equations : casadi.Function
        ``(Y, D, W) -> (J, R, g)``.
    times : ndarray
        Interval boundaries (the deviations are constant between them).
    deviations : casadi.Function
        ``Y -> delta (2, N)`` (zeros without a schedule).
    """

    scenario: CodesignScenario
    n: int
    lbx: NDArray[np.float64]
    ubx: NDArray[np.float64]
    y0: NDArray[np.float64]
    lbg: NDArray[np.float64]
    ubg: NDArray[np.float64]
    groups: dict[str, slice]
    equations: ca.Function
    times: NDArray[np.float64]
    deviations: ca.Function


def _deviation_bounds(problem: CodesignProblem) -> NDArray[np.float64]:
    s = problem.schedule
    return np.array([s.alpha3_deviation, s.alpha4_deviation]) if s is not None else \
        np.zeros(2)


def _schedule_terms(problem: CodesignProblem, D: ca.MX, Dl: ca.MX, h: NDArray[np.float64]
                    ) -> tuple[ca.MX, ca.MX, NDArray[np.float64], NDArray[np.float64]]:
    """``R = weight sum_k h_k |delta_k|^2`` and ``lo <= alpha_base + delta_k <= hi``."""
    s = problem.schedule
    if s is None:
        raise ValueError("the problem has no schedule")
    N = h.size
    R = s.weight * ca.sum2(ca.DM(h).T * ca.sum1(Dl**2))
    g = ca.vec(ca.repmat(D[0:2], 1, N) + Dl)
    b3 = s.alpha3_bounds if s.alpha3_bounds is not None else problem.alpha3_bounds
    b4 = s.alpha4_bounds if s.alpha4_bounds is not None else problem.alpha4_bounds
    lo = np.tile([b3[0], b4[0]], N)
    hi = np.tile([b3[1], b4[1]], N)
    return R, g, lo, hi


def _start_trajectory(problem: CodesignProblem, sc: CodesignScenario, t: NDArray[np.float64],
                      gains: NDArray[np.float64]) -> NDArray[np.float64]:
    with np.errstate(over="ignore", invalid="ignore"):
        x = np.asarray(simulate(problem.model, sc.profile, t, p=gains,
                                allow_unstable=True).x)
    return np.where(np.isfinite(x), x, 0.0)


def collocation_block(problem: CodesignProblem, sc: CodesignScenario,
                      start: NDArray[np.float64], w0: NDArray[np.float64]) -> TrajectoryBlock:
    """Radau collocation of one scenario.

    Parameters
    ----------
    problem : CodesignProblem
        The problem (``degree``, ``intervals``, schedule).
    sc : CodesignScenario
        The scenario (horizon resolved).
    start : ndarray
        Start design (:func:`design_names` order).
    w0 : ndarray
        Parameter values :data:`PARAMETER_NAMES`.

    Returns
    -------
    TrajectoryBlock
        The block.
    """
    m = problem.model
    nd = len(design_names(problem))
    sched = problem.schedule is not None
    nu = 2 if sched else 1
    x, u, t = ca.MX.sym("x", m.nx), ca.MX.sym("u", nu), ca.MX.sym("t")
    p = ca.MX.sym("p", nd + 3)
    gains = gains_expr(problem, p[:nd], p[nd:])
    if sched:
        gains = gains + ca.vertcat(u, ca.DM.zeros(3))
    load = m.input_function(sc.profile)(t)
    M1, K3 = ca.DM(m.matrices.M1), ca.DM(m.matrices.K3)
    nw, nq = m.nw, m.nq
    cost = (ca.sumsqr(load[:nw] - ca.mtimes(M1, x[:nw]))
            + problem.weight_psi * ca.sumsqr(load[nw:nq] - ca.mtimes(K3, x[nw:nq])))
    f = expand_if_possible(ca.Function("model_a", [x, u, t, p], [m.dynamics(x, load, gains)]))
    lf = expand_if_possible(ca.Function("tracking", [x, u, t, p], [cost]))
    lo, hi = design_bounds(problem)
    dev = _deviation_bounds(problem)[:nu] if sched else np.zeros(1)
    mesh = codesign_mesh(replace(problem, t_end=float(sc.t_end or problem.t_end)))
    ocp = OptimalControlProblem(
        dynamics=f, running_cost=lf, mesh=mesh, x0=np.zeros(m.nx), u_lower=-dev,
        u_upper=dev, design=DesignVariables(names=list(design_names(problem)), lower=lo,
                                            upper=hi),
        parameters=Parameters(names=list(PARAMETER_NAMES), values=w0),
        name=f"codesign_{sc.name}")
    tr = Collocation(degree=problem.degree).transcribe(ocp)
    z, W = tr.nlp["x"], tr.nlp["p"]
    nz = z.shape[0] - nd
    N = ocp.intervals
    nX = m.nx * (N + 1)
    total, _, _ = tr.quadratures(z, W)
    Ul = ca.reshape(z[nX:nX + nu * N], nu, N)
    g, lbg, ubg, groups = tr.nlp["g"], tr.lbg, tr.ubg, dict(tr.groups)
    R: ca.MX = ca.MX(0.0)
    Dl = Ul if sched else ca.MX.zeros(2, N)
    if sched:
        R, gs, glo, ghi = _schedule_terms(problem, z[nz:], Ul, np.diff(mesh))
        k0 = g.shape[0]
        g = ca.vertcat(g, gs)
        groups["scheduled gains within the design bounds"] = slice(k0, k0 + gs.shape[0])
        lbg, ubg = np.r_[lbg, glo], np.r_[ubg, ghi]
    Y, D, Wn = ca.MX.sym("Y", nz), ca.MX.sym("D", nd), ca.MX.sym("W", 3)
    inner = ca.Function("block", [z, W], [total, R, g])
    J, Rv, gv = inner(ca.vertcat(Y, D), Wn)
    eqs = ca.Function(f"block_{sc.name}", [Y, D, Wn], [J, Rv, gv], ["Y", "D", "W"],
                      ["J", "R", "g"])
    devs = ca.Function("deviations", [z], [Dl])
    g0 = np.r_[start[:2], (start[2:4] if problem.design_damping else w0[:2]), w0[2]]
    X0 = _start_trajectory(problem, sc, mesh, g0)
    y0 = tr.pack(X0, np.zeros((N, nu)), start)[:nz]
    return TrajectoryBlock(scenario=sc, n=nz, lbx=tr.lbx[:nz], ubx=tr.ubx[:nz], y0=y0,
                           lbg=lbg, ubg=ubg, groups=groups, equations=eqs, times=mesh,
                           deviations=ca.Function("deviations", [Y], [devs(ca.vertcat(
                               Y, ca.DM.zeros(nd)))]))


def exact_block(problem: CodesignProblem, sc: CodesignScenario, start: NDArray[np.float64],
                w0: NDArray[np.float64]) -> TrajectoryBlock:
    """Multiple shooting of one scenario on the exact interval map.

    Parameters
    ----------
    problem : CodesignProblem
        The problem (``intervals``, ``substeps``, schedule).
    sc : CodesignScenario
        The scenario (horizon resolved).
    start : ndarray
        Start design (:func:`design_names` order).
    w0 : ndarray
        Parameter values :data:`PARAMETER_NAMES`.

    Returns
    -------
    TrajectoryBlock
        The block: ``Y`` = the states at the ends of the intervals, then the
        deviations (with a schedule).
    """
    m = problem.model
    nd = len(design_names(problem))
    N, M = problem.intervals, problem.substeps
    t_end = float(sc.t_end or problem.t_end)
    h = t_end / N
    _, hi = design_bounds(problem)
    dmax = hi[2:4] if problem.design_damping else w0[:2]
    s = problem.schedule
    g3 = max(hi[0], s.alpha3_bounds[1]) if s is not None and s.alpha3_bounds else hi[0]
    g4 = max(hi[1], s.alpha4_bounds[1]) if s is not None and s.alpha4_bounds else hi[1]
    step = gain_interval_function(m, h=h, substeps=M, weight_psi=problem.weight_psi,
                                  max_gains=[max(g3, 100.0), max(g4, 50.0),
                                             dmax[0], dmax[1], w0[2]])
    t0 = h * np.arange(N)
    tt = (t0[:, None] + (h / M) * np.arange(M + 1)[None, :]).ravel()
    loads = m.loads(sc.profile, tt).reshape(N, M + 1, m.nq).transpose(0, 2, 1)
    Ucat = ca.DM(loads.transpose(1, 2, 0).reshape(m.nq, (M + 1) * N, order="F"))
    sched = problem.schedule is not None
    nS = m.nx * N
    nY = nS + (2 * N if sched else 0)
    Y, D, W = ca.MX.sym("Y", nY), ca.MX.sym("D", nd), ca.MX.sym("W", 3)
    S = ca.reshape(Y[:nS], m.nx, N)
    Dl = ca.reshape(Y[nS:], 2, N) if sched else ca.MX.zeros(2, N)
    G = ca.repmat(gains_expr(problem, D, W), 1, N) + ca.vertcat(Dl, ca.MX.zeros(3, N))
    Xs = ca.horzcat(ca.DM.zeros(m.nx), S[:, :-1])
    xf, q = step.map(N)(Xs, G, Ucat)
    g = ca.vec(xf - S)
    groups = {"dynamics": slice(0, nS)}
    lbg, ubg = np.zeros(nS), np.zeros(nS)
    R: ca.MX = ca.MX(0.0)
    dev = _deviation_bounds(problem)
    if sched:
        R, gs, glo, ghi = _schedule_terms(problem, D, Dl, np.full(N, h))
        g = ca.vertcat(g, gs)
        groups["scheduled gains within the design bounds"] = slice(nS, nS + gs.shape[0])
        lbg, ubg = np.r_[lbg, glo], np.r_[ubg, ghi]
    eqs = ca.Function(f"block_{sc.name}", [Y, D, W], [ca.sum2(q), R, g], ["Y", "D", "W"],
                      ["J", "R", "g"])
    g0 = np.r_[start[:2], (start[2:4] if problem.design_damping else w0[:2]), w0[2]]
    X0, _ = rollout(step, np.zeros(m.nx), np.tile(g0, (N, 1)), loads)
    X0 = np.where(np.isfinite(X0), X0, 0.0)
    y0 = np.r_[X0[1:].ravel(), np.zeros(nY - nS)]
    lbx = np.r_[np.full(nS, -np.inf), np.tile(-dev, N) if sched else np.zeros(0)]
    ubx = np.r_[np.full(nS, np.inf), np.tile(dev, N) if sched else np.zeros(0)]
    return TrajectoryBlock(scenario=sc, n=nY, lbx=lbx, ubx=ubx, y0=y0, lbg=lbg, ubg=ubg,
                           groups=groups, equations=eqs, times=np.r_[t0, t_end],
                           deviations=ca.Function("deviations", [Y], [Dl]))
