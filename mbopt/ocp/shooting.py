"""Direct multiple shooting with a fixed-step Runge-Kutta integrator.

Every control interval ``[t_k, t_k + h_k]`` is integrated by ``substeps`` classical
RK4 steps of the state augmented with the quadratures (running cost and bounded
integrands), so the cost is integrated to the same fourth order as the state; each
stage is one evaluation of :meth:`OptimalControlProblem.integrand`. One
interval is one ``casadi.Function``; ``Function.map`` evaluates all of them in one
call, so the graph is built once whatever the number of intervals. The NLP variables
are the states at the mesh points and the controls; the defects are the continuity
gaps ``x_{k+1} - Phi(x_k, u_k)``. Design variables are further NLP variables and
parameters NLP inputs; both reach every interval as its input ``p``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import count
from mbopt.errors import ConfigError
from mbopt.ocp.nlp import (
    TranscribedNLP,
    assemble,
    default_p,
    design_symbols,
    expand_if_possible,
)
from mbopt.ocp.problem import OptimalControlProblem

__all__ = ["MultipleShooting"]


@dataclass(frozen=True)
class MultipleShooting:
    """Direct multiple shooting (RK4 sub-steps on each control interval).

    Parameters
    ----------
    substeps : int
        RK4 steps per control interval.
    cse : bool
        Merge common subexpressions of the interval function when it is expanded to
        SX (:func:`mbopt.ocp.nlp.expand_if_possible`): the same values, smaller
        derivative graphs.

    Examples
    --------
    >>> MultipleShooting(substeps=2).name
    'multiple-shooting'
    """

    substeps: int = 4
    cse: bool = True

    def __post_init__(self) -> None:
        count("substeps", self.substeps, minimum=1, maximum=1000)
        if not isinstance(self.cse, bool):
            raise ConfigError(f"cse must be true or false, got {self.cse!r}")

    @property
    def name(self) -> str:
        """Transcription name."""
        return "multiple-shooting"

    def interval(self, problem: OptimalControlProblem) -> ca.Function:
        """One interval: ``(x0, u, t0, h[, p]) -> (xf, q)`` with ``q`` the quadratures.

        The input ``p`` (design variables, then parameters) is there only when the
        problem declares some.

        Parameters
        ----------
        problem : OptimalControlProblem
            The OCP.

        Returns
        -------
        casadi.Function
            The RK4 flow of the augmented state.
        """
        nx, nu = problem.nx, problem.nu
        fq = problem.integrand()
        nq = fq.size1_out(1)
        x0 = ca.MX.sym("x0", nx)
        u = ca.MX.sym("u", nu)
        t0 = ca.MX.sym("t0")
        h = ca.MX.sym("h")
        dt = h / self.substeps
        p = [ca.MX.sym("p", problem.n_p)] if problem.n_p else []

        def rhs(x: ca.MX, t: ca.MX) -> tuple[ca.MX, ca.MX]:
            xdot, q = fq(x, u, t, *p)
            return xdot, q

        x, q = x0, ca.MX.zeros(nq)
        for j in range(self.substeps):
            t = t0 + j * dt
            k1, l1 = rhs(x, t)
            k2, l2 = rhs(x + 0.5 * dt * k1, t + 0.5 * dt)
            k3, l3 = rhs(x + 0.5 * dt * k2, t + 0.5 * dt)
            k4, l4 = rhs(x + dt * k3, t + dt)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            q = q + dt / 6 * (l1 + 2 * l2 + 2 * l3 + l4)
        return expand_if_possible(ca.Function("rk4_interval", [x0, u, t0, h, *p], [x, q],
                                              ["x0", "u", "t0", "h", "p"][:4 + len(p)],
                                              ["xf", "q"]),
                                  cse=self.cse)

    def transcribe(self, problem: OptimalControlProblem) -> TranscribedNLP:
        """The NLP of ``problem``.

        Parameters
        ----------
        problem : OptimalControlProblem
            The OCP.

        Returns
        -------
        TranscribedNLP
            Variables: node states, controls and design variables.
        """
        nx, nu, N = problem.nx, problem.nu, problem.intervals
        step = self.interval(problem).map(N)
        X = ca.MX.sym("X", nx, N + 1)
        U = ca.MX.sym("U", nu, N)
        D, W, P = design_symbols(problem)
        t0 = ca.DM(problem.mesh[:-1]).T
        h = ca.DM(np.diff(problem.mesh)).T
        xf, Q = step(X[:, :-1], U, t0, h, *P)
        defects = ca.vec(X[:, 1:] - xf)

        def no_extra(Xn: NDArray[np.float64], Un: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.zeros(0)

        return assemble(problem, X=X, U=U, extra=ca.MX(0, 1), defects=defects, Q=Q,
                        method=self.name, pack_extra=no_extra, D=D, W=W)

    def simulate(self, problem: OptimalControlProblem, U: NDArray[np.float64],
                 p: ArrayLike | None = None
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Roll the integrator forward under given controls (a feasible initial guess).

        Parameters
        ----------
        problem : OptimalControlProblem
            The OCP.
        U : ndarray, shape (N, nu)
            Controls per interval.
        p : array_like, optional
            Design variables then parameters (default: the design guess and the
            parameters' default values).

        Returns
        -------
        X, Q : ndarray
            Node states ``(N + 1, nx)`` and per-interval quadratures ``(N, 1 + m)``.
        """
        step = self.interval(problem)
        h = np.diff(problem.mesh)
        X = [problem.x0]
        Q = []
        pv = [default_p(problem) if p is None else np.asarray(p, dtype=float)] \
            if problem.n_p else []
        for k in range(problem.intervals):
            xf, q = step(X[-1], U[k], problem.mesh[k], h[k], *pv)
            X.append(np.asarray(xf).ravel())
            Q.append(np.asarray(q).ravel())
        return np.array(X), np.array(Q)
