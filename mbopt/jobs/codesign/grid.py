"""The baseline of model A's co-design: the thesis's grid of leg stiffnesses (Tables 4.2,
4.3) simulated, the spectral abscissa of a design, and the NLP's starting design.

The baseline is the best of the chapter-4 grid (alpha3 in {1, 10, 100}, alpha4 in
{0, 20, 50}, projected onto the bounds, meeting the margin) evaluated by simulation
with :func:`mbopt.sim.simulate`; the NLP of :func:`mbopt.jobs.codesign.run.solve_codesign`
starts from it (or, if no grid design meets the margin, from the most stable point of a
9 x 9 grid over the bounds).
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt.errors import SolverError
from mbopt.jobs.codesign.costs import aggregate_cost, scenario_costs
from mbopt.jobs.codesign.nlp import measure
from mbopt.jobs.codesign.scenario import CodesignProblem

__all__ = ["GRID_ALPHA3", "GRID_ALPHA4", "feasible", "grid_best", "grid_costs",
           "grid_designs", "spectral_abscissa", "start_design"]

#: The thesis's grid (Tables 4.2, 4.3).
GRID_ALPHA3 = (1.0, 10.0, 100.0)
GRID_ALPHA4 = (0.0, 20.0, 50.0)


def spectral_abscissa(problem: CodesignProblem, alpha3: float, alpha4: float, *,
                      alpha_w: float | None = None, alpha_psi: float | None = None) -> float:
    """Largest real part of the closed-loop eigenvalues (numpy).

    Parameters
    ----------
    problem : CodesignProblem
        The problem (model and damping).
    alpha3, alpha4 : float
        The design.
    alpha_w, alpha_psi : float, optional
        Damping (default: the problem's).

    Returns
    -------
    float
        ``max Re lambda(A(p))``.
    """
    return float(problem.model.eigenvalues(
        problem.gains(alpha3, alpha4, alpha_w, alpha_psi))[0].real)


def grid_costs(problem: CodesignProblem, alpha3: Any, alpha4: Any, *,
               steps: int | None = None) -> NDArray[np.float64]:
    """Simulated total costs (tracking + stiffness) over a grid of designs.

    Parameters
    ----------
    problem : CodesignProblem
        The problem.
    alpha3, alpha4 : array_like
        Grid values of each stiffness.
    steps : int, optional
        Output steps of each simulation (see :func:`mbopt.jobs.codesign.costs.simulated_cost`).

    Returns
    -------
    ndarray, shape (len(alpha3), len(alpha4))
        Costs; ``inf`` where the design violates the margin (or is unstable when no
        margin is imposed).
    """
    a3, a4 = np.asarray(alpha3, float).ravel(), np.asarray(alpha4, float).ravel()
    out = np.full((a3.size, a4.size), np.inf)
    sigma = problem.margin if problem.margin is not None else 0.0
    for i, j in itertools.product(range(a3.size), range(a4.size)):
        s = spectral_abscissa(problem, a3[i], a4[j])
        if (s <= -sigma) if problem.margin is not None else (s < 0.0):
            out[i, j] = aggregate_cost(problem, scenario_costs(
                problem, [a3[i], a4[j]], steps=steps)) + problem.stiffness(a3[i], a4[j])
    return out


def feasible(problem: CodesignProblem, s: float) -> bool:
    """Whether a spectral abscissa meets the problem's margin (or is stable without one).

    Parameters
    ----------
    problem : CodesignProblem
        The problem.
    s : float
        A design's spectral abscissa.

    Returns
    -------
    bool
        ``s <= -margin``, or ``s < 0`` without a margin.
    """
    return (s <= -problem.margin) if problem.margin is not None else (s < 0.0)


def grid_best(problem: CodesignProblem) -> dict[str, Any] | None:
    """The best of the thesis's grid (projected onto the bounds) that meets the margin.

    Parameters
    ----------
    problem : CodesignProblem
        The problem.

    Returns
    -------
    dict or None
        ``design``, ``tracking_cost`` (simulated), ``cost`` (with the stiffness) and
        ``spectral_abscissa``; None when no grid design meets the margin.
    """
    lo3, hi3 = problem.alpha3_bounds
    lo4, hi4 = problem.alpha4_bounds
    pairs = sorted({(float(np.clip(a3, lo3, hi3)), float(np.clip(a4, lo4, hi4)))
                    for a3, a4 in itertools.product(GRID_ALPHA3, GRID_ALPHA4)})
    best: dict[str, Any] | None = None
    for a3, a4 in pairs:
        s = spectral_abscissa(problem, a3, a4)
        if not feasible(problem, s):
            continue
        tc = aggregate_cost(problem, scenario_costs(problem, [a3, a4]))
        total = tc + problem.stiffness(a3, a4)
        if best is None or total < best["cost"]:
            best = {"design": {"alpha3": a3, "alpha4": a4}, "tracking_cost": tc,
                    "cost": total, "spectral_abscissa": s}
    return best


def start_design(problem: CodesignProblem, best: dict[str, Any] | None
                 ) -> tuple[float, float]:
    """The grid's best, else the most stable point of a 9 x 9 grid over the bounds.

    Parameters
    ----------
    problem : CodesignProblem
        The problem.
    best : dict or None
        :func:`grid_best`'s answer.

    Returns
    -------
    alpha3, alpha4 : float
        Where the NLP starts.

    Raises
    ------
    SolverError
        If no point of the 9 x 9 grid meets the margin.
    """
    if best is not None:
        return best["design"]["alpha3"], best["design"]["alpha4"]
    cands = [(spectral_abscissa(problem, a3, a4), a3, a4)
             for a3 in np.linspace(*problem.alpha3_bounds, 9)
             for a4 in np.linspace(*problem.alpha4_bounds, 9)]
    s, a3, a4 = min(cands)
    if not feasible(problem, s):
        sigma = problem.margin if problem.margin is not None else 0.0
        raise SolverError(f"no design found inside the bounds with spectral abscissa <= "
                          f"-{sigma:g} (best {s:.3g} at alpha3={a3:g}, alpha4={a4:g}): "
                          "stability certificate constraints infeasible",
                          status="infeasible_margin")
    return float(a3), float(a4)


def grid_designs(problem: CodesignProblem) -> list[dict[str, Any]]:
    """The thesis's nine grid designs (projected onto the bounds), simulated.

    Parameters
    ----------
    problem : CodesignProblem
        The problem.

    Returns
    -------
    list of dict
        ``design``, ``stiffness``, ``tracking_cost`` (``inf`` if unstable),
        ``spectral_abscissa`` and ``feasible`` (meets the margin).
    """
    lo3, hi3 = problem.alpha3_bounds
    lo4, hi4 = problem.alpha4_bounds
    out = []
    for a3, a4 in itertools.product(GRID_ALPHA3, GRID_ALPHA4):
        a3, a4 = float(np.clip(a3, lo3, hi3)), float(np.clip(a4, lo4, hi4))
        s = spectral_abscissa(problem, a3, a4)
        out.append({"design": {"alpha3": a3, "alpha4": a4},
                    "stiffness": measure(problem, a3, a4),
                    "tracking_cost": aggregate_cost(problem, scenario_costs(problem, [a3, a4]))
                    if s < 0 else float("inf"),
                    "spectral_abscissa": s, "feasible": feasible(problem, s)})
    return out
