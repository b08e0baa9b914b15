"""Optimal control problems, their transcriptions and the Ipopt backend (generic).

The problem (:class:`OptimalControlProblem`) is separate from the transcription
(:class:`MultipleShooting`, :class:`Collocation`) and from the solver backend
(:func:`solve_ocp` with :class:`Ipopt` options).
"""

from mbopt.ocp.collocation import Collocation
from mbopt.ocp.ipopt import Ipopt, solve_ocp
from mbopt.ocp.problem import OptimalControlProblem, geometric_mesh
from mbopt.ocp.result import OcpResult
from mbopt.ocp.shooting import MultipleShooting

__all__ = ["Collocation", "Ipopt", "MultipleShooting", "OcpResult", "OptimalControlProblem",
           "geometric_mesh", "solve_ocp"]
