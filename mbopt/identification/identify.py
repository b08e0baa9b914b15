"""Identify the substrate parameters (beta1, beta2, beta_mu) from sensor data.

Three methods share one problem (:class:`mbopt.identification.problem.SensorProblem`),
so they minimise the same weighted residual ``R = 1/2 ||r(theta)||^2``:

* ``ipopt``: an NLP with exact CasADi derivatives (multiple shooting by default);
* ``nelder-mead``: the thesis's method, derivative-free simplex, single shooting;
* ``least-squares``: scipy's trust-region reflective least squares with
  finite-difference Jacobians, single shooting.

Uncertainty: the Gauss-Newton covariance ``sigma^2 (J^T J)^-1`` at the
estimate, with ``sigma^2 = ||r||^2 / (m - k)``, Student-t 95 % intervals, the
correlation matrix, and optionally profile-likelihood intervals (the set where
``(R_profile - R_min) / sigma^2 <= chi2_1(0.95) / 2``).  An ill-conditioned
``J^T J`` or a relative standard error above 50 % gives an identifiability
warning rather than confident digits.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq, least_squares, minimize
from scipy.stats import t as student_t

from mbopt.errors import ConfigError, SolverError
from mbopt.identification.data import Measurements
from mbopt.identification.experiment import Experiment
from mbopt.identification.problem import SensorProblem

__all__ = ["METHODS", "IdentificationResult", "identify"]

log = logging.getLogger(__name__)

METHODS = ("ipopt", "nelder-mead", "least-squares")
#: chi-square(1) 95 % quantile: profile intervals are {theta_i : 2 (R - R*) / s^2 <= this}
CHI2_1_95 = 3.841458820694124
#: condition number of the relatively scaled J^T J above which parameters are weakly
#: determined: a relative perturbation of 1/sqrt(cond) in the data moves them by O(1).
COND_WARN = 1e8
REL_SE_WARN = 0.5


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
    extra: dict[str, Any] = field(default_factory=dict, repr=False)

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
            wall_s`` and more.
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
        }
        if self.profile_ci95 is not None:
            d["profile_ci95"] = {k: [fl(lo), fl(hi)] for k, (lo, hi)
                                 in zip(self.names, self.profile_ci95, strict=True)}
        return d


# ---------------------------------------------------------------------- solvers
def _rss(problem: SensorProblem, theta: NDArray[np.float64]) -> float:
    r = problem.r(theta)
    return float(r @ r)


def _solve_ipopt(problem: SensorProblem, x0: NDArray[np.float64], transcription: str,
                 *, fix: tuple[int, float] | None = None,
                 warm: NDArray[np.float64] | None = None) -> dict[str, Any]:
    solver, ns = problem.nlp_solver(transcription)
    lbx = np.r_[problem.lower, np.full(ns, -np.inf)]
    ubx = np.r_[problem.upper, np.full(ns, np.inf)]
    if fix is not None:
        lbx[fix[0]] = ubx[fix[0]] = fix[1]
    if warm is not None:
        z0 = warm.copy()
    else:
        z0 = np.r_[x0, problem.states(x0)[1:].ravel()] if ns else x0.copy()
    if fix is not None:
        z0[fix[0]] = fix[1]
    kw: dict[str, Any] = {"x0": z0, "lbx": lbx, "ubx": ubx, "p": problem.pvec}
    if ns:
        kw.update(lbg=0.0, ubg=0.0)
    sol = solver(**kw)
    st = solver.stats()
    z = np.asarray(sol["x"]).ravel()
    status = str(st.get("return_status", "unknown"))
    return {"theta": z[: len(x0)], "z": z, "status": status,
            "success": status in ("Solve_Succeeded", "Solved_To_Acceptable_Level"),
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
    return {"theta": np.asarray(res.x), "status": str(res.message), "success": bool(res.success),
            "iterations": int(res.nit), "nfev": int(res.nfev)}


def _solve_least_squares(problem: SensorProblem, x0: NDArray[np.float64]) -> dict[str, Any]:
    def r(th: NDArray[np.float64]) -> NDArray[np.float64]:
        return problem.r(th)

    res = least_squares(r, x0, bounds=(problem.lower, problem.upper), method="trf",
                        jac="2-point", x_scale="jac", ftol=1e-14, xtol=1e-14, gtol=1e-14,
                        max_nfev=40 * problem.experiment.max_iter)
    nfev = int(res.nfev) + int(res.njev or 0) * len(x0)  # FD Jacobians cost k evals each
    return {"theta": np.asarray(res.x), "status": str(res.message),
            "success": bool(res.status > 0), "iterations": int(res.njev or res.nfev),
            "nfev": nfev}


# ---------------------------------------------------------------------- uncertainty
def _covariance(problem: SensorProblem, theta: NDArray[np.float64]) -> dict[str, Any]:
    r = problem.r(theta)
    J = problem.J(theta)
    m, k = J.shape
    dof = max(m - k, 1)
    s2 = float(r @ r) / dof
    JtJ = J.T @ J
    scale = np.where(theta != 0, np.abs(theta), 1.0)
    JtJ_rel = JtJ * np.outer(scale, scale)
    try:
        cond = float(np.linalg.cond(JtJ_rel))
        cov = s2 * np.linalg.inv(JtJ)
        se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        cond, cov, se = math.inf, np.full((k, k), np.nan), np.full(k, np.nan)
    if not np.isfinite(cond) or cond > 1e15:
        se = np.full(k, np.nan)
    q = float(student_t.ppf(0.975, dof))
    ci = np.column_stack([theta - q * se, theta + q * se])
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    return {"stderr": se, "ci95": ci, "correlation": corr, "sigma": math.sqrt(s2),
            "condition": cond, "rms": math.sqrt(float(r @ r) / m), "s2": s2, "m": m}


def _warnings(names: tuple[str, ...], theta: NDArray[np.float64], se: NDArray[np.float64],
              cond: float) -> tuple[str, ...]:
    out = []
    if not math.isfinite(cond) or cond > COND_WARN:
        out.append(f"J^T J is ill-conditioned (condition {cond:.2e} > {COND_WARN:.0e}): the "
                   "data determine the parameters only weakly; do not trust their digits")
    for name, v, s in zip(names, theta, se, strict=True):
        if not math.isfinite(s):
            out.append(f"{name}: no standard error (singular J^T J)")
        elif v != 0 and s / abs(v) > REL_SE_WARN:
            out.append(f"{name} is weakly identified: relative standard error "
                       f"{100 * s / abs(v):.0f}% > {100 * REL_SE_WARN:.0f}%")
    return tuple(out)


def profile_intervals(problem: SensorProblem, theta: NDArray[np.float64], z: NDArray[np.float64],
                      stderr: NDArray[np.float64], s2: float, *,
                      transcription: str = "multiple_shooting",
                      max_steps: int = 12) -> NDArray[np.float64]:
    """Profile-likelihood 95 % intervals, by re-optimising the other unknowns.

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

    Returns
    -------
    ndarray, shape (k, 2)
        Intervals; NaN where the profile stays below the threshold up to a bound.
    """
    r_min = _rss(problem, theta)
    thr = CHI2_1_95 * s2

    def excess(i: int, v: float, warm: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        out = _solve_ipopt(problem, theta, transcription, fix=(i, v), warm=warm)
        return _rss(problem, out["theta"]) - r_min - thr, out["z"]

    ci = np.full((len(theta), 2), np.nan)
    for i in range(len(theta)):
        step0 = stderr[i] if math.isfinite(stderr[i]) and stderr[i] > 0 else 0.1 * abs(theta[i])
        for side, sgn in ((0, -1.0), (1, 1.0)):
            bound = problem.lower[i] if sgn < 0 else problem.upper[i]
            prev_v, warm, step = float(theta[i]), z, float(step0)
            found = False
            for _ in range(max_steps):
                v = prev_v + sgn * step
                if (v - bound) * sgn >= 0:
                    v = float(bound)
                e, warm_new = excess(i, v, warm)
                if e > 0:
                    def g(vv: float, _i: int = i, _w: NDArray[np.float64] = warm) -> float:
                        return excess(_i, vv, _w)[0]
                    ci[i, side] = brentq(g, prev_v, v, xtol=1e-6 * max(abs(v), 1e-3))
                    found = True
                    break
                if v == bound:
                    break
                prev_v, warm, step = v, warm_new, 2 * step
            if not found:
                ci[i, side] = np.nan
    return ci


# ---------------------------------------------------------------------- entry point
def identify(experiment: Experiment, data: Measurements, *, method: str = "ipopt",
             problem: SensorProblem | None = None, seed: int = 0,
             profile: bool | None = None) -> IdentificationResult:
    """Estimate the unknowns of ``experiment`` from ``data``.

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
        Seed of the multistart points.
    profile : bool, optional
        Compute profile-likelihood intervals (default: ``experiment.profile``).

    Returns
    -------
    IdentificationResult
        Estimates, uncertainty and solver statistics.

    Raises
    ------
    SolverError
        If the solver does not converge (status and what to try in the message).
    """
    if method not in METHODS:
        raise ConfigError(f"method must be one of {list(METHODS)}, got {method!r}")
    prob = problem if problem is not None else SensorProblem(experiment, data)
    start = experiment.start()
    x0s = [np.array([start[k] for k in prob.names])]
    rng = np.random.default_rng(seed)
    for _ in range(experiment.multistart):
        lo = np.log(np.maximum(prob.lower, 1e-3))
        hi = np.log(prob.upper)
        x0s.append(np.exp(rng.uniform(lo, hi)))
    if method == "ipopt":
        prob.nlp_solver(experiment.transcription)  # one-off build, not part of wall_s
    t0 = time.perf_counter()
    best: dict[str, Any] | None = None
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
        out["rss"] = _rss(prob, out["theta"])
        if out["success"] and (best is None or out["rss"] < best["rss"]):
            best = out
        elif best is None and not out["success"]:
            last_fail = out
    wall = time.perf_counter() - t0
    if best is None:
        raise SolverError(
            f"{method} did not converge from {len(x0s)} start(s): {last_fail['status']}; try "
            "identify.multistart = 5, wider identify.bounds, or another --method",
            status=str(last_fail["status"]))
    theta = best["theta"]
    cov = _covariance(prob, theta)
    warns = _warnings(prob.names, theta, cov["stderr"], cov["condition"])
    pci = None
    do_profile = experiment.profile if profile is None else profile
    if do_profile:
        z = best.get("z")
        if z is None:
            z = _solve_ipopt(prob, theta, experiment.transcription)["z"]
        pci = profile_intervals(prob, theta, z, cov["stderr"], cov["s2"],
                                transcription=experiment.transcription)
    return IdentificationResult(
        method=method, names=prob.names, theta=theta, stderr=cov["stderr"], ci95=cov["ci95"],
        correlation=cov["correlation"], residual_rms=cov["rms"], sigma=cov["sigma"],
        condition=cov["condition"], iterations=iters, nfev=nfev, status=best["status"],
        success=True, wall_s=wall, warnings=warns, profile_ci95=pci, starts=len(x0s))
