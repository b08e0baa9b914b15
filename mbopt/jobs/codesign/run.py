"""Co-design of model A: constant leg stiffnesses optimised with a stability certificate.

The problem (:class:`mbopt.jobs.codesign.scenario.CodesignProblem`) is::

    minimise   int_0^T ||F_w - M1 a||^2 + rho ||F_psi - K3 b||^2 dt + J_s(alpha3, alpha4)
    over       alpha3, alpha4 (design variables, constant in time)
    subject to model A (eq 4.8) from rest, alpha_lo <= alpha <= alpha_hi,
               A(p)^T P + P A(p) + 2 sigma P = -I,  P = L L^T,  diag(L) > 0,
               trace P <= 1 / (2 delta),

with ``J_s = rho_s (alpha3^2 + alpha4^2)`` (or ``rho_s (alpha3 + alpha4)``). The
trajectory is transcribed by Radau collocation on the generic layer
(:class:`mbopt.ocp.collocation.Collocation` with
:class:`mbopt.ocp.design.DesignVariables`); the certificate adds the ``n(n+1)/2``
entries of the Cholesky factor ``L`` as NLP variables, the upper triangle of the
Lyapunov equation as equality constraints and the bound on ``trace P``. It is written
for ``T^-1 A T`` with a constant diagonal ``T`` (the balancing of ``A`` at the start
design), which keeps ``P`` well conditioned and changes no eigenvalue.

An eigenvector ``v`` of ``A`` gives ``2 (Re lambda + sigma) v* P v = -|v|^2``; with
``P = L L^T`` positive definite this forces ``Re lambda < -sigma``, and with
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

The NLP is built once (:class:`_Nlp`), with the damping ``alpha_w, alpha_psi`` and the
weights of tracking and stiffness as its parameters and a bound on the stiffness
measure as its last constraint: :func:`pareto_front` re-solves it warm-started for
the epsilon-constraint sweep, and the multipliers of the solution give the
sensitivities of the optimal cost.
"""

from __future__ import annotations

import itertools
import logging
import time
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg
from numpy.typing import NDArray
from scipy.integrate import simpson

from mbopt.errors import SolverError
from mbopt.jobs.codesign.scenario import CodesignProblem
from mbopt.ocp.collocation import Collocation
from mbopt.ocp.design import DesignVariables
from mbopt.ocp.ipopt import Ipopt
from mbopt.ocp.nlp import expand_if_possible
from mbopt.ocp.parameters import Parameters
from mbopt.ocp.problem import OptimalControlProblem, geometric_mesh
from mbopt.sim.simulate import simulate

__all__ = ["CERTIFICATE_SLACK", "GRID_ALPHA3", "GRID_ALPHA4", "CodesignResult", "as_ocp",
           "codesign_mesh", "grid_costs", "grid_designs", "lyapunov_residual", "pareto_front",
           "simulated_cost", "solve_codesign", "spectral_abscissa"]

log = logging.getLogger(__name__)

