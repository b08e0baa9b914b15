"""Optimal control problems, their transcriptions and the Ipopt backend (generic).

The problem (:class:`OptimalControlProblem`) is separate from the transcription
(:class:`MultipleShooting`, :class:`Collocation`) and from the solver backend
(:func:`solve_ocp` with :class:`Ipopt` options, or :class:`OcpSolver` to solve
again without rebuilding). Design variables (:class:`DesignVariables`) are optimised
with the controls; parameters (:class:`Parameters`) are fixed per solve; several
scenarios share one design in :class:`MultiScenarioProblem`.
"""

from mbopt.ocp.collocation import Collocation
from mbopt.ocp.design import DesignVariables
from mbopt.ocp.ipopt import Ipopt, OcpSolver, solve_ocp
from mbopt.ocp.multi import (
    MultiScenarioProblem,
    MultiScenarioResult,
    MultiScenarioSolver,
    solve_multi,
)
from mbopt.ocp.parameters import Parameters
from mbopt.ocp.problem import OptimalControlProblem, geometric_mesh
from mbopt.ocp.result import OcpResult
from mbopt.ocp.shooting import MultipleShooting

__all__ = ["Collocation", "DesignVariables", "Ipopt", "MultiScenarioProblem",
           "MultiScenarioResult", "MultiScenarioSolver", "MultipleShooting", "OcpResult",
           "OcpSolver", "OptimalControlProblem", "Parameters", "geometric_mesh",
           "solve_multi", "solve_ocp"]
