"""Symbolic matrix exponential for exact discretisations with exact derivatives.

:func:`expm_taylor` writes ``expm(M)`` as scaling and squaring of a Taylor polynomial in
CasADi operations, so a solver differentiating through an exact (zero-order or
first-order hold) discretisation gets exact derivatives with respect to the parameters
that enter ``M``.
"""

from __future__ import annotations

import math

import casadi as ca

__all__ = ["TAYLOR_DEGREE", "expm_taylor", "squarings_for"]

#: Taylor degree of :func:`expm_taylor`; with ``||M / 2^s|| <= 1/2`` the truncation
#: error is below ``0.5^17 / 17! ~ 2e-20`` relative.
TAYLOR_DEGREE = 16


def squarings_for(norm: float) -> int:
    """Number of squarings ``s`` so that ``norm / 2^s <= 1/2``.

    Parameters
    ----------
    norm : float
        An upper bound of ``||A h||_1``.

    Returns
    -------
    int
        ``s >= 0``.
    """
    return max(0, math.ceil(math.log2(max(norm, 1e-300) / 0.5)))


def expm_taylor(M: ca.MX, squarings: int, degree: int = TAYLOR_DEGREE) -> ca.MX:
    """Symbolic matrix exponential by scaling, Taylor polynomial and squaring.

    Parameters
    ----------
    M : casadi.MX
        Square matrix expression.
    squarings : int
        ``s``; must satisfy ``||M|| / 2^s <= 1/2`` for every value ``M`` takes.
    degree : int
        Taylor degree.

    Returns
    -------
    casadi.MX
        ``expm(M)``.
    """
    n = M.shape[0]
    eye = ca.MX.eye(n)
    B = M / (2.0**squarings)
    T = eye
    for k in range(degree, 0, -1):
        T = eye + ca.mtimes(B, T) / k
    for _ in range(squarings):
        T = ca.mtimes(T, T)
    return T

