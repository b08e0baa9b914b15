"""Basis sizes shared by the reduced-order models (internal)."""

from __future__ import annotations

from mbopt.beam.galerkin import GalerkinMatrices


class FieldSizes:
    """Mixin: sizes of the deflection and rotation bases of ``self.matrices``."""

    matrices: GalerkinMatrices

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
