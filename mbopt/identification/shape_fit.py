"""Model C's output rows as smooth functions of the sensor position (Chebyshev fits),
so CasADi can differentiate the information with respect to where the sensors are."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt.errors import ConfigError

__all__ = ["SHAPE_DEGREE", "SHAPE_TOL", "ShapeFit"]

#: Degree of the Chebyshev fits of the output rows (mode shapes are entire functions;
#: degree 40 fits the thesis's modes to ~1e-14, checked at build time).
SHAPE_DEGREE = 40
#: Largest accepted error of those fits (relative to the largest row entry).
SHAPE_TOL = 1e-9


class ShapeFit:
    """Output rows ``w(x) = c_w(x) . x_state`` and ``psi(x)`` as smooth functions of ``x``.

    Chebyshev fits (degree :data:`SHAPE_DEGREE`) of the rows of
    :meth:`mbopt.models.sensing.SensingModel.output_matrices`, restricted to the modal
    coordinates that enter (``a`` for ``w``, ``b`` for ``psi``), so CasADi can
    differentiate them with respect to the sensor position.

    Parameters
    ----------
    model : SensingModel
        The model.

    Attributes
    ----------
    error : float
        Largest fit error on a check grid of 1001 points, relative to the largest entry.
    """

    def __init__(self, model: Any) -> None:
        self.nw, self.nq = int(model.nw), int(model.nw + model.npsi)
        k = np.arange(SHAPE_DEGREE + 1)
        xn = 0.5 * (1.0 - np.cos(np.pi * (k + 0.5) / (SHAPE_DEGREE + 1)))
        self._model = model
        rows = self._rows(xn)
        self.coef = np.polynomial.chebyshev.chebfit(2.0 * xn - 1.0, rows, SHAPE_DEGREE)
        xc = np.linspace(0.0, 1.0, 1001)
        exact = self._rows(xc)
        fit = np.polynomial.chebyshev.chebval(2.0 * xc - 1.0, self.coef).T
        self.error = float(np.abs(fit - exact).max() / np.abs(exact).max())
        if self.error > SHAPE_TOL:
            raise ConfigError(f"the Chebyshev fit of the mode shapes misses by "
                              f"{self.error:.2e} > {SHAPE_TOL:g}; use fewer modes")

    def _rows(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        Cw, Cp, _ = self._model.output_matrices(x)
        return np.hstack([Cw[:, :self.nw], Cp[:, self.nw:self.nq]])  # (len(x), nq)

    def rows(self, x: ArrayLike) -> NDArray[np.float64]:
        """Exact rows at positions ``x`` (numeric, from the mode shapes).

        Parameters
        ----------
        x : array_like
            Positions in ``[0, 1]``.

        Returns
        -------
        ndarray, shape (len(x), nq)
            ``w(x)`` weights of ``a`` then ``psi(x)`` weights of ``b``; columns of the
            other channel are zero.
        """
        return self._rows(np.atleast_1d(np.asarray(x, dtype=float)))

    def symbolic(self, x: ca.MX) -> ca.MX:
        """The fitted row at a symbolic position (Clenshaw recurrence).

        Parameters
        ----------
        x : casadi.MX
            Scalar position.

        Returns
        -------
        casadi.MX
            Row vector ``(1, nq)``.
        """
        s = 2.0 * x - 1.0
        b1 = ca.MX.zeros(1, self.nq)
        b2 = ca.MX.zeros(1, self.nq)
        for j in range(SHAPE_DEGREE, 0, -1):
            b1, b2 = 2.0 * s * b1 - b2 + ca.DM(self.coef[j][None, :]), b1
        return s * b1 - b2 + ca.DM(self.coef[0][None, :])
