"""Identify the substrate parameters (beta1, beta2, beta_mu) from sensor data.

Three methods share one problem (:class:`mbopt.identification.problem.SensorProblem`),
so they minimise the same weighted residual ``R = 1/2 ||r(theta)||^2``:

* ``ipopt``: an NLP with exact CasADi derivatives (single shooting by default);
* ``nelder-mead``: the thesis's method, derivative-free simplex, single shooting;
* ``least-squares``: scipy's trust-region reflective least squares with
  finite-difference Jacobians, single shooting.

Globalisation: the residual has several local minima on weakly informative data
(often on faces of the bound box).  By default (``screen`` > 0) the objective alone
(one mapped CasADi function, no derivatives) is evaluated at the initial point and at
``screen`` points of a scrambled Sobol sequence in the log-space of the bounds (seeded,
so deterministic); the local solves start from the best of distinct regions, in order,
and stop once at least :data:`~mbopt.identification.multistart.SCREEN_MIN_SOLVES` ran
and two reached the best minimum found, or after ``1 + multistart`` solves.  With
``screen = 0`` every method is started from the initial point and from ``multistart``
further Sobol points (the exhaustive search).  The best converged solution wins.  The
converged solutions are clustered into distinct minima
(:func:`mbopt.identification.multistart.cluster_minima`), which the result reports.
The pieces: :mod:`~mbopt.identification.multistart` (starts, minima),
:mod:`~mbopt.identification.solvers` (one local solve),
:mod:`~mbopt.identification.uncertainty` (covariance, warnings, profiles) and
:mod:`~mbopt.identification.result` (:class:`IdentificationResult`).

Uncertainty: the Gauss-Newton covariance ``sigma^2 (J^T J)^-1`` at the
estimate, with ``sigma^2 = ||r||^2 / (m - k)``, Student-t intervals at the confidence
``level`` (default 0.95: ``theta +- t_{m-k}((1 + level)/2) se``; with
``identify.interval = "log"``, the default, those of the positive unknowns are formed in
``log theta``: ``theta exp(+- t se / theta)``, positive and asymmetric), the correlation
matrix, and optionally profile-likelihood intervals (the set where
``(R_profile - R_min) / sigma^2 <= chi2_1(level) / 2``).  The 95 % Gauss-Newton
intervals are always reported as ``ci95`` too.  An ill-conditioned
``J^T J`` or a relative standard error above 50 % gives an identifiability
warning rather than confident digits.  A parameter whose estimate sits on a bound
(:func:`~mbopt.identification.uncertainty.at_bound`) gets a one-sided interval, clipped
at that bound, and the covariance of the others is that of the reduced Fisher
information, with it fixed on the bound.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np

from mbopt.errors import ConfigError, SolverError
from mbopt.identification.data import Measurements
from mbopt.identification.experiment import Experiment
from mbopt.identification.multistart import (
    SCREEN_MIN_SOLVES,
    cluster_minima,
    rank_points,
    same_minimum,
    screen_points,
    start_points,
)
from mbopt.identification.problem import SensorProblem
from mbopt.identification.result import IdentificationResult
from mbopt.identification.solvers import (
    _rss,
    _solve_ipopt,
    _solve_least_squares,
    _solve_nelder_mead,
)
from mbopt.identification.uncertainty import (
    _covariance,
    _rival_minima,
    _warnings,
    profile_intervals,
)

__all__ = ["METHODS", "identify"]

log = logging.getLogger(__name__)

METHODS = ("ipopt", "nelder-mead", "least-squares")


def identify(experiment: Experiment, data: Measurements, *, method: str = "ipopt",
             problem: SensorProblem | None = None, seed: int = 0,
             profile: bool | None = None, level: float | None = None,
             estimate_initial_state: bool | None = None) -> IdentificationResult:
    """Estimate the unknowns of ``experiment`` from ``data``.

    The starts are ranked by a screen of ``experiment.screen`` points (the default) or
    are the initial point and ``experiment.multistart`` points of a space-filling
    design (``screen = 0``; :func:`start_points`); the best converged solution is the
    estimate, and the distinct minima found are reported.

    Parameters
    ----------
    experiment : Experiment
        Beam, legs, load, unknowns, bounds, options.
    data : Measurements
        The measurements.
    method : {"ipopt", "nelder-mead", "least-squares"}
        Solver (all minimise the same residual).
    problem : SensorProblem, optional
        Reuse a problem built for the same experiment and data (benchmarks,
        replicate studies): the CasADi graph is then not rebuilt.
    seed : int
        Seed of the multistart design.
    profile : bool, optional
        Compute profile-likelihood intervals (default: ``experiment.profile``).
    level : float, optional
        Confidence level of the intervals in (0, 1) (default ``experiment.level``,
        0.95).
    estimate_initial_state : bool, optional
        Estimate the initial modal state too (default
        ``experiment.estimate_initial_state``).

    Returns
    -------
    IdentificationResult
        Estimates, uncertainty and solver statistics.

    Raises
    ------
    SolverError
        If the solver does not converge from any start, or a profile solve fails
        (status and what to try in the message).
    KeyboardInterrupt
        On Ctrl-C, also when it arrives inside an Ipopt solve.
    """
    if method not in METHODS:
        raise ConfigError(f"method must be one of {list(METHODS)}, got {method!r}")
    from dataclasses import replace

    changes: dict[str, Any] = {}
    if level is not None:
        changes["level"] = level
    if estimate_initial_state is not None:
        changes["estimate_initial_state"] = estimate_initial_state
    if changes:
        experiment = replace(experiment, **changes)  # validates
    lvl = experiment.level
    prob = problem if problem is not None else SensorProblem(experiment, data)
    if prob.experiment.estimate_initial_state != experiment.estimate_initial_state:
        raise ConfigError("the problem given was built with estimate_initial_state = "
                          f"{prob.experiment.estimate_initial_state}; build it with the "
                          "experiment's setting")
    kp = prob.n_params
    screening = experiment.screen > 0 and experiment.multistart > 0
    make = screen_points if screening else start_points
    x0s = make(experiment, prob.names[:kp], prob.lower[:kp], prob.upper[:kp], seed)
    if len(prob.names) > kp:  # the initial state starts at rest
        x0s = np.hstack([x0s, np.zeros((x0s.shape[0], len(prob.names) - kp))])
    if method == "ipopt":
        prob.nlp_solver(experiment.transcription)  # one-off build, not part of wall_s
    t0 = time.perf_counter()
    n_solves = len(x0s)
    if screening:
        x0s = x0s[rank_points(prob.objectives(x0s), x0s, prob.lower[:kp],
                               prob.upper[:kp])]
        n_solves = 1 + experiment.multistart
    same = same_minimum(prob)
    sols: list[dict[str, Any]] = []
    last_fail: dict[str, Any] = {}
    iters = nfev = solved = 0
    for x0 in x0s[:n_solves]:
        solved += 1
        if method == "ipopt":
            out = _solve_ipopt(prob, x0, experiment.transcription)
        elif method == "nelder-mead":
            out = _solve_nelder_mead(prob, x0)
        else:
            out = _solve_least_squares(prob, x0)
        iters += out["iterations"]
        nfev += out["nfev"]
        if out["success"]:
            out["objective"] = 0.5 * _rss(prob, out["theta"])
            out["solve"] = solved
            sols.append(out)
            if screening and solved >= SCREEN_MIN_SOLVES and _confirmed(sols, same):
                break
        else:
            last_fail = out
    wall = time.perf_counter() - t0
    if not sols:
        raise SolverError(
            f"{method} did not converge from {solved} start(s): {last_fail['status']}; try "
            "a larger identify.max_iter, wider identify.bounds, or another --method",
            status=str(last_fail["status"]))
    best = min(sols, key=lambda o: o["objective"])
    minima = cluster_minima(prob, sols)
    found_by = min(o["solve"] for o in sols if same(o["objective"], o["theta"],
                                                    minima[0].objective, minima[0].theta))
    theta = best["theta"]
    cov = _covariance(prob, theta, lvl, interval=experiment.interval)
    warns = _warnings(prob, theta, cov["stderr"], cov["condition"])
    warns += _rival_minima(prob.names[:kp], minima, cov["s2"], lvl)
    pci = None
    do_profile = experiment.profile if profile is None else profile
    if do_profile:
        z = best.get("z")
        if z is None:
            z = _solve_ipopt(prob, theta, experiment.transcription)["z"]
        pci = profile_intervals(prob, theta, z, cov["stderr"], cov["s2"],
                                transcription=experiment.transcription, level=lvl)
    physical = None
    if experiment.physical is not None:
        physical = experiment.physical.substrate(
            prob.names[:kp], theta[:kp], cov["covariance"][:kp, :kp],
            alpha3=experiment.alpha3, quantile=cov["quantile"])
        physical["level"] = lvl
    return IdentificationResult(
        method=method, names=prob.names, theta=theta, stderr=cov["stderr"], ci95=cov["ci95"],
        correlation=cov["correlation"], residual_rms=cov["rms"], sigma=cov["sigma"],
        condition=cov["condition"], iterations=iters, nfev=nfev, status=best["status"],
        success=True, wall_s=wall, warnings=warns,
        profile_ci95=pci if lvl == 0.95 else None, starts=solved,
        objective=float(best["objective"]), converged=len(sols), minima=tuple(minima),
        level=lvl, ci=cov["ci"], profile_ci=pci, n_params=kp, physical=physical,
        screened=len(x0s) if screening else 0, found_by=found_by,
        interval_kind=cov["kinds"], ci95_linear=cov["ci95_linear"],
        at_bound={prob.names[i]: side for i, side in cov["at_bound"].items()})


def _confirmed(sols: list[dict[str, Any]], same: Any) -> bool:
    """Whether two of the converged solves reached the best minimum found so far."""
    best = min(sols, key=lambda o: o["objective"])
    return sum(1 for o in sols if same(o["objective"], o["theta"], best["objective"],
                                       best["theta"])) >= 2
