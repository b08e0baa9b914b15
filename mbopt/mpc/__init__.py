"""Linear model-predictive control of model A (shape tracking, chapter 4).

The pieces, one per module: :mod:`~mbopt.mpc.reference` (separable reference and its
exosystem), :mod:`~mbopt.mpc.actuators` (point and distributed forces and torques),
:mod:`~mbopt.mpc.plant` (the augmented LTI plant, exact discretisation),
:mod:`~mbopt.mpc.cost` (field-norm quadratic forms), :mod:`~mbopt.mpc.qp` (the sparse
QP built once), :mod:`~mbopt.mpc.condensed` (the same QP with the states eliminated),
:mod:`~mbopt.mpc.box_qp` (warm-started active set for box-constrained QPs),
:mod:`~mbopt.mpc.backends` (OSQP and CasADi conic solvers), :mod:`~mbopt.mpc.formulation`
(which formulation and solver, ``"auto"``: the fastest measured),
:mod:`~mbopt.mpc.closed_loop` (the harness); output feedback is in
:mod:`mbopt.estimation`, the ``mbopt mpc`` job (its scenario file and runner) in
:mod:`mbopt.jobs.mpc`.

The job is also reachable here, like the other jobs' short names (``mbopt.track``,
...; :mod:`mbopt.jobs.registry`): ``mbopt.mpc.load(path, overrides=None)``,
``mbopt.mpc.from_dict(data)``, ``mbopt.mpc.run(scenario, **options)`` (as
``mbopt.run(scenario)``) and ``mbopt.mpc.job``, the registry's entry.
"""

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mbopt.mpc.actuators import Actuator
from mbopt.mpc.cost import FieldCost, point_outputs
from mbopt.mpc.plant import DiscretePlant, ModelAPlant
from mbopt.mpc.qp import ModelAMpc, MpcSettings, Plan
from mbopt.mpc.reference import Reference

__all__ = ["Actuator", "DiscretePlant", "FieldCost", "ModelAMpc", "ModelAPlant",
           "MpcSettings", "Plan", "Reference", "from_dict", "job", "load", "point_outputs", "run"]


def load(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Any:
    """Read an ``mbopt mpc`` scenario file.

    Parameters
    ----------
    path : str or Path
        The TOML file.
    overrides : mapping, optional
        Dotted keys replacing values of the file (``{"mpc.steps": 10}``).

    Returns
    -------
    MpcScenario
        The scenario.
    """
    from mbopt.jobs.registry import job

    return job("mpc").load(path, overrides=overrides)


def from_dict(data: Mapping[str, Any], *, overrides: Mapping[str, Any] | None = None,
              name: str = "scenario") -> Any:
    """Build an ``mbopt mpc`` scenario from a parsed document.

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
    MpcScenario
        The scenario.
    """
    from mbopt.jobs.registry import job

    return job("mpc").from_dict(data, overrides=overrides, name=name)


def run(scenario: Any, **options: Any) -> Any:
    """Run an ``mbopt mpc`` scenario (:func:`mbopt.jobs.mpc.run.run_mpc`).

    Parameters
    ----------
    scenario : MpcScenario
        The scenario (:func:`load`).
    **options : Any
        The job's options (``steps``, ``formulation``, ``solver``: overrides of the
        scenario's ``mpc`` keys; ``callback``).

    Returns
    -------
    MpcResult or NonlinearMpcResult
        The closed-loop result; its ``to_dict()`` is ``mbopt mpc --json``.

    Raises
    ------
    SolverError
        If every step failed or the closed loop diverged.
    """
    from mbopt.jobs.registry import job

    return job("mpc").run(scenario, **options)


def __getattr__(name: str) -> Any:
    if name == "job":  # the registry's entry of the mbopt mpc job (imported lazily)
        from mbopt.jobs.registry import job as _job

        return _job("mpc")
    raise AttributeError(f"module 'mbopt.mpc' has no attribute {name!r}")
