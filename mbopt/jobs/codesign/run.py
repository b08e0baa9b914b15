"""Co-design of model A: constant leg stiffnesses optimised with a stability certificate.

The problem (:class:`mbopt.jobs.codesign.scenario.CodesignProblem`) is::

    minimise   int_0^T ||F_w - M1 a||^2 + rho ||F_psi - K3 b||^2 dt + J_s(alpha3, alpha4)
    over       alpha3, alpha4 (design variables, constant in time)
    subject to model A (eq 4.8) from rest, alpha_lo <= alpha <= alpha_hi,
               P(D) solves A(D)^T P + P A(D) + 2 sigma P = -I,  P(D) > 0,
               trace P(D) <= 1 / (2 delta),

with ``J_s = rho_s (alpha3^2 + alpha4^2)`` (or ``rho_s (alpha3 + alpha4)``). The
trajectory is transcribed by Radau collocation on the generic layer
(:class:`mbopt.ocp.collocation.Collocation` with
:class:`mbopt.ocp.design.DesignVariables`). The certificate adds no NLP variables:
``P(D)`` is a CasADi expression of the design, the solution of the Lyapunov equation
(a linear system in the ``n(n+1)/2`` entries of ``P``,
:func:`mbopt.jobs.codesign.nlp.lyapunov_solution`); ``P > 0`` is imposed as positive
``L D L^T`` pivots (Sylvester's test) and the trace bound as
``1 / (2 delta trace P) >= 1``, which is about linear in the spectral abscissa near
the boundary (``trace P`` grows like ``1 / (-Re lambda - sigma)``). It is written
for ``T^-1 A T`` with a constant diagonal ``T`` (the balancing of ``A`` at the start
design), which keeps ``P`` well conditioned and changes no eigenvalue. (An earlier
formulation carried the Cholesky factor of ``P`` as NLP variables with the Lyapunov
equation as bilinear equality constraints: the same feasible set in ``D``, but Ipopt
ended ``Maximum_Iterations_Exceeded`` at margin 2.8 on ``valley.toml``'s short
horizon; this one converges there in 27 iterations.)

By Lyapunov's theorem ``P(D) > 0`` holds exactly when ``A + sigma I`` is Hurwitz. An
eigenvector ``v`` of ``A`` gives ``2 (Re lambda + sigma) v* P v = -|v|^2``, and with
``v* P v <= trace(P) |v|^2 <= |v|^2 / (2 delta)`` it forces
``Re lambda <= -sigma - delta``: a feasible point certifies a spectral abscissa at most
``-(sigma + delta)``, ``delta`` = :data:`CERTIFICATE_SLACK`. Without the trace bound
the certified set is open (``P`` grows without bound as the margin becomes active)
and Ipopt cannot converge to a design on its boundary. After the solve the
eigenvalues of the returned design are computed again with numpy, independently of
the certificate.

The baseline is the best of the chapter-4 grid (alpha3 in {1, 10, 100}, alpha4 in
{0, 20, 50}, projected onto the bounds, meeting the margin) evaluated by simulation
with :func:`mbopt.sim.simulate`; the NLP starts from it (or, if no grid design meets
the margin, from the most stable point of a 9 x 9 grid over the bounds), and the
reported costs are simulated, not the NLP's.

The NLP is built once (:class:`mbopt.jobs.codesign.nlp.CodesignNlp`), with the damping
``alpha_w, alpha_psi``, ``omega_star``, the margin ``sigma`` and the weights of
tracking and stiffness as its parameters and a bound on the stiffness measure as its
last constraint: :func:`pareto_front` re-solves it warm-started for the
epsilon-constraint sweep, and the multipliers of the solution give the sensitivities
of the optimal cost.

Extensions (fields of the problem, all off by default): the damping as design
variables too (``design_damping``), several scenarios sharing the design with a
weighted-sum or worst-case aggregate (``scenarios``, ``aggregate``), the exact
interval map instead of collocation (``transcription = "exact"``), and
piecewise-constant deviations around the designed gains (``schedule``).
"""

from __future__ import annotations

import logging
import time
from dataclasses import replace
from typing import Any

import casadi as ca
import numpy as np

from mbopt.errors import SolverError
from mbopt.jobs.codesign.blocks import design_names
from mbopt.jobs.codesign.costs import (
    aggregate_cost,
    scenario_costs,
    simulated_cost,
    simulated_schedule_cost,
)
from mbopt.jobs.codesign.grid import feasible, grid_best, spectral_abscissa, start_design
from mbopt.jobs.codesign.memory import check_memory
from mbopt.jobs.codesign.mesh import codesign_mesh
from mbopt.jobs.codesign.nlp import (
    CERTIFICATE_SLACK,
    CodesignNlp,
    lyapunov_residual,
    measure,
    tril,
)
from mbopt.jobs.codesign.result import CodesignResult
from mbopt.jobs.codesign.scenario import CodesignProblem
from mbopt.ocp.design import DesignVariables
from mbopt.ocp.nlp import expand_if_possible
from mbopt.ocp.parameters import Parameters
from mbopt.ocp.problem import OptimalControlProblem

