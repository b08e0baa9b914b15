"""Nonlinear MPC of model A with the leg stiffnesses as controls (Ipopt, warm-started).

Model A (eq 4.8) with the gains ``alpha = (alpha3, alpha4)`` as controls is bilinear:
the stiffnesses multiply the state. Each step solves, over ``N`` intervals of length
``h`` starting at the current time ``t0`` and state ``x0``::

    minimise   sum_k  J_k / s + w_u ||(alpha_k - alpha_nom) / span||^2
                      + w_du ||(alpha_k - alpha_{k-1}) / span||^2
    subject to model A from x0 at t0,  alpha_lo <= alpha_k <= alpha_hi,
               |alpha_k - alpha_{k-1}| <= rate h   (alpha_{-1}: the applied control)

with ``J_k`` the tracking error of the schedule OCP (``||F_w - M1 a||^2 + rho ||F_psi
- K3 b||^2`` integrated over the interval) and ``s`` the cost of leaving the beam at
rest over one horizon, so that the objective is of unit size.

The horizon NLP (:class:`HorizonNlp`) is Radau IIA collocation on the model's
``casadi.Function`` (bilinear constraints: cheap exact Hessians; the exact
discretisation of :mod:`mbopt.jobs.schedule.exact` costs ~0.7 s per Hessian evaluation
for two modes and is used here for the plant and as the second method,
:func:`shooting_interval`). It is built ONCE: the initial state, the previous control
and the load samples of the horizon (the reference, a function of ``t0``) are its
parameters. Its residual form ``objective = ||R(z, p)||^2`` is what the real-time
iteration (:mod:`mbopt.mpc.rti`) linearises (Gauss-Newton). :class:`NonlinearMpc`
solves it to convergence with Ipopt, warm-started from the shifted previous solution
(primal and dual); a failed step applies the previous plan shifted and is recorded as
``"failed"``.

The problem's definition (:class:`NmpcProblem`, :func:`shooting_interval`,
:class:`ControlStep`) is in :mod:`mbopt.mpc.nmpc_problem`, re-exported here.
"""

from __future__ import annotations

import logging
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import count, positive
from mbopt.errors import ConfigError
from mbopt.mpc._warmstart import WarmStart
from mbopt.mpc.nmpc_problem import ControlStep, NmpcProblem, shooting_interval
from mbopt.ocp.ipopt import IPOPT_SUCCESS, run_nlpsol
from mbopt.ocp.nlp import expand_if_possible

__all__ = ["ControlStep", "HorizonNlp", "NmpcProblem", "NonlinearMpc", "shooting_interval"]

log = logging.getLogger(__name__)


