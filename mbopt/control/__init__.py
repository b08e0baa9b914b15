"""Feedback laws and controllers for the reduced-order models.

The names are imported lazily, so that importing the path-following law does not
pay for the MPC's QP solvers (OSQP, cvxpy).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__all__ = ["LinearMPC", "MpcSolution", "PathFollowing", "PathFollowingResult"]

_LAZY = {"LinearMPC": "mbopt.control.mpc", "MpcSolution": "mbopt.control.mpc",
         "PathFollowing": "mbopt.control.passivity",
         "PathFollowingResult": "mbopt.control.passivity"}

if TYPE_CHECKING:  # pragma: no cover
    from mbopt.control.mpc import LinearMPC, MpcSolution
    from mbopt.control.passivity import PathFollowing, PathFollowingResult


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'mbopt.control' has no attribute {name!r}")
