"""Exact discretisation of model C on a time grid, numeric and symbolic.

The load is piecewise constant (on in ``[t_on, t_off)``), so on every grid
interval of length ``h`` the state maps exactly as ``x+ = Phi x + g`` with
``[Phi g; 0 1] = expm([A h, B u h; 0 0])``.  The symbolic version
(:func:`mbopt.numerics.expm.expm_taylor`) writes the matrix exponential as scaling and squaring of a
Taylor polynomial in CasADi operations, so Ipopt gets exact derivatives of the
exact discretisation with respect to the parameters.
"""

from __future__ import annotations


import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from mbopt.errors import ConfigError

__all__ = ["TimeGrid", "simulate_states"]

class TimeGrid:
    """Simulation nodes: 0, the load switches and every measurement time.

    Parameters
    ----------
    times : array_like
        Measurement times (any order, repeats allowed), all >= 0.
    t_on, t_off : float
        Load interval.

    Attributes
    ----------
    nodes : ndarray
        Sorted unique node times, starting at 0.
    on : ndarray of bool
        Whether the load acts on interval ``[nodes[k], nodes[k+1])``.
    steps : ndarray
        Interval lengths, rounded to 1e-12 so that equal steps share a matrix.
    """

    def __init__(self, times: ArrayLike, t_on: float, t_off: float) -> None:
        ta = np.asarray(times, dtype=float).ravel()
        if ta.size == 0 or np.any(ta < 0) or not np.all(np.isfinite(ta)):
            raise ConfigError("measurement times must be finite and >= 0")
        pts = [0.0, *ta.tolist()]
        pts += [t for t in (t_on, t_off) if 0.0 <= t <= ta.max()]
        self.nodes = np.unique(np.round(np.asarray(pts), 12))
        mid = 0.5 * (self.nodes[:-1] + self.nodes[1:])
        self.on = (mid >= t_on) & (mid < t_off)
        self.steps = np.round(np.diff(self.nodes), 12)

    def index_of(self, times: ArrayLike) -> NDArray[np.int_]:
        """Node index of each time.

        Parameters
        ----------
        times : array_like
            Times that are nodes.

        Returns
        -------
        ndarray of int
            Indices into :attr:`nodes`.
        """
        ta = np.round(np.asarray(times, dtype=float), 12)
        idx = np.searchsorted(self.nodes, ta)
        return np.asarray(idx, dtype=int)

    def kinds(self) -> list[tuple[float, bool]]:
        """Distinct ``(step, on)`` pairs, one matrix exponential each.

        Returns
        -------
        list of (float, bool)
            Sorted pairs.
        """
        return sorted({(float(h), bool(o)) for h, o in zip(self.steps, self.on, strict=True)})


def simulate_states(A: NDArray[np.float64], B: NDArray[np.float64], u0: ArrayLike,
                    grid: TimeGrid) -> NDArray[np.float64]:
    """States at every node, from rest at ``t = 0`` (numeric, scipy's expm).

    Parameters
    ----------
    A, B : ndarray
        State-space matrices.
    u0 : array_like
        Load while on.
    grid : TimeGrid
        Nodes and load intervals.

    Returns
    -------
    ndarray, shape (len(nodes), nx)
        States.
    """
    nx = A.shape[0]
    Bu = B @ np.asarray(u0, dtype=float)
    maps: dict[tuple[float, bool], tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
    for h, on in grid.kinds():
        Z = np.zeros((nx + 1, nx + 1))
        Z[:nx, :nx] = A * h
        if on:
            Z[:nx, nx] = Bu * h
        E = sla.expm(Z)
        maps[(h, on)] = (E[:nx, :nx], E[:nx, nx])
    X = np.zeros((len(grid.nodes), nx))
    for k, (h, on) in enumerate(zip(grid.steps, grid.on, strict=True)):
        Phi, g = maps[(float(h), bool(on))]
        X[k + 1] = Phi @ X[k] + g
    return X
