"""The co-design NLP: scenarios sharing one design, the certificate, built once.

Variables: every scenario's trajectory (:mod:`mbopt.jobs.codesign.blocks`, Radau
collocation or exact multiple shooting), the design ``D`` (``alpha3, alpha4`` and,
with ``design_damping``, ``alpha_w, alpha_psi``), the epigraph variable of the
worst case (:func:`mbopt.ocp.multi.aggregate`); the certificate is an expression of
the design (:func:`lyapunov_solution`, :func:`ldl_pivots`), no variables. Parameters
``p = (alpha_w, alpha_psi, omega_star, sigma, w_track, w_stiff)``: the fixed damping,
the damping frequency, the margin and the weights, so that re-solves (Pareto sweep,
finite differences) reuse the built solver and the multipliers ``lam_p`` give the
sensitivities of the optimum to each. The objective is::

    w_track * A_i(J_i + R_i) + w_stiff * S(alpha3, alpha4) + rho_d * S(alpha_w, alpha_psi)

with ``A`` the weighted sum or the weighted maximum over the scenarios, ``J_i`` the
tracking cost, ``R_i`` the schedule cost; the last constraint is ``S <= eps`` (the
epsilon-constraint of the Pareto sweep, ``eps = inf`` by default).
"""

from __future__ import annotations

import logging
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from mbopt.errors import SolverError
from mbopt.jobs.codesign.blocks import (
    PARAMETER_NAMES,
    TrajectoryBlock,
    collocation_block,
    design_bounds,
    design_names,
    exact_block,
    gains_expr,
)
from mbopt.jobs.codesign.scenario import CodesignProblem
from mbopt.ocp.ipopt import IPOPT_SUCCESS, Ipopt, make_nlpsol, run_nlpsol
from mbopt.ocp.multi import aggregate

__all__ = ["CERTIFICATE_SLACK", "NLP_PARAMETERS", "CodesignNlp", "ldl_pivots",
           "lyapunov_residual", "lyapunov_solution", "measure", "tril"]

log = logging.getLogger(__name__)

#: ``delta``: the certificate's bound ``trace P <= 1 / (2 delta)`` costs this much margin.
CERTIFICATE_SLACK = 1e-3
#: The NLP's parameters ``p``, in order.
NLP_PARAMETERS = (*PARAMETER_NAMES, "margin", "w_track", "w_stiff")


def tril(n: int) -> list[tuple[int, int]]:
    """Indices of the lower triangle of an ``n x n`` matrix, row by row.

    Parameters
    ----------
    n : int
        Size.

    Returns
    -------
    list of (int, int)
        ``(i, j)`` with ``j <= i``.
    """
    return [(i, j) for i in range(n) for j in range(i + 1)]


def lyapunov_residual(A: Any, L: Any, sigma: Any, M: Any = None) -> Any:
    """Upper triangle of ``A^T P + P A + 2 sigma P + Q`` with ``P = L L^T``.

    Parameters
    ----------
    A : casadi.MX, casadi.SX or ndarray
        System matrix ``(n, n)``.
    L : same kind
        Lower-triangular factor of ``P`` ``(n, n)``.
    sigma : float or casadi symbol
        Margin.
    M : same kind, optional
        Lower-triangular factor of ``Q = M M^T`` (default ``Q = I``).

    Returns
    -------
    same kind
        The ``n(n+1)/2`` residuals (zero for a certificate).
    """
    P = L @ L.T
    R = A.T @ P + P @ A + 2.0 * sigma * P
    n = R.shape[0]
    if M is None:
        vals = [R[j, i] + (1.0 if i == j else 0.0) for i, j in tril(n)]
    else:
        Q = M @ M.T
        vals = [R[j, i] + Q[j, i] for i, j in tril(n)]
    if isinstance(R, np.ndarray):
        return np.array(vals)
    return ca.vertcat(*vals)


def _lyapunov_operator(n: int) -> ca.Function:
    """``As -> K`` with ``K vech(P) = vech(As^T P + P As)`` (exact: the map is linear)."""
    As = ca.SX.sym("As", n, n)
    idx = tril(n)
    pv = ca.SX.sym("p", len(idx))
    P = ca.SX(n, n)
    for kk, (i, j) in enumerate(idx):
        P[i, j] = pv[kk]
        P[j, i] = pv[kk]
    R = As.T @ P + P @ As
    r = ca.vertcat(*[R[i, j] for i, j in idx])
    return ca.Function("lyapunov_operator", [As], [ca.jacobian(r, pv)])


