"""Mode shapes on the half-beam grid: nodal states, states between nodes, rigid shares.

A mode is stored as its states ``(W, Psi, M, Q)`` at the ``2^L + 1`` nodes of
``[0, 1/2]`` (the null vector of the assembled dynamic stiffness,
:mod:`mbopt.beam.roots`), so its shape stays accurate when the evanescent solutions
grow by many orders of magnitude over the beam (stiff springs, slender beams); the
other half follows by parity.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mbopt.beam.roots import element_stiffness
from mbopt.beam.transfer import expm_batch, system_matrices
from mbopt.errors import SolverError

__all__ = ["half_states", "mode_nodes", "rigid_body_share"]

# Dof of the node at x = 1/2 removed by the symmetry condition: Psi (sym), W (anti)
_BC_DOF = {"sym": 1, "anti": 0}

_EPS = float(np.finfo(float).eps)
_SHARE_GAUSS = 16  # Gauss points per element for the rigid share (exact to ~1e-16)
_GAUSS_T, _GAUSS_W = np.polynomial.legendre.leggauss(_SHARE_GAUSS)


#: Up to this size the banded system is solved densely by numpy (LAPACK gesv, partial
#: pivoting like gbsv): ~20 ms at the limit, and ``mbopt modes`` does not pay for
#: importing scipy.linalg (about 0.5 s).
DENSE_MAX = 1024


def _solve_band(ab: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Solve the system in LAPACK band storage (3 sub- and 3 super-diagonals)."""
    N = ab.shape[1]
    if N > DENSE_MAX:
        from scipy.linalg import solve_banded

        return np.asarray(solve_banded((3, 3), ab, x, check_finite=False))
    A = np.zeros((N, N))
    for d in range(-3, 4):  # ab[3 + i - j, j] = A[i, j]
        j = np.arange(max(0, -d), min(N, N - d))
        A[j + d, j] = ab[3 + d, j]
    return np.asarray(np.linalg.solve(A, x), dtype=np.float64)


def mode_nodes(omega: float, family: str, L: int, alpha1: float, alpha2: float,
               alpha3: float) -> NDArray[np.float64]:
    """States ``(W, Psi, M, Q)`` of one mode at the ``2^L + 1`` nodes of ``[0, 1/2]``.

    The nodal displacements are the null vector of the assembled dynamic stiffness
    at ``omega`` (inverse iteration with a banded LU), the end forces of each element
    follow from its stiffness.  Unlike a shooting solution from ``x = 0`` nothing
    grows faster than ``exp(|lambda| h)``, ``h`` the element length.

    Parameters
    ----------
    omega : float
        A natural frequency of the family.
    family : {"sym", "anti"}
        Symmetric or antisymmetric modes.
    L : int
        Grid level: ``2^L`` elements on the half beam (at least
        :func:`mbopt.beam.roots.grid_levels` at ``omega``).
    alpha1, alpha2, alpha3 : float
        Nondimensional groups (see :class:`mbopt.beam.Groups`).

    Returns
    -------
    ndarray, shape (2^L + 1, 4)
        ``(W, Psi, M, Q)`` at each node, unnormalised.

    Raises
    ------
    SolverError
        If the null vector's residual is not small (``omega`` is not a natural
        frequency of the family).
    """
    m = 2**L
    h = 0.5 / m
    K00, K01, K11 = (k[0] for k in element_stiffness(np.array([omega]), h, alpha1, alpha2,
                                                     alpha3))
    N = 2 * (m + 1)
    D = np.zeros((m + 1, 2, 2))
    D[:-1] += K00
    D[1:] += K11
    ab = np.zeros((7, N))  # LAPACK band storage, 3 sub- and 3 super-diagonals
    node = np.arange(m + 1)
    for p in range(2):
        for q in range(2):
            i, j = 2 * node + p, 2 * node + q
            ab[3 + i - j, j] += D[:, p, q]
            i, j = 2 * node[:-1] + p, 2 * node[1:] + q
            ab[3 + i - j, j] += K01[p, q]
            ab[3 + j - i, i] += K01[p, q]
    bc = 2 * m + _BC_DOF[family]
    ab[:, bc] = 0.0
    for col in range(max(0, bc - 3), min(N, bc + 4)):
        ab[3 + bc - col, col] = 0.0
    ab[3, bc] = 1.0
    scale = float(np.abs(ab).max())

    def apply(x: NDArray[np.float64]) -> NDArray[np.float64]:
        d = x.reshape(m + 1, 2)
        r = np.einsum("ipq,iq->ip", D, d)
        r[:-1] += d[1:] @ K01.T
        r[1:] += d[:-1] @ K01
        out = r.ravel()
        out[bc] = 0.0
        return out

    x = np.random.default_rng(0).standard_normal(N)  # fixed start: reproducible shapes
    x[bc] = 0.0
    band = ab
    for _ in range(3):  # inverse iteration; the null direction gains ~1/eps per solve
        try:
            y = _solve_band(band, x)
        except np.linalg.LinAlgError:  # exactly singular: shift off the eigenvalue
            band = ab.copy()
            band[3] -= 64.0 * _EPS * scale
            band[3, bc] = 1.0
            continue
        y[bc] = 0.0
        x = y / np.abs(y).max()
    res = float(np.abs(apply(x)).max()) / scale
    if not res < 1e-8:
        raise SolverError(f"{family} mode at omega = {omega:.10g}: nodal residual {res:.1e}",
                          status="degenerate_mode")
    d = x.reshape(m + 1, 2)
    F = np.empty_like(d)  # (Q, M) at every node
    F[:-1] = -(d[:-1] @ K00.T + d[1:] @ K01.T)
    F[-1] = d[-2] @ K01 + K11 @ d[-1]
    return np.column_stack([d[:, 0], d[:, 1], F[:, 1], F[:, 0]])


