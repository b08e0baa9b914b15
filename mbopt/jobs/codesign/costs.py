"""Simulated costs of co-designs: the second method next to the NLP's quadratures.

Every reported cost is re-simulated with :func:`mbopt.sim.simulate` (the exact
discretisation of model A) and integrated by Simpson's rule: constant designs in one
run, scheduled gains interval by interval (:func:`simulated_schedule_cost`), several
scenarios aggregated by the problem's weights (:func:`aggregate_cost`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import simpson

from mbopt.jobs.codesign.scenario import CodesignProblem, CodesignScenario
from mbopt.profiles.profile import Profile
from mbopt.sim.simulate import simulate

__all__ = ["aggregate_cost", "scenario_costs", "simulated_cost",
           "simulated_schedule_cost"]


def _running(problem: CodesignProblem, x: NDArray[np.float64],
             u: NDArray[np.float64]) -> NDArray[np.float64]:
    m = problem.model
    nw, nq = m.nw, m.nq
    ew = u[:, :nw] - x[:, :nw] @ np.asarray(m.matrices.M1).T
    c = np.sum(ew**2, axis=1)
    if problem.weight_psi:
        ep = u[:, nw:nq] - x[:, nw:nq] @ np.asarray(m.matrices.K3).T
        c = c + problem.weight_psi * np.sum(ep**2, axis=1)
    return np.asarray(c)


def simulated_cost(problem: CodesignProblem, alpha3: float, alpha4: float, *,
                   steps: int | None = None, alpha_w: float | None = None,
                   alpha_psi: float | None = None, profile: Profile | None = None,
                   t_end: float | None = None) -> float:
    """Integrated tracking cost of a constant design, by simulation.

    Parameters
    ----------
    problem : CodesignProblem
        The problem.
    alpha3, alpha4 : float
        The design.
    steps : int, optional
        Even number of output steps (default ``max(2000, 20 * intervals)``): the model
        is simulated with :func:`mbopt.sim.simulate` (exact discretisation) and the
        cost integrated by Simpson's rule.
    alpha_w, alpha_psi : float, optional
        Damping (default: the problem's).
    profile : Profile, optional
        Profile (default: the problem's).
    t_end : float, optional
        Horizon (default: the problem's).

    Returns
    -------
    float
        The cost (``inf`` when it overflows).
    """
    n = steps if steps is not None else max(2000, 20 * problem.intervals)
    n += n % 2
    t = np.linspace(0.0, problem.t_end if t_end is None else t_end, n + 1)
    with np.errstate(over="ignore", invalid="ignore"):
        res = simulate(problem.model, problem.profile if profile is None else profile, t,
                       p=problem.gains(alpha3, alpha4, alpha_w, alpha_psi),
                       allow_unstable=True)
        val = float(simpson(_running(problem, np.asarray(res.x), np.asarray(res.u)), x=t))
    return val if np.isfinite(val) else float("inf")


def simulated_schedule_cost(problem: CodesignProblem, scenario: CodesignScenario,
                            times: Any, gains: Any, *, steps: int | None = None) -> float:
    """Integrated tracking cost of piecewise-constant gains, by simulation.

    Parameters
    ----------
    problem : CodesignProblem
        The problem.
    scenario : CodesignScenario
        Profile (and horizon ``times[-1]``).
    times : array_like, shape (N + 1,)
        Interval boundaries.
    gains : array_like, shape (N, 5)
        Model A's gains on each interval.
    steps : int, optional
        Output steps over the horizon (default ``max(2000, 20 * intervals)``), spread
        over the intervals in proportion to their length (at least 2 each, even).

    Returns
    -------
    float
        The cost (``inf`` when it overflows).
    """
    tb = np.asarray(times, dtype=float).ravel()
    gv = np.asarray(gains, dtype=float).reshape(tb.size - 1, 5)
    n = steps if steps is not None else max(2000, 20 * problem.intervals)
    dt = (tb[-1] - tb[0]) / n
    x0 = np.zeros(problem.model.nx)
    total = 0.0
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(tb.size - 1):
            nk = max(2, int(np.ceil((tb[k + 1] - tb[k]) / dt)))
            nk += nk % 2
            t = np.linspace(tb[k], tb[k + 1], nk + 1)
            res = simulate(problem.model, scenario.profile, t, p=gv[k], x0=x0,
                           allow_unstable=True)
            x = np.asarray(res.x)
            total += float(simpson(_running(problem, x, np.asarray(res.u)), x=t))
            x0 = x[-1]
    return total if np.isfinite(total) else float("inf")


def scenario_costs(problem: CodesignProblem, design: Any, *,
                   steps: int | None = None) -> NDArray[np.float64]:
    """Simulated tracking cost of a constant design in every scenario.

    Parameters
    ----------
    problem : CodesignProblem
        The problem.
    design : array_like
        ``(alpha3, alpha4)`` or ``(alpha3, alpha4, alpha_w, alpha_psi)``.
    steps : int, optional
        See :func:`simulated_cost`.

    Returns
    -------
    ndarray
        One cost per scenario (unweighted).
    """
    d = np.asarray(design, dtype=float).ravel()
    aw, ap = (float(d[2]), float(d[3])) if d.size == 4 else (None, None)
    return np.array([simulated_cost(problem, float(d[0]), float(d[1]), steps=steps,
                                    alpha_w=aw, alpha_psi=ap, profile=s.profile,
                                    t_end=s.t_end)
                     for s in problem.all_scenarios()])


def aggregate_cost(problem: CodesignProblem, costs: Any) -> float:
    """The problem's aggregate of per-scenario costs.

    Parameters
    ----------
    problem : CodesignProblem
        The problem (``aggregate`` and the scenarios' weights).
    costs : array_like
        One cost per scenario.

    Returns
    -------
    float
        ``sum_i w_i c_i`` or ``max_i w_i c_i``.
    """
    w = np.array([s.weight for s in problem.all_scenarios()])
    c = w * np.asarray(costs, dtype=float).ravel()
    return float(c.sum() if problem.aggregate == "sum" else c.max())
