"""Basis sizes and read-only accessors shared by the reduced-order models (internal)."""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt.beam.galerkin import GalerkinMatrices


class FieldSizes:
    """Mixin: sizes of the bases of ``self.matrices``, the rotation modes, the Jacobian."""

    matrices: GalerkinMatrices
    _ip: NDArray[np.int_]
    _jac: ca.Function

    @property
    def rotation_modes(self) -> NDArray[np.int_]:
        """Indices of the modes that carry a rotation field ``Psi_i`` in the Galerkin system.

        The rotation equation is written for these modes only (the rigid translation has
        no rotation field); the output and load matrices for ``psi`` use them.

        Returns
        -------
        ndarray of int
            Mode indices (a copy).
        """
        return np.array(self._ip, copy=True)

    @property
    def jacobian_function(self) -> ca.Function:
        """The linearisation ``p -> (A, B)`` as a CasADi function (built once, read-only).

        ``A = d xdot / dx`` and ``B = d xdot / du`` of the model's ``dynamics``, which is
        affine in ``x`` and ``u``, so they depend on the parameters ``p`` only. The
        function takes numeric or symbolic ``p`` (SX or MX), which is how the
        identification, scheduling and co-design problems embed the model; the model's
        ``state_space`` is its validated numeric form.

        Returns
        -------
        casadi.Function
            Input ``p``, outputs ``A`` ``(nx, nx)`` and ``B`` ``(nx, nu)``.
        """
        return self._jac

    @property
    def nw(self) -> int:
        """Number of deflection amplitudes ``a`` (``n``, plus 2 with rigid modes)."""
        return int(self.matrices.M1.shape[0])

    @property
    def npsi(self) -> int:
        """Number of rotation amplitudes ``b`` (``n``, plus 1 with rigid modes)."""
        return int(self.matrices.M2.shape[0])

    @property
    def nq(self) -> int:
        """Number of beam amplitudes ``q = (a, b)``, also the size of the load ``u``."""
        return self.nw + self.npsi