def _ldl_pivots(n: int) -> ca.Function:
    """``P -> d``: the pivots of ``P = L D L^T`` without pivoting (Sylvester's test:
    a symmetric ``P`` is positive definite iff every pivot is positive)."""
    P = ca.SX.sym("P", n, n)
    M = [[P[i, j] for j in range(n)] for i in range(n)]
    d = []
    for kk in range(n):
        d.append(M[kk][kk])
        for i in range(kk + 1, n):
            f = M[i][kk] / M[kk][kk]
            for j in range(kk + 1, n):
                M[i][j] = M[i][j] - f * M[kk][j]
    return ca.Function("ldl_pivots", [P], [ca.vertcat(*d)])


def lyapunov_solution(As: Any) -> Any:
    """The symmetric ``P`` with ``As^T P + P As = -I``, as a CasADi expression.

    Parameters
    ----------
    As : casadi.MX
        ``(n, n)`` matrix (``A + sigma I``).

    Returns
    -------
    casadi.MX
        ``P`` ``(n, n)``; unique when no two eigenvalues of ``As`` sum to zero.
    """
    n = As.shape[0]
    idx = tril(n)
    rhs = np.array([-1.0 if i == j else 0.0 for i, j in idx])
    pv = ca.solve(_lyapunov_operator(n)(As), ca.DM(rhs))
    rows = []
    pos = {ij: kk for kk, ij in enumerate(idx)}
    for i in range(n):
        rows.append(ca.horzcat(*[pv[pos[(max(i, j), min(i, j))]] for j in range(n)]))
    return ca.vertcat(*rows)


def ldl_pivots(P: Any) -> Any:
    """The ``n`` pivots of ``P = L D L^T`` (all positive iff ``P`` is positive definite).

    Parameters
    ----------
    P : casadi.MX
        Symmetric ``(n, n)`` matrix.

    Returns
    -------
    casadi.MX
        ``(n, 1)`` pivots.
    """
    return _ldl_pivots(P.shape[0])(P)


def measure(problem: CodesignProblem, a: Any, b: Any) -> Any:
    """The unweighted cost measure of a pair: ``a + b`` (linear) or ``a^2 + b^2``.

    Parameters
    ----------
    problem : CodesignProblem
        The problem (``stiffness_cost``).
    a, b : float or casadi symbol
        The pair.

    Returns
    -------
    float or casadi symbol
        ``S``.
    """
    return (a + b) if problem.stiffness_cost == "linear" else a**2 + b**2


