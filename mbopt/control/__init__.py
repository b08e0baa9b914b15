"""Feedback laws for the reduced-order models."""

from mbopt.control.mpc import LinearMPC, MpcSolution
from mbopt.control.passivity import PathFollowing, PathFollowingResult

__all__ = ["LinearMPC", "MpcSolution", "PathFollowing", "PathFollowingResult"]