__all__ = ["CERTIFICATE_SLACK", "as_ocp", "codesign_mesh", "lyapunov_residual",
           "pareto_front", "simulated_cost", "simulated_schedule_cost", "solve_codesign"]

log = logging.getLogger(__name__)

#: The NLP of :func:`pareto_front` (the name earlier versions used).
_Nlp = CodesignNlp
_tril = tril


def _system_matrix(problem: CodesignProblem, *, damping: bool = False) -> ca.Function:
    """``(alpha3, alpha4[, (alpha_w, alpha_psi)]) -> A(p)`` (A is affine in the gains)."""
    m = problem.model
    x, u, d = ca.SX.sym("x", m.nx), ca.SX.sym("u", m.nq), ca.SX.sym("d", 2)
    w = ca.SX.sym("w", 2)
    p = ca.vertcat(d, w if damping else ca.vertcat(problem.alpha_w, problem.alpha_psi),
                   problem.omega_star)
    A = ca.jacobian(m.dynamics(x, u, p), x)
    A = ca.substitute(A, ca.vertcat(x, u), ca.DM.zeros(m.nx + m.nq))
    return ca.Function("A_of_design", [d, w] if damping else [d], [A])


def as_ocp(problem: CodesignProblem) -> OptimalControlProblem:
    """The co-design trajectory problem on the generic layer (without the certificate).

    Parameters
    ----------
    problem : CodesignProblem
        The problem.

    Returns
    -------
    OptimalControlProblem
        State: model A's; one dummy control fixed to 0; design variables
        ``alpha3, alpha4`` with the stiffness cost; parameters ``alpha_w, alpha_psi``
        (the damping, changeable between solves); the profile's load enters through
        :meth:`ShapeTrackingModel.input_function` of time.
    """
    m = problem.model
    x, a, t = ca.MX.sym("x", m.nx), ca.MX.sym("u", 1), ca.MX.sym("t")
    d = ca.MX.sym("d", 4)
    u = m.input_function(problem.profile)(t)
    p = ca.vertcat(d, problem.omega_star)
    M1, K3 = ca.DM(m.matrices.M1), ca.DM(m.matrices.K3)
    nw, nq = m.nw, m.nq
    cost = (ca.sumsqr(u[:nw] - ca.mtimes(M1, x[:nw]))
            + problem.weight_psi * ca.sumsqr(u[nw:nq] - ca.mtimes(K3, x[nw:nq])))
    f = expand_if_possible(ca.Function("model_a", [x, a, t, d], [m.dynamics(x, u, p)]))
    lf = expand_if_possible(ca.Function("tracking", [x, a, t, d], [cost]))
    ds = ca.SX.sym("d", 2)
    rho = problem.weight_stiffness
    js = rho * (ds[0] + ds[1]) if problem.stiffness_cost == "linear" else rho * ca.sumsqr(ds)
    design = DesignVariables(names=["alpha3", "alpha4"],
                             lower=[problem.alpha3_bounds[0], problem.alpha4_bounds[0]],
                             upper=[problem.alpha3_bounds[1], problem.alpha4_bounds[1]],
                             cost=ca.Function("stiffness", [ds], [js]))
    return OptimalControlProblem(dynamics=f, running_cost=lf,
                                 mesh=codesign_mesh(problem),
                                 x0=np.zeros(m.nx), u_lower=[0.0], u_upper=[0.0],
                                 design=design, name="codesign",
                                 parameters=Parameters(names=["alpha_w", "alpha_psi"],
                                                       values=[problem.alpha_w,
                                                               problem.alpha_psi]))


def _sensitivity(problem: CodesignProblem, sol: dict[str, Any], nlp: CodesignNlp
                 ) -> dict[str, Any]:
    """Derivatives of the optimal NLP cost from the solution's multipliers.

    CasADi's Lagrangian is ``f + lam_x^T x + lam_g^T g``: a bound ``b`` active on
    ``x_i`` moves the optimum by ``d f*/d b = -lam_x[i]`` and a parameter by
    ``d f*/d p = -lam_p``; the parameters are ``(alpha_w, alpha_psi, omega_star, sigma,
    w_track, rho_s)`` (:data:`mbopt.jobs.codesign.nlp.NLP_PARAMETERS`), so
    ``d f*/d rho_s = -lam_p[5]`` (the stiffness measure at the optimum). With
    ``design_damping`` the fixed-damping parameters do not enter and their entries
    are 0.
    """
    i0, nd = nlp.i_design, nlp.nd
    lam = sol["lam_x"][i0:i0 + nd]
    d = sol["full_design"]
    bounds: dict[str, float] = {}
    for k, name in enumerate(design_names(problem)):
        lo, hi = getattr(problem, f"{name}_bounds")
        tol = 1e-3 * max(hi - lo, 1e-12)
        if lam[k] > 0 and abs(d[k] - hi) <= tol:
            bounds[f"{name}_upper"] = float(-lam[k])
        elif lam[k] < 0 and abs(d[k] - lo) <= tol:
            bounds[f"{name}_lower"] = float(-lam[k])
    lp = -sol["lam_p"]
    out: dict[str, Any] = {"bounds": bounds, "alpha_w": float(lp[0]),
                           "alpha_psi": float(lp[1]), "weight_stiffness": float(lp[5]),
                           "omega_star": float(lp[2])}
    if problem.margin is not None:
        out["margin"] = float(lp[3])
    return out


