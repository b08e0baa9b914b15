"""Linear model-predictive control of model A (shape tracking, chapter 4).

The pieces, one per module: :mod:`~mbopt.mpc.reference` (separable reference and its
exosystem), :mod:`~mbopt.mpc.actuators` (point and distributed forces and torques),
:mod:`~mbopt.mpc.plant` (the augmented LTI plant, exact discretisation),
:mod:`~mbopt.mpc.cost` (field-norm quadratic forms), :mod:`~mbopt.mpc.qp` (the sparse
QP built once), :mod:`~mbopt.mpc.condensed` (the same QP with the states eliminated),
:mod:`~mbopt.mpc.box_qp` (warm-started active set for box-constrained QPs),
:mod:`~mbopt.mpc.backends` (OSQP and CasADi conic solvers),
:mod:`~mbopt.mpc.closed_loop` (the harness), :mod:`~mbopt.estimation.output_feedback` (output
feedback: Kalman filter and linear MHE), :mod:`~mbopt.mpc.scenario` and
:mod:`~mbopt.mpc.run` (the ``mbopt mpc`` job).
"""

from mbopt.mpc.actuators import Actuator
from mbopt.mpc.cost import FieldCost, point_outputs
from mbopt.mpc.plant import DiscretePlant, ModelAPlant
from mbopt.mpc.qp import ModelAMpc, MpcSettings, Plan
from mbopt.mpc.reference import Reference

__all__ = ["Actuator", "DiscretePlant", "FieldCost", "ModelAMpc", "ModelAPlant",
           "MpcSettings", "Plan", "Reference", "point_outputs"]