#: The thesis's grid (Tables 4.2, 4.3).
GRID_ALPHA3 = (1.0, 10.0, 100.0)
GRID_ALPHA4 = (0.0, 20.0, 50.0)
#: ``delta``: the certificate's bound ``trace P <= 1 / (2 delta)`` costs this much margin.
CERTIFICATE_SLACK = 1e-3
_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass(frozen=True)
class CodesignResult:
    """A co-designed pair of leg stiffnesses and the grid's best.

    Parameters
    ----------
    alpha3, alpha4 : float
        The design.
    tracking_cost : float
        Integrated tracking cost of the design, simulated.
    stiffness_cost : float
        Its stiffness cost.
    nlp_tracking_cost : float
        The tracking cost the NLP reports (its transcription).
    spectral_abscissa : float
        Largest real part of the closed-loop eigenvalues (numpy).
    eigenvalues : ndarray
        Those eigenvalues.
    margin : float or None
        The imposed margin (``None``: no certificate).
    grid_best : dict or None
        ``{"design": {...}, "tracking_cost", "cost", "spectral_abscissa"}`` of the best
        grid point that meets the margin (``None`` if none does).
    status : str
        Ipopt's status.
    iterations : int
        Ipopt iterations.
    wall_s : float
        Total time of the run.
    sensitivity : dict
        Derivatives of the optimal NLP cost: ``bounds`` (each active design bound) and
        ``weight_stiffness``; see :func:`solve_codesign`.
    pareto : list of dict or None
        The epsilon-constraint front (:func:`pareto_front`), if asked for.
    """

    alpha3: float
    alpha4: float
    tracking_cost: float
    stiffness_cost: float
    nlp_tracking_cost: float
    spectral_abscissa: float
    eigenvalues: NDArray[np.complex128]
    margin: float | None
    grid_best: dict[str, Any] | None
    status: str
    iterations: int
    wall_s: float
    sensitivity: dict[str, Any] = field(default_factory=dict)
    pareto: list[dict[str, Any]] | None = None

    @property
    def cost(self) -> float:
        """Tracking plus stiffness cost."""
        return self.tracking_cost + self.stiffness_cost

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the ``mbopt codesign --json`` contract).

        Returns
        -------
        dict
            ``design``, ``tracking_cost``, ``stiffness_cost``, ``spectral_abscissa``,
            ``eigenvalues_checked``, ``grid_best``, ``solver_status`` and more.
        """
        return {"design": {"alpha3": self.alpha3, "alpha4": self.alpha4},
                "tracking_cost": self.tracking_cost,
                "stiffness_cost": self.stiffness_cost,
                "cost": self.cost,
                "nlp_tracking_cost": self.nlp_tracking_cost,
                "spectral_abscissa": self.spectral_abscissa,
                "eigenvalues_checked": True,
                "stable": bool(self.spectral_abscissa < 0.0),
                "margin": self.margin,
                "eigenvalues": [[float(z.real), float(z.imag)] for z in self.eigenvalues],
                "grid_best": self.grid_best,
                "sensitivity": self.sensitivity, "pareto": self.pareto,
                "solver_status": self.status, "iterations": self.iterations,
                "wall_s": self.wall_s}


def spectral_abscissa(problem: CodesignProblem, alpha3: float, alpha4: float) -> float:
    """Largest real part of the closed-loop eigenvalues (numpy).

    Parameters
    ----------
    problem : CodesignProblem
        The problem (model and damping).
    alpha3, alpha4 : float
        The design.

    Returns
    -------
    float
        ``max Re lambda(A(p))``.
    """
    return float(problem.model.eigenvalues(problem.gains(alpha3, alpha4))[0].real)


def simulated_cost(problem: CodesignProblem, alpha3: float, alpha4: float, *,
                   steps: int | None = None) -> float:
    """Integrated tracking cost of a constant design, by simulation.

    Parameters
    ----------
    problem : CodesignProblem
        The problem.
    alpha3, alpha4 : float
        The design.
    steps : int, optional
        Even number of output steps (default ``max(2000, 20 * intervals)``): the model
        is simulated with :func:`mbopt.sim.simulate` (exact discretisation) and the
        cost integrated by Simpson's rule.

    Returns
    -------
    float
        The cost (``inf`` when it overflows).
    """
    n = steps if steps is not None else max(2000, 20 * problem.intervals)
    n += n % 2
    m = problem.model
    t = np.linspace(0.0, problem.t_end, n + 1)
    with np.errstate(over="ignore", invalid="ignore"):
        res = simulate(m, problem.profile, t, p=problem.gains(alpha3, alpha4),
                       allow_unstable=True)
        x, u = np.asarray(res.x), np.asarray(res.u)
        nw, nq = m.nw, m.nq
        ew = u[:, :nw] - x[:, :nw] @ np.asarray(m.matrices.M1).T
        c = np.sum(ew**2, axis=1)
        if problem.weight_psi:
            ep = u[:, nw:nq] - x[:, nw:nq] @ np.asarray(m.matrices.K3).T
            c = c + problem.weight_psi * np.sum(ep**2, axis=1)
        val = float(simpson(c, x=t))
    return val if np.isfinite(val) else float("inf")


def grid_costs(problem: CodesignProblem, alpha3: Any, alpha4: Any, *,
               steps: int | None = None) -> NDArray[np.float64]:
    """Simulated total costs (tracking + stiffness) over a grid of designs.

    Parameters
    ----------
    problem : CodesignProblem
        The problem.
    alpha3, alpha4 : array_like
        Grid values of each stiffness.
    steps : int, optional
        Output steps of each simulation (see :func:`simulated_cost`).

    Returns
    -------
    ndarray, shape (len(alpha3), len(alpha4))
        Costs; ``inf`` where the design violates the margin (or is unstable when no
        margin is imposed).
    """
    a3, a4 = np.asarray(alpha3, float).ravel(), np.asarray(alpha4, float).ravel()
    out = np.full((a3.size, a4.size), np.inf)
    sigma = problem.margin if problem.margin is not None else 0.0
    for i, j in itertools.product(range(a3.size), range(a4.size)):
        s = spectral_abscissa(problem, a3[i], a4[j])
        if (s <= -sigma) if problem.margin is not None else (s < 0.0):
            out[i, j] = simulated_cost(problem, a3[i], a4[j], steps=steps) + \
                problem.stiffness(a3[i], a4[j])
    return out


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


def _tril(n: int) -> list[tuple[int, int]]:
    return [(i, j) for i in range(n) for j in range(i + 1)]


def lyapunov_residual(A: Any, L: Any, sigma: float, M: Any = None) -> Any:
    """Upper triangle of ``A^T P + P A + 2 sigma P + Q`` with ``P = L L^T``.

    Parameters
    ----------
    A : casadi.MX, casadi.SX or ndarray
        System matrix ``(n, n)``.
    L : same kind
        Lower-triangular factor of ``P`` ``(n, n)``.
    sigma : float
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
        vals = [R[j, i] + (1.0 if i == j else 0.0) for i, j in _tril(n)]
    else:
        Q = M @ M.T
        vals = [R[j, i] + Q[j, i] for i, j in _tril(n)]
    if isinstance(R, np.ndarray):
        return np.array(vals)
    return ca.vertcat(*vals)


