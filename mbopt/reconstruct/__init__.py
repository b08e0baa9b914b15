"""Substrate reconstruction: the profile ``eta(x)`` or ``eta(x, t)`` from the body's shape.

Model A's beam, pressed onto an unknown substrate by its legs, deforms in a way that is
linear in the profile. Measured deflections and rotations at sensor points therefore
give a linear inverse problem for the profile's coefficients in a smooth basis, solved
as a regularised (Bayesian) least-squares problem: :func:`reconstruct_static` for a
static profile, :func:`reconstruct_moving` for a profile that changes in time.

The ``mbopt reconstruct`` job is reachable here too: ``mbopt.reconstruct.load(path,
overrides=None)``, ``from_dict(data)`` and ``run(scenario, data=csv)``
(:mod:`mbopt.jobs.registry`).
"""

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mbopt.reconstruct.basis import ProfileBasis
from mbopt.reconstruct.moving import reconstruct_moving
from mbopt.reconstruct.problem import Reconstruction
from mbopt.reconstruct.static import forward_map, reconstruct_static

__all__ = ["ProfileBasis", "Reconstruction", "forward_map", "from_dict", "load",
           "reconstruct_moving", "reconstruct_static", "run"]


def load(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Any:
    """Read an ``mbopt reconstruct`` scenario file.

    Parameters
    ----------
    path : str or Path
        The TOML file.
    overrides : mapping, optional
        Dotted keys replacing values of the file (``{"reconstruct.terms": 6}``).

    Returns
    -------
    ReconstructScenario
        The scenario.
    """
    from mbopt.jobs.registry import job

    return job("reconstruct").load(path, overrides=overrides)


def from_dict(data: Mapping[str, Any], *, overrides: Mapping[str, Any] | None = None,
              name: str = "scenario") -> Any:
    """Build an ``mbopt reconstruct`` scenario from a parsed document.

    Parameters
    ----------
    data : mapping
        The tables of the scenario file.
    overrides : mapping, optional
        Dotted keys replacing values.
    name : str
        Label.

    Returns
    -------
    ReconstructScenario
        The scenario.
    """
    from mbopt.jobs.registry import job

    return job("reconstruct").from_dict(data, overrides=overrides, name=name)


def run(scenario: Any, **options: Any) -> Any:
    """Reconstruct the profile of an ``mbopt reconstruct`` scenario (as the command does).

    Parameters
    ----------
    scenario : ReconstructScenario
        The scenario.
    **options
        ``data``: the measurements (a CSV file).

    Returns
    -------
    ReconstructOutcome
        The result; its ``to_dict()`` is the command's ``--json`` payload.
    """
    from mbopt.jobs.registry import job

    return job("reconstruct").run(scenario, **options)