class HorizonNlp:
    """The horizon NLP of an :class:`NmpcProblem` (Radau collocation), built once.

    Each control interval is split into ``substeps`` sub-intervals with Radau IIA
    collocation of degree 3 (L-stable: the stiff rotation modes need no small steps;
    the constraints are bilinear, so the exact Hessian is cheap). Variables
    ``z = (vec(X), vec(A))`` with ``X`` the collocation states (``nx x 3 substeps N``;
    the last point of a sub-interval is its end) and ``A`` the gains (column per
    interval); parameters ``p = (x0, alpha_prev, vec(U))`` with ``U`` the loads at the
    collocation times. Objective ``||R(z, p)||^2`` (Radau quadrature of the tracking
    error, plus the regularisation); constraints ``g(z, p) = (collocation equations,
    gain increments)``.

    Parameters
    ----------
    problem : NmpcProblem
        The problem.

    Attributes
    ----------
    residual, constraints : casadi.Function
        ``(z, p) -> R`` and ``(z, p) -> g``.
    loads : casadi.Function
        ``t0 -> U`` (``nq x 3 substeps N``): the horizon's load samples.
    """

    DEGREE = 3

    def __init__(self, problem: NmpcProblem) -> None:
        self.problem = pb = problem
        m, N, L, d = pb.model, pb.horizon, pb.substeps, self.DEGREE
        self.nx, self.nq, self.N = nx, nq, _ = m.nx, m.nq, N
        nw = m.nw
        tau = np.r_[0.0, ca.collocation_points(d, "radau")]
        D = np.zeros((d + 1, d + 1))  # D[r, j] = l_r'(tau_j)
        bq = np.zeros(d + 1)
        for r in range(d + 1):
            c = np.poly1d([1.0])
            for s_ in range(d + 1):
                if s_ != r:
                    c *= np.poly1d([1.0, -tau[s_]]) / (tau[r] - tau[s_])
            D[r] = np.polyder(c)(tau)
            bq[r] = np.polyint(c)(1.0)
        hs = pb.h / L
        offsets = (np.arange(N * L)[:, None] * hs + hs * tau[None, 1:]).ravel()
        t0 = ca.MX.sym("t0")
        ufun = m.input_function(pb.profile)
        self.loads = expand_if_possible(ca.Function(
            "loads", [t0], [ufun.map(offsets.size)(t0 + ca.DM(offsets).T)]))
        wq = bq[1:] * hs
        M1, K3 = m.matrices.M1, m.matrices.K3
        if pb.tracking_scale is None:  # the cost of staying at rest over one horizon
            Ut = [np.asarray(self.loads(t)) for t in np.linspace(0.0, 8 * np.pi, 65)]
            rest = [float(np.sum(np.tile(wq, N * L) * (np.sum(u[:nw] ** 2, axis=0)
                                                       + pb.weight_psi
                                                       * np.sum(u[nw:] ** 2, axis=0))))
                    for u in Ut]
            scale = float(np.mean(rest)) or 1.0
        else:
            scale = pb.tracking_scale
        self.scale = scale
        # one sub-interval, in SX
        xs, Xc = ca.SX.sym("xs", nx), ca.SX.sym("Xc", nx, d)
        al, Uc = ca.SX.sym("alpha", 2), ca.SX.sym("Uc", nq, d)
        pvec = ca.vertcat(al, pb.alpha_w, pb.alpha_psi, pb.omega_star)
        Xall = ca.horzcat(xs, Xc)
        eqs, res = [], []
        for j in range(1, d + 1):
            xdot = ca.mtimes(Xall, ca.DM(D[:, j]))
            eqs.append(xdot - hs * m.dynamics(Xc[:, j - 1], Uc[:, j - 1], pvec))
            e = Uc[:nw, j - 1] - ca.mtimes(ca.DM(M1), Xc[:nw, j - 1])
            if pb.weight_psi > 0:
                e = ca.vertcat(e, np.sqrt(pb.weight_psi)
                               * (Uc[nw:, j - 1] - ca.mtimes(ca.DM(K3), Xc[nw:nq, j - 1])))
            res.append(np.sqrt(wq[j - 1] / scale) * e)
        sub = ca.Function("collocation", [xs, Xc, al, Uc], [ca.vertcat(*eqs),
                                                             ca.vertcat(*res)])
        self.L, self.d = L, d
        K = N * L
        # variable scaling: states by the size of the quasi-static response to the
        # load, gains onto [0, 1] (the QPs of the RTI are badly conditioned otherwise)
        self.x_scale = sx = self._state_scale()
        span_np = pb.upper - pb.lower
        Xs = ca.MX.sym("X", nx, d * K)
        V = ca.MX.sym("V", 2, N)
        X = ca.DM(sx) * Xs
        A = ca.DM(pb.lower) + ca.DM(span_np) * V
        x0, a_prev = ca.MX.sym("x0", nx), ca.MX.sym("a_prev", 2)
        U = ca.MX.sym("U", nq, d * K)
        ends = X[:, [d * k + d - 1 for k in range(K)]]
        starts = ca.horzcat(x0, ends[:, :-1])
        geq_raw, r_track = sub.map(K)(starts, X, A[:, [k // L for k in range(K)]], U)
        geq = geq_raw / ca.DM(np.tile(sx, d))
        span = ca.DM(span_np)
        Ad = ca.horzcat(a_prev, A)
        du = (Ad[:, 1:] - Ad[:, :-1]) / span
        R = ca.vertcat(ca.vec(r_track),
                       np.sqrt(pb.weight_u) * ca.vec((A - ca.DM(pb.alpha_nominal)) / span),
                       np.sqrt(pb.weight_du) * ca.vec(du))
        g = ca.vertcat(ca.vec(geq), ca.vec(du))
        self.z = z = ca.vertcat(ca.vec(Xs), ca.vec(V))
        self.p = p = ca.vertcat(x0, a_prev, ca.vec(U))
        self.nz, self.ng = z.shape[0], g.shape[0]
        self.residual = ca.Function("R", [z, p], [R], ["z", "p"], ["R"])
        self.constraints = ca.Function("g", [z, p], [g], ["z", "p"], ["g"])
        self.expr = {"R": R, "g": g}
        self._nxz = nxz = nx * d * K
        self.lbx = np.r_[np.full(nxz, -np.inf), np.zeros(2 * N)]
        self.ubx = np.r_[np.full(nxz, np.inf), np.ones(2 * N)]
        self.lbg = np.r_[np.zeros(nxz), -np.tile(pb.max_step / span_np, N)]
        self.ubg = np.r_[np.zeros(nxz), np.tile(pb.max_step / span_np, N)]

    def _state_scale(self) -> NDArray[np.float64]:
        pb, m = self.problem, self.problem.model
        pv = m.parameters(alpha3=pb.alpha_nominal[0], alpha4=pb.alpha_nominal[1],
                          alpha_w=pb.alpha_w, alpha_psi=pb.alpha_psi,
                          omega_star=pb.omega_star)
        ts = np.linspace(0.0, 8 * np.pi, 97)
        A, B = m.state_space(pv)
        X = np.linalg.solve(A, -B @ m.loads(pb.profile, ts).T).T  # quasi-static states
        Xd = np.gradient(X[:, :m.nq], ts, axis=0)
        rms = np.sqrt(np.mean(np.c_[X[:, :m.nq], Xd] ** 2, axis=0))
        return np.maximum(rms, 1e-3 * max(float(rms.max()), 1e-12))

    # ------------------------------------------------------------------ helpers
    def parameters(self, x0: ArrayLike, t0: float, alpha_prev: ArrayLike) -> NDArray[np.float64]:
        """The parameter vector for a step.

        Parameters
        ----------
        x0 : array_like, shape (nx,)
            Current (estimated) state.
        t0 : float
            Current time.
        alpha_prev : array_like, shape (2,)
            Gains applied on the previous interval.

        Returns
        -------
        ndarray
            ``p``.
        """
        xa = np.asarray(x0, dtype=float).ravel()
        if xa.shape != (self.nx,) or not np.all(np.isfinite(xa)):
            raise ConfigError(f"x0 must be {self.nx} finite numbers, got shape {xa.shape}")
        U = np.asarray(self.loads(float(t0)))
        return np.r_[xa, np.asarray(alpha_prev, dtype=float).ravel(), U.ravel(order="F")]

    def split(self, z: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """End-of-interval states ``(N, nx)`` and gains ``(N, 2)`` of a variable vector.

        Parameters
        ----------
        z : array_like
            Variables.

        Returns
        -------
        S, A : ndarray
            Predicted states at the ends of the intervals, and the gains.
        """
        za = np.asarray(z, dtype=float).ravel()
        Xc = za[:self._nxz].reshape(-1, self.nx)  # one row per collocation point
        per = self.L * self.d
        pb = self.problem
        return (Xc[per - 1::per] * self.x_scale,
                pb.lower + (pb.upper - pb.lower) * za[self._nxz:].reshape(self.N, 2))

    def initial_guess(self, x0: ArrayLike, p: NDArray[np.float64],
                      alpha: ArrayLike) -> NDArray[np.float64]:
        """Constant gains, and the state held at ``x0``.

        Parameters
        ----------
        x0 : array_like
            Initial state.
        p : ndarray
            Parameters of the step (unused; the same signature as a simulated guess).
        alpha : array_like, shape (2,)
            The constant gains.

        Returns
        -------
        ndarray
            ``z``.
        """
        xa = np.asarray(x0, dtype=float).ravel()
        pb = self.problem
        v = (np.asarray(alpha, dtype=float) - pb.lower) / (pb.upper - pb.lower)
        return np.r_[np.tile(xa / self.x_scale, self._nxz // self.nx), np.tile(v, self.N)]

    def _shift_block(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        a, b = v[:self._nxz].reshape(self.N, -1), v[self._nxz:].reshape(self.N, -1)
        return np.r_[np.r_[a[1:], a[-1:]].ravel(), np.r_[b[1:], b[-1:]].ravel()]

    def shift(self, z: NDArray[np.float64], lam_g: NDArray[np.float64] | None = None,
              lam_x: NDArray[np.float64] | None = None
              ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None,
                         NDArray[np.float64] | None]:
        """Shift a solution by one interval (the last interval repeated).

        Parameters
        ----------
        z : ndarray
            Variables.
        lam_g, lam_x : ndarray, optional
            Constraint and bound multipliers.

        Returns
        -------
        z, lam_g, lam_x : ndarray
            Shifted copies.
        """
        zs = self._shift_block(np.asarray(z, dtype=float))
        lg = None if lam_g is None else self._shift_block(np.asarray(lam_g, dtype=float))
        lx = None if lam_x is None else self._shift_block(np.asarray(lam_x, dtype=float))
        return zs, lg, lx


def _status(ok: bool) -> str:
    return "ok" if ok else "failed"


class NonlinearMpc:
    """Fully converged NMPC: the :class:`HorizonNlp` solved by Ipopt at every step.

    Parameters
    ----------
    problem : NmpcProblem or HorizonNlp
        The problem (or its already built NLP, to share it with an RTI).
    max_iter : int
        Ipopt iteration limit per step.
    tol : float
        Ipopt tolerance (the objective is of unit size).
    warm_start : bool
        Start Ipopt from the shifted previous primal and dual solution with
        ``warm_start_init_point`` (otherwise only the primal guess is shifted).

    Examples
    --------
    >>> from mbopt.models.shape_tracking import ShapeTrackingModel
    >>> ctl = NonlinearMpc(NmpcProblem(model=ShapeTrackingModel(alpha1=0.1, alpha2=1000.0,
    ...                                                          n=1), horizon=3))
    >>> step = ctl.step(np.zeros(4), 0.0)
    >>> step.status, step.plan.shape
    ('ok', (3, 2))
    """

    def __init__(self, problem: NmpcProblem | HorizonNlp, *, max_iter: int = 200,
                 tol: float = 1e-8, warm_start: bool = True) -> None:
        self.nlp = problem if isinstance(problem, HorizonNlp) else HorizonNlp(problem)
        self.problem = self.nlp.problem
        self.warm_start = warm_start
        opts: dict[str, Any] = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                                "ipopt.max_iter": count("max_iter", max_iter),
                                "ipopt.tol": positive("tol", tol)}
        self._opts_cold = dict(opts)
        if warm_start:
            opts.update({"ipopt.warm_start_init_point": "yes",
                         "ipopt.warm_start_bound_push": 1e-9,
                         "ipopt.warm_start_bound_frac": 1e-9,
                         "ipopt.warm_start_slack_bound_push": 1e-9,
                         "ipopt.warm_start_slack_bound_frac": 1e-9,
                         "ipopt.warm_start_mult_bound_push": 1e-9,
                         "ipopt.mu_init": 1e-4})
        e = self.nlp.expr
        nlp = {"x": self.nlp.z, "p": self.nlp.p, "f": ca.sumsqr(e["R"]), "g": e["g"]}
        self.solver = ca.nlpsol("nmpc", "ipopt", nlp, opts)
        self.cold_solver = (ca.nlpsol("nmpc_cold", "ipopt", nlp, self._opts_cold)
                            if warm_start else self.solver)
        self._warm = WarmStart(self.nlp)

    def reset(self, alpha: ArrayLike | None = None) -> None:
        """Forget the warm start; ``alpha`` is the control applied before the first step.

        Parameters
        ----------
        alpha : array_like, optional
            Default ``alpha_nominal``.
        """
        self._warm.reset(alpha)

    @property
    def alpha_prev(self) -> NDArray[np.float64]:
        """Gains applied on the previous interval (``alpha_nominal`` after a reset)."""
        return self._warm.alpha_prev

    def solve(self, x0: ArrayLike, t0: float, *, z0: NDArray[np.float64] | None = None,
              lam_g: NDArray[np.float64] | None = None,
              lam_x: NDArray[np.float64] | None = None
              ) -> tuple[dict[str, Any], str, int, float]:
        """One Ipopt solve of the horizon at ``(x0, t0)`` (no state kept).

        Parameters
        ----------
        x0 : array_like
            State.
        t0 : float
            Time.
        z0, lam_g, lam_x : ndarray, optional
            Primal and dual starting point (dual only with ``warm_start``).

        Returns
        -------
        sol, status, iterations, wall_s
            Ipopt's solution (numpy arrays), its status, iterations and the solve time.
        """
        nlp = self.nlp
        p = nlp.parameters(x0, t0, self.alpha_prev)
        if z0 is None:
            z0 = nlp.initial_guess(x0, p, self.alpha_prev)
        warm = self.warm_start and lam_g is not None and lam_x is not None
        args: dict[str, Any] = {"x0": z0, "lbx": nlp.lbx, "ubx": nlp.ubx,
                                "lbg": nlp.lbg, "ubg": nlp.ubg, "p": p}
        if warm and lam_g is not None and lam_x is not None:
            sol, st, status, wall = run_nlpsol(self.solver, **args, lam_g0=ca.DM(lam_g),
                                               lam_x0=ca.DM(lam_x))
        else:
            sol, st, status, wall = run_nlpsol(self.cold_solver, **args)
        return ({k: np.asarray(v).ravel() for k, v in sol.items()}, status,
                int(st.get("iter_count", -1)), wall)

    def step(self, x0: ArrayLike, t0: float) -> ControlStep:
        """Solve at the current state and time; return the control to apply.

        Parameters
        ----------
        x0 : array_like
            Current (estimated) state of the controller model.
        t0 : float
            Current time.

        Returns
        -------
        ControlStep
            Applied gains, status, iterations, wall time, plan.
        """
        warm = self._warm
        z0, lg, lx = warm.shifted()
        sol, status, iters, wall = self.solve(x0, t0, z0=z0, lam_g=lg, lam_x=lx)
        ok = status in IPOPT_SUCCESS and bool(np.all(np.isfinite(sol["x"])))
        if ok:
            A = warm.accept(sol["x"], sol["lam_g"], sol["lam_x"])
            obj = float(sol["f"][0])
        else:
            log.info("NMPC step at t=%.4g failed (%s): applying the previous plan",
                     t0, status)
            A = warm.reject(z0)
            obj = float("nan")
        return ControlStep(alpha=warm.advance(A), status=_status(ok), solver_status=status,
                           iterations=iters, wall_s=wall, objective=obj, plan=A)