def codesign_mesh(problem: CodesignProblem) -> NDArray[np.float64]:
    """The collocation mesh: steps of ``t_end / intervals``, refined at ``t = 0``.

    The valley step loads the body from rest at ``t = 0``; the fast transient it
    excites (closed-loop eigenvalues with ``|Im| ~ 30``) dominates the tracking cost,
    so the first step is ``min(dt, 0.01)`` and the steps grow by 1.2 up to ``dt``.

    Parameters
    ----------
    problem : CodesignProblem
        The problem.

    Returns
    -------
    ndarray
        Mesh times from 0 to ``t_end``.
    """
    dt = problem.t_end / problem.intervals
    return geometric_mesh(problem.t_end, dt_max=dt, dt_min=min(dt, 0.01), growth=1.2)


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


def _feasible(problem: CodesignProblem, s: float) -> bool:
    return (s <= -problem.margin) if problem.margin is not None else (s < 0.0)


def _grid_best(problem: CodesignProblem) -> dict[str, Any] | None:
    lo3, hi3 = problem.alpha3_bounds
    lo4, hi4 = problem.alpha4_bounds
    pairs = sorted({(float(np.clip(a3, lo3, hi3)), float(np.clip(a4, lo4, hi4)))
                    for a3, a4 in itertools.product(GRID_ALPHA3, GRID_ALPHA4)})
    best: dict[str, Any] | None = None
    for a3, a4 in pairs:
        s = spectral_abscissa(problem, a3, a4)
        if not _feasible(problem, s):
            continue
        tc = simulated_cost(problem, a3, a4)
        total = tc + problem.stiffness(a3, a4)
        if best is None or total < best["cost"]:
            best = {"design": {"alpha3": a3, "alpha4": a4}, "tracking_cost": tc,
                    "cost": total, "spectral_abscissa": s}
    return best


