"""Real-time iteration (RTI): one Gauss-Newton SQP step of the NMPC's NLP per sample.

At every step the NLP of :class:`mbopt.mpc.nmpc.HorizonNlp` (objective
``||R(z, p)||^2``, constraints ``g(z, p)``) is linearised at the previous solution
shifted by one interval, with the new initial state and loads in ``p``::

    minimise   1/2 dz' (2 J_R' J_R) dz + (2 J_R' R)' dz
    subject to lbg - g <= J_g dz <= ubg - g,   lbx - z <= dz <= ubx - z

and the full step ``z + dz`` is taken. The Jacobians and the Gauss-Newton Hessian
are one ``casadi.Function`` built once; the QP is solved by OSQP (matrices set up once,
values updated, warm-started) or by a CasADi conic solver (``casadi.conic``:
``"qpoases"``, or CasADi's sparse active-set ``"qrqp"``). Because the gradient is
exact, a fixed point of the iteration is a KKT point of the NLP: with ``iterations``
large, the RTI converges to the fully converged NMPC (:class:`NonlinearMpc`).

:func:`simulate_closed_loop` runs either controller against a model-A plant (possibly
with more modes), with state feedback or output feedback through a Kalman filter
(:mod:`mbopt.estimation.kalman`), and records per-step solve times, iterations, statuses and
the closed-loop cost (:class:`ClosedLoopResult`); these live in
:mod:`mbopt.mpc.nonlinear_loop` and are re-exported here.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import casadi as ca
import numpy as np
import osqp
import scipy.sparse as sps
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import choice, count, positive
from mbopt.mpc._warmstart import WarmStart
from mbopt.mpc.backends import make_conic
from mbopt.mpc.nmpc import ControlStep, HorizonNlp, NmpcProblem
from mbopt.mpc.nonlinear_loop import (
    ClosedLoopResult,
    Controller,
    OutputFeedback,
    simulate_closed_loop,
)

__all__ = ["QP_SOLVERS", "ClosedLoopResult", "Controller", "OutputFeedback", "RealTimeIteration",
           "simulate_closed_loop"]

log = logging.getLogger(__name__)

#: QP solvers of the RTI: OSQP (operator splitting) or a CasADi conic plugin.
QP_SOLVERS = ("osqp", "qpoases", "qrqp")


def _csc(sp: ca.Sparsity, values: NDArray[np.float64]) -> sps.csc_matrix:
    colind, row = sp.get_ccs()
    return sps.csc_matrix((values, np.asarray(row), np.asarray(colind)), shape=sp.shape)


class RealTimeIteration:
    """RTI controller: one QP (or ``iterations`` QPs) per step.

    Parameters
    ----------
    problem : NmpcProblem or HorizonNlp
        The problem (or the NLP already built for an NMPC, to share it).
    qp : {"osqp", "qpoases", "qrqp"}
        QP solver.
    iterations : int
        SQP iterations per step (1: the real-time iteration).
    initial_iterations : int
        SQP iterations at the first step (from the cold guess; the RTI is normally
        started from a converged solution).
    tol : float
        Largest step entry below which extra SQP iterations stop.
    qp_tol : float
        OSQP's ``eps_abs = eps_rel`` (the solution is then polished, so its accuracy
        is that of the active set's KKT solve).
    hessian_reg, control_reg : float
        Levenberg-Marquardt terms added to the Gauss-Newton Hessian on the (scaled)
        states and gains. Neither moves a fixed point (they multiply ``dz``); the
        gains' term makes up for the curvature of the bilinear dynamics that
        Gauss-Newton drops, without which the full-step iteration does not contract
        on this problem (measured: a 2-cycle).

    Examples
    --------
    >>> from mbopt.models.shape_tracking import ShapeTrackingModel
    >>> m = ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=1)
    >>> rti = RealTimeIteration(NmpcProblem(model=m, horizon=3, substeps=2))
    >>> rti.step(np.zeros(4), 0.0).status
    'ok'
    """

    def __init__(self, problem: NmpcProblem | HorizonNlp, *, qp: str = "osqp",
                 iterations: int = 1, initial_iterations: int = 30,
                 tol: float = 1e-8, qp_tol: float = 1e-7, hessian_reg: float = 1e-8,
                 control_reg: float = 1e-2) -> None:
        self.nlp = nlp = problem if isinstance(problem, HorizonNlp) else HorizonNlp(problem)
        self.problem = nlp.problem
        self.qp = choice("qp", qp, QP_SOLVERS)
        self.iterations = count("iterations", iterations)
        self.initial_iterations = count("initial_iterations", initial_iterations)
        self.tol = positive("tol", tol)
        self.qp_tol = positive("qp_tol", qp_tol)
        R, g = nlp.expr["R"], nlp.expr["g"]
        JR = ca.jacobian(R, nlp.z)
        Jg = ca.jacobian(g, nlp.z)
        # Gauss-Newton Hessian; a small Levenberg-Marquardt term makes it definite on the
        # states the cost does not see (it vanishes at a fixed point, dz = 0)
        reg = np.r_[np.full(nlp.nz - 2 * nlp.N, hessian_reg), np.full(2 * nlp.N, control_reg)]
        H = 2.0 * ca.mtimes(JR.T, JR) + ca.diag(ca.DM(reg))
        Aqp = ca.vertcat(Jg, ca.DM.eye(nlp.nz))
        self.lin = ca.Function("rti_lin", [nlp.z, nlp.p],
                               [H, ca.triu(H), 2.0 * ca.mtimes(JR.T, R), g, Aqp,
                                ca.sumsqr(R)],
                               ["z", "p"], ["H", "H_triu", "grad", "g", "A", "f"])
        self._sp_H = self.lin.sparsity_out(0)
        self._sp_Ht = self.lin.sparsity_out(1)
        self._sp_A = self.lin.sparsity_out(4)
        self._osqp: Any = None
        self._conic: ca.Function | None = None
        if self.qp != "osqp":
            opts: dict[str, Any] = {"error_on_fail": False}
            if self.qp == "qpoases":
                opts.update({"printLevel": "none", "sparse": True})
            else:
                opts.update({"print_iter": False, "print_header": False,
                             "print_info": False})
            self._conic = make_conic("rti_qp", self.qp, {"h": self._sp_H,
                                                         "a": self.lin.sparsity_out(4)}, opts)
        self._warm = WarmStart(nlp)
        self.reset()

    def reset(self, alpha: ArrayLike | None = None) -> None:
        """Forget the linearisation point; ``alpha`` is the control applied before.

        Parameters
        ----------
        alpha : array_like, optional
            Default ``alpha_nominal``.
        """
        self._warm.reset(alpha)
        self._y: NDArray[np.float64] | None = None

    @property
    def alpha_prev(self) -> NDArray[np.float64]:
        """Gains applied on the previous interval (``alpha_nominal`` after a reset)."""
        return self._warm.alpha_prev

    # ------------------------------------------------------------------ one QP
    def _qp(self, z: NDArray[np.float64], p: NDArray[np.float64]
            ) -> tuple[NDArray[np.float64] | None, str, int, float]:
        nlp = self.nlp
        H, Ht, grad, g_dm, A, f = self.lin(z, p)
        g = np.asarray(g_dm).ravel()
        lo = np.r_[nlp.lbg - g, nlp.lbx - z]
        hi = np.r_[nlp.ubg - g, nlp.ubx - z]
        q = np.asarray(grad).ravel()
        if self.qp == "osqp":
            Px, Ax = np.asarray(Ht.nonzeros()), np.asarray(A.nonzeros())
            if self._osqp is None:
                self._osqp = osqp.OSQP()
                self._osqp.setup(_csc(self._sp_Ht, Px), q, _csc(self._sp_A, Ax), lo, hi,
                                 verbose=False, eps_abs=self.qp_tol, eps_rel=self.qp_tol,
                                 max_iter=20000, polishing=True, warm_starting=True)
            else:
                self._osqp.update(Px=Px, Ax=Ax, q=q, l=lo, u=hi)
                self._osqp.warm_start(x=np.zeros(nlp.nz), y=self._y)
            res = self._osqp.solve(raise_error=False)
            status = str(res.info.status)
            ok = res.info.status_val in (osqp.SolverStatus.OSQP_SOLVED,
                                         osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
            dz = np.asarray(res.x, dtype=float) if ok else None
            if ok:
                self._y = np.asarray(res.y, dtype=float)
            return dz, status, int(res.info.iter), float(f)
        assert self._conic is not None
        sol = self._conic(h=H, g=q, a=A, lba=lo, uba=hi)
        st = self._conic.stats()
        ok = bool(st.get("success", False))
        status = str(st.get("return_status", "unknown"))
        dz = np.asarray(sol["x"]).ravel() if ok else None
        return dz, status, int(st.get("iter_count", -1)), float(f)

    def solve(self, x0: ArrayLike, t0: float, *, z0: NDArray[np.float64] | None = None,
              iterations: int | None = None
              ) -> tuple[NDArray[np.float64] | None, str, int, float, int]:
        """SQP iterations at ``(x0, t0)`` from ``z0`` (no state kept).

        Parameters
        ----------
        x0 : array_like
            State.
        t0 : float
            Time.
        z0 : ndarray, optional
            Linearisation point (default: constant gains, state held).
        iterations : int, optional
            SQP iterations (default :attr:`iterations`); stops early when the step's
            largest entry is below ``tol``.

        Returns
        -------
        z, status, qp_iterations, wall_s, sqp_iterations
            The new iterate (``None`` if a QP failed), the last QP status, the QP
            iterations summed, the wall time, the SQP iterations done.
        """
        nlp = self.nlp
        p = nlp.parameters(x0, t0, self.alpha_prev)
        z = nlp.initial_guess(x0, p, self.alpha_prev) if z0 is None else z0.copy()
        n_it = self.iterations if iterations is None else count("iterations", iterations)
        t_start = time.perf_counter()
        total, status, k = 0, "unknown", 0
        for k in range(1, n_it + 1):
            dz, status, it, _ = self._qp(z, p)
            total += it
            if dz is None:
                return None, status, total, time.perf_counter() - t_start, k
            z = z + dz
            if float(np.max(np.abs(dz))) < self.tol:
                break
        return z, status, total, time.perf_counter() - t_start, k

    def step(self, x0: ArrayLike, t0: float) -> ControlStep:
        """One RTI step: linearise at the shifted previous solution, solve, full step.

        Parameters
        ----------
        x0 : array_like
            Current (estimated) state of the controller model.
        t0 : float
            Current time.

        Returns
        -------
        ControlStep
            Applied gains, status, QP iterations, wall time, plan.
        """
        nlp, warm = self.nlp, self._warm
        first = warm.first
        z0 = warm.shifted()[0]
        z, status, iters, wall, _ = self.solve(
            x0, t0, z0=z0, iterations=self.initial_iterations if first else None)
        if z is not None and np.all(np.isfinite(z)):
            A = warm.accept(z)
            p = nlp.parameters(x0, t0, self.alpha_prev)
            obj = float(ca.sumsqr(nlp.residual(z, p)))
            ok = True
        else:
            log.info("RTI step at t=%.4g failed (%s): applying the previous plan",
                     t0, status)
            A = warm.reject(z0)
            obj, ok = float("nan"), False
        return ControlStep(alpha=warm.advance(A), status="ok" if ok else "failed",
                           solver_status=status, iterations=iters, wall_s=wall,
                           objective=obj, plan=A)

