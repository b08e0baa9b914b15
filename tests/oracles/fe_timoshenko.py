"""Independent finite-element model of the free-free Timoshenko beam (test oracle).

Nondimensional equations on ``x in [0, 1]`` (``alpha3``: distributed springs)::

    w_tt = (w_x - psi)_x - alpha3 w
    alpha1 psi_tt = psi_xx + alpha1 alpha2 (w_x - psi)

Free ends carry only natural boundary conditions (``w_x - psi = 0`` and
``psi_x = 0``), so nothing is imposed on the discrete space.  Multiplying the
first equation by ``alpha1 alpha2`` makes the weak form symmetric: with
``u = (w, psi)`` and test functions ``(v, phi)``, ``K u = omega^2 M u`` where::

    m(u, (v, phi)) = int alpha1 alpha2 w v + alpha1 psi phi dx
    a(u, (v, phi)) = int alpha1 alpha2 (w_x - psi)(v_x - phi) + psi_x phi_x
                         + alpha1 alpha2 alpha3 w v dx

Discretisation: ``n_elem`` equal elements, continuous Lagrange elements of
``degree`` p on equispaced nodes for both ``w`` and ``psi`` (equal-order, so
low p with large ``alpha2`` shows shear locking), element integrals by
``p + 1`` point Gauss-Legendre quadrature, which is exact for the degree-``2p``
integrands (full integration).  The dense generalised symmetric eigenproblem
is solved by ``scipy.linalg.eigh`` for its lowest eigenvalues.  For a smooth
mode the eigenvalue error is ``O(h^(2p))``.

Static shape tracking on legs (model A, thesis eqs 4.4b,c without time
derivatives), :func:`fe_static`: with leg gains ``alpha3`` (springs on ``w``)
and ``alpha4`` (rotational legs driven by the substrate curvature ``eta''``)::

    -w'' + psi' + alpha3 w = alpha3 eta
    -psi'' - alpha4 psi' - alpha1 alpha2 (w' - psi) = -alpha4 eta''

in the weak form obtained by integrating only the second-derivative terms by
parts, for all test functions ``(v, phi)``::

    int w' v' - psi v' + alpha3 w v dx                        = int alpha3 eta v dx
    int psi' phi' - alpha4 psi' phi + alpha1 alpha2 (psi - w') phi dx = -int alpha4 eta'' phi dx

(free ends: natural conditions only, nothing imposed).  The ``alpha4 psi' phi``
term makes the matrix non-symmetric; it is assembled sparse and solved by a
general sparse LU.  Same elements as above; element matrices by ``p + 1``
Gauss points (exact), load integrals by ``p + 3`` points (exact for
polynomial ``eta`` up to degree ``p + 5``).  For a smooth solution the L2 error
is ``O(h^(p+1))``.

Only numpy and scipy are used; this module deliberately knows nothing of mbopt.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import eigh
from scipy.sparse.linalg import spsolve

__all__ = ["FEModes", "FEStatic", "element_gauss", "fe_frequencies", "fe_modes", "fe_rigid_shares",
           "fe_static"]


def _lagrange(xi: NDArray[np.float64], degree: int) -> tuple[NDArray[np.float64],
                                                             NDArray[np.float64]]:
    """Lagrange shape functions on equispaced nodes of [-1, 1] and their
    derivatives at points ``xi``; both of shape (len(xi), degree + 1)."""
    nodes = np.linspace(-1.0, 1.0, degree + 1)
    N = np.ones((len(xi), degree + 1))
    dN = np.zeros((len(xi), degree + 1))
    for i in range(degree + 1):
        others = [j for j in range(degree + 1) if j != i]
        denom = np.prod(nodes[i] - nodes[others])
        factors = xi[:, None] - nodes[others][None, :]  # (len(xi), degree)
        N[:, i] = np.prod(factors, axis=1) / denom
        for k in range(degree):  # product rule: drop one factor at a time
            dN[:, i] += np.prod(np.delete(factors, k, axis=1), axis=1) / denom
    return N, dN


@dataclass(frozen=True)
class FEModes:
    """Lowest FE eigenpairs. ``w``/``psi``: nodal coefficients, shape (modes, nodes)."""

    omega: NDArray[np.float64]
    w: NDArray[np.float64]
    psi: NDArray[np.float64]
    n_elem: int
    degree: int

    def _interp(self, coef: NDArray[np.float64], x: ArrayLike) -> NDArray[np.float64]:
        xa = np.atleast_1d(np.asarray(x, dtype=float))
        e = np.clip(np.floor(xa * self.n_elem).astype(int), 0, self.n_elem - 1)
        xi = 2.0 * (xa * self.n_elem - e) - 1.0
        N, _ = _lagrange(xi, self.degree)
        idx = e[:, None] * self.degree + np.arange(self.degree + 1)[None, :]
        return np.einsum("mjk,jk->mj", coef[:, idx], N)

    def W(self, x: ArrayLike) -> NDArray[np.float64]:
        """Deflection of every mode at ``x``, shape (modes, len(x))."""
        return self._interp(self.w, x)

    def Psi(self, x: ArrayLike) -> NDArray[np.float64]:
        """Rotation of every mode at ``x``, shape (modes, len(x))."""
        return self._interp(self.psi, x)


def fe_modes(alpha1: float, alpha2: float, alpha3: float = 0.0, n_elem: int = 200,
             degree: int = 3, n_modes: int = 12) -> FEModes:
    """Lowest ``n_modes`` eigenpairs (rigid-body modes included), ascending."""
    p = degree
    h = 1.0 / n_elem
    xi, wq = np.polynomial.legendre.leggauss(p + 1)
    N, dN = _lagrange(xi, p)
    dN = dN * (2.0 / h)  # d/dx
    wq = wq * (h / 2.0)  # dx
    NN = np.einsum("q,qi,qj->ij", wq, N, N)
    DD = np.einsum("q,qi,qj->ij", wq, dN, dN)
    DN = np.einsum("q,qi,qj->ij", wq, dN, N)  # int N_i' N_j
    s = alpha1 * alpha2
    # element blocks, dofs ordered (w_0..w_p, psi_0..psi_p)
    Ke = np.block([[s * DD + s * alpha3 * NN, -s * DN], [-s * DN.T, s * NN + DD]])
    Me = np.block([[s * NN, np.zeros_like(NN)], [np.zeros_like(NN), alpha1 * NN]])

    n_nodes = n_elem * p + 1
    K = np.zeros((2 * n_nodes, 2 * n_nodes))
    M = np.zeros_like(K)
    for e in range(n_elem):
        loc = e * p + np.arange(p + 1)
        dofs = np.concatenate([loc, n_nodes + loc])
        K[np.ix_(dofs, dofs)] += Ke
        M[np.ix_(dofs, dofs)] += Me
    lam, vec = eigh(K, M, subset_by_index=[0, n_modes - 1])
    omega = np.sqrt(np.clip(lam, 0.0, None))
    return FEModes(omega=omega, w=vec[:n_nodes].T, psi=vec[n_nodes:].T,
                   n_elem=n_elem, degree=p)


def fe_frequencies(alpha1: float, alpha2: float, alpha3: float = 0.0, n_elem: int = 200,
                   degree: int = 3, n_modes: int = 12) -> NDArray[np.float64]:
    """Lowest ``n_modes`` FE natural frequencies, ascending; for ``alpha3 = 0``
    the first two (rigid-body) are ~0."""
    return fe_modes(alpha1, alpha2, alpha3, n_elem, degree, n_modes).omega


def fe_rigid_shares(modes: FEModes, alpha2: float) -> NDArray[np.float64]:
    """Rigid-body share of every FE mode: the fraction of its kinetic norm
    ``int w^2 + psi^2/alpha2 dx`` (the FE mass divided by ``alpha1 alpha2``) that lies in
    the span of the rigid motions ``(w, psi) = (1, 0)`` and ``(x - 1/2, 1)``.

    The two are orthogonal in that inner product (``int x - 1/2 dx = 0``), so the share
    is ``(<u, t>^2 / <t, t> + <u, r>^2 / <r, r>) / <u, u>`` with ``<t, t> = 1`` and
    ``<r, r> = 1/12 + 1/alpha2``.  Integrals by ``degree + 2`` Gauss points per element,
    exact for these polynomial integrands.  No symmetry is assumed.
    """
    x, w = element_gauss(modes.n_elem, modes.degree + 2)
    W, P = modes.W(x), modes.Psi(x)
    norm = (W * W) @ w + (P * P) @ w / alpha2
    t = W @ w
    r = (W * (x - 0.5)) @ w + P @ w / alpha2
    return np.asarray((t * t + r * r / (1.0 / 12.0 + 1.0 / alpha2)) / norm)


# ---------------------------------------------------------------------- static legs


@dataclass(frozen=True)
class FEStatic:
    """Static FE solution. ``w``/``psi``: nodal coefficients, shape (nodes,)."""

    w: NDArray[np.float64]
    psi: NDArray[np.float64]
    n_elem: int
    degree: int

    def _eval(self, coef: NDArray[np.float64], x: ArrayLike,
              derivative: bool) -> NDArray[np.float64]:
        xa = np.atleast_1d(np.asarray(x, dtype=float))
        e = np.clip(np.floor(xa * self.n_elem).astype(int), 0, self.n_elem - 1)
        xi = 2.0 * (xa * self.n_elem - e) - 1.0
        N, dN = _lagrange(xi, self.degree)
        idx = e[:, None] * self.degree + np.arange(self.degree + 1)[None, :]
        if derivative:
            return np.einsum("jk,jk->j", coef[idx], dN) * (2.0 * self.n_elem)
        return np.einsum("jk,jk->j", coef[idx], N)

    def W(self, x: ArrayLike) -> NDArray[np.float64]:
        """Deflection ``w`` at ``x``."""
        return self._eval(self.w, x, False)

    def dW(self, x: ArrayLike) -> NDArray[np.float64]:
        """Slope ``w'`` at ``x`` (one-sided inside the element holding ``x``)."""
        return self._eval(self.w, x, True)

    def Psi(self, x: ArrayLike) -> NDArray[np.float64]:
        """Rotation ``psi`` at ``x``."""
        return self._eval(self.psi, x, False)

    def dPsi(self, x: ArrayLike) -> NDArray[np.float64]:
        """Curvature ``psi'`` at ``x`` (one-sided inside the element holding ``x``)."""
        return self._eval(self.psi, x, True)


