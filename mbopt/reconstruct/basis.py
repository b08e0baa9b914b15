"""A smooth basis for substrate profiles: shifted Legendre polynomials on ``[0, 1]``.

``eta(x) = sum_j c_j P_j(2 x - 1)``. The basis functions are also returned as
:class:`mbopt.profiles.Profile` objects, so their projection on the modes is the one
model A uses for any profile (no second copy of the load integrals). The prior's
quadratic forms are exact: ``c' R0 c = int_0^1 eta^2 dx`` and
``c' R2 c = int_0^1 eta_xx^2 dx`` by Gauss-Legendre quadrature of sufficient order.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.polynomial import legendre as npleg
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import count
from mbopt.profiles.profile import Profile

__all__ = ["MAX_TERMS", "ProfileBasis"]

#: Most basis functions (degree ``MAX_TERMS - 1``); beyond it the monomial expansion
#: of the profile expressions loses digits.
MAX_TERMS = 16


@dataclass(frozen=True)
class ProfileBasis:
    """Shifted Legendre polynomials ``P_0 .. P_{terms-1}`` on ``[0, 1]``.

    Parameters
    ----------
    terms : int
        Number of basis functions (``1 <= terms <= 16``).

    Examples
    --------
    >>> b = ProfileBasis(terms=3)
    >>> b.values([0.0, 1.0]).round(12).tolist()
    [[1.0, -1.0, 1.0], [1.0, 1.0, 1.0]]
    """

    terms: int = 8

    def __post_init__(self) -> None:
        object.__setattr__(self, "terms", count("terms", self.terms, minimum=1,
                                                maximum=MAX_TERMS))

    def _coef(self, j: int, derivative: int = 0) -> NDArray[np.float64]:
        c = np.zeros(j + 1)
        c[j] = 1.0
        # d/dx = 2 d/ds with s = 2 x - 1
        return np.asarray(npleg.legder(c, derivative) * 2.0**derivative if derivative
                          else c)

    def values(self, x: ArrayLike, *, derivative: int = 0) -> NDArray[np.float64]:
        """Basis functions (or their derivatives) at ``x``.

        Parameters
        ----------
        x : array_like
            Positions in ``[0, 1]``.
        derivative : int
            0, 1 or 2.

        Returns
        -------
        ndarray, shape (len(x), terms)
            ``Phi[i, j] = d^k P_j(2 x_i - 1) / dx^k``.
        """
        s = 2.0 * np.atleast_1d(np.asarray(x, dtype=float)) - 1.0
        return np.stack([npleg.legval(s, self._coef(j, derivative))
                         for j in range(self.terms)], axis=1)

    def profiles(self) -> list[Profile]:
        """The basis functions as profiles (for model A's load projection).

        Returns
        -------
        list of Profile
            ``P_j(2 x - 1)`` written as a polynomial in ``Profile.x``.
        """
        return list(_legendre_profiles(self.terms))

    def gram(self, *, derivative: int = 0) -> NDArray[np.float64]:
        """``R[j, k] = int_0^1 P_j^(d) P_k^(d) dx``.

        Parameters
        ----------
        derivative : int
            0 (the L2 norm) or 2 (the roughness ``int eta_xx^2``).

        Returns
        -------
        ndarray, shape (terms, terms)
            The Gram matrix (exact: the quadrature integrates degree ``2 terms``).
        """
        xg, wg = np.polynomial.legendre.leggauss(self.terms + 2)
        x = 0.5 * (xg + 1.0)
        V = self.values(x, derivative=derivative)
        return np.asarray((V * (0.5 * wg)[:, None]).T @ V)

    def fit(self, f: ArrayLike, x: ArrayLike) -> NDArray[np.float64]:
        """Least-squares coefficients of samples ``f(x)`` (for the truth in tests).

        Parameters
        ----------
        f, x : array_like
            Samples and their positions.

        Returns
        -------
        ndarray, shape (terms,)
            Coefficients.
        """
        V = self.values(x)
        return np.asarray(np.linalg.lstsq(V, np.asarray(f, dtype=float), rcond=None)[0])


@functools.lru_cache(maxsize=MAX_TERMS)
def _legendre_profiles(terms: int) -> tuple[Profile, ...]:
    """The first ``terms`` shifted Legendre polynomials as (immutable) profiles, built once."""
    s = 2.0 * Profile.x - 1.0
    out = []
    for j in range(terms):
        c = np.zeros(j + 1)
        c[j] = 1.0
        expr = ca.SX(0.0)
        for a in npleg.leg2poly(c)[::-1]:  # Horner
            expr = expr * s + float(a)
        out.append(Profile(expr, name=f"P{j}"))
    return tuple(out)
