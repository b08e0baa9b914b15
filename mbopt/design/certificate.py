r"""Exact stability margin: the spectral abscissa itself as a constraint.

The constraint is ``Re lambda_i(A(c)) <= -margin`` for the ``m`` rightmost eigenvalues
(one per complex-conjugate pair, sorted by real part): the first of them *is* the
spectral abscissa, so every design meeting the constraint has abscissa
``<= -margin`` (no conservatism, unlike a Lyapunov certificate with a trace bound);
the next ``m - 1`` warn the solver of eigenvalues about to overtake the rightmost one.
Sorted real parts are continuous in ``c`` and smooth wherever the eigenvalues are
simple; there, with right and left eigenvectors ``A v = lambda v``, ``u^H A = lambda
u^H``, ``d lambda / d c_j = u^H (dA/dc_j) v / (u^H v)``, and ``dA/dc_j`` is a column of
:attr:`DesignSystem.LA` (the design enters ``A`` linearly). A conjugate pair has one
real part and the derivative of either member. The solver is then checked
independently: :func:`abscissa` with numpy's ``eigvals``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from mbopt.design.matrices import DesignSystem

__all__ = ["AbscissaConstraint", "EigenConstraint", "abscissa", "rightmost"]


def abscissa(A: NDArray[np.float64]) -> float:
    """Spectral abscissa ``max Re lambda(A)`` by numpy.

    Parameters
    ----------
    A : ndarray
        Square matrix.

    Returns
    -------
    float
        The largest real part (``inf`` for a non-finite matrix).
    """
    if not np.all(np.isfinite(A)):
        return float("inf")
    return float(np.linalg.eigvals(A).real.max())


def rightmost(system: DesignSystem, c: NDArray[np.float64], count: int) -> tuple[
        NDArray[np.float64], NDArray[np.float64]]:
    """Real parts of the ``count`` rightmost eigenvalues and their gradients.

    Parameters
    ----------
    system : DesignSystem
        ``A(c) = A0 + reshape(LA c)``.
    c : ndarray, shape (nc,)
        Design vector.
    count : int
        Number of eigenvalues (conjugate pairs counted once).

    Returns
    -------
    re : ndarray, shape (count,)
        Decreasing real parts.
    jac : ndarray, shape (count, nc)
        Their derivatives by the eigenvector formula.
    """
    A = system.A(c)
    lam, U, V = sla.eig(A, left=True, right=True)
    keep = np.flatnonzero(lam.imag >= -1e-12 * max(1.0, float(np.abs(lam).max())))
    order = keep[np.argsort(-lam[keep].real, kind="stable")][:count]
    re = lam[order].real
    jac = np.zeros((count, system.LA.shape[1]))
    for i, j in enumerate(order):
        u, v = U[:, j], V[:, j]
        outer = np.outer(np.conj(u), v).ravel(order="F")
        # the real part of (outer @ LA) / (u^H v), real and imaginary parts apart (a
        # complex-by-real product has no BLAS path in numpy)
        q = np.conj(u) @ v
        jac[i] = ((outer.real @ system.LA) * q.real + (outer.imag @ system.LA) * q.imag
                  ) / abs(q) ** 2
    if re.size < count:  # fewer distinct eigenvalues than asked: repeat the last
        re = np.concatenate([re, np.full(count - re.size, re[-1])])
        jac[len(order):] = jac[len(order) - 1]
    return np.asarray(re), jac


class _Jac(ca.Callback):  # type: ignore[misc]
    def __init__(self, name: str, owner: EigenConstraint,
                 opts: Mapping[str, Any]) -> None:
        ca.Callback.__init__(self)
        self._o = owner
        self.construct(name, dict(opts))

    def get_n_in(self) -> int:
        return 2

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._o.nc, 1) if i == 0 else ca.Sparsity.dense(
            self._o.count, 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._o.count, self._o.nc)

    def eval(self, arg: Sequence[ca.DM]) -> list[ca.DM]:
        return [ca.DM(self._o.evaluate(np.asarray(arg[0]).ravel())[1])]


class EigenConstraint(ca.Callback):  # type: ignore[misc]
    """Base of the design's margin constraints as CasADi callbacks: ``c -> g(c)`` with
    the Jacobian of :meth:`evaluate` (its subclasses set ``nc``, ``count`` and
    ``_jac = None`` before ``construct``, and define ``evaluate(c) -> (g, jac)``)."""

    nc: int
    count: int
    _jac: _Jac | None

    def __init__(self) -> None:
        ca.Callback.__init__(self)

    def evaluate(self, c: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                        NDArray[np.float64]]:
        """Values and Jacobian at ``c`` (the subclass's).

        Parameters
        ----------
        c : ndarray
            Design vector.

        Returns
        -------
        g, jac : ndarray
        """
        raise NotImplementedError

    def get_n_in(self) -> int:
        """One input, the design vector.

        Returns
        -------
        int
        """
        return 1

    def get_n_out(self) -> int:
        """One output, the real parts.

        Returns
        -------
        int
        """
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        """Dense design vector.

        Parameters
        ----------
        i : int
            Input index.

        Returns
        -------
        casadi.Sparsity
        """
        return ca.Sparsity.dense(self.nc, 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        """Dense vector of ``count`` real parts.

        Parameters
        ----------
        i : int
            Output index.

        Returns
        -------
        casadi.Sparsity
        """
        return ca.Sparsity.dense(self.count, 1)

    def eval(self, arg: Sequence[ca.DM]) -> list[ca.DM]:
        """Real parts at the design.

        Parameters
        ----------
        arg : list of casadi.DM
            The design vector.

        Returns
        -------
        list of casadi.DM
        """
        return [ca.DM(self.evaluate(np.asarray(arg[0]).ravel())[0])]

    def has_jacobian(self) -> bool:
        """The Jacobian is the eigenvector formula.

        Returns
        -------
        bool
        """
        return True

    def get_jacobian(self, name: str, inames: Sequence[str], onames: Sequence[str],
                     opts: Mapping[str, Any]) -> ca.Function:
        """The Jacobian function (kept alive on the instance).

        Parameters
        ----------
        name : str
            Its name.
        inames, onames : list of str
            Its input and output names (unused).
        opts : dict
            Its options.

        Returns
        -------
        casadi.Function
        """
        self._jac = _Jac(name, self, opts)
        return self._jac


class AbscissaConstraint(EigenConstraint):
    """``c -> (Re lambda_1, ..., Re lambda_m)`` as a CasADi function with a Jacobian.

    Parameters
    ----------
    system : DesignSystem
        The design's ``A(c)``.
    count : int
        Number of rightmost eigenvalues constrained.
    """

    def __init__(self, system: DesignSystem, count: int = 3) -> None:
        EigenConstraint.__init__(self)
        self.system = system
        self.nc = int(system.LA.shape[1])
        self.count = int(count)
        self.calls = 0
        self._cache: tuple[bytes, tuple[NDArray[np.float64], NDArray[np.float64]]] | None = \
            None
        self._jac: _Jac | None = None
        self.construct("abscissa", {"enable_fd": False})

    def evaluate(self, c: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                        NDArray[np.float64]]:
        """Values and Jacobian at ``c`` (cached for the last ``c``).

        Parameters
        ----------
        c : ndarray
            Design vector.

        Returns
        -------
        re, jac : ndarray
            See :func:`rightmost`.
        """
        key = np.asarray(c, dtype=float).tobytes()
        if self._cache is None or self._cache[0] != key:
            self.calls += 1
            self._cache = (key, rightmost(self.system, c, self.count))
        return self._cache[1]
