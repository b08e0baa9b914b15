"""Quadratic forms of field norms on the augmented state of model A.

The tracking term ``||w - eta||^2 + ||psi - eta_x||^2`` (L2 norms over ``[0, 1]``) is a
quadratic form ``z' Q z`` in ``z = (a, b, a', b', sigma)``, since
``w = sum_i W_i a_i``, ``psi = sum_i Psi_i b_i`` and ``eta = e(x) sigma_0``. It is
assembled from the mode shapes at Gauss-Legendre points, so it is the field norm
whatever the modes' normalisation (the normalisation cancels). :func:`point_outputs`
gives the rows ``w(x_p) = C z`` used by output constraints.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import nonnegative, real
from mbopt.beam.quadrature import gauss_legendre
from mbopt.errors import ConfigError
from mbopt.mpc.actuators import rotation_index
from mbopt.mpc.plant import ORDER, PANELS, ModelAPlant

__all__ = ["FieldCost", "point_outputs"]


@dataclass(frozen=True)
class FieldCost:
    """Stage cost ``w_w ||w - eta||^2 + w_psi ||psi - eta_x||^2 + r |u|^2``.

    Parameters
    ----------
    plant : ModelAPlant
        Fixes the basis, the reference and the number of inputs.
    input_weight : float
        ``r`` (1e-3 in the benchmark).
    w_weight, psi_weight : float
        Weights of the two field norms (1 and 1).

    Attributes
    ----------
    Q : ndarray, shape (nz, nz)
        Tracking form (symmetric positive semidefinite).
    R : ndarray, shape (nu, nu)
        ``r I``.
    """

    plant: ModelAPlant
    input_weight: float = 1e-3
    w_weight: float = 1.0
    psi_weight: float = 1.0
    Q: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    R: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        r = real("input_weight", self.input_weight)
        if not r > 0:
            raise ConfigError(f"input_weight must be > 0 (the QP needs R positive "
                              f"definite), got {r:g}")
        ww = nonnegative("w_weight", self.w_weight)
        wp = nonnegative("psi_weight", self.psi_weight)
        pl = self.plant
        m = pl.model
        xq, wq = gauss_legendre(panels=PANELS, order=ORDER)
        st = m.basis.state(xq)
        ip = rotation_index(m)
        e, ex, _ = pl.reference.fields(xq)
        nw, nq, nx = m.nw, m.nq, m.nx
        Rw = np.zeros((xq.size, pl.nz))
        Rw[:, :nw] = st[:, :, 0].T
        Rw[:, nx] = -e
        Rp = np.zeros((xq.size, pl.nz))
        Rp[:, nw:nq] = st[ip, :, 2].T
        Rp[:, nx] = -ex
        Q = ww * (Rw * wq[:, None]).T @ Rw + wp * (Rp * wq[:, None]).T @ Rp
        object.__setattr__(self, "Q", 0.5 * (Q + Q.T))
        object.__setattr__(self, "R", r * np.eye(pl.nu))

    def tracking(self, z: ArrayLike) -> NDArray[np.float64]:
        """Tracking term ``z' Q z`` of one or many states.

        Parameters
        ----------
        z : array_like, shape (..., nz)
            Augmented states.

        Returns
        -------
        ndarray
            One value per state.
        """
        za = np.asarray(z, dtype=float)
        return np.asarray(np.einsum("...i,ij,...j->...", za, self.Q, za))

    def stage(self, z: ArrayLike, u: ArrayLike) -> NDArray[np.float64]:
        """Stage cost ``z' Q z + u' R u``.

        Parameters
        ----------
        z : array_like, shape (..., nz)
            States.
        u : array_like, shape (..., nu)
            Inputs.

        Returns
        -------
        ndarray
            One value per pair.
        """
        ua = np.asarray(u, dtype=float)
        return self.tracking(z) + np.einsum("...i,ij,...j->...", ua, self.R, ua)


def point_outputs(plant: ModelAPlant, positions: ArrayLike) -> NDArray[np.float64]:
    """Rows ``C`` with ``w(x_p) = C z`` for the deflection at points.

    Parameters
    ----------
    plant : ModelAPlant
        The plant.
    positions : array_like
        Points ``x_p`` in ``[0, 1]``.

    Returns
    -------
    ndarray, shape (len(positions), nz)
        Output rows.
    """
    xp = np.atleast_1d(np.asarray(positions, dtype=float)).ravel()
    if xp.size == 0 or np.any(xp < 0) or np.any(xp > 1) or not np.all(np.isfinite(xp)):
        raise ConfigError(f"output positions must be in [0, 1], got {xp.tolist()}")
    st = plant.model.basis.state(xp)
    C = np.zeros((xp.size, plant.nz))
    C[:, :plant.model.nw] = st[:, :, 0].T
    return C
