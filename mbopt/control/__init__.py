"""Feedback laws and controllers for the reduced-order models.

The names are imported lazily, so that importing one law does not pay for the others'
dependencies. Model-predictive control lives in :mod:`mbopt.mpc` (on any linear model:
:mod:`mbopt.mpc.tracking`; cvxpy as a second method: :mod:`mbopt.mpc.cvxpy_qp`).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__all__ = ["PathFollowing", "PathFollowingResult"]

_LAZY = {"PathFollowing": "mbopt.control.passivity",
         "PathFollowingResult": "mbopt.control.passivity"}

if TYPE_CHECKING:  # pragma: no cover
    from mbopt.control.passivity import PathFollowing, PathFollowingResult


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'mbopt.control' has no attribute {name!r}")
