"""``mbopt codesign``: leg stiffnesses alpha3, alpha4 of model A optimised with the
motion they produce, under a certified stability margin (Ipopt)."""

from mbopt.jobs.codesign.result import CodesignResult
from mbopt.jobs.codesign.run import as_ocp, solve_codesign
from mbopt.jobs.codesign.scenario import CodesignProblem, load_codesign

__all__ = ["CodesignProblem", "CodesignResult", "as_ocp", "load_codesign", "solve_codesign"]