class CodesignNlp:
    """The co-design NLP built once, solved for several weights, bounds and parameters.

    Parameters
    ----------
    problem : CodesignProblem
        The problem.
    start : array_like
        Start design (:func:`mbopt.jobs.codesign.blocks.design_names` order); it must
        meet the margin (the certificate's start is its Lyapunov factor).
    c0 : float
        Cost scale (the start's cost): Ipopt's objective is scaled by ``1 / c0``.
    max_iter : int
        Ipopt iteration limit.

    Attributes
    ----------
    blocks : list of TrajectoryBlock
        One per scenario.
    nd : int
        Number of design variables.
    i_design : int
        Index of the first design variable in the NLP's variables.
    nz : int
        ``i_design + nd`` (kept for callers that index the design from the end).
    """

    def __init__(self, problem: CodesignProblem, start: Any, c0: float, *,
                 max_iter: int) -> None:
        self.problem = problem
        start = np.asarray(start, dtype=float).ravel()
        m = problem.model
        names = design_names(problem)
        nd = self.nd = len(names)
        self.scenarios = problem.all_scenarios()
        self.w0 = np.array([problem.alpha_w, problem.alpha_psi, problem.omega_star,
                            problem.margin if problem.margin is not None else 0.0])
        build = exact_block if problem.transcription == "exact" else collocation_block
        self.blocks: list[TrajectoryBlock] = [build(problem, sc, start, self.w0[:3])
                                              for sc in self.scenarios]
        D = ca.MX.sym("D", nd)
        P = ca.MX.sym("p", len(NLP_PARAMETERS))
        W3, sigma, w_track, w_stiff = P[0:3], P[3], P[4], P[5]
        ys, gs, Js, Rs = [], [], [], []
        lbx, ubx, lbg, ubg = [], [], [], []
        groups: dict[str, slice] = {}
        k = 0
        for i, b in enumerate(self.blocks):
            Y = ca.MX.sym(f"Y{i}", b.n)
            J, R, g = b.equations(Y, D, W3)
            ys.append(Y)
            Js.append(J)
            Rs.append(R)
            gs.append(g)
            lbx.append(b.lbx)
            ubx.append(b.ubx)
            lbg.append(b.lbg)
            ubg.append(b.ubg)
            prefix = "" if len(self.blocks) == 1 else f"scenario {b.scenario.name}: "
            for gname, s in b.groups.items():
                groups[prefix + gname] = slice(k + s.start, k + s.stop)
            k += b.lbg.size
        self.i_design = sum(b.n for b in self.blocks)
        self.nz = self.i_design + nd
        lo, hi = design_bounds(problem)
        weights = [sc.weight for sc in self.scenarios]
        agg = aggregate([J + R for J, R in zip(Js, Rs, strict=True)], weights,
                        problem.aggregate)
        z = ca.vertcat(*ys, D, agg.variables)
        z0 = [*(b.y0 for b in self.blocks), start]
        lbx += [lo, agg.lbx]
        ubx += [hi, agg.ubx]
        if agg.constraints.shape[0]:
            gs.append(agg.constraints)
            lbg.append(agg.lbg)
            ubg.append(agg.ubg)
            groups["worst-case epigraph"] = slice(k, k + len(weights))
            k += len(weights)
        self.evaluate = ca.Function("codesign_costs", [ca.vertcat(*ys, D), P],
                                    [ca.vertcat(*Js), ca.vertcat(*Rs)])
        if agg.variables.shape[0]:
            jv, rv = self.evaluate(np.concatenate(z0), np.r_[self.w0, 1.0, 0.0])
            z0.append(np.array([float(np.max(np.asarray(weights) *
                                             np.asarray(jv + rv).ravel()))]))
        n = m.nx
        if problem.margin is not None:
            # a constant diagonal similarity (balancing at the start design) keeps P well
            # conditioned; eigenvalues, hence the certificate, are unchanged
            g0 = np.r_[start[:2], start[2:4] if problem.design_damping else self.w0[:2],
                       self.w0[2]]
            A0 = m.state_space(g0)[0]
            _, tb = scipy.linalg.matrix_balance(A0, permute=False)
            tv = np.diag(tb)
            Tm, Ti = ca.DM(np.diag(tv)), ca.DM(np.diag(1.0 / tv))
            A = Ti @ m.jacobian_function(gains_expr(problem, D, W3))[0] @ Tm
            # P(D) solves (A + sigma I)^T P + P (A + sigma I) = -I (a linear solve, no
            # NLP variables); it is positive definite (every LDL^T pivot > 0) exactly
            # when A + sigma I is Hurwitz, and trace P <= 1 / (2 slack) keeps the
            # feasible set closed at the price of certifying sigma + slack. The bound
            # is written as 1 / (2 slack trace P) >= 1: trace P grows like
            # 1 / (-Re lambda - sigma) towards the boundary, its reciprocal is about
            # linear in the spectral abscissa there (and changes sign across it)
            P_ = lyapunov_solution(A + sigma * ca.DM.eye(n))
            gs.append(ca.vertcat(ldl_pivots(P_),
                                 1.0 / (2.0 * CERTIFICATE_SLACK * ca.trace(P_))))
            groups["stability certificate"] = slice(k, k + n + 1)
            k += n + 1
            lbg.append(np.r_[np.zeros(n), 1.0])
            ubg.append(np.full(n + 1, np.inf))
        S = measure(problem, D[0], D[1])
        f = w_track * agg.objective + w_stiff * S
        if problem.design_damping:
            f = f + problem.weight_damping * measure(problem, D[2], D[3])
        gs.append(S)
        groups["stiffness bound"] = slice(k, k + 1)
        self.lbg = np.concatenate([*lbg, [-np.inf]])
        self.ubg = np.concatenate([*ubg, [np.inf]])
        self.lbx, self.ubx = np.concatenate(lbx), np.concatenate(ubx)
        self.groups, self.z0 = groups, np.concatenate(z0)
        self.design_lower, self.design_upper = lo, hi
        opts = Ipopt(max_iter=max_iter, tol=1e-10,
                     objective_scale=1.0 / max(c0, 1e-12)).options()
        # a warm start from a feasible design: a small initial barrier parameter keeps
        # the first steps from leaving the certified region far behind
        opts["ipopt.mu_init"] = 1e-4
        opts["ipopt.theta_max_fact"] = 10.0
        self.solver = make_nlpsol("codesign", {"x": z, "f": f, "g": ca.vertcat(*gs),
                                               "p": P}, opts)

    def parameters(self, w_track: float, w_stiff: float, *, margin: float | None = None,
                   omega_star: float | None = None, alpha_w: float | None = None,
                   alpha_psi: float | None = None) -> NDArray[np.float64]:
        """The NLP's parameter vector.

        Parameters
        ----------
        w_track, w_stiff : float
            Weights.
        margin, omega_star, alpha_w, alpha_psi : float, optional
            Overrides of the problem's values.

        Returns
        -------
        ndarray
            In the order :data:`NLP_PARAMETERS`.
        """
        w = self.w0.copy()
        for i, v in enumerate((alpha_w, alpha_psi, omega_star, margin)):
            if v is not None:
                w[i] = v
        return np.r_[w, w_track, w_stiff]

    def solve(self, w_track: float, w_stiff: float, eps: float = np.inf,
              warm: dict[str, Any] | None = None, **overrides: float | None
              ) -> dict[str, Any]:
        """Solve for the weights and the stiffness bound, optionally warm-started.

        Parameters
        ----------
        w_track, w_stiff : float
            Weights of the aggregate cost and of the stiffness measure.
        eps : float
            Bound on the stiffness measure.
        warm : dict, optional
            A previous :meth:`solve` output (primal and dual start).
        **overrides : float
            ``margin``, ``omega_star``, ``alpha_w``, ``alpha_psi`` (see
            :meth:`parameters`).

        Returns
        -------
        dict
            ``x, f, g, lam_x, lam_g, lam_p`` (ndarrays), ``status``, ``iterations``,
            ``design`` (``(alpha3, alpha4)``, clipped to the bounds), ``full_design``
            (every design variable), ``tracking`` (the NLP's aggregate of tracking plus
            schedule costs), ``scenario_tracking``, ``scenario_schedule``.

        Raises
        ------
        SolverError
            If Ipopt fails (status and the worst constraint group).
        """
        ubg = self.ubg.copy()
        ubg[-1] = eps
        p = self.parameters(w_track, w_stiff, **overrides)
        args: dict[str, Any] = {"x0": self.z0, "lbx": self.lbx, "ubx": self.ubx,
                                "lbg": self.lbg, "ubg": ubg, "p": p}
        if warm is not None:
            args.update(x0=warm["x"], lam_x0=warm["lam_x"], lam_g0=warm["lam_g"])
        sol, st, status, _ = run_nlpsol(self.solver, **args)
        gv = np.asarray(sol["g"]).ravel()
        viol = np.maximum(np.maximum(self.lbg - gv, gv - ubg), 0.0)
        by_group = {k: float(viol[s].max(initial=0.0)) for k, s in self.groups.items()}
        if status not in IPOPT_SUCCESS:
            worst = max(by_group, key=lambda k: by_group[k])
            raise SolverError(f"codesign failed: {status}; largest violation "
                              f"{by_group[worst]:.2e} in {worst} constraints",
                              status=status)
        out: dict[str, Any] = {k: np.asarray(sol[k]).ravel()
                               for k in ("x", "f", "g", "lam_x", "lam_g", "lam_p")}
        zs = out["x"].copy()
        i0 = self.i_design
        d = np.clip(zs[i0:i0 + self.nd], self.design_lower, self.design_upper)
        zs[i0:i0 + self.nd] = d
        jv, rv = self.evaluate(zs[:self.nz], p)
        jv, rv = np.asarray(jv).ravel(), np.asarray(rv).ravel()
        w = np.array([sc.weight for sc in self.scenarios])
        tot = w * (jv + rv)
        agg = float(tot.sum() if self.problem.aggregate == "sum" else tot.max())
        out.update(status=status, iterations=int(st.get("iter_count", -1)),
                   design=(float(d[0]), float(d[1])), full_design=d,
                   tracking=agg, scenario_tracking=jv, scenario_schedule=rv,
                   deviations=[np.asarray(b.deviations(self._y(zs, i))) for i, b in
                               enumerate(self.blocks)])
        return out

    def _y(self, z: NDArray[np.float64], i: int) -> NDArray[np.float64]:
        k = sum(b.n for b in self.blocks[:i])
        return z[k:k + self.blocks[i].n]
