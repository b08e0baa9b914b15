"""Uncertainty of an identification: Gauss-Newton covariance, identifiability
warnings and profile-likelihood intervals."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq
from scipy.stats import chi2
from scipy.stats import t as student_t

from mbopt.errors import SolverError
from mbopt.identification.multistart import Minimum
from mbopt.identification.problem import SensorProblem
from mbopt.identification.solvers import _rss, _solve_ipopt
from mbopt.ocp._watch import stage

__all__ = ["CHI2_1_95", "COND_WARN", "ON_BOUND_RTOL", "REL_SE_WARN", "profile_intervals"]

#: chi-square(1) 95 % quantile: profile intervals are {theta_i : 2 (R - R*) / s^2 <= this}
CHI2_1_95 = 3.841458820694124
#: condition number of the relatively scaled J^T J above which parameters are weakly
#: determined: a relative perturbation of 1/sqrt(cond) in the data moves them by O(1).
COND_WARN = 1e8
REL_SE_WARN = 0.5
#: an estimate this close to a bound (relative to the bound, or to the box width for a
#: zero bound) is on it: the interior point stops at a distance of about
#: mu / |gradient| from an active bound, 1e-8 relative on informative data and more
#: where the objective is flat (1.5e-6 for a bound of 2e-6 on beta2, where the model
#: barely depends on beta2)
ON_BOUND_RTOL = 1e-5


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
        with stage(f"profile of {problem.names[i]}"):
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
