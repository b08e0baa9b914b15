"""Timoshenko beam: nondimensional groups, modal basis, Galerkin matrices."""

from mbopt.beam.galerkin import GalerkinMatrices, field_matrices, galerkin_matrices, project
from mbopt.beam.groups import Groups
from mbopt.beam.modes import ModalBasis, axial_modes, natural_frequencies
from mbopt.beam.quadrature import gauss_legendre
from mbopt.beam.transfer import transfer_matrix

__all__ = [
    "GalerkinMatrices",
    "Groups",
    "ModalBasis",
    "axial_modes",
    "field_matrices",
    "galerkin_matrices",
    "gauss_legendre",
    "natural_frequencies",
    "project",
    "transfer_matrix",
]
