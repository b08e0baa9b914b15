"""The front of tracking cost against the price of stiff legs (``mbopt codesign --pareto``).

A distributed design trades the tracking cost ``J`` against the stiffness measure
``S = int alpha3^2 + alpha4^2 dx`` (or ``int alpha3 + alpha4 dx`` for a linear price).
The front is traced by the weighted sum the design problem already minimises,
``J + rho_s S + mu R``, re-solved over ``k`` price weights ``rho_s``:

* the weights are spread log-uniformly over six decades around a reference price,
  ``rho_ref 10^-3 .. rho_ref 10^3`` (so an odd ``k`` contains ``rho_ref`` itself):
  three decades below, the price hardly matters and the legs go as stiff as the box
  and the margin let them; three decades above, it dominates the tracking cost;
* ``rho_ref`` is the problem's own price ``design.price``, or, when that is 0, the
  price at which both terms are equal at the solved design, ``J / S``;
* the NLP takes the price as a parameter (:meth:`DesignProblem.with_price`), so one
  built solver serves every point; each solve is warm-started from its neighbour on
  the front, outwards from the point nearest ``rho_ref`` (which starts from the
  solved design).

For exact optima the weighted sum gives a monotone front: with ``rho_1 < rho_2``,
``S(rho_1) >= S(rho_2)`` and ``J + mu R`` non-decreasing (add the two optimality
inequalities). Every point is a solve of the full problem, margin included, and is
certified by numpy's eigenvalues like the design itself.
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt.design.problem import DesignProblem
from mbopt.design.result import DesignResult
from mbopt.errors import ConfigError

__all__ = ["DECADES", "front_prices", "pareto_front"]

log = logging.getLogger(__name__)

#: Decades of the price weight on each side of the reference price.
DECADES = 3.0


def front_prices(problem: DesignProblem, result: DesignResult, k: int
                 ) -> NDArray[np.float64]:
    """The ``k`` price weights of the front, ascending.

    Parameters
    ----------
    problem : DesignProblem
        The problem (its ``design.price`` is the reference price when positive).
    result : DesignResult
        Its solved design (the reference price ``J / S`` there when the price is 0).
    k : int
        Points (``>= 1``; one point is the reference price alone).

    Returns
    -------
    ndarray, shape (k,)
        ``rho_ref 10^linspace(-3, 3, k)``.

    Raises
    ------
    ConfigError
        If ``k < 1``, or the price is 0 and the solved design has no positive tracking
        cost and stiffness measure to set a reference.
    """
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ConfigError(f"the front needs an integer number of points >= 1, got {k!r}")
    ref = float(problem.design.price)
    if ref <= 0.0:
        s = problem.price_measure(result.x)
        j = float(result.tracking_cost)
        if not (s > 0.0 and math.isfinite(j) and j > 0.0):
            raise ConfigError(f"design.price is 0 and the solved design gives no reference "
                              f"price: tracking cost {j}, stiffness measure {s} (both must "
                              "be > 0)")
        ref = j / s
    if k == 1:
        return np.array([ref])
    return np.asarray(ref * 10.0 ** np.linspace(-DECADES, DECADES, int(k)))


def _mean_fields(problem: DesignProblem, x: NDArray[np.float64]) -> tuple[float, float]:
    """``int alpha3 dx`` and ``int alpha4 dx`` (the body's length is 1)."""
    _, g = problem.design.gram()
    k = problem.design.segments
    return float(g @ x[:k]), float(g @ x[k:2 * k])


def pareto_front(problem: DesignProblem, result: DesignResult, k: int, *,
                 max_iter: int | None = None) -> list[dict[str, Any]]:
    """Tracking cost against the stiffness price over ``k`` price weights.

    Parameters
    ----------
    problem : DesignProblem
        The problem that ``result`` solves.
    result : DesignResult
        Its solved design (the first warm start).
    k : int
        Points of the front (see :func:`front_prices`).
    max_iter : int, optional
        Ipopt's iteration limit per point (default the problem's).

    Returns
    -------
    list of dict
        One flat row per price weight, ascending: ``price_weight``, ``tracking_cost``,
        ``stiffness_measure`` (``S``, unweighted), ``stiffness_cost`` (``rho_s S``),
        ``smoothness_cost``, ``objective``, ``spectral_abscissa``, ``certified``,
        ``status``, ``iterations``, ``wall_s``, ``alpha3_mean``, ``alpha4_mean``
        (``int alpha dx``), ``alpha3_min``, ``alpha3_max``, ``alpha4_min``,
        ``alpha4_max`` (of the coefficients) and ``on_bound`` (coefficients on a
        bound). A point whose solve fails is kept, with its status and
        ``certified = False``.
    """
    prices = front_prices(problem, result, k)
    # the reference price is the geometric centre of the weights
    ref = int(np.argmin(np.abs(np.log(prices) - np.log(prices).mean())))
    rows: list[dict[str, Any] | None] = [None] * prices.size
    t0 = time.perf_counter()
    # outwards from the reference point, each solve warm-started from its neighbour
    for order in (range(ref, prices.size), range(ref - 1, -1, -1)):
        x = result.x
        for i in order:
            res = problem.with_price(float(prices[i])).solve(start=x, max_iter=max_iter)
            rows[i] = _row(problem, float(prices[i]), res)
            if res.certified:
                x = res.x
    log.info("design front: %d points in %.2f s", prices.size, time.perf_counter() - t0)
    return [r for r in rows if r is not None]


def _row(problem: DesignProblem, price: float, res: DesignResult) -> dict[str, Any]:
    f = res.fields()
    m3, m4 = _mean_fields(problem, res.x)
    return {"price_weight": price, "tracking_cost": float(res.tracking_cost),
            "stiffness_measure": problem.price_measure(res.x),
            "stiffness_cost": float(res.stiffness_cost),
            "smoothness_cost": float(res.smoothness_cost),
            "objective": float(res.objective),
            "spectral_abscissa": float(res.spectral_abscissa),
            "certified": bool(res.certified), "status": res.status,
            "iterations": int(res.iterations), "wall_s": float(res.wall_s),
            "alpha3_mean": m3, "alpha4_mean": m4,
            "alpha3_min": float(f["alpha3"].min()), "alpha3_max": float(f["alpha3"].max()),
            "alpha4_min": float(f["alpha4"].min()), "alpha4_max": float(f["alpha4"].max()),
            "on_bound": int(sum(len(v) for fl in res.on_bound().values()
                                for v in fl.values())),
            **({"damping_cost": float(res.damping_cost),
                "alpha_w_min": float(f["alpha_w"].min()),
                "alpha_w_max": float(f["alpha_w"].max()),
                "alpha_psi_min": float(f["alpha_psi"].min()),
                "alpha_psi_max": float(f["alpha_psi"].max())} if "alpha_w" in f else {})}
