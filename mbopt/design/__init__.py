"""Distributed leg design of model A: segment matrices, exact costs, exact margins.

The numerical core of co-design at scale: :class:`SegmentDesign` (leg stiffness fields
on ``K`` segments), :class:`DesignProblem` (exact tracking cost, exact abscissa
constraint, a design-only Ipopt NLP), :class:`RobustDesignProblem` (several scenarios
sharing one design: expected cost or worst case) and :func:`load` (a design TOML file).
"""

from mbopt.design.problem import DesignProblem, DesignResult
from mbopt.design.robust import RobustDesignProblem
from mbopt.design.scenario import load
from mbopt.design.segments import FieldDesign, SegmentDesign

__all__ = ["DesignProblem", "DesignResult", "FieldDesign", "RobustDesignProblem",
           "SegmentDesign", "load"]