def _start(problem: CodesignProblem, best: dict[str, Any] | None) -> tuple[float, float]:
    """The grid's best, else the most stable point of a 9 x 9 grid over the bounds."""
    if best is not None:
        return best["design"]["alpha3"], best["design"]["alpha4"]
    cands = [(spectral_abscissa(problem, a3, a4), a3, a4)
             for a3 in np.linspace(*problem.alpha3_bounds, 9)
             for a4 in np.linspace(*problem.alpha4_bounds, 9)]
    s, a3, a4 = min(cands)
    if not _feasible(problem, s):
        sigma = problem.margin if problem.margin is not None else 0.0
        raise SolverError(f"no design found inside the bounds with spectral abscissa <= "
                          f"-{sigma:g} (best {s:.3g} at alpha3={a3:g}, alpha4={a4:g}): "
                          "stability certificate constraints infeasible",
                          status="infeasible_margin")
    return float(a3), float(a4)


class _Nlp:
    """The co-design NLP built once, solved for several weights and stiffness bounds.

    Its parameters are ``(w_track, w_stiff)``: the objective is
    ``w_track * tracking + w_stiff * S(alpha)`` with ``S`` the unweighted stiffness
    measure (``alpha3^2 + alpha4^2`` or ``alpha3 + alpha4``); its last constraint is
    ``S(alpha) <= eps`` (``eps = inf`` by default, the epsilon-constraint of the sweep).
    """

    def __init__(self, problem: CodesignProblem, g3: float, g4: float, c0: float, *,
                 max_iter: int) -> None:
        self.problem = problem
        ocp = as_ocp(replace(problem, weight_stiffness=0.0))
        tr = Collocation(degree=problem.degree).transcribe(ocp)
        self.tr = tr
        z, f, g = tr.nlp["x"], tr.nlp["f"], tr.nlp["g"]
        lbx, ubx, lbg, ubg = tr.lbx, tr.ubx, tr.lbg, tr.ubg
        groups = dict(tr.groups)
        m = problem.model
        res0 = simulate(m, problem.profile, ocp.mesh, p=problem.gains(g3, g4))
        z0 = tr.pack(np.asarray(res0.x), np.zeros((ocp.intervals, 1)), [g3, g4])
        self.nz = nz = z.shape[0]
        D = z[nz - 2:]
        W = tr.nlp["p"]
        self.w0 = np.array([problem.alpha_w, problem.alpha_psi])
        n = m.nx
        idx = _tril(n)
        if problem.margin is not None:
            sigma = float(problem.margin)
            nt = len(idx)
            lv = ca.MX.sym("L", nt)
            Lm = ca.MX(n, n)
            for k, (i, j) in enumerate(idx):
                Lm[i, j] = lv[k]
            # a constant diagonal similarity (balancing at the start design) keeps P well
            # conditioned; eigenvalues, hence the certificate, are unchanged
            A0 = np.asarray(_system_matrix(problem)([g3, g4]))
            _, tb = scipy.linalg.matrix_balance(A0, permute=False)
            tv = np.diag(tb)
            Tm, Ti = ca.DM(np.diag(tv)), ca.DM(np.diag(1.0 / tv))
            A = Ti @ _system_matrix(problem, damping=True)(D, W) @ Tm
            # trace P <= 1 / (2 slack): P stays bounded as the margin becomes active (the
            # feasible set is closed) at the price of certifying sigma + slack
            cert = ca.vertcat(lyapunov_residual(A, Lm, sigma), ca.sumsqr(lv))
            k0 = g.shape[0]
            g = ca.vertcat(g, cert)
            groups["stability certificate"] = slice(k0, k0 + nt + 1)
            lbg = np.r_[lbg, np.zeros(nt), -np.inf]
            ubg = np.r_[ubg, np.zeros(nt), 1.0 / (2.0 * CERTIFICATE_SLACK)]
            diag = np.array([i == j for i, j in idx])
            lbx = np.r_[lbx, np.where(diag, 1e-8, -np.inf)]
            ubx = np.r_[ubx, np.full(nt, np.inf)]
            A0 = A0 * (1.0 / tv)[:, None] * tv[None, :]
            P0 = scipy.linalg.solve_continuous_lyapunov((A0 + sigma * np.eye(n)).T,
                                                        -np.eye(n))
            L0 = np.linalg.cholesky(0.5 * (P0 + P0.T))
            z0 = np.r_[z0, [L0[i, j] for i, j in idx]]
            z = ca.vertcat(z, lv)
        S = (D[0] + D[1]) if problem.stiffness_cost == "linear" else ca.sumsqr(D)
        k0 = g.shape[0]
        g = ca.vertcat(g, S)
        groups["stiffness bound"] = slice(k0, k0 + 1)
        self.lbg, self.ubg = np.r_[lbg, -np.inf], np.r_[ubg, np.inf]
        self.lbx, self.ubx, self.groups, self.z0 = lbx, ubx, groups, z0
        w = ca.MX.sym("weights", 2)
        scale = 1.0 / max(c0, 1e-12)
        opts = Ipopt(max_iter=max_iter, tol=1e-10, objective_scale=scale).options()
        # a warm start from a feasible design: a small initial barrier parameter keeps
        # the first steps from leaving the certified region far behind
        opts["ipopt.mu_init"] = 1e-4
        self.solver = ca.nlpsol("codesign", "ipopt",
                                {"x": z, "f": w[0] * f + w[1] * S, "g": g,
                                 "p": ca.vertcat(W, w)},
                                opts)  # type: ignore[arg-type]

    def solve(self, w_track: float, w_stiff: float, eps: float = np.inf,
              warm: dict[str, Any] | None = None) -> dict[str, Any]:
        """Solve for the weights and the stiffness bound, optionally warm-started.

        Parameters
        ----------
        w_track, w_stiff : float
            Weights of the tracking cost and of the stiffness measure.
        eps : float
            Bound on the stiffness measure.
        warm : dict, optional
            A previous :meth:`solve` output (primal and dual start).

        Returns
        -------
        dict
            ``x, f, g, lam_x, lam_g, lam_p`` (ndarrays), ``status``, ``iterations``,
            ``design`` (clipped to the bounds) and ``tracking`` (the NLP's).

        Raises
        ------
        SolverError
            If Ipopt fails (status and the worst constraint group).
        """
        pb = self.problem
        ubg = self.ubg.copy()
        ubg[-1] = eps
        args: dict[str, Any] = {"x0": self.z0, "lbx": self.lbx, "ubx": self.ubx,
                                "lbg": self.lbg, "ubg": ubg,
                                "p": np.r_[self.w0, w_track, w_stiff]}
        if warm is not None:
            args.update(x0=warm["x"], lam_x0=warm["lam_x"], lam_g0=warm["lam_g"])
        sol = self.solver(**args)
        st = self.solver.stats()
        status = str(st.get("return_status", "unknown"))
        gv = np.asarray(sol["g"]).ravel()
        viol = np.maximum(np.maximum(self.lbg - gv, gv - ubg), 0.0)
        by_group = {k: float(viol[s].max(initial=0.0)) for k, s in self.groups.items()}
        if status not in _SUCCESS:
            worst = max(by_group, key=lambda k: by_group[k])
            raise SolverError(f"codesign failed: {status}; largest violation "
                              f"{by_group[worst]:.2e} in {worst} constraints",
                              status=status)
        out: dict[str, Any] = {k: np.asarray(sol[k]).ravel()
                               for k in ("x", "f", "g", "lam_x", "lam_g", "lam_p")}
        zs, nz = out["x"], self.nz
        d = np.clip(zs[nz - 2:nz], [pb.alpha3_bounds[0], pb.alpha4_bounds[0]],
                    [pb.alpha3_bounds[1], pb.alpha4_bounds[1]])
        zq = zs[:nz].copy()
        zq[nz - 2:] = d
        total, _, jd = self.tr.quadratures(zq, self.w0)
        out.update(status=status, iterations=int(st.get("iter_count", -1)),
                   design=(float(d[0]), float(d[1])),
                   tracking=float(total) - float(jd))
        return out


