"""Galerkin matrices and load projections on a :class:`ModalBasis` (eq 4.7).

::

    M1 = int w w^T     M2 = int psi psi^T
    K1 = int w' w'^T   K2 = int psi' psi'^T   K3 = int psi psi'^T
    Kc = int w' psi^T
    F_w = int w eta    F_psi = int psi eta_xx

All integrals use composite Gauss-Legendre quadrature; :func:`galerkin_matrices`
repeats the computation on twice as many panels and reports the difference,
so the quadrature error is measured, not assumed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from mbopt._validate import count, positive
from mbopt.beam.modes import ModalBasis
from mbopt.beam.quadrature import gauss_legendre
from mbopt.errors import ConfigError, SolverError

__all__ = ["MAX_MASS_CONDITION", "GalerkinMatrices", "field_matrices", "galerkin_matrices",
           "project"]

#: Largest condition number of M1, M2 that the models accept: they invert the mass
#: matrices, so above ~1e10 the reduced dynamics lose more than 10 of 16 digits
#: (measured: n = 32 gives spurious unstable eigenvalues).
MAX_MASS_CONDITION = 1e10


def _frozen(a: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class GalerkinMatrices:
    """The matrices of eq 4.7 for one basis.

    Parameters
    ----------
    M1, M2, K1, K2, K3, Kc : ndarray, shape (n, n)
        See the module docstring.
    quadrature_error : float
        Largest change of any entry when the number of quadrature panels is
        doubled, relative to the largest entry of its matrix (absolute for
        matrices whose entries are all below 1, such as ``K3`` for ``n = 1``,
        which vanishes by symmetry).
    """

    M1: NDArray[np.float64]
    M2: NDArray[np.float64]
    K1: NDArray[np.float64]
    K2: NDArray[np.float64]
    K3: NDArray[np.float64]
    Kc: NDArray[np.float64]
    quadrature_error: float = field(default=0.0)

    def __post_init__(self) -> None:
        for name in ("M1", "M2", "K1", "K2", "K3", "Kc"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))

    @property
    def n(self) -> int:
        """Number of basis functions."""
        return int(self.M1.shape[0])


def _matrices(basis: ModalBasis, panels: int, order: int) -> dict[str, NDArray[np.float64]]:
    x, w = gauss_legendre(panels=panels, order=order)
    st = basis.state(x)
    W, dW, P, dP = st[:, :, 0], st[:, :, 1], st[:, :, 2], st[:, :, 3]

    def inner(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray((a * w) @ b.T)

    return {"M1": inner(W, W), "M2": inner(P, P), "K1": inner(dW, dW),
            "K2": inner(dP, dP), "K3": inner(P, dP), "Kc": inner(dW, P)}


def galerkin_matrices(basis: ModalBasis, *, panels: int | None = None, order: int = 16,
                      tol: float = 1e-10) -> GalerkinMatrices:
    """Compute the Galerkin matrices with a quadrature convergence check.

    Parameters
    ----------
    basis : ModalBasis
        The modes.
    panels : int, optional
        Quadrature panels; default ``max(8, n)``, so each panel holds at most
        about one half-wave of the highest mode.
    order : int
        Gauss points per panel.
    tol : float
        Largest acceptable relative change when the panels are doubled.

    Returns
    -------
    GalerkinMatrices
        The matrices, with the measured quadrature error.

    Raises
    ------
    SolverError
        If doubling the panels changes an entry by more than ``tol``.
    """
    panels = count("panels", max(8, basis.size) if panels is None else panels)
    order = count("order", order)
    positive("tol", tol)
    coarse = _matrices(basis, panels, order)
    fine = _matrices(basis, 2 * panels, order)
    err = max(float(np.abs(fine[k] - coarse[k]).max() / max(np.abs(fine[k]).max(), 1.0))
              for k in fine)
    if err > tol:
        raise SolverError(f"Galerkin quadrature not converged: relative change {err:.2e} "
                          f"> tol {tol:.1e} with {2 * panels} panels; raise panels",
                          status="quadrature_not_converged")
    return GalerkinMatrices(**fine, quadrature_error=err)


def project(basis: ModalBasis, f: Callable[[NDArray[np.float64]], NDArray[np.float64]],
            *, against: str = "W", panels: int | None = None,
            order: int = 16) -> NDArray[np.float64]:
    """Project a function of ``x`` on the basis: ``int phi_i(x) f(x) dx``.

    Parameters
    ----------
    basis : ModalBasis
        The modes.
    f : callable
        Vectorised function of ``x`` (for example ``eta``, its slope or curvature).
    against : {"W", "dW", "Psi", "dPsi"}
        Which field of the modes is the test function.
    panels, order : int
        Quadrature (see :func:`galerkin_matrices`).

    Returns
    -------
    ndarray, shape (size,)
        The projections.
    """
    cols = {"W": 0, "dW": 1, "Psi": 2, "dPsi": 3}
    if against not in cols:
        raise ConfigError(f"against must be one of {sorted(cols)}, got {against!r}")
    panels = max(8, basis.size) if panels is None else panels
    x, w = gauss_legendre(panels=panels, order=order)
    vals = np.asarray(f(x), dtype=float)
    if vals.shape != x.shape or not np.all(np.isfinite(vals)):
        raise ConfigError("the function to project must return finite values of the "
                          f"same shape as x ({x.shape}), got shape {vals.shape}")
    phi = basis.state(x)[:, :, cols[against]]
    return np.asarray(phi @ (w * vals))


def field_matrices(basis: ModalBasis, **quadrature: int | float) -> tuple[
        GalerkinMatrices, NDArray[np.int_]]:
    """Galerkin matrices with separate deflection and rotation bases.

    Every mode of ``basis`` is a deflection basis function ``w_i``; its rotation
    field ``psi_i`` is a rotation basis function unless it vanishes identically,
    which happens for the rigid translation (``W = 1, Psi = 0``). So with rigid
    modes there are ``n + 2`` deflection and ``n + 1`` rotation functions and
    ``Kc`` is rectangular; without them both bases have ``n`` functions.

    Parameters
    ----------
    basis : ModalBasis
        The modes.
    **quadrature : int or float
        Passed to :func:`galerkin_matrices` (``panels``, ``order``, ``tol``).

    Returns
    -------
    matrices : GalerkinMatrices
        ``M1, K1`` over the deflection basis, ``M2, K2, K3`` over the rotation
        basis, ``Kc`` deflection x rotation.
    psi_index : ndarray of int
        Indices of the modes whose rotation fields form the rotation basis.

    Raises
    ------
    ConfigError
        If ``M1`` or ``M2`` is too ill-conditioned to invert reliably
        (:data:`MAX_MASS_CONDITION`): the rotation fields of many modes become
        nearly linearly dependent (for the chapter-4 beam, ``cond(M2)`` is 8e8 at
        ``n = 20`` and 7e10 at ``n = 24``).
    """
    full = galerkin_matrices(basis, **quadrature)  # type: ignore[arg-type]
    # (the models call this and then invert M1 and M2: check they can)
    iw = np.arange(basis.size)
    ip = np.array([i for i in range(basis.size)
                   if not (basis.is_rigid[i] and basis.symmetric[i])], dtype=int)
    mats = GalerkinMatrices(
        M1=full.M1[np.ix_(iw, iw)], M2=full.M2[np.ix_(ip, ip)],
        K1=full.K1[np.ix_(iw, iw)], K2=full.K2[np.ix_(ip, ip)],
        K3=full.K3[np.ix_(ip, ip)], Kc=full.Kc[np.ix_(iw, ip)],
        quadrature_error=full.quadrature_error)
    for name in ("M1", "M2"):
        cond = float(np.linalg.cond(getattr(mats, name)))
        if not cond < MAX_MASS_CONDITION:
            raise ConfigError(
                f"{basis.size} modes make the basis numerically dependent: cond({name}) = "
                f"{cond:.2e} > {MAX_MASS_CONDITION:.0e}; use fewer modes (at most 23 "
                f"for alpha1 = 0.1, alpha2 = 1000)")
    return mats, ip
