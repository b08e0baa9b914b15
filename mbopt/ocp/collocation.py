"""Direct collocation on Legendre or Radau points.

On each control interval the state is the polynomial of degree ``d`` through the
mesh state ``x_k`` and ``d`` collocation states; the dynamics hold at the collocation
points, continuity links the polynomial's end value to ``x_{k+1}``, and the running
cost and the bounded integrands are integrated by the interpolatory quadrature on
the same points (order ``2d - 1`` for Radau, ``2d`` for Legendre); the dynamics and
the integrands are one evaluation of :meth:`OptimalControlProblem.integrand` per
collocation point. The coefficients
follow the CasADi ``direct_collocation`` example (Lagrange basis, derivative and
end-value matrices). One interval's equations are one ``casadi.Function``, mapped
over all intervals.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt._validate import choice, count
from mbopt.errors import ConfigError
from mbopt.ocp.nlp import TranscribedNLP, assemble, design_symbols, expand_if_possible
from mbopt.ocp.problem import OptimalControlProblem

__all__ = ["Collocation"]


def _coefficients(tau: list[float]) -> tuple[NDArray[np.float64], ...]:
    """Derivative matrix C, end-value weights D and quadrature weights B."""
    pts = np.r_[0.0, tau]
    d = len(tau)
    C = np.zeros((d + 1, d + 1))
    D = np.zeros(d + 1)
    B = np.zeros(d + 1)
    for j in range(d + 1):
        p = np.poly1d([1.0])
        for r in range(d + 1):
            if r != j:
                p *= np.poly1d([1.0, -pts[r]]) / (pts[j] - pts[r])
        D[j] = p(1.0)
        dp = np.polyder(p)
        for r in range(d + 1):
            C[j, r] = dp(pts[r])
        B[j] = np.polyint(p)(1.0)
    return C, D, B


@dataclass(frozen=True)
class Collocation:
    """Direct collocation with piecewise-constant controls.

    Parameters
    ----------
    degree : int
        Collocation points per interval.
    scheme : {"radau", "legendre"}
        Point family.
    cse : bool
        Merge common subexpressions of the interval function when it is expanded to
        SX (:func:`mbopt.ocp.nlp.expand_if_possible`): the same values, smaller
        derivative graphs.

    Examples
    --------
    >>> Collocation(degree=3).name
    'collocation-radau-3'
    """

    degree: int = 3
    scheme: Literal["radau", "legendre"] = "radau"
    cse: bool = True

    def __post_init__(self) -> None:
        count("degree", self.degree, minimum=1, maximum=9)
        choice("scheme", self.scheme, ("radau", "legendre"))
        if not isinstance(self.cse, bool):
            raise ConfigError(f"cse must be true or false, got {self.cse!r}")

    @property
    def name(self) -> str:
        """Transcription name."""
        return f"collocation-{self.scheme}-{self.degree}"

    @property
    def points(self) -> list[float]:
        """Collocation points in ``(0, 1]``."""
        return [float(v) for v in ca.collocation_points(self.degree, self.scheme)]

    def interval(self, problem: OptimalControlProblem) -> ca.Function:
        """One interval: ``(x0, Xc, u, t0, h[, p]) -> (defects, x_end, q)``.

        The input ``p`` (design variables, then parameters) is there only when the
        problem declares some.

        Parameters
        ----------
        problem : OptimalControlProblem
            The OCP.

        Returns
        -------
        casadi.Function
            Collocation equations, end value and quadratures.
        """
        nx, nu, d = problem.nx, problem.nu, self.degree
        fq = problem.integrand()
        tau = self.points
        C, D, B = _coefficients(tau)
        x0 = ca.MX.sym("x0", nx)
        Xc = ca.MX.sym("Xc", nx, d)
        u = ca.MX.sym("u", nu)
        t0 = ca.MX.sym("t0")
        h = ca.MX.sym("h")
        p = [ca.MX.sym("p", problem.n_p)] if problem.n_p else []
        Xall = ca.horzcat(x0, Xc)
        eqs = []
        q = 0
        for j in range(1, d + 1):
            xp = ca.mtimes(Xall, ca.DM(C[:, j]))
            tj = t0 + tau[j - 1] * h
            fx, qx = fq(Xc[:, j - 1], u, tj, *p)
            eqs.append(h * fx - xp)
            q = q + B[j] * h * qx
        x_end = ca.mtimes(Xall, ca.DM(D))
        return expand_if_possible(ca.Function(
            "collocation_interval", [x0, Xc, u, t0, h, *p], [ca.vertcat(*eqs), x_end, q],
            ["x0", "Xc", "u", "t0", "h", "p"][:5 + len(p)], ["defects", "x_end", "q"]),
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
            Variables: node states, controls, collocation states and design
            variables.
        """
        nx, nu, N, d = problem.nx, problem.nu, problem.intervals, self.degree
        fun = self.interval(problem).map(N)
        X = ca.MX.sym("X", nx, N + 1)
        U = ca.MX.sym("U", nu, N)
        Xc = ca.MX.sym("Xc", nx, d * N)
        t0 = ca.DM(problem.mesh[:-1]).T
        h = ca.DM(np.diff(problem.mesh)).T
        D, W, P = design_symbols(problem)
        eqs, x_end, Q = fun(X[:, :-1], Xc, U, t0, h, *P)
        defects = ca.vertcat(ca.vec(eqs), ca.vec(X[:, 1:] - x_end))
        tau = np.asarray(self.points)

        def pack_extra(Xn: NDArray[np.float64], Un: NDArray[np.float64]) -> NDArray[np.float64]:
            # linear interpolation of the node guess at the collocation points
            a, b = Xn[:-1], Xn[1:]
            cols = a[:, None, :] + tau[None, :, None] * (b - a)[:, None, :]  # (N, d, nx)
            return cols.reshape(N * d, nx).ravel()

        return assemble(problem, X=X, U=U, extra=ca.vec(Xc), defects=defects, Q=Q,
                        method=self.name, pack_extra=pack_extra, D=D, W=W)
