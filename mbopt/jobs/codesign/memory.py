"""The memory a model-A co-design NLP will need, estimated before it is built, and the
refusal of one that does not fit.

The NLP has ``n = S (N (d + 1) + 1) n_x`` variables for Radau collocation (``S``
scenarios, ``N`` intervals, ``d`` points per interval, ``n_x`` states; exact multiple
shooting: ``n = S (N + 1) n_x``). Its Jacobian and Hessian are sparse (banded blocks of
``(d + 1) n_x`` per interval) except for the design columns, which every collocation
equation and the certificate depend on: these dense columns let the sparse
factorisation of the KKT matrix fill in far beyond the band, and Ipopt's MUMPS
allocates a multiple of the predicted fill and grows it when pivoting needs more. The
measured peak therefore grows faster than ``n``; it is bounded by::

    peak [MB] <= 150 + 5.5e-6 n^2

Calibration: peak resident memory (``resource.getrusage``, whole process, of
``solve_codesign`` on ``problems/design/valley.toml``, 1 scenario, 8 states) on the
2-core test machine, MB (``n`` in parentheses)::

    N x d     peak      N x d     peak
    25 x 3    117 (808)   100 x 9   192 (8008)
    50 x 3    120 (1608)  150 x 9   307 (12008)
    100 x 3   127 (3208)  200 x 5   227 (9608)
    300 x 3   378 (9608)  200 x 9   1468 (16008)
    50 x 9    165 (4008)  400 x 9   3104 (32008) in the first 3 iterations

The peak is reached in the first iterations (the full runs of ``100 x 9``, ``150 x 9``
and ``300 x 3`` peak as their 3-iteration runs); ``400 x 9`` was reported to reach
13 GB over a whole run, as MUMPS's workspace grows. The bound is the envelope of the
worst point (``200 x 9``: 5.3e-6 n^2 above the 120 MB of the loaded package): it
predicts 5.6 GB for ``400 x 9`` and 0.2 GB for the shipped ``100 x 3`` files. It is a
fitted envelope, not a count of the factor's entries: the fill depends on the
ordering MUMPS picks, which changes with the sizes (``300 x 3`` needs 1.7 times the
memory of ``200 x 5`` with the same ``n``).
"""

from __future__ import annotations

import logging
from typing import Any

from mbopt._memory import ENV_LIMIT, available_gb
from mbopt.errors import ConfigError

__all__ = ["ENV_LIMIT", "available_gb", "check_memory", "estimate_gb", "nlp_variables"]

log = logging.getLogger(__name__)

_BASE_MB = 150.0
_QUADRATIC_MB = 5.5e-6


def nlp_variables(*, intervals: int, degree: int, states: int, scenarios: int = 1,
                  transcription: str = "collocation") -> int:
    """The number of trajectory variables of the co-design NLP.

    Parameters
    ----------
    intervals, degree : int
        ``[codesign] intervals, degree``.
    states : int
        The model's state count.
    scenarios : int
        Number of scenarios (each has its own trajectory).
    transcription : {"collocation", "exact"}
        Radau collocation or exact multiple shooting.

    Returns
    -------
    int
        ``S (N (d + 1) + 1) n_x`` (collocation) or ``S (N + 1) n_x`` (exact).

    Examples
    --------
    >>> nlp_variables(intervals=100, degree=3, states=8)
    3208
    """
    per_interval = 1 if transcription == "exact" else degree + 1
    return int(scenarios) * (int(intervals) * per_interval + 1) * int(states)


def estimate_gb(*, intervals: int, degree: int, states: int, scenarios: int = 1,
                transcription: str = "collocation") -> float:
    """The estimated peak memory of the co-design, in GB (module docstring).

    Parameters
    ----------
    intervals, degree, states, scenarios, transcription
        As for :func:`nlp_variables`.

    Returns
    -------
    float
        ``(150 + 5.5e-6 n^2) / 1024``.

    Examples
    --------
    >>> round(estimate_gb(intervals=400, degree=9, states=8), 1)
    5.6
    """
    n = nlp_variables(intervals=intervals, degree=degree, states=states,
                      scenarios=scenarios, transcription=transcription)
    return (_BASE_MB + _QUADRATIC_MB * float(n) ** 2) / 1024.0


def check_memory(problem: Any) -> float:
    """Refuse a co-design whose estimated memory exceeds what is available.

    Parameters
    ----------
    problem : CodesignProblem
        The problem (``intervals, degree, transcription``, its model and scenarios).

    Returns
    -------
    float
        The estimate, GB.

    Raises
    ------
    ConfigError
        One line with the estimate, the limit and what to reduce.
    """
    kw = {"intervals": problem.intervals, "degree": problem.degree,
          "states": problem.model.nx, "scenarios": len(problem.all_scenarios()),
          "transcription": problem.transcription}
    need = estimate_gb(**kw)
    have, source = available_gb()
    log.info("co-design memory estimate %.2f GB (%d NLP variables), available %.2f GB (%s)",
             need, nlp_variables(**kw), have, source)
    if need > have:
        where = (f"set by {ENV_LIMIT}" if source == ENV_LIMIT else
                 f"{source}; {ENV_LIMIT} overrides")
        what = ("codesign.intervals" if problem.transcription == "exact" else
                "codesign.intervals or codesign.degree")
        raise ConfigError(
            f"the co-design needs about {need:.3g} GB of memory (intervals = "
            f"{problem.intervals}, degree = {problem.degree}, {kw['scenarios']} "
            f"scenario(s), {kw['states']} states: {nlp_variables(**kw)} NLP variables), "
            f"more than the {have:.3g} GB available ({where}); "
            f"reduce {what} (the estimate grows with the square of intervals x "
            f"(degree + 1))")
    return need