def _evaluate(problem: CodesignProblem, nlp: CodesignNlp, sol: dict[str, Any]
              ) -> tuple[list[dict[str, Any]], dict[str, Any] | None]:
    """Each scenario's simulated costs at the solution, and the schedule summary."""
    d = sol["full_design"]
    aw, ap = (float(d[2]), float(d[3])) if problem.design_damping else (
        problem.alpha_w, problem.alpha_psi)
    base = problem.gains(float(d[0]), float(d[1]), aw, ap)
    rows, sched_rows = [], []
    for i, (sc, b) in enumerate(zip(nlp.scenarios, nlp.blocks, strict=True)):
        if problem.schedule is not None:
            dev = np.asarray(sol["deviations"][i]).reshape(2, -1).T
            # Ipopt relaxes bounds by 1e-8 relative: project the deviations back
            lim = np.array([problem.schedule.alpha3_deviation,
                            problem.schedule.alpha4_deviation])
            dev = np.clip(dev, -lim, lim)
            g = np.tile(base, (dev.shape[0], 1))
            g[:, :2] += dev
            tc = simulated_schedule_cost(problem, sc, b.times, g)
            sched_rows.append({"name": sc.name, "t": b.times.tolist(),
                               "delta3": dev[:, 0].tolist(), "delta4": dev[:, 1].tolist()})
        else:
            tc = simulated_cost(problem, float(d[0]), float(d[1]), alpha_w=aw,
                                alpha_psi=ap, profile=sc.profile, t_end=sc.t_end)
        rs = float(sol["scenario_schedule"][i])
        rows.append({"name": sc.name, "weight": sc.weight, "tracking_cost": tc,
                     "nlp_tracking_cost": float(sol["scenario_tracking"][i]),
                     "schedule_cost": rs, "cost": tc + rs})
    sched = None
    if problem.schedule is not None:
        s = problem.schedule
        sched = {"alpha3_deviation": s.alpha3_deviation,
                 "alpha4_deviation": s.alpha4_deviation, "weight": s.weight,
                 "scenarios": sched_rows}
    return rows, sched


