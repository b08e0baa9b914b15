r"""The stability margin as smooth constraints: tracked eigenvalue pairs.

The margin ``max Re lambda(A(c)) <= -m`` is written with the shifted eigenvalues
``s = lambda + m`` in pairs. Each pair is a complex-conjugate pair or two real
eigenvalues, and both members have ``Re s <= 0`` exactly when

.. math:: g_1 = \tfrac12 \mathrm{Re}(s_a + s_b) \le 0, \qquad
          g_2 = -\mathrm{Re}(s_a s_b) / (1 + m^2) \le 0

(for a conjugate pair ``s_a s_b = |s|^2 >= 0`` and ``g_1 = Re s``; for two reals,
a negative sum and a positive product mean both negative). The sum and the product
are the coefficients of the pair's characteristic polynomial, so they are smooth
where the two members meet and split: at such an exceptional point the rightmost
real eigenvalue behaves like a square root of the design (infinite derivative), and
a constraint on it alone is not differentiable. This is where the optimum of
``valley.toml`` with a high stiffness price sits (price 1e-6, margin 1.5: the slow
pair is critically damped at the margin), and Ipopt, given the rightmost real parts
(:class:`mbopt.design.certificate.AbscissaConstraint`), zigzagged to its iteration
limit there.

The pairs are fixed at the solve's start (:meth:`PairedMargin.reset`: conjugates
together, real eigenvalues in adjacent pairs by value, an odd one alone with
``Re s <= 0``) and followed as the design moves: each evaluation matches the
spectrum to the previous one (:func:`match`, an optimal assignment), so every
constraint keeps its eigenvalues, also when they exchange the rightmost place.
Derivatives come from left and right eigenvectors,
``d lambda / d c_j = u^H (dA/dc_j) v / (u^H v)``, and the constraints' curvature
(for Ipopt's Hessian of the Lagrangian) from central differences of those exact
gradients along the few directions in which ``A`` varies.

Every design is still certified independently afterwards by numpy's ``eigvals``.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from mbopt.design.certificate import EigenConstraint
from mbopt.design.matrices import DesignSystem

__all__ = ["PairedMargin", "match", "pair_spectrum", "spectrum_derivatives"]


def spectrum_derivatives(system: DesignSystem, c: NDArray[np.float64]) -> tuple[
        NDArray[np.complex128], NDArray[np.complex128]]:
    """All eigenvalues of ``A(c)`` and their (complex) gradients.

    Parameters
    ----------
    system : DesignSystem
        ``A(c) = A0 + reshape(LA c)``.
    c : ndarray, shape (nc,)
        Design vector.

    Returns
    -------
    lam : ndarray of complex, shape (nx,)
    dlam : ndarray of complex, shape (nx, nc)
        ``d lambda_i / d c_j``.
    """
    lam, U, V = sla.eig(system.A(c), left=True, right=True)
    # column j of LA is vec(dA/dc_j), column-major: u^H dA v = sum_kl conj(u_k) v_l dA_kl
    W = np.einsum("ki,li->ikl", np.conj(U), V).reshape(lam.size, -1, order="F")
    scale = np.einsum("ki,ki->i", np.conj(U), V)
    # real and imaginary parts apart: numpy's complex-by-real product takes a path
    # without BLAS, 200 times slower here (17 ms against 0.08 ms for K = 256)
    LA = system.LA
    return lam, (W.real @ LA + 1j * (W.imag @ LA)) / scale[:, None]


def match(lam: NDArray[np.complex128], reference: NDArray[np.complex128]) -> NDArray[np.intp]:
    """The order of ``lam`` that continues ``reference``: ``lam[order][j]`` is the
    eigenvalue nearest ``reference[j]`` in an optimal assignment.

    Parameters
    ----------
    lam, reference : ndarray of complex, same size
        Eigenvalues now and at the previous evaluation.

    Returns
    -------
    ndarray of int
    """
    rows, cols = linear_sum_assignment(np.abs(reference[:, None] - lam[None, :]))
    order = np.empty(lam.size, dtype=np.intp)
    order[rows] = cols
    return order


def pair_spectrum(lam: NDArray[np.complex128]) -> tuple[NDArray[np.complex128],
                                                        list[tuple[int, int]], list[int]]:
    """Order a spectrum and pair it: conjugates together, reals adjacent by value.

    Parameters
    ----------
    lam : ndarray of complex
        Eigenvalues of a real matrix.

    Returns
    -------
    ordered : ndarray of complex
        The spectrum, pairs first (by decreasing real part), then a lone real.
    pairs : list of (int, int)
        Index pairs into ``ordered``.
    singles : list of int
        A real eigenvalue left alone (at most one).
    """
    tol = 1e-9 * max(1.0, float(np.abs(lam).max()))
    upper = sorted((z for z in lam if z.imag > tol), key=lambda z: -z.real)
    reals = sorted((z.real for z in lam if abs(z.imag) <= tol), reverse=True)
    groups: list[list[complex]] = [[z, np.conj(z)] for z in upper]
    groups += [[complex(reals[i]), complex(reals[i + 1])] for i in range(0, len(reals) - 1, 2)]
    groups.sort(key=lambda g: -max(v.real for v in g))
    single = [complex(reals[-1])] if len(reals) % 2 else []
    ordered = np.array([v for g in groups for v in g] + single, dtype=complex)
    pairs = [(2 * i, 2 * i + 1) for i in range(len(groups))]
    return ordered, pairs, [ordered.size - 1] if single else []


class PairedMargin(EigenConstraint):
    """``c -> g(c) <= 0``: the margin on tracked eigenvalue pairs (module docstring).

    Parameters
    ----------
    system : DesignSystem
        The design's ``A(c)``.
    margin : float
        The margin ``m``.
    """

    def __init__(self, system: DesignSystem, margin: float) -> None:
        EigenConstraint.__init__(self)
        self.system = system
        self.margin = float(margin)
        self.nc = int(system.LA.shape[1])
        nx = int(system.nx)
        self.count = 2 * (nx // 2) + nx % 2
        #: Which entries are products (the others are sums or lone real parts).
        self.is_product = np.array([i % 2 == 1 and i < 2 * (nx // 2) for i in
                                    range(self.count)])
        self._ref: NDArray[np.complex128] | None = None
        self._pairs: list[tuple[int, int]] = []
        self._singles: list[int] = []
        self._cache: tuple[bytes, tuple[NDArray[np.float64], NDArray[np.float64]]] | None = \
            None
        self._jac = None
        self._curv: _Curvature | None = None
        _, sv, Vt = np.linalg.svd(system.LA, full_matrices=False)
        self.basis = Vt[:int(np.sum(sv > 1e-13 * sv[0]))].T.copy()
        self.construct("paired_margin", {"enable_fd": False})

    # ------------------------------------------------------------------ values
    def reset(self, c: NDArray[np.float64]) -> None:
        """Fix the pairs at ``c`` (the solve's start) and track from there.

        Parameters
        ----------
        c : ndarray
            Design vector.
        """
        lam = np.linalg.eigvals(self.system.A(np.asarray(c, dtype=float))).astype(complex)
        self._ref, self._pairs, self._singles = pair_spectrum(lam)
        self._cache = None

    def _values(self, lam: NDArray[np.complex128], dlam: NDArray[np.complex128]
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        m = self.margin
        q = 1.0 + m * m
        g, jac = [], []
        for a, b in self._pairs:
            sa, sb = lam[a] + m, lam[b] + m
            g += [0.5 * (sa + sb).real, -(sa * sb).real / q]
            jac += [0.5 * (dlam[a] + dlam[b]).real, -(sb * dlam[a] + sa * dlam[b]).real / q]
        for a in self._singles:
            g.append((lam[a] + m).real)
            jac.append(dlam[a].real)
        return np.asarray(g), np.asarray(jac)

    def _tracked(self, c: NDArray[np.float64], reference: NDArray[np.complex128]
                 ) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
        lam, dlam = spectrum_derivatives(self.system, c)
        order = match(lam, reference)
        return lam[order], dlam[order]

    def evaluate(self, c: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                        NDArray[np.float64]]:
        """Constraint values and Jacobian at ``c`` (cached for the last ``c``).

        Parameters
        ----------
        c : ndarray
            Design vector.

        Returns
        -------
        g : ndarray, shape (count,)
        jac : ndarray, shape (count, nc)
        """
        cv = np.asarray(c, dtype=float).ravel()
        key = cv.tobytes()
        if self._cache is None or self._cache[0] != key:
            if self._ref is None:
                self.reset(cv)
            lam, dlam = self._tracked(cv, self._ref)  # type: ignore[arg-type]
            self._ref = lam
            self._cache = (key, self._values(lam, dlam))
        return self._cache[1]

    def margin_derivative(self, c: NDArray[np.float64]) -> NDArray[np.float64]:
        """``d g / d m`` at ``c`` (for the sensitivity of the optimum to the margin).

        Parameters
        ----------
        c : ndarray
            Design vector.

        Returns
        -------
        ndarray, shape (count,)
        """
        self.evaluate(c)
        lam, m = self._ref, self.margin
        out = []
        for a, b in self._pairs:
            sa, sb = lam[a] + m, lam[b] + m  # type: ignore[index]
            out += [1.0, -(sa + sb).real / (1.0 + m * m)
                    + 2.0 * m * (sa * sb).real / (1.0 + m * m) ** 2]
        out += [1.0] * len(self._singles)
        return np.asarray(out)

    def curvature(self, c: NDArray[np.float64], weights: NDArray[np.float64], *,
                  step: float = 1e-6) -> NDArray[np.float64]:
        """``sum_i w_i d^2 g_i / dc^2`` by central differences of the exact gradients
        along :attr:`basis` (``2 r`` eigendecompositions), tracked like the values.

        Parameters
        ----------
        c : ndarray
            Design vector.
        weights : ndarray, shape (count,)
            The constraints' multipliers.
        step : float
            Relative step (times ``max(1, |c|_inf)``).

        Returns
        -------
        ndarray, shape (nc, nc)
            Symmetric: ``basis @ curvature_reduced(c, weights) @ basis.T``.
        """
        V = self.basis
        return np.asarray(V @ self.curvature_reduced(c, weights, step=step) @ V.T)

    def curvature_reduced(self, c: NDArray[np.float64], weights: NDArray[np.float64], *,
                          step: float = 1e-6) -> NDArray[np.float64]:
        """:meth:`curvature` in the coordinates of :attr:`basis` (``r x r``; the
        constraints vary only along it).

        Parameters
        ----------
        c : ndarray
            Design vector.
        weights : ndarray, shape (count,)
            The constraints' multipliers.
        step : float
            Relative step (times ``max(1, |c|_inf)``).

        Returns
        -------
        ndarray, shape (r, r)
            Symmetric.
        """
        w = np.asarray(weights, dtype=float).ravel()
        V = self.basis
        if not np.any(w):
            return np.zeros((V.shape[1], V.shape[1]))
        cv = np.asarray(c, dtype=float).ravel()
        self.evaluate(cv)
        ref = self._ref.copy()  # type: ignore[union-attr]
        h = step * max(1.0, float(np.max(np.abs(cv))))
        Hr = np.zeros((V.shape[1], V.shape[1]))
        for j in range(V.shape[1]):
            grads = [w @ self._values(*self._tracked(cv + sg * h * V[:, j], ref))[1]
                     for sg in (1.0, -1.0)]
            Hr[:, j] = (grads[0] - grads[1]) @ V / (2.0 * h)
        return np.asarray(0.5 * (Hr + Hr.T))

    def curvature_function(self) -> ca.Function:
        """``(c, lam_g) -> (r x r)``: :meth:`curvature_reduced` as a CasADi function
        (kept alive on the instance); the full curvature is ``basis H_r basis^T``
        (left to the caller's graph: a dense ``nc x nc`` matrix through Python cost
        18 ms per Hessian for ``K = 256``).

        Returns
        -------
        casadi.Function
        """
        if self._curv is None:
            self._curv = _Curvature(self)
        return self._curv


class _Curvature(ca.Callback):  # type: ignore[misc]
    def __init__(self, owner: PairedMargin) -> None:
        ca.Callback.__init__(self)
        self._o = owner
        self.construct("paired_margin_curvature", {"enable_fd": False})

    def get_n_in(self) -> int:
        return 2

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._o.nc, 1) if i == 0 else ca.Sparsity.dense(
            self._o.count, 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        r = self._o.basis.shape[1]
        return ca.Sparsity.dense(r, r)

    def eval(self, arg: Sequence[ca.DM]) -> list[ca.DM]:
        return [ca.DM(self._o.curvature_reduced(np.asarray(arg[0]).ravel(),
                                                np.asarray(arg[1]).ravel()))]
