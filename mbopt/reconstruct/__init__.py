"""Substrate reconstruction: the profile ``eta(x)`` or ``eta(x, t)`` from the body's shape.

Model A's beam, pressed onto an unknown substrate by its legs, deforms in a way that is
linear in the profile. Measured deflections and rotations at sensor points therefore
give a linear inverse problem for the profile's coefficients in a smooth basis, solved
as a regularised (Bayesian) least-squares problem: :func:`reconstruct_static` for a
static profile, :func:`reconstruct_moving` for a profile that changes in time.
"""

from mbopt.reconstruct.basis import ProfileBasis
from mbopt.reconstruct.moving import reconstruct_moving
from mbopt.reconstruct.problem import Reconstruction
from mbopt.reconstruct.static import forward_map, reconstruct_static

__all__ = ["ProfileBasis", "Reconstruction", "forward_map", "reconstruct_moving",
           "reconstruct_static"]
