"""Identify the substrate parameters (beta1, beta2, beta_mu) from sensor data.

Three methods share one problem (:class:`mbopt.identification.problem.SensorProblem`),
so they minimise the same weighted residual ``R = 1/2 ||r(theta)||^2``:

* ``ipopt``: an NLP with exact CasADi derivatives (single shooting by default);
* ``nelder-mead``: the thesis's method, derivative-free simplex, single shooting;
* ``least-squares``: scipy's trust-region reflective least squares with
  finite-difference Jacobians, single shooting.

Globalisation: the residual has several local minima on weakly informative data
(often on faces of the bound box), so every method is started from the initial point
and from ``multistart`` further points of a scrambled Sobol sequence in the log-space
of the bounds (seeded, so deterministic), and the best converged solution wins.  The
converged solutions are clustered into distinct minima (:data:`MINIMUM_RTOL`,
:data:`MINIMUM_LOG_TOL`), which the result reports.

Uncertainty: the Gauss-Newton covariance ``sigma^2 (J^T J)^-1`` at the
estimate, with ``sigma^2 = ||r||^2 / (m - k)``, Student-t intervals at the confidence
``level`` (default 0.95: ``theta +- t_{m-k}((1 + level)/2) se``), the correlation matrix,
and optionally profile-likelihood intervals (the set where
``(R_profile - R_min) / sigma^2 <= chi2_1(level) / 2``).  The 95 % Gauss-Newton
intervals are always reported as ``ci95`` too.  An ill-conditioned
``J^T J`` or a relative standard error above 50 % gives an identifiability
warning rather than confident digits.
"""

from __future__ import annotations

import contextlib
import logging
import math
import signal
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq, least_squares, minimize
from scipy.stats import chi2, qmc
from scipy.stats import t as student_t

from mbopt.errors import ConfigError, SolverError
from mbopt.identification.data import Measurements
from mbopt.identification.experiment import Experiment
from mbopt.identification.problem import SensorProblem
from mbopt.ocp.ipopt import IPOPT_SUCCESS, run_nlpsol

__all__ = ["METHODS", "IdentificationResult", "Minimum", "identify", "start_points"]

log = logging.getLogger(__name__)

METHODS = ("ipopt", "nelder-mead", "least-squares")
#: chi-square(1) 95 % quantile: profile intervals are {theta_i : 2 (R - R*) / s^2 <= this}
CHI2_1_95 = 3.841458820694124
#: condition number of the relatively scaled J^T J above which parameters are weakly
#: determined: a relative perturbation of 1/sqrt(cond) in the data moves them by O(1).
COND_WARN = 1e8
REL_SE_WARN = 0.5
#: two converged starts are the same minimum when their objectives agree to this
#: relative tolerance (or to MINIMUM_ATOL times the objective of the zero model,
#: ``1/2 ||y / scale||^2``, for near-perfect fits of noise-free data) ...
MINIMUM_RTOL = 1e-8
MINIMUM_ATOL = 1e-12
#: ... and their unknowns to this distance in the normalised log-space of the bounds
#: (each coordinate ``log(theta)`` divided by the log-width of its box, so 1e-3 is
#: 0.7 % relative on a box of 3 decades)
MINIMUM_LOG_TOL = 1e-3
#: an estimate this close to a bound (relative to the bound, or to the box width for a
#: zero bound) is on it: the interior point stops at a distance of about
#: mu / |gradient| from an active bound, 1e-8 relative on informative data and more
#: where the objective is flat (1.5e-6 for a bound of 2e-6 on beta2, where the model
#: barely depends on beta2)
ON_BOUND_RTOL = 1e-5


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