def half_states(omega: NDArray[np.float64], nodes: NDArray[np.float64], L: int,
                xr: NDArray[np.float64], alpha1: float, alpha2: float,
                alpha3: float) -> NDArray[np.float64]:
    """States ``(W, Psi, M, Q)`` of modes stored on a half-beam grid, at any positions.

    ``T(omega, x - x_e)`` applied to the state at the left node ``x_e`` of the
    element holding ``x``.

    Parameters
    ----------
    omega : ndarray, shape (modes,)
        Each mode's natural frequency.
    nodes : ndarray, shape (modes, 2^L + 1, 4)
        Each mode's nodal states (:func:`mode_nodes`).
    L : int
        Grid level of ``nodes``.
    xr : ndarray
        Positions in ``[0, 1/2]``.
    alpha1, alpha2, alpha3 : float
        Nondimensional groups (see :class:`mbopt.beam.Groups`).

    Returns
    -------
    ndarray, shape (modes, len(xr), 4)
        ``(W, Psi, M, Q)`` of each mode at each position.
    """
    m = 2**L
    h = 0.5 / m
    e = np.clip(np.floor(xr / h).astype(int), 0, m - 1)
    xi = xr - e * h
    A = system_matrices(omega, alpha1, alpha2, alpha3)
    T = expm_batch(A[:, None, :, :] * xi[None, :, None, None])
    return np.asarray(np.einsum("mpjk,mpk->mpj", T, nodes[:, e, :]))


def rigid_body_share(omega: float, symmetric: bool, nodes: NDArray[np.float64], L: int,
                     alpha1: float, alpha2: float, alpha3: float) -> float:
    """Fraction of the mode's kinetic norm ``int W^2 + Psi^2/alpha2`` in the rigid span.

    By parity a symmetric mode can only project on the translation ``(1, 0)`` and an
    antisymmetric one on the rotation ``(x - 1/2, 1)``, whose squared norm is
    ``1/12 + 1/alpha2``.  Gauss quadrature, 16 points on each element of the half beam.

    Parameters
    ----------
    omega : float
        The mode's natural frequency.
    symmetric : bool
        Whether the mode is symmetric about ``x = 1/2``.
    nodes : ndarray, shape (2^L + 1, 4)
        The mode's nodal states (:func:`mode_nodes`).
    L : int
        Grid level of ``nodes``.
    alpha1, alpha2, alpha3 : float
        Nondimensional groups (see :class:`mbopt.beam.Groups`).

    Returns
    -------
    float
        The rigid-body share, in ``[0, 1]``.
    """
    m = 2**L
    h = 0.5 / m
    xi = 0.5 * h * (_GAUSS_T + 1.0)
    w = 0.5 * h * _GAUSS_W
    A = system_matrices(np.array([omega]), alpha1, alpha2, alpha3)[0]
    T = expm_batch(A[None, :, :] * xi[:, None, None])
    y = np.einsum("qjk,ek->eqj", T, nodes[:-1])  # (elements, points, 4)
    W, P = y[..., 0], y[..., 1]
    norm = 2.0 * float(np.sum(w * (W * W + P * P / alpha2)))
    if symmetric:
        proj, rr = 2.0 * float(np.sum(w * W)), 1.0
    else:
        x = h * np.arange(m)[:, None] + xi[None, :]
        proj = 2.0 * float(np.sum(w * (W * (x - 0.5) + P / alpha2)))
        rr = 1.0 / 12.0 + 1.0 / alpha2
    return proj * proj / (norm * rr)
