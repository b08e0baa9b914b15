"""mbopt: optimal control and design optimisation of a millipede-inspired robot.

The robot's body is a Timoshenko beam coupled to the ground by compliant legs
(a two-parameter elastic foundation).  mbopt builds reduced-order models by
Galerkin projection on free-free Timoshenko modes and writes them in CasADi.

The top-level names are imported lazily, so ``import mbopt`` (and the CLI's
``mbopt modes``) does not pay for CasADi until a model is used.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from mbopt.errors import ConfigError, MboptError, SolverError, UnstableError

__version__ = "0.1.0"

_LAZY = {
    "GalerkinMatrices": "mbopt.beam.galerkin",
    "galerkin_matrices": "mbopt.beam.galerkin",
    "Groups": "mbopt.beam.groups",
    "ModalBasis": "mbopt.beam.modes",
    "natural_frequencies": "mbopt.beam.modes",
    "ShapeTrackingModel": "mbopt.models.shape_tracking",
    "Profile": "mbopt.profiles.profile",
    "SimulationResult": "mbopt.sim.result",
    "simulate": "mbopt.sim.simulate",
}

__all__ = [
    "ConfigError",
    "GalerkinMatrices",
    "Groups",
    "MboptError",
    "ModalBasis",
    "Profile",
    "ShapeTrackingModel",
    "SimulationResult",
    "SolverError",
    "UnstableError",
    "__version__",
    "galerkin_matrices",
    "natural_frequencies",
    "simulate",
]

if TYPE_CHECKING:  # pragma: no cover
    from mbopt.beam.galerkin import GalerkinMatrices, galerkin_matrices
    from mbopt.beam.groups import Groups
    from mbopt.beam.modes import ModalBasis, natural_frequencies
    from mbopt.models.shape_tracking import ShapeTrackingModel
    from mbopt.profiles.profile import Profile
    from mbopt.sim.result import SimulationResult
    from mbopt.sim.simulate import simulate


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'mbopt' has no attribute {name!r}")
