"""A warm-started primal-dual active-set method for strictly convex box-constrained QPs.

For ``minimise 1/2 x' H x + g' x  subject to  lo <= x <= hi`` (``H`` positive definite)
the primal-dual active-set method (Hintermueller, Ito and Kunisch, SIAM J. Optim. 13,
2002; Bergounioux, Ito and Kunisch, SIAM J. Control Optim. 37, 1999) guesses which
bounds are active, solves the equality-constrained QP on the free variables, and
updates the guess from the multipliers ``mu = H x + g`` and the bound violations::

    L+ = { i : mu_i + c_i (lo_i - x_i) > 0 },   U+ = { i : mu_i + c_i (hi_i - x_i) < 0 }

(``c_i = H_ii``). When the guess no longer changes, the point satisfies the KKT
conditions exactly (free variables inside their bounds with zero gradient, lower-active
ones with ``mu >= 0``, upper-active ones with ``mu <= 0``): it is the unique optimum.
The method is a semismooth Newton method; it converges in finitely many steps for
M-matrices and locally superlinearly in general, but it can cycle from a poor guess,
so it is given a few iterations and the caller falls back to a general solver when it
has not converged.

In receding-horizon control the active set of the previous step, shifted by one
stage, is an excellent guess: most steps then need one iteration (one Cholesky solve on
the free variables, none when every input is saturated), which is what makes the
condensed MPC fast (:mod:`mbopt.mpc.condensed`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["BoxQpResult", "solve_box_qp"]


@dataclass(frozen=True)
class BoxQpResult:
    """One solve of :func:`solve_box_qp`.

    Parameters
    ----------
    x : ndarray
        The solution (meaningful only when ``converged``).
    lower, upper : ndarray of bool
        Final active sets (the guess for the next solve).
    converged : bool
        Whether the active set settled (then ``x`` is the exact optimum).
    iterations : int
        Linear solves performed.
    status : str
        ``"solved"``, ``"singular"`` (the free block of ``H`` could not be factored)
        or ``"max_iterations"`` (the active set did not settle).
    """

    x: NDArray[np.float64]
    lower: NDArray[np.bool_]
    upper: NDArray[np.bool_]
    converged: bool
    iterations: int
    status: str = "solved"


def solve_box_qp(H: NDArray[np.float64], g: NDArray[np.float64], lo: NDArray[np.float64],
                 hi: NDArray[np.float64], *, lower: NDArray[np.bool_] | None = None,
                 upper: NDArray[np.bool_] | None = None,
                 max_iter: int = 10) -> BoxQpResult:
    """Solve a strictly convex box-constrained QP from an active-set guess.

    Parameters
    ----------
    H : ndarray, shape (n, n)
        Symmetric positive definite Hessian.
    g : ndarray, shape (n,)
        Linear term.
    lo, hi : ndarray, shape (n,)
        Bounds (``-inf`` / ``inf`` allowed), ``lo <= hi``.
    lower, upper : ndarray of bool, optional
        Guessed active sets (default: none active).
    max_iter : int
        Linear solves allowed before giving up.

    Returns
    -------
    BoxQpResult
        The solution and final active sets; ``converged`` is ``False`` when the set
        did not settle within ``max_iter`` (use another solver then).
    """
    n = g.shape[0]
    fin_lo, fin_hi = np.isfinite(lo), np.isfinite(hi)
    L = np.zeros(n, dtype=bool) if lower is None else lower & fin_lo
    U = np.zeros(n, dtype=bool) if upper is None else upper & fin_hi & ~L
    c = np.diag(H)
    x = np.zeros(n)
    for it in range(1, max_iter + 1):
        A = L | U
        F = ~A
        x = np.where(L, lo, np.where(U, hi, 0.0))
        iF = np.flatnonzero(F)
        if iF.size:
            iA = np.flatnonzero(A)
            rhs = -g[iF]
            if iA.size:
                rhs -= H[iF[:, None], iA] @ x[iA]
            try:  # plain LAPACK solve: the wrappers' checks cost more than the solve
                x[iF] = np.linalg.solve(H[iF[:, None], iF], rhs)
            except np.linalg.LinAlgError:
                return BoxQpResult(x=x, lower=L, upper=U, converged=False, iterations=it,
                                   status="singular")
        mu = H @ x + g
        mu[F] = 0.0
        with np.errstate(invalid="ignore"):
            L2 = (mu + c * (lo - x) > 0) & fin_lo
            U2 = (mu + c * (hi - x) < 0) & fin_hi & ~L2
        if np.array_equal(L2, L) and np.array_equal(U2, U):
            return BoxQpResult(x=x, lower=L, upper=U, converged=True, iterations=it)
        L, U = L2, U2
    return BoxQpResult(x=x, lower=L, upper=U, converged=False, iterations=max_iter,
                       status="max_iterations")
