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

from typing import Any

from mbopt.mpc.actuators import Actuator
from mbopt.mpc.cost import FieldCost, point_outputs
from mbopt.mpc.plant import DiscretePlant, ModelAPlant
from mbopt.mpc.qp import ModelAMpc, MpcSettings, Plan
from mbopt.mpc.reference import Reference

__all__ = ["Actuator", "DiscretePlant", "FieldCost", "ModelAMpc", "ModelAPlant",
           "MpcSettings", "Plan", "Reference", "from_dict", "job", "load", "point_outputs",
           "run"]


#: The ``mbopt mpc`` job's entry points, taken from the jobs registry when first
#: used (:class:`mbopt.jobs.job.Job`: ``load(path, overrides=None)``,
#: ``from_dict(data, overrides=None, name=...)``, ``run(scenario, **options)``; ``job``
#: is the entry itself). Imported lazily: the library does not load the jobs layer.
_JOB_NAMES = ("from_dict", "job", "load", "run")


def __getattr__(name: str) -> Any:
    if name in _JOB_NAMES:
        from mbopt.jobs.registry import job as _job

        entry = _job("mpc")
        return entry if name == "job" else getattr(entry, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