def solve_codesign(problem: CodesignProblem, *, max_iter: int = 300,
                   pareto: int = 0) -> CodesignResult:
    """Co-design the leg stiffnesses, warm-started from the best grid design.

    Parameters
    ----------
    problem : CodesignProblem
        The problem.
    max_iter : int
        Ipopt iteration limit.
    pareto : int
        Points of the epsilon-constraint front (tracking cost against the stiffness
        measure), ``0`` for none; see :func:`pareto_front`.

    Returns
    -------
    CodesignResult
        The design, its simulated costs, its eigenvalues, the grid's best, the
        sensitivities of the optimal NLP cost (``sensitivity``: each active design
        bound, ``alpha_w``, ``alpha_psi``, ``omega_star``, ``margin`` (with the
        certificate) and ``weight_stiffness``, from the solution's multipliers
        ``lam_x`` and ``lam_p``) and, if asked for, the Pareto front.

    Raises
    ------
    ConfigError
        If the NLP's estimated memory exceeds the available memory
        (:func:`mbopt.jobs.codesign.memory.check_memory`).
    SolverError
        If no grid design is feasible to start from, if Ipopt fails (status and the
        constraint group with the largest violation), or if the returned design
        violates the margin when checked with numpy.
    """
    t_start = time.perf_counter()
    check_memory(problem)  # before any NLP is built: refuse what cannot fit
    grid_pb = problem
    if problem.design_damping:
        # the grid and the start use the given damping, projected onto its bounds
        grid_pb = replace(problem,
                          alpha_w=float(np.clip(problem.alpha_w, *problem.alpha_w_bounds)),
                          alpha_psi=float(np.clip(problem.alpha_psi,
                                                  *problem.alpha_psi_bounds)))
    gb = grid_best(grid_pb)
    g3, g4 = start_design(grid_pb, gb)
    c0 = gb["cost"] if gb is not None else aggregate_cost(
        grid_pb, scenario_costs(grid_pb, [g3, g4])) + problem.stiffness(g3, g4)
    start = [g3, g4] + ([grid_pb.alpha_w, grid_pb.alpha_psi] if problem.design_damping
                        else [])
    nlp = CodesignNlp(grid_pb, start, c0, max_iter=max_iter)
    sol = nlp.solve(1.0, problem.weight_stiffness)
    d = sol["full_design"]
    a3, a4 = sol["design"]
    aw, ap = (float(d[2]), float(d[3])) if problem.design_damping else (
        problem.alpha_w, problem.alpha_psi)
    ev = problem.model.eigenvalues(problem.gains(a3, a4, aw, ap))
    sa = float(ev[0].real)
    if problem.margin is not None and sa > -problem.margin + 1e-6 * max(1.0, problem.margin):
        raise SolverError(f"the returned design alpha3={a3:g}, alpha4={a4:g} has spectral "
                          f"abscissa {sa:.3g} > -{problem.margin:g}: stability certificate "
                          "constraints not met", status="certificate_failed")
    rows, sched = _evaluate(grid_pb, nlp, sol)
    single = len(rows) == 1 and problem.schedule is None
    tc = rows[0]["tracking_cost"] if single else aggregate_cost(
        problem, [r["tracking_cost"] for r in rows])
    agg = aggregate_cost(problem, [r["cost"] for r in rows])
    sens = _sensitivity(problem, sol, nlp)
    front = pareto_front(nlp, pareto) if pareto else None
    return CodesignResult(alpha3=a3, alpha4=a4, tracking_cost=tc,
                          stiffness_cost=problem.stiffness(a3, a4),
                          nlp_tracking_cost=sol["tracking"],
                          spectral_abscissa=sa, eigenvalues=ev, margin=problem.margin,
                          grid_best=gb, status=sol["status"],
                          iterations=sol["iterations"],
                          wall_s=time.perf_counter() - t_start, sensitivity=sens,
                          pareto=front, alpha_w=aw, alpha_psi=ap,
                          damping_cost=problem.damping_cost(aw, ap),
                          design_damping=problem.design_damping,
                          aggregate=problem.aggregate, aggregate_cost=agg,
                          scenarios=rows, transcription=problem.transcription,
                          schedule=sched)


def pareto_front(nlp: CodesignNlp, k: int) -> list[dict[str, Any]]:
    """Epsilon-constraint front: minimal tracking cost for K bounds on stiffness.

    The ends are the tracking-only optimum (``S_hi``) and the least stiff design of a
    41 x 41 grid over the bounds that meets the margin (``S_lo``, checked with numpy:
    a stiffness-only solve ends on the margin, where Ipopt may stall); the K bounds are
    spaced evenly from ``S_hi`` down to ``S_lo``, each solve warm-started (primal and
    dual) from the previous one.

    Parameters
    ----------
    nlp : CodesignNlp
        The built NLP.
    k : int
        Number of points (at least 2).

    Returns
    -------
    list of dict
        By increasing stiffness: ``stiffness`` (``S``), ``stiffness_cost``
        (``rho_s S``), ``tracking_cost`` (simulated, aggregated over the scenarios),
        ``nlp_tracking_cost``, ``design``, ``spectral_abscissa``, ``bound``.
    """
    pb = nlp.problem
    k = max(int(k), 2)
    hi = nlp.solve(1.0, 0.0)
    s_hi = measure(pb, *hi["design"])
    cands = [measure(pb, a3, a4) for a3 in np.linspace(*pb.alpha3_bounds, 41)
             for a4 in np.linspace(*pb.alpha4_bounds, 41)
             if feasible(pb, spectral_abscissa(pb, a3, a4))]
    s_lo = min(min(cands, default=s_hi), s_hi)
    pts = []
    warm = hi
    for eps in np.linspace(s_hi, s_lo, k):
        sol = hi if eps == s_hi else nlp.solve(1.0, 0.0, float(eps), warm=warm)
        warm = sol
        a3, a4 = sol["design"]
        d = sol["full_design"]
        design = {"alpha3": a3, "alpha4": a4}
        if pb.design_damping:
            design.update(alpha_w=float(d[2]), alpha_psi=float(d[3]))
        sa = spectral_abscissa(pb, a3, a4, alpha_w=design.get("alpha_w"),
                               alpha_psi=design.get("alpha_psi"))
        pts.append({"bound": float(eps), "stiffness": measure(pb, a3, a4),
                    "stiffness_cost": pb.stiffness(a3, a4),
                    "tracking_cost": aggregate_cost(pb, scenario_costs(pb, list(
                        design.values()))),
                    "nlp_tracking_cost": sol["tracking"],
                    "design": design, "spectral_abscissa": sa})
    return pts[::-1]
