"""Exact discretisation of linear time-invariant systems with sampled inputs.

For ``x' = A x + B u(t)`` with ``u`` linear between samples (first-order hold),
one step of length ``h`` is exactly ``x+ = Phi x + G0 u_k + G1 u_{k+1}``, read off
one matrix exponential of an augmented matrix. Shared by models A and C.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from mbopt.errors import ConfigError

__all__ = ["foh_step", "simulate_foh"]


def foh_step(A: NDArray[np.float64], B: NDArray[np.float64],
             dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Exact first-order-hold step matrices.

    Parameters
    ----------
    A, B : ndarray
        System matrices, shapes ``(nx, nx)`` and ``(nx, nu)``.
    dt : float
        Step length.

    Returns
    -------
    Phi, G0, G1 : ndarray
        ``x+ = Phi x + G0 u_k + G1 u_{k+1}``.
    """
    nx, nu = B.shape
    Z = np.zeros((nx + 2 * nu, nx + 2 * nu))
    Z[:nx, :nx] = A * dt
    Z[:nx, nx:nx + nu] = B * dt
    Z[nx:nx + nu, nx + nu:] = np.eye(nu)
    E = sla.expm(Z)
    Phi = E[:nx, :nx]
    G1 = E[:nx, nx:nx + nu]
    G2 = E[:nx, nx + nu:]
    return Phi, G1 - G2, G2


def simulate_foh(A: NDArray[np.float64], B: NDArray[np.float64], t: ArrayLike,
                 U: ArrayLike, x0: ArrayLike | None = None) -> NDArray[np.float64]:
    """States on a time grid for inputs sampled on the same grid (linear in between).

    Parameters
    ----------
    A, B : ndarray
        System matrices.
    t : array_like, shape (N,)
        Strictly increasing times.
    U : array_like, shape (N, nu)
        Input samples.
    x0 : array_like, optional
        Initial state (default zero).

    Returns
    -------
    ndarray, shape (N, nx)
        States; exact for piecewise-linear inputs.
    """
    ta = np.asarray(t, dtype=float).ravel()
    Ua = np.asarray(U, dtype=float)
    nx = A.shape[0]
    if ta.size < 2 or not np.all(np.isfinite(ta)) or np.any(np.diff(ta) <= 0):
        raise ConfigError("t must hold at least two finite, strictly increasing times")
    if Ua.shape != (ta.size, B.shape[1]) or not np.all(np.isfinite(Ua)):
        raise ConfigError(f"inputs must be finite with shape ({ta.size}, {B.shape[1]}), got "
                          f"{Ua.shape}")
    X = np.empty((ta.size, nx))
    X[0] = 0.0 if x0 is None else np.asarray(x0, dtype=float)
    dts = np.round(np.diff(ta), 12)
    steps = {float(dt): foh_step(A, B, float(dt)) for dt in np.unique(dts)}
    if len(steps) == 1:  # uniform grid: input terms of all steps in two products
        Phi, G0, G1 = next(iter(steps.values()))
        drive = Ua[:-1] @ G0.T + Ua[1:] @ G1.T
        PhiT = Phi.T
        for k in range(ta.size - 1):
            X[k + 1] = X[k] @ PhiT + drive[k]
    else:
        for k in range(ta.size - 1):
            Phi, G0, G1 = steps[float(dts[k])]
            X[k + 1] = Phi @ X[k] + G0 @ Ua[k] + G1 @ Ua[k + 1]
    return X
