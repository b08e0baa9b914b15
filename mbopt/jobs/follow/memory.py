"""The memory ``mbopt follow --controller optimal`` will need, estimated before anything
is built, and the refusal of a horizon or mesh that does not fit.

The head-force NLP has ``n = N (d + 1) n_x + n_x + N n_u`` variables for Radau
collocation of degree ``d`` on ``N`` intervals (``n_x = 6`` states, ``n_u = 3`` forces;
multiple shooting: ``n = (N + 1) n_x + N n_u``). Its Jacobian and Hessian are banded
(one block per interval, the rate limits link neighbouring forces) apart from the one
row of the effort budget, which touches every force but causes no fill when it is
eliminated last, so the peak grows linearly with ``n`` (unlike the co-design of model
A, whose design columns are dense: :mod:`mbopt.jobs.codesign.memory`). The bound is::

    peak [MB] <= 150 + 5e-3 n

Calibration: peak resident memory (``resource.getrusage``, whole process of the
``a3_20_v0.03`` scenario with its horizon set by ``path.s_end``: baseline, NLP
construction, Ipopt, tracked execution) on the 2-core test machine, MB::

    N      n       peak
    46     1248    125
    222    5994    146
    1222   32994   244

The fit through these is ``120 + 3.8e-3 n``; the bound adds 30 MB and a third to the
slope. The longest accepted mesh (:data:`mbopt.ocp.problem.MAX_INTERVALS`, 20 000
intervals) would need about 2.8 GB.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from typing import Any

from mbopt._memory import ENV_LIMIT, available_gb
from mbopt.errors import ConfigError

__all__ = ["check_memory", "estimate_gb", "mesh_intervals", "nlp_variables"]

log = logging.getLogger(__name__)

_BASE_MB = 150.0
_LINEAR_MB = 5e-3
_NX, _NU = 6, 3


def nlp_variables(*, intervals: int, degree: int, transcription: str = "collocation") -> int:
    """The number of variables of the head-force NLP.

    Parameters
    ----------
    intervals : int
        Control intervals ``N``.
    degree : int
        Collocation degree ``d`` (ignored for multiple shooting).
    transcription : {"collocation", "multiple-shooting"}
        The transcription.

    Returns
    -------
    int
        ``N (d + 1) 6 + 6 + 3 N`` (collocation) or ``(N + 1) 6 + 3 N``.

    Examples
    --------
    >>> nlp_variables(intervals=222, degree=3)
    6000
    """
    per = degree + 1 if transcription == "collocation" else 1
    return int(intervals) * (per * _NX + _NU) + _NX


def estimate_gb(*, intervals: int, degree: int, transcription: str = "collocation") -> float:
    """The estimated peak memory of an optimal following run, GB (module docstring).

    Parameters
    ----------
    intervals, degree, transcription
        As for :func:`nlp_variables`.

    Returns
    -------
    float
        ``(150 + 5e-3 n) / 1024``.

    Examples
    --------
    >>> round(estimate_gb(intervals=20_000, degree=3), 1)
    2.8
    """
    n = nlp_variables(intervals=intervals, degree=degree, transcription=transcription)
    return (_BASE_MB + _LINEAR_MB * float(n)) / 1024.0


def mesh_intervals(t_end: float, *, dt_max: float, dt_min: float, growth: float) -> int:
    """An upper bound of the intervals of the geometric mesh, without building it.

    Parameters
    ----------
    t_end, dt_max, dt_min, growth : float
        As for :func:`mbopt.ocp.problem.geometric_mesh`.

    Returns
    -------
    int
        The refined steps from ``dt_min`` to ``dt_max`` plus ``ceil(t_end / dt_max)``.

    Examples
    --------
    >>> mesh_intervals(500.0, dt_max=2.5, dt_min=0.02, growth=1.2)
    227
    """
    dt0 = min(dt_min, dt_max)
    geo = math.ceil(math.log(dt_max / dt0) / math.log(growth)) if dt0 < dt_max else 0
    return int(geo + math.ceil(t_end / dt_max))


def check_memory(*, t_end: float, optimal: Mapping[str, Any], transcription: str) -> float:
    """Refuse an optimal following run whose estimated memory exceeds what is available.

    Parameters
    ----------
    t_end : float
        Horizon.
    optimal : dict
        The scenario's validated ``[optimal]`` table (``dt_max, dt_min, growth,
        degree``).
    transcription : {"collocation", "multiple-shooting"}
        The transcription.

    Returns
    -------
    float
        The estimate, GB.

    Raises
    ------
    ConfigError
        One line with the estimate, the limit and what to reduce.
    """
    dt_max, dt_min = float(optimal["dt_max"]), float(optimal["dt_min"])
    growth, degree = float(optimal["growth"]), int(optimal["degree"])
    n_int = mesh_intervals(t_end, dt_max=dt_max, dt_min=dt_min, growth=growth)
    need = estimate_gb(intervals=n_int, degree=degree, transcription=transcription)
    n = nlp_variables(intervals=n_int, degree=degree, transcription=transcription)
    have, source = available_gb()
    log.info("optimal following memory estimate %.2f GB (%d intervals, %d NLP variables), "
             "available %.2f GB (%s)", need, n_int, n, have, source)
    if need > have:
        where = (f"set by {ENV_LIMIT}" if source == ENV_LIMIT else
                 f"{source}; {ENV_LIMIT} overrides")
        raise ConfigError(
            f"the optimal following needs about {need:.3g} GB of memory (horizon "
            f"{t_end:g}, optimal.dt_max = {dt_max:g}: about {n_int} intervals, {n} NLP "
            f"variables), more than the {have:.3g} GB available ({where}); shorten the "
            "horizon or raise optimal.dt_max (the estimate grows linearly with the "
            "intervals)")
    return need
