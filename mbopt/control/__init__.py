"""Feedback laws for the reduced-order models."""

from mbopt.control.passivity import PathFollowing, PathFollowingResult

__all__ = ["PathFollowing", "PathFollowingResult"]
