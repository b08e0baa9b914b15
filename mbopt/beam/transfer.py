"""First-order system of the Timoshenko beam's modes and its transfer matrices.

With the bending moment ``M = Psi'`` and the shear force ``Q = alpha1 alpha2 (W' - Psi)``
the state ``y = (W, Psi, M, Q)`` of the spatial eigenproblem (see
:mod:`mbopt.beam.modes`) obeys ``y' = A(omega) y``::

    W' = Psi + Q / (alpha1 alpha2)      Psi' = M
    M' = -alpha1 omega^2 Psi - Q         Q' = -alpha1 alpha2 (omega^2 - alpha3) W

(this scaling keeps ``A`` well conditioned in the Euler-Bernoulli limit
``alpha1 alpha2 -> infinity``, where the state ``(W, W', Psi, Psi')`` is not),
with transfer matrix ``expm(A x)``.  The modes split into those symmetric about
``x = 1/2`` (``Psi(1/2) = Q(1/2) = 0``) and antisymmetric ones
(``W(1/2) = M(1/2) = 0``), so each family is a problem on the half beam
``[0, 1/2]`` with its own characteristic determinant.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["expm_batch", "family_det", "system_matrices", "transfer_matrix"]

# State y = (W, Psi, M, Q). Free-end states at x = 0: y0 = P @ (W0, Psi0)
_P0 = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
# Rows picking the symmetry conditions at x = 1/2
_ROWS = {
    "sym": np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]),
    "anti": np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]),
}


def system_matrices(omega: NDArray[np.float64], alpha1: float, alpha2: float,
                    alpha3: float) -> NDArray[np.float64]:
    """First-order system matrices ``A(omega)`` of the state ``(W, Psi, M, Q)``.

    Parameters
    ----------
    omega : ndarray
        Nondimensional angular frequencies (any shape).
    alpha1, alpha2, alpha3 : float
        Nondimensional groups (see :class:`mbopt.beam.Groups`).

    Returns
    -------
    ndarray, shape (*omega.shape, 4, 4)
        One matrix per frequency.
    """
    om2 = np.asarray(omega, dtype=float) ** 2
    s = alpha1 * alpha2
    A = np.zeros((*om2.shape, 4, 4))
    A[..., 0, 1] = 1.0
    A[..., 0, 3] = 1.0 / s
    A[..., 1, 2] = 1.0
    A[..., 2, 1] = -alpha1 * om2
    A[..., 2, 3] = -1.0
    A[..., 3, 0] = -s * (om2 - alpha3)
    return A


def expm_batch(A: NDArray[np.float64]) -> NDArray[np.float64]:
    """Matrix exponential of a stack of small matrices, vectorised.

    Scaling and squaring with a degree-16 Taylor polynomial: after scaling,
    ``||A / 2^s||_inf <= 1/2``, where the truncation error is below
    ``0.5^17 / 17! < 1e-19`` relative.  Checked against ``scipy.linalg.expm``
    in the tests.

    Parameters
    ----------
    A : ndarray, shape (..., k, k)
        Stack of square matrices.

    Returns
    -------
    ndarray, shape (..., k, k)
        ``expm`` of each matrix.
    """
    A = np.asarray(A, dtype=float)
    norm = np.abs(A).sum(axis=-1).max(axis=-1)
    s = np.maximum(0, np.ceil(np.log2(np.maximum(norm, 1e-300) / 0.5))).astype(int)
    B = A / (2.0 ** s)[..., None, None]
    eye = np.broadcast_to(np.eye(A.shape[-1]), A.shape)
    T = eye.copy()
    for k in range(16, 0, -1):  # Horner: I + B/1 (I + B/2 (I + ...))
        T = eye + (B @ T) / k
    smax = int(s.max()) if s.size else 0
    for j in range(smax):
        sq = T @ T
        todo = (s > j)[..., None, None]
        T = np.where(todo, sq, T)
    return T


def transfer_matrix(omega: float, x: float, *, alpha1: float, alpha2: float,
                    alpha3: float = 0.0) -> NDArray[np.float64]:
    """Transfer matrix ``expm(A(omega) x)`` of the state ``(W, Psi, M, Q)``.

    ``M = Psi'`` is the bending moment and ``Q = alpha1 alpha2 (W' - Psi)`` the
    shear force, both nondimensional (see :mod:`mbopt.beam.transfer`).

    Parameters
    ----------
    omega : float
        Nondimensional angular frequency.
    x : float
        Position along the beam.
    alpha1, alpha2, alpha3 : float
        Nondimensional groups (see :class:`mbopt.beam.Groups`).

    Returns
    -------
    ndarray, shape (4, 4)
        The transfer matrix.
    """
    A = system_matrices(np.array([omega]), alpha1, alpha2, alpha3)[0]
    return np.asarray(expm_batch(A * x))


def family_det(omega: NDArray[np.float64], family: str, alpha1: float, alpha2: float,
               alpha3: float) -> NDArray[np.float64]:
    """Half-beam characteristic determinant of one symmetry family.

    The 2x2 determinant of the family's conditions at ``x = 1/2`` applied to the
    transfer of the free-end states at ``x = 0``; continuous in ``omega`` and zero at
    the family's natural frequencies.

    Parameters
    ----------
    omega : ndarray
        Nondimensional angular frequencies (any shape).
    family : {"sym", "anti"}
        Symmetric (``Psi(1/2) = Q(1/2) = 0``) or antisymmetric
        (``W(1/2) = M(1/2) = 0``) modes.
    alpha1, alpha2, alpha3 : float
        Nondimensional groups (see :class:`mbopt.beam.Groups`).

    Returns
    -------
    ndarray, shape omega.shape
        The determinant at each frequency.
    """
    T = expm_batch(system_matrices(omega, alpha1, alpha2, alpha3) * 0.5)
    Mf = _ROWS[family] @ T @ _P0
    return np.asarray(Mf[..., 0, 0] * Mf[..., 1, 1] - Mf[..., 0, 1] * Mf[..., 1, 0])
