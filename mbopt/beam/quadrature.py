"""Composite Gauss-Legendre quadrature on [0, 1]."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mbopt._validate import count

__all__ = ["gauss_legendre"]


def gauss_legendre(*, panels: int = 8, order: int = 16) -> tuple[NDArray[np.float64],
                                                                  NDArray[np.float64]]:
    """Nodes and weights of composite Gauss-Legendre quadrature on ``[0, 1]``.

    Parameters
    ----------
    panels : int
        Number of equal sub-intervals.
    order : int
        Gauss points per panel (exact for polynomials of degree ``2 order - 1``).

    Returns
    -------
    x, w : ndarray
        Nodes (ascending) and weights (summing to 1).
    """
    panels = count("panels", panels)
    order = count("order", order)
    t, wt = np.polynomial.legendre.leggauss(order)
    h = 1.0 / panels
    left = h * np.arange(panels)[:, None]
    x = (left + h * (t[None, :] + 1.0) / 2.0).ravel()
    w = np.tile(wt * h / 2.0, panels)
    return x, w