def element_gauss(n_elem: int, order: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Composite Gauss-Legendre rule on ``[0, 1]`` with one panel per element.

    ``order`` points per element: exact for piecewise polynomials of degree
    ``2 order - 1`` on this mesh (and for products of FE fields of a mesh whose
    elements nest in these).  Returns nodes (ascending) and weights.
    """
    t, wt = np.polynomial.legendre.leggauss(order)
    x = ((np.arange(n_elem)[:, None] + (t[None, :] + 1.0) / 2.0) / n_elem).ravel()
    return x, np.tile(wt / (2.0 * n_elem), n_elem)


def fe_static(alpha1: float, alpha2: float, alpha3: float, alpha4: float,
              eta: Callable[[NDArray[np.float64]], NDArray[np.float64]],
              eta_xx: Callable[[NDArray[np.float64]], NDArray[np.float64]],
              n_elem: int = 64, degree: int = 3) -> FEStatic:
    """Static shape-tracking solution on the free beam (weak form in the module
    docstring); ``eta``/``eta_xx``: vectorised substrate profile and curvature."""
    p = degree
    h = 1.0 / n_elem
    xi, wq = np.polynomial.legendre.leggauss(p + 1)
    N, dN = _lagrange(xi, p)
    dN = dN * (2.0 / h)
    wq = wq * (h / 2.0)
    NN = np.einsum("q,qi,qj->ij", wq, N, N)
    DD = np.einsum("q,qi,qj->ij", wq, dN, dN)
    DN = np.einsum("q,qi,qj->ij", wq, dN, N)  # int N_i' N_j (test i differentiated)
    s = alpha1 * alpha2
    # rows: test functions (v_0..v_p, phi_0..phi_p); columns: (w_0..w_p, psi_0..psi_p)
    Ke = np.block([[DD + alpha3 * NN, -DN],
                   [-s * DN.T, DD - alpha4 * DN.T + s * NN]])
    xl, wl = np.polynomial.legendre.leggauss(p + 3)
    NL, _ = _lagrange(xl, p)
    wl = wl * (h / 2.0)

    n_nodes = n_elem * p + 1
    rows, cols, vals = [], [], []
    F = np.zeros(2 * n_nodes)
    for e in range(n_elem):
        loc = e * p + np.arange(p + 1)
        dofs = np.concatenate([loc, n_nodes + loc])
        rows.append(np.repeat(dofs, dofs.size))
        cols.append(np.tile(dofs, dofs.size))
        vals.append(Ke.ravel())
        x = (e + (xl + 1.0) / 2.0) * h
        F[loc] += alpha3 * (wl * np.asarray(eta(x), dtype=float)) @ NL
        F[n_nodes + loc] -= alpha4 * (wl * np.asarray(eta_xx(x), dtype=float)) @ NL
    K = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(2 * n_nodes, 2 * n_nodes))  # duplicates are summed
    u = spsolve(K, F)
    return FEStatic(w=u[:n_nodes], psi=u[n_nodes:], n_elem=n_elem, degree=p)
