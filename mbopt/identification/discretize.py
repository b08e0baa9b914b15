"""Exact simulation of model C on a time grid (numeric).

The load is piecewise constant (on in ``[t_on, t_off)``) or, for measured series and
time expressions, linear between nodes; on every grid interval of length ``h`` the
state then maps exactly by one matrix exponential of an augmented matrix
(:mod:`mbopt.numerics.lti`). The grids are in :mod:`mbopt.identification.grid`; the
symbolic discretisation the identification problem differentiates is
:class:`mbopt.numerics.step_exponentials.StepExponentials`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt.identification.grid import BaseGrid, TimeGrid
from mbopt.numerics.lti import augmented_step, zoh_step

__all__ = ["simulate_loaded", "simulate_states"]


def simulate_states(A: NDArray[np.float64], B: NDArray[np.float64], u0: ArrayLike,
                    grid: TimeGrid | BaseGrid) -> NDArray[np.float64]:
    """States at every node, from rest at ``t = 0`` (numeric, :func:`mbopt.numerics.lti.zoh_step`).

    Parameters
    ----------
    A, B : ndarray
        State-space matrices.
    u0 : array_like
        Load while on.
    grid : TimeGrid or BaseGrid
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
        Phi, Gamma = zoh_step(A, (Bu if on else np.zeros(nx))[:, None], h)
        maps[(h, on)] = (Phi, Gamma[:, 0])
    X = np.zeros((len(grid.nodes), nx))
    for k, (h, on) in enumerate(zip(grid.steps, grid.on, strict=True)):
        Phi, g = maps[(float(h), bool(on))]
        X[k + 1] = Phi @ X[k] + g
    return X


def simulate_loaded(A: NDArray[np.float64], B: NDArray[np.float64],
                    shapes: NDArray[np.float64], sigma: NDArray[np.float64],
                    rho: NDArray[np.float64] | None, nodes: NDArray[np.float64],
                    x0: ArrayLike | None = None) -> NDArray[np.float64]:
    """States at every node for loads ``shapes @ (sigma_k + rho_k (t - n_k))`` on each
    interval (numeric, scipy's expm of the augmented matrix, exact).

    Parameters
    ----------
    A, B : ndarray
        State-space matrices.
    shapes : ndarray, shape (nu, nc)
        Projected load of each component.
    sigma, rho : ndarray, shape (len(nodes) - 1, nc)
        Signal at the start of each interval and its slope (``None``: held).
    nodes : ndarray
        Node times, from 0.
    x0 : array_like, optional
        State at ``nodes[0]`` (default: at rest).

    Returns
    -------
    ndarray, shape (len(nodes), nx)
        States.
    """
    nx = A.shape[0]
    Bs = B @ shapes
    steps = np.round(np.diff(np.asarray(nodes, dtype=float)), 12)
    maps: dict[float, NDArray[np.float64]] = {}
    X = np.zeros((len(nodes), nx))
    if x0 is not None:
        X[0] = np.asarray(x0, dtype=float)
    for k, h in enumerate(steps.tolist()):
        if h not in maps:
            maps[h] = augmented_step(A, Bs, h, linear=rho is not None)
        aug = np.concatenate([X[k], sigma[k]] + ([] if rho is None else [rho[k]]))
        X[k + 1] = maps[h] @ aug
    return X
