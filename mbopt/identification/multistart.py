"""The multistart of the identification: start points and the distinct minima reached.

Every method is started from the initial point and from a space-filling design of
further points (:func:`start_points`); the converged solutions are clustered into
distinct minima (:class:`Minimum`, :data:`MINIMUM_RTOL`, :data:`MINIMUM_LOG_TOL`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.stats import qmc

from mbopt.identification.experiment import Experiment
from mbopt.identification.problem import SensorProblem

__all__ = ["MINIMUM_ATOL", "MINIMUM_LOG_TOL", "MINIMUM_RTOL", "Minimum", "cluster_minima",
           "start_points"]

#: two converged starts are the same minimum when their objectives agree to this
#: relative tolerance (or to MINIMUM_ATOL times the objective of the zero model,
#: ``1/2 ||y / scale||^2``, for near-perfect fits of noise-free data) ...
MINIMUM_RTOL = 1e-8
MINIMUM_ATOL = 1e-12
#: ... and their unknowns to this distance in the normalised log-space of the bounds
#: (each coordinate ``log(theta)`` divided by the log-width of its box, so 1e-3 is
#: 0.7 % relative on a box of 3 decades)
MINIMUM_LOG_TOL = 1e-3

@dataclass(frozen=True)
class Minimum:
    """One distinct local minimum reached by the multistart.

    Parameters
    ----------
    objective : float
        ``R = 1/2 ||r||^2`` there (the lowest among the starts that reached it).
    theta : ndarray
        The unknowns there.
    starts : int
        How many starts converged to it.
    """

    objective: float
    theta: NDArray[np.float64]
    starts: int


def start_points(experiment: Experiment, names: tuple[str, ...], lower: NDArray[np.float64],
                 upper: NDArray[np.float64], seed: int = 0) -> NDArray[np.float64]:
    """The starts of the multistart: the initial point, then a space-filling design.

    The design is the first ``experiment.multistart`` points of a scrambled Sobol
    sequence (seeded: the same points for the same seed) in the log-space of the bounds
    (a lower bound of 0 is replaced by ``min(1e-3, upper / 1e3)`` there).

    Parameters
    ----------
    experiment : Experiment
        Supplies ``initial`` (or the geometric mean of the bounds) and ``multistart``.
    names : tuple of str
        The unknowns.
    lower, upper : ndarray
        Their bounds.
    seed : int
        Seed of the scrambling.

    Returns
    -------
    ndarray, shape (1 + multistart, k)
        The starts, the initial point first.
    """
    start = experiment.start()
    first = np.array([start[k] for k in names])
    n = experiment.multistart
    if n == 0:
        return first[None, :]
    lo = np.log(np.where(lower > 0, lower, np.minimum(1e-3, upper / 1e3)))
    hi = np.log(upper)
    m = max(0, math.ceil(math.log2(n)))
    u = qmc.Sobol(len(names), scramble=True, seed=seed).random_base2(m)[:n]
    pts = np.clip(np.exp(lo + u * (hi - lo)), lower, upper)
    return np.vstack([first, pts])


def cluster_minima(problem: SensorProblem, sols: list[dict[str, Any]]) -> list[Minimum]:
    """Group converged solutions into distinct minima, best first.

    Solutions are the same minimum when their objectives agree to
    :data:`MINIMUM_RTOL` (or :data:`MINIMUM_ATOL` of the zero model's) and their
    parameters to :data:`MINIMUM_LOG_TOL` in the normalised log-space of the bounds (an
    estimated initial state follows the parameters).

    Parameters
    ----------
    problem : SensorProblem
        The problem (bounds, data and scales).
    sols : list of dict
        Converged solutions with ``"objective"`` and ``"theta"``.

    Returns
    -------
    list of Minimum
        The distinct minima, lowest objective first.
    """
    kp = getattr(problem, "n_params", len(problem.names))
    lower, upper = problem.lower[:kp], problem.upper[:kp]
    lo = np.log(np.where(lower > 0, lower, np.minimum(1e-3, upper / 1e3)))
    width = np.log(upper) - lo

    def coords(th: NDArray[np.float64]) -> NDArray[np.float64]:
        return (np.log(np.maximum(th[:kp], np.exp(lo))) - lo) / width

    n_w = getattr(problem, "n_w", problem.data.w.size)
    y = problem.yvec / np.repeat(problem.scale, [n_w, problem.yvec.size - n_w])
    atol = MINIMUM_ATOL * 0.5 * float(y @ y)
    groups: list[tuple[float, NDArray[np.float64], NDArray[np.float64], int]] = []
    for s in sorted(sols, key=lambda o: o["objective"]):
        f, c = s["objective"], coords(s["theta"])
        for j, (fg, th, cg, count) in enumerate(groups):
            if (abs(f - fg) <= MINIMUM_RTOL * abs(fg) + atol
                    and np.max(np.abs(c - cg)) <= MINIMUM_LOG_TOL):
                groups[j] = (fg, th, cg, count + 1)
                break
        else:
            groups.append((f, s["theta"], c, 1))
    return [Minimum(objective=f, theta=th, starts=count) for f, th, _, count in groups]
