"""The co-design job of a design file: solve, check, certify, optionally a front.

``mbopt codesign FILE`` with the design formulation (:mod:`mbopt.jobs.codesign.formulation`)
calls :func:`run_design`; ``problem.solve()`` is the same solve without the job's
refusals.
"""

from __future__ import annotations

import logging
import math

from mbopt.design.problem import DesignProblem
from mbopt.design.result import DesignResult
from mbopt.design.robust import RobustDesignProblem
from mbopt.errors import ConfigError, SolverError
from mbopt.ocp.ipopt import IPOPT_SUCCESS

__all__ = ["run_design"]

log = logging.getLogger(__name__)


def run_design(problem: DesignProblem | RobustDesignProblem, *, max_iter: int = 300, pareto: int = 0
               ) -> DesignResult:
    """Solve a design problem as the co-design job does.

    Parameters
    ----------
    problem : DesignProblem or RobustDesignProblem
        The problem (:func:`mbopt.design.scenario.load`; robust with ``[[scenario]]``
        tables).
    max_iter : int
        Ipopt's iteration limit.
    pareto : int
        Points of the front of tracking cost against stiffness price (0: none;
        :func:`mbopt.design.front.pareto_front`).

    Returns
    -------
    DesignResult
        The certified design, its tracking cost also simulated independently.

    Raises
    ------
    ConfigError
        If ``max_iter`` or ``pareto`` is out of range, or no design in the box meets
        the margin at the start (``evaluate`` is ``inf`` there and on the grid).
    SolverError
        If Ipopt fails or the returned design is not certified by numpy's eigenvalues.
    """
    if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
        raise ConfigError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    if isinstance(pareto, bool) or not isinstance(pareto, int) or not 0 <= pareto <= 50:
        raise ConfigError(f"pareto must be an integer in [0, 50], got {pareto!r}")
    if pareto and isinstance(problem, RobustDesignProblem):
        raise ConfigError("--pareto applies to a single-scenario design; a robust design "
                          "(several [[scenario]] tables) has no front yet")
    if not math.isfinite(problem.evaluate(problem.start)):
        _, a = problem.margin_met(problem.start)
        log.info("the start design misses the margin (abscissa %.4g); Ipopt starts "
                    "infeasible", a)
    res = problem.solve(check=True, max_iter=max_iter)
    if not res.certified:
        raise SolverError(f"no design found that meets the stability margin "
                          f"{problem.margin:g}: the design NLP ended {res.status} at a "
                          f"spectral abscissa of {res.spectral_abscissa:.6g}",
                          status=res.status)
    if res.status not in IPOPT_SUCCESS:
        raise SolverError(f"the design NLP ended {res.status}", status=res.status)
    if pareto and isinstance(problem, DesignProblem):  # a robust one was refused above
        from mbopt.design.front import pareto_front

        res = res.with_pareto(pareto_front(problem, res, pareto))
    return res