@dataclass(frozen=True)
class IdentificationResult:
    """Estimates with their uncertainty, and how the solver got there.

    Parameters
    ----------
    method : str
        ``ipopt``, ``nelder-mead`` or ``least-squares``.
    names : tuple of str
        The unknowns.
    theta : ndarray
        The estimates.
    stderr : ndarray
        Gauss-Newton standard errors (NaN if ``J^T J`` is singular).
    ci95 : ndarray, shape (k, 2)
        Student-t 95 % intervals.
    correlation : ndarray, shape (k, k)
        Correlation matrix of the estimates.
    residual_rms : float
        RMS of the weighted residuals (each quantity divided by its max |data| with
        ``weighting = "scaled"``, raw with ``"none"``).
    sigma : float
        Estimated noise level of the weighted residuals.
    condition : float
        Condition number of ``J^T J`` after scaling each column by its estimate.
    iterations : int
        Solver iterations (simplex iterations for Nelder-Mead, Jacobian evaluations
        for least squares).
    nfev : int
        Residual evaluations (for Ipopt: NLP objective evaluations).
    status : str
        The solver's status.
    success : bool
        Whether the solver reports convergence.
    wall_s : float
        Wall time of the solve, excluding the one-off model build.
    warnings : tuple of str
        Identifiability warnings.
    profile_ci95 : ndarray or None
        Profile-likelihood 95 % intervals (NaN where unbounded within the bounds).
    starts : int
        Number of starting points tried.
    objective : float
        The objective ``R = 1/2 ||r||^2`` at the estimate (the best of all starts).
    converged : int
        Starts whose solve converged.
    minima : tuple of Minimum
        The distinct minima the converged starts reached, best first (clustered with
        :data:`MINIMUM_RTOL` and :data:`MINIMUM_LOG_TOL`).
    level : float
        Confidence level of :attr:`ci` and :attr:`profile_ci`.
    ci : ndarray or None
        Student-t intervals at :attr:`level` (``None``: :attr:`ci95`).
    profile_ci : ndarray or None
        Profile-likelihood intervals at :attr:`level`.
    n_params : int or None
        How many of :attr:`names` are parameters (the rest: the estimated initial
        state); ``None``: all.
    physical : dict or None
        Physical substrate parameters (SI experiments,
        :meth:`mbopt.identification.units.PhysicalProperties.substrate`).
    """

    method: str
    names: tuple[str, ...]
    theta: NDArray[np.float64]
    stderr: NDArray[np.float64]
    ci95: NDArray[np.float64]
    correlation: NDArray[np.float64]
    residual_rms: float
    sigma: float
    condition: float
    iterations: int
    nfev: int
    status: str
    success: bool
    wall_s: float
    warnings: tuple[str, ...] = ()
    profile_ci95: NDArray[np.float64] | None = None
    starts: int = 1
    objective: float = math.nan
    converged: int = 1
    minima: tuple[Minimum, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict, repr=False)
    level: float = 0.95
    ci: NDArray[np.float64] | None = None
    profile_ci: NDArray[np.float64] | None = None
    n_params: int | None = None
    physical: dict[str, Any] | None = None

    @property
    def interval(self) -> NDArray[np.float64]:
        """Gauss-Newton intervals at :attr:`level`."""
        return self.ci95 if self.ci is None else self.ci

    @property
    def estimates(self) -> dict[str, float]:
        """``name -> estimate``."""
        return {k: float(v) for k, v in zip(self.names, self.theta, strict=True)}

    @property
    def identifiable(self) -> bool:
        """False when a warning says the data determine the parameters only weakly."""
        return not self.warnings

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the ``mbopt identify --json`` contract).

        Returns
        -------
        dict
            ``estimates, stderr, ci95, residual_rms, iterations, status, method,
            wall_s`` and more; the globalisation as ``starts, converged_starts,
            distinct_minima, objective`` (the best), ``minima`` (each distinct
            minimum's objective, estimates and number of starts, best first) and
            ``minimum_tolerance`` (the clustering tolerances).
        """

        def fl(v: float) -> float | None:
            return None if not math.isfinite(v) else float(v)

        d: dict[str, Any] = {
            "estimates": self.estimates,
            "stderr": {k: fl(v) for k, v in zip(self.names, self.stderr, strict=True)},
            "ci95": {k: [fl(lo), fl(hi)] for k, (lo, hi) in zip(self.names, self.ci95,
                                                                strict=True)},
            "residual_rms": self.residual_rms,
            "iterations": self.iterations,
            "status": self.status,
            "method": self.method,
            "wall_s": self.wall_s,
            "nfev": self.nfev,
            "sigma": self.sigma,
            "condition": fl(self.condition),
            "correlation": [[fl(v) for v in row] for row in self.correlation],
            "identifiable": self.identifiable,
            "warnings": list(self.warnings),
            "starts": self.starts,
            "converged_starts": self.converged,
            "distinct_minima": len(self.minima),
            "objective": fl(self.objective),
            "minima": [{"objective": fl(m.objective), "starts": m.starts,
                        "estimates": {k: float(v) for k, v in zip(self.names, m.theta,
                                                                  strict=True)}}
                       for m in self.minima],
            "minimum_tolerance": {"objective_rtol": MINIMUM_RTOL,
                                  "objective_atol_of_zero_model": MINIMUM_ATOL,
                                  "log_parameter": MINIMUM_LOG_TOL},
        }
        if self.profile_ci95 is not None:
            d["profile_ci95"] = {k: [fl(lo), fl(hi)] for k, (lo, hi)
                                 in zip(self.names, self.profile_ci95, strict=True)}
        d["level"] = self.level
        d["ci"] = {k: [fl(lo), fl(hi)] for k, (lo, hi) in zip(self.names, self.interval,
                                                             strict=True)}
        if self.profile_ci is not None:
            d["profile_ci"] = {k: [fl(lo), fl(hi)] for k, (lo, hi)
                               in zip(self.names, self.profile_ci, strict=True)}
        if self.n_params is not None and self.n_params < len(self.names):
            d["initial_state"] = {k: float(v) for k, v in
                                  zip(self.names[self.n_params:], self.theta[self.n_params:],
                                      strict=True)}
        if self.physical is not None:
            d["physical"] = self.physical
        return d


# ---------------------------------------------------------------------- solvers
def _rss(problem: SensorProblem, theta: NDArray[np.float64]) -> float:
    r = problem.r(theta)
    return float(r @ r)


@contextlib.contextmanager
def _sigint_seen() -> Iterator[list[int] | None]:
    """Record a Ctrl-C (SIGINT) that arrives during a solve.

    CasADi checks for interrupts while Ipopt runs; the Python handler then raises
    ``KeyboardInterrupt`` inside CasADi, which ends the solve with the status
    ``NonIpopt_Exception_Thrown`` (or ``User_Requested_Stop``) and does not re-raise
    it.  This context wraps the handler that is installed (normally Python's own) so
    that the interrupt is also recorded, and the caller raises ``KeyboardInterrupt``
    again.  Signal handlers exist only in the main thread: elsewhere it yields
    ``None`` and the status alone tells.
    """
    if threading.current_thread() is not threading.main_thread():
        yield None
        return
    seen: list[int] = []
    previous = signal.getsignal(signal.SIGINT)

    def handler(signum: int, frame: Any) -> None:
        seen.append(signum)
        if callable(previous):
            previous(signum, frame)
        elif previous != signal.SIG_IGN:
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)
    try:
        yield seen
    finally:
        signal.signal(signal.SIGINT, previous)


def _check_interrupt(status: str, seen: list[int] | None) -> None:
    """Raise ``KeyboardInterrupt`` if the solve ended because of a Ctrl-C.

    A recorded SIGINT always counts.  ``User_Requested_Stop`` can only come from the
    interrupt check (no intermediate callback is installed), so it counts too.
    ``NonIpopt_Exception_Thrown`` is also what an exception inside an evaluation gives;
    it counts only with a recorded SIGINT.  Outside the main thread Python runs no
    signal handlers, so CasADi's interrupt check never fires there and that status is
    a genuine failure.
    """
    if seen or status == "User_Requested_Stop":
        raise KeyboardInterrupt(f"interrupted during an Ipopt solve (status {status})")


def _solve_ipopt(problem: SensorProblem, x0: NDArray[np.float64], transcription: str,
                 *, fix: tuple[int, float] | None = None,
                 warm: NDArray[np.float64] | None = None) -> dict[str, Any]:
    solver, ns = problem.nlp_solver(transcription)
    k = len(x0)
    lbx = np.r_[problem.to_nlp(problem.lower), np.full(ns, -np.inf)]
    ubx = np.r_[problem.to_nlp(problem.upper), np.full(ns, np.inf)]
    if warm is not None:
        z0 = warm.copy()
    else:
        z0 = np.r_[problem.to_nlp(x0), problem.base_states(x0)[1:].ravel()] if ns \
            else problem.to_nlp(x0)
    if fix is not None:
        fixed = np.array(x0, dtype=float)
        fixed[fix[0]] = fix[1]
        lbx[fix[0]] = ubx[fix[0]] = z0[fix[0]] = problem.to_nlp(fixed)[fix[0]]
    g_bounds: dict[str, Any] = {"lbg": 0.0, "ubg": 0.0} if ns else {}
    with _sigint_seen() as seen:
        try:
            sol, st, status, _ = run_nlpsol(solver, x0=z0, lbx=lbx, ubx=ubx,
                                            p=problem.pvec, **g_bounds)
        except RuntimeError as exc:
            # a Ctrl-C can also come back from the call as a RuntimeError naming
            # KeyboardInterrupt (CasADi's Function::call, seen in a CI run), not as a
            # solver status
            if seen or "KeyboardInterrupt" in str(exc):
                raise KeyboardInterrupt("interrupted during an Ipopt solve") from exc
            raise
    _check_interrupt(status, seen)
    z = np.asarray(sol["x"]).ravel()
    # Ipopt keeps its iterates inside the bounds (bound_relax_factor = 0); from_nlp's
    # clip only removes the rounding of exp(log(bound))
    theta = problem.from_nlp(z[:k])
    if fix is not None:
        theta[fix[0]] = fix[1]
    return {"theta": theta, "z": z, "status": status,
            "success": status in IPOPT_SUCCESS,
            "iterations": int(st.get("iter_count", -1)),
            "nfev": int(st.get("n_call_nlp_f", -1))}


def _solve_nelder_mead(problem: SensorProblem, x0: NDArray[np.float64]) -> dict[str, Any]:
    limit = 40 * problem.experiment.max_iter
    def f(th: NDArray[np.float64]) -> float:
        return 0.5 * _rss(problem, th)

    res = minimize(f, x0, method="Nelder-Mead",
                   bounds=list(zip(problem.lower, problem.upper, strict=True)),
                   options={"xatol": 1e-10, "fatol": 1e-14, "maxfev": limit,
                            "maxiter": limit, "adaptive": True})
    return {"theta": np.clip(np.asarray(res.x), problem.lower, problem.upper),
            "status": str(res.message), "success": bool(res.success),
            "iterations": int(res.nit), "nfev": int(res.nfev)}


def _solve_least_squares(problem: SensorProblem, x0: NDArray[np.float64]) -> dict[str, Any]:
    def r(th: NDArray[np.float64]) -> NDArray[np.float64]:
        return problem.r(th)

    res = least_squares(r, x0, bounds=(problem.lower, problem.upper), method="trf",
                        jac="2-point", x_scale="jac", ftol=1e-14, xtol=1e-14, gtol=1e-14,
                        max_nfev=40 * problem.experiment.max_iter)
    nfev = int(res.nfev) + int(res.njev or 0) * len(x0)  # FD Jacobians cost k evals each
    return {"theta": np.clip(np.asarray(res.x), problem.lower, problem.upper),
            "status": str(res.message),
            "success": bool(res.status > 0), "iterations": int(res.njev or res.nfev),
            "nfev": nfev}


# ---------------------------------------------------------------------- uncertainty
def _covariance(problem: SensorProblem, theta: NDArray[np.float64],
                level: float = 0.95) -> dict[str, Any]:
    r = problem.r(theta)
    J = problem.J(theta)
    m, k = J.shape
    kp = getattr(problem, "n_params", k)
    dof = max(m - k, 1)
    s2 = float(r @ r) / dof
    JtJ = J.T @ J
    scale = np.where(theta != 0, np.abs(theta), 1.0)
    try:
        if kp == k:
            cond = float(np.linalg.cond(JtJ * np.outer(scale, scale)))
            cov = s2 * np.linalg.inv(JtJ)
        else:
            # the initial state eliminated: the parameters' columns projected off the
            # span of the state's columns (directions the sensors do not see drop out)
            Jp, Jx = J[:, :kp], J[:, kp:]
            U, sv, _ = np.linalg.svd(Jx, full_matrices=False)
            rank = int(np.sum(sv > sv.max(initial=0.0) * 1e-10)) if sv.size else 0
            Q = U[:, :rank]
            Jperp = Jp - Q @ (Q.T @ Jp)
            info = Jperp.T @ Jperp
            dof = max(m - kp - rank, 1)
            s2 = float(r @ r) / dof
            cond = float(np.linalg.cond(info * np.outer(scale[:kp], scale[:kp])))
            cov = s2 * np.linalg.pinv(JtJ, rcond=1e-12)
            cov[:kp, :kp] = s2 * np.linalg.inv(info)
        se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        cond, cov, se = math.inf, np.full((k, k), np.nan), np.full(k, np.nan)
    if not np.isfinite(cond) or cond > 1e15:
        se = np.full(k, np.nan)
    q95 = float(student_t.ppf(0.975, dof))
    q = float(student_t.ppf(0.5 + 0.5 * level, dof))
    ci95 = np.column_stack([theta - q95 * se, theta + q95 * se])
    ci = np.column_stack([theta - q * se, theta + q * se])
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    return {"stderr": se, "ci95": ci95, "ci": ci, "quantile": q, "covariance": cov,
            "correlation": corr, "sigma": math.sqrt(s2), "condition": cond,
            "rms": math.sqrt(float(r @ r) / m), "s2": s2, "m": m}


def _warnings(problem: SensorProblem, theta: NDArray[np.float64], se: NDArray[np.float64],
              cond: float) -> tuple[str, ...]:
    out = []
    if not math.isfinite(cond) or cond > COND_WARN:
        out.append(f"J^T J is ill-conditioned (condition {cond:.2e} > {COND_WARN:.0e}): the "
                   "data determine the parameters only weakly; do not trust their digits")
    kp = getattr(problem, "n_params", len(problem.names))
    for i, (name, v, s) in enumerate(zip(problem.names[:kp], theta[:kp], se[:kp],
                                         strict=True)):
        lo, hi = float(problem.lower[i]), float(problem.upper[i])
        for side, b in (("lower", lo), ("upper", hi)):
            if abs(v - b) <= ON_BOUND_RTOL * (abs(b) if b != 0 else hi - lo):
                out.append(f"{name} = {v:.6g} is on its {side} bound: the data favour a "
                           "value outside the bounds, and its standard error and "
                           "Gauss-Newton interval do not apply")
        if not math.isfinite(s):
            out.append(f"{name}: no standard error (singular J^T J)")
        elif v != 0 and s / abs(v) > REL_SE_WARN:
            out.append(f"{name} is weakly identified: relative standard error "
                       f"{100 * s / abs(v):.0f}% > {100 * REL_SE_WARN:.0f}%")
    return tuple(out)


def _rival_minima(names: tuple[str, ...], minima: list[Minimum], s2: float,
                  level: float = 0.95) -> tuple[str, ...]:
    """Warnings for other minima inside the joint likelihood region of the best.

    A minimum with ``2 (R - R_best) / sigma^2 <= chi2_k(level)`` (``k`` unknowns) is a
    point the data cannot reject at that level, so the estimate is not unique.
    """
    if len(minima) < 2 or not s2 > 0:
        return ()
    thr = float(chi2.ppf(level, len(names)))
    out = []
    best = minima[0]
    for m in minima[1:]:
        stat = 2.0 * (m.objective - best.objective) / s2
        if stat <= thr:
            where = ", ".join(f"{k} = {v:.4g}" for k, v in zip(names, m.theta, strict=True))
            out.append(f"another local minimum ({where}) fits almost as well: "
                       f"2 dR / sigma^2 = {stat:.3g} <= chi2_{len(names)}({level:g}) = "
                       f"{thr:.3g}, "
                       "so the data do not single out the estimate")
    return tuple(out)


def profile_intervals(problem: SensorProblem, theta: NDArray[np.float64], z: NDArray[np.float64],
                      stderr: NDArray[np.float64], s2: float, *,
                      transcription: str = "single_shooting",
                      max_steps: int = 12, level: float = 0.95) -> NDArray[np.float64]:
    """Profile-likelihood intervals, by re-optimising the other unknowns.

    The interval of ``theta_i`` is where ``(R_profile - R_min) / sigma^2 <=
    chi2_1(level) / 2``; only the parameters get one (an estimated initial state's
    entries get NaN).

    Every profile solve must converge: one that fails is retried once from the
    estimate (instead of the neighbouring profile point), and if that fails too the
    intervals are not computed (``SolverError``) rather than built on a point that is
    not a profile minimum.  A Ctrl-C raises ``KeyboardInterrupt``.

    Parameters
    ----------
    problem : SensorProblem
        The problem.
    theta : ndarray
        The estimate.
    z : ndarray
        Full NLP solution at the estimate (warm start).
    stderr : ndarray
        Gauss-Newton standard errors (initial step sizes).
    s2 : float
        Noise variance of the weighted residuals.
    transcription : str
        NLP transcription.
    max_steps : int
        Doubling steps outwards before giving up on a side.
    level : float
        Confidence level.

    Returns
    -------
    ndarray, shape (k, 2)
        Intervals; NaN where the profile stays below the threshold up to a bound.

    Raises
    ------
    SolverError
        If a profile solve does not converge (its status, the unknown and the value
        in the message).
    """
    r_min = _rss(problem, theta)
    thr = (CHI2_1_95 if level == 0.95 else float(chi2.ppf(level, 1))) * s2

    def excess(i: int, v: float, warm: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        out = _solve_ipopt(problem, theta, transcription, fix=(i, v), warm=warm)
        if not out["success"]:
            # retry from the estimate itself (other unknowns at their estimates)
            x0 = theta.copy()
            x0[i] = v
            first = out["status"]
            out = _solve_ipopt(problem, x0, transcription, fix=(i, v))
            if not out["success"]:
                raise SolverError(
                    f"profile of {problem.names[i]} at {v:.6g}: Ipopt did not converge "
                    f"({first}, then {out['status']} from the estimate); the profile "
                    "intervals are not computed. Try without --profile, or a larger "
                    "identify.max_iter", status=str(out["status"]))
        return _rss(problem, out["theta"]) - r_min - thr, out["z"]

    ci = np.full((len(theta), 2), np.nan)
    for i in range(getattr(problem, "n_params", len(theta))):
        step0 = stderr[i] if math.isfinite(stderr[i]) and stderr[i] > 0 else 0.1 * abs(theta[i])
        for side, sgn in ((0, -1.0), (1, 1.0)):
            bound = problem.lower[i] if sgn < 0 else problem.upper[i]
            prev_v, warm, step = float(theta[i]), z, float(step0)
            for _ in range(max_steps):
                v = prev_v + sgn * step
                if (v - bound) * sgn >= 0:
                    v = float(bound)
                e, warm_new = excess(i, v, warm)
                if e > 0:
                    def g(vv: float, _i: int = i, _w: NDArray[np.float64] = warm) -> float:
                        return excess(_i, vv, _w)[0]
                    ci[i, side] = brentq(g, prev_v, v, xtol=1e-6 * max(abs(v), 1e-3))
                    break
                if v == bound:
                    break
                prev_v, warm, step = v, warm_new, 2 * step
    return ci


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


def _cluster(problem: SensorProblem, sols: list[dict[str, Any]]) -> list[Minimum]:
    """Group converged solutions into distinct minima, best first (by the parameters;
    an estimated initial state follows them)."""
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


# ---------------------------------------------------------------------- entry point
def identify(experiment: Experiment, data: Measurements, *, method: str = "ipopt",
             problem: SensorProblem | None = None, seed: int = 0,
             profile: bool | None = None, level: float | None = None,
             estimate_initial_state: bool | None = None) -> IdentificationResult:
    """Estimate the unknowns of ``experiment`` from ``data``.

    Every method starts from the initial point and from ``experiment.multistart``
    points of a space-filling design (:func:`start_points`); the best converged
    solution is the estimate, and the distinct minima found are reported.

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
    x0s = start_points(experiment, prob.names[:kp], prob.lower[:kp], prob.upper[:kp], seed)
    if len(prob.names) > kp:  # the initial state starts at rest
        x0s = np.hstack([x0s, np.zeros((x0s.shape[0], len(prob.names) - kp))])
    if method == "ipopt":
        prob.nlp_solver(experiment.transcription)  # one-off build, not part of wall_s
    t0 = time.perf_counter()
    sols: list[dict[str, Any]] = []
    last_fail: dict[str, Any] = {}
    iters = nfev = 0
    for x0 in x0s:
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
            sols.append(out)
        else:
            last_fail = out
    wall = time.perf_counter() - t0
    if not sols:
        raise SolverError(
            f"{method} did not converge from {len(x0s)} start(s): {last_fail['status']}; try "
            "a larger identify.max_iter, wider identify.bounds, or another --method",
            status=str(last_fail["status"]))
    best = min(sols, key=lambda o: o["objective"])
    minima = _cluster(prob, sols)
    theta = best["theta"]
    cov = _covariance(prob, theta, lvl)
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
        profile_ci95=pci if lvl == 0.95 else None, starts=len(x0s),
        objective=float(best["objective"]), converged=len(sols), minima=tuple(minima),
        level=lvl, ci=cov["ci"], profile_ci=pci, n_params=kp, physical=physical)
