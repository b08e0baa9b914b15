"""The multistart of the identification: start points and the distinct minima reached.

Every method is started from the initial point and from a space-filling design of
further points (:func:`start_points`), or, with a screen (the default), from the best
of a larger design ranked by the objective alone (:func:`screen_points`,
:func:`rank_points`); the converged solutions are clustered into distinct minima
(:class:`Minimum`, :func:`same_minimum`, :data:`MINIMUM_RTOL`, :data:`MINIMUM_LOG_TOL`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.stats import qmc

from mbopt.identification.experiment import Experiment
from mbopt.identification.problem import SensorProblem

__all__ = ["MINIMUM_ATOL", "MINIMUM_LOG_TOL", "MINIMUM_RTOL", "SCREEN_MIN_SOLVES",
           "SCREEN_SPACING", "Minimum", "cluster_minima", "rank_points", "same_minimum",
           "screen_points", "start_points"]

#: two converged starts are the same minimum when their objectives agree to this
#: relative tolerance (or to MINIMUM_ATOL times the objective of the zero model,
#: ``1/2 ||y / scale||^2``, for near-perfect fits of noise-free data) ...
MINIMUM_RTOL = 1e-8
MINIMUM_ATOL = 1e-12
#: ... and their unknowns to this distance in the normalised log-space of the bounds
#: (each coordinate ``log(theta)`` divided by the log-width of its box, so 1e-3 is
#: 0.7 % relative on a box of 3 decades)
MINIMUM_LOG_TOL = 1e-3
#: the screen's starts are this far apart (max-norm, normalised log-space of the bounds):
#: about the spacing of 64 Sobol points in 3 dimensions (64 ** (-1/3) = 0.25)
SCREEN_SPACING = 0.25
#: ... and the screen solves from at least this many of them: two solves reaching the
#: same minimum cannot tell it from a rival whose basin is as large (seen: two minima
#: 2e-6 apart, each with a third of the box; the first two starts fell into the worse)
SCREEN_MIN_SOLVES = 3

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
    return _sobol(experiment, names, lower, upper, seed, experiment.multistart)


def _sobol(experiment: Experiment, names: tuple[str, ...], lower: NDArray[np.float64],
           upper: NDArray[np.float64], seed: int, n: int) -> NDArray[np.float64]:
    start = experiment.start()
    first = np.array([start[k] for k in names])
    if n == 0:
        return first[None, :]
    lo = np.log(np.where(lower > 0, lower, np.minimum(1e-3, upper / 1e3)))
    hi = np.log(upper)
    m = max(0, math.ceil(math.log2(n)))
    u = qmc.Sobol(len(names), scramble=True, seed=seed).random_base2(m)[:n]
    pts = np.clip(np.exp(lo + u * (hi - lo)), lower, upper)
    return np.vstack([first, pts])


def screen_points(experiment: Experiment, names: tuple[str, ...], lower: NDArray[np.float64],
                  upper: NDArray[np.float64], seed: int = 0) -> NDArray[np.float64]:
    """The points of the screen: the initial point, then ``experiment.screen`` points.

    The same log box and scrambled Sobol sequence as :func:`start_points`, so the
    first ``multistart`` screened points are the exhaustive multistart's starts; the
    screen only ranks them by their objective (:func:`rank_points`).

    Parameters
    ----------
    experiment : Experiment
        Supplies ``initial`` and ``screen``.
    names : tuple of str
        The unknowns.
    lower, upper : ndarray
        Their bounds.
    seed : int
        Seed of the scrambling.

    Returns
    -------
    ndarray, shape (1 + screen, k)
        The points, the initial point first.
    """
    return _sobol(experiment, names, lower, upper, seed, experiment.screen)


def rank_points(objectives: NDArray[np.float64], points: NDArray[np.float64],
                lower: NDArray[np.float64], upper: NDArray[np.float64], *,
                spacing: float = SCREEN_SPACING) -> NDArray[np.int_]:
    """The order in which the screened points are solved from: the best of distinct regions.

    The points are ranked by their objective (NaN last; ties keep the order, so the
    initial point comes first among equals); then, going down the ranking, a point
    is taken when it is farther than ``spacing`` (max-norm, in the normalised log-space
    of the bounds) from every point taken before; the points left out follow, in rank
    order.  Neighbours of a good point usually fall into its basin: two solves from
    them reaching the same minimum would say little about the rest of the box.

    Parameters
    ----------
    objectives : ndarray, shape (n,)
        The objective at each point.
    points : ndarray, shape (n, k)
        The points (only the first ``len(lower)`` columns are compared).
    lower, upper : ndarray
        The bounds of the compared columns.
    spacing : float
        The least distance between taken points.

    Returns
    -------
    ndarray of int
        The order.
    """
    f = np.where(np.isnan(objectives), np.inf, objectives)
    ranked = np.argsort(f, kind="stable")
    kp = len(lower)
    lo = np.log(np.where(lower > 0, lower, np.minimum(1e-3, upper / 1e3)))
    c = (np.log(np.maximum(points[:, :kp], np.exp(lo))) - lo) / (np.log(upper) - lo)
    taken: list[int] = []
    for i in ranked[np.isfinite(f[ranked])]:
        if all(np.max(np.abs(c[i] - c[j])) > spacing for j in taken):
            taken.append(int(i))
    rest = [int(i) for i in ranked if int(i) not in set(taken)]
    return np.array(taken + rest, dtype=int)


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
    same = same_minimum(problem)
    groups: list[tuple[float, NDArray[np.float64], int]] = []
    for s in sorted(sols, key=lambda o: o["objective"]):
        f, th = s["objective"], s["theta"]
        for j, (fg, tg, count) in enumerate(groups):
            if same(f, th, fg, tg):
                groups[j] = (fg, tg, count + 1)
                break
        else:
            groups.append((f, th, 1))
    return [Minimum(objective=f, theta=th, starts=count) for f, th, count in groups]


def same_minimum(problem: SensorProblem
                 ) -> Callable[[float, NDArray[np.float64], float, NDArray[np.float64]], bool]:
    """The test of :func:`cluster_minima`: are two solutions the same minimum?

    Parameters
    ----------
    problem : SensorProblem
        The problem (bounds, data and scales).

    Returns
    -------
    callable
        ``same(f1, theta1, f2, theta2)``: whether the objectives agree to
        :data:`MINIMUM_RTOL` of ``|f2|`` (or :data:`MINIMUM_ATOL` of the zero model's)
        and the parameters to :data:`MINIMUM_LOG_TOL` in the normalised log-space of the
        bounds.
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

    def same(f1: float, th1: NDArray[np.float64], f2: float,
             th2: NDArray[np.float64]) -> bool:
        return bool(abs(f1 - f2) <= MINIMUM_RTOL * abs(f2) + atol
                    and np.max(np.abs(coords(th1) - coords(th2))) <= MINIMUM_LOG_TOL)

    return same