def _measure(problem: CodesignProblem, alpha3: float, alpha4: float) -> float:
    """The unweighted stiffness measure ``S`` (``J_s = rho_s S``)."""
    return (alpha3 + alpha4) if problem.stiffness_cost == "linear" else \
        alpha3**2 + alpha4**2


def _sensitivity(problem: CodesignProblem, sol: dict[str, Any], nz: int) -> dict[str, Any]:
    """Derivatives of the optimal NLP cost from the solution's multipliers.

    CasADi's Lagrangian is ``f + lam_x^T x + lam_g^T g``: a bound ``b`` active on
    ``x_i`` moves the optimum by ``d f*/d b = -lam_x[i]`` and a parameter by
    ``d f*/d p = -lam_p``; the parameters are ``(alpha_w, alpha_psi, w_track, rho_s)``,
    so ``d f*/d rho_s = -lam_p[3]`` (the stiffness measure at the optimum).
    """
    lam = sol["lam_x"][nz - 2:nz]
    d = sol["design"]
    bounds: dict[str, float] = {}
    for k, name in enumerate(("alpha3", "alpha4")):
        lo, hi = getattr(problem, f"{name}_bounds")
        tol = 1e-3 * max(hi - lo, 1e-12)
        if lam[k] > 0 and abs(d[k] - hi) <= tol:
            bounds[f"{name}_upper"] = float(-lam[k])
        elif lam[k] < 0 and abs(d[k] - lo) <= tol:
            bounds[f"{name}_lower"] = float(-lam[k])
    lp = -sol["lam_p"]
    return {"bounds": bounds, "alpha_w": float(lp[0]), "alpha_psi": float(lp[1]),
            "weight_stiffness": float(lp[3])}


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
        bound, ``alpha_w``, ``alpha_psi`` and ``weight_stiffness``, from the solution's
        multipliers ``lam_x`` and ``lam_p``) and, if asked for, the Pareto front.

    Raises
    ------
    SolverError
        If no grid design is feasible to start from, if Ipopt fails (status and the
        constraint group with the largest violation), or if the returned design
        violates the margin when checked with numpy.
    """
    t_start = time.perf_counter()
    gb = _grid_best(problem)
    g3, g4 = _start(problem, gb)
    c0 = gb["cost"] if gb is not None else simulated_cost(problem, g3, g4) + \
        problem.stiffness(g3, g4)
    nlp = _Nlp(problem, g3, g4, c0, max_iter=max_iter)
    sol = nlp.solve(1.0, problem.weight_stiffness)
    a3, a4 = sol["design"]
    m = problem.model
    ev = m.eigenvalues(problem.gains(a3, a4))
    sa = float(ev[0].real)
    if problem.margin is not None and sa > -problem.margin + 1e-6 * max(1.0, problem.margin):
        raise SolverError(f"the returned design alpha3={a3:g}, alpha4={a4:g} has spectral "
                          f"abscissa {sa:.3g} > -{problem.margin:g}: stability certificate "
                          "constraints not met", status="certificate_failed")
    tc = simulated_cost(problem, a3, a4)
    sens = _sensitivity(problem, sol, nlp.nz)
    front = pareto_front(nlp, pareto) if pareto else None
    return CodesignResult(alpha3=a3, alpha4=a4, tracking_cost=tc,
                          stiffness_cost=problem.stiffness(a3, a4),
                          nlp_tracking_cost=sol["tracking"],
                          spectral_abscissa=sa, eigenvalues=ev, margin=problem.margin,
                          grid_best=gb, status=sol["status"],
                          iterations=sol["iterations"],
                          wall_s=time.perf_counter() - t_start, sensitivity=sens,
                          pareto=front)


def pareto_front(nlp: _Nlp, k: int) -> list[dict[str, Any]]:
    """Epsilon-constraint front: minimal tracking cost for K bounds on stiffness.

    The ends are the tracking-only optimum (``S_hi``) and the least stiff design of a
    41 x 41 grid over the bounds that meets the margin (``S_lo``, checked with numpy:
    a stiffness-only solve ends on the margin, where Ipopt may stall); the K bounds are
    spaced evenly from ``S_hi`` down to ``S_lo``, each solve warm-started (primal and
    dual) from the previous one.

    Parameters
    ----------
    nlp : _Nlp
        The built NLP.
    k : int
        Number of points (at least 2).

    Returns
    -------
    list of dict
        By increasing stiffness: ``stiffness`` (``S``), ``stiffness_cost``
        (``rho_s S``), ``tracking_cost`` (simulated), ``nlp_tracking_cost``,
        ``design``, ``spectral_abscissa``, ``bound``.
    """
    pb = nlp.problem
    k = max(int(k), 2)
    hi = nlp.solve(1.0, 0.0)
    s_hi = _measure(pb, *hi["design"])
    cands = [_measure(pb, a3, a4) for a3 in np.linspace(*pb.alpha3_bounds, 41)
             for a4 in np.linspace(*pb.alpha4_bounds, 41)
             if _feasible(pb, spectral_abscissa(pb, a3, a4))]
    s_lo = min(min(cands, default=s_hi), s_hi)
    pts = []
    warm = hi
    for eps in np.linspace(s_hi, s_lo, k):
        sol = hi if eps == s_hi else nlp.solve(1.0, 0.0, float(eps), warm=warm)
        warm = sol
        a3, a4 = sol["design"]
        pts.append({"bound": float(eps), "stiffness": _measure(pb, a3, a4),
                    "stiffness_cost": pb.stiffness(a3, a4),
                    "tracking_cost": simulated_cost(pb, a3, a4),
                    "nlp_tracking_cost": sol["tracking"],
                    "design": {"alpha3": a3, "alpha4": a4},
                    "spectral_abscissa": spectral_abscissa(pb, a3, a4)})
    return pts[::-1]


def grid_designs(problem: CodesignProblem) -> list[dict[str, Any]]:
    """The thesis's nine grid designs (projected onto the bounds), simulated.

    Parameters
    ----------
    problem : CodesignProblem
        The problem.

    Returns
    -------
    list of dict
        ``design``, ``stiffness``, ``tracking_cost`` (``inf`` if unstable),
        ``spectral_abscissa`` and ``feasible`` (meets the margin).
    """
    lo3, hi3 = problem.alpha3_bounds
    lo4, hi4 = problem.alpha4_bounds
    out = []
    for a3, a4 in itertools.product(GRID_ALPHA3, GRID_ALPHA4):
        a3, a4 = float(np.clip(a3, lo3, hi3)), float(np.clip(a4, lo4, hi4))
        s = spectral_abscissa(problem, a3, a4)
        out.append({"design": {"alpha3": a3, "alpha4": a4},
                    "stiffness": _measure(problem, a3, a4),
                    "tracking_cost": simulated_cost(problem, a3, a4) if s < 0 else
                    float("inf"),
                    "spectral_abscissa": s, "feasible": _feasible(problem, s)})
    return out
