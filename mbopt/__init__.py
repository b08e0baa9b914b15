"""mbopt: optimal control and design optimisation of a millipede-inspired robot.

The robot's body is a Timoshenko beam coupled to the ground by compliant legs
(a two-parameter elastic foundation).  mbopt builds reduced-order models by
Galerkin projection on free-free Timoshenko modes and writes them in CasADi.

The top-level names are imported lazily, so ``import mbopt`` (and the CLI's
``mbopt modes``) does not pay for CasADi until a model is used.

The jobs of the command line are one call each (:mod:`mbopt.jobs.registry`)::

    sc = mbopt.load("problems/shape_tracking/valley.toml", {"gains.alpha3": 10.0})
    res = mbopt.run(sc)          # res.to_dict(): what ``mbopt track --json`` prints

and each job has a short name with ``load``, ``from_dict`` and ``run``:
``mbopt.track``, ``codesign``, ``identify``, ``follow``, ``schedule``, ``modes``,
``study``. ``mbopt.mpc`` and ``mbopt.reconstruct`` are library packages (the MPC, the
substrate reconstruction); each exposes its job's ``load`` and ``from_dict`` as well,
``mbopt.reconstruct.run`` and ``mbopt.mpc.job.run`` (``mbopt.jobs.mpc.run`` is the job's
module).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from pathlib import Path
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

#: Short names of the jobs (the registry's entries).
_JOB_NAMES = ("codesign", "follow", "identify", "modes", "schedule", "study", "track")
#: Jobs whose short name is a library subpackage of the same name, which exposes the
#: job's ``load``, ``from_dict`` and ``run``.
_JOB_PACKAGES = ("mpc", "reconstruct")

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
    "codesign",
    "follow",
    "galerkin_matrices",
    "identify",
    "load",
    "modes",
    "mpc",
    "natural_frequencies",
    "reconstruct",
    "run",
    "schedule",
    "simulate",
    "study",
    "track",
]

if TYPE_CHECKING:  # pragma: no cover
    from mbopt.beam.galerkin import GalerkinMatrices, galerkin_matrices
    from mbopt.beam.groups import Groups
    from mbopt.beam.modes import ModalBasis, natural_frequencies
    from mbopt.models.shape_tracking import ShapeTrackingModel
    from mbopt.profiles.profile import Profile
    from mbopt.sim.result import SimulationResult
    from mbopt.sim.simulate import simulate


def load(path: str | Path, overrides: Mapping[str, Any] | None = None, *,
         job: str | None = None) -> Any:
    """Read a scenario file into the typed scenario of its job.

    Parameters
    ----------
    path : str or Path
        The TOML file (a track, schedule, codesign, follow, mpc, reconstruct,
        experiment or study file).
    overrides : mapping, optional
        Dotted keys replacing values of the file, as ``--set`` on the command line
        (``{"gains.alpha3": 10.0}``).
    job : str, optional
        The job (default: inferred from the file's tables).

    Returns
    -------
    object
        The validated scenario (``TrackScenario``, ``CodesignProblem``, ``Study``, ...).

    Raises
    ------
    ConfigError
        If the file is missing or invalid, or an override key is unknown.
    """
    from mbopt.jobs.registry import load as _load

    return _load(path, overrides, job=job)


def run(scenario: Any, *, job: str | None = None, **options: Any) -> Any:
    """Run a scenario with its job's runner.

    Parameters
    ----------
    scenario : object
        A scenario from :func:`load`.
    job : str, optional
        The job (default: the one of the scenario's type; an experiment runs
        ``identify``, ``job="design-experiment"`` designs it).
    **options
        The command's options by their keyword (``controller="optimal"``,
        ``data="measurements.csv"``, ``method="exact"``, ``out="folder"``).

    Returns
    -------
    object
        The job's result; its ``to_dict()`` equals the command's ``--json`` output
        without ``mbopt_version``, ``command``, ``status`` and ``solver_status``.

    Raises
    ------
    SolverError
        When the job's solver fails.
    """
    from mbopt.jobs.registry import run as _run

    return _run(scenario, job=job, **options)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    if name in _JOB_NAMES:
        from mbopt.jobs.registry import job as _job

        return _job(name)
    if name in _JOB_PACKAGES:
        return importlib.import_module(f"mbopt.{name}")
    raise AttributeError(f"module 'mbopt' has no attribute {name!r}")
