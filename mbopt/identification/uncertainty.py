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

from mbopt.errors import ConfigError, SolverError
from mbopt.identification.multistart import Minimum
from mbopt.identification.problem import SensorProblem
from mbopt.identification.solvers import _rss, _solve_ipopt
from mbopt.ocp._watch import stage

__all__ = ["CHI2_1_95", "COND_WARN", "INTERVAL_KINDS", "ON_BOUND_RTOL", "REL_SE_WARN",
           "at_bound", "profile_intervals"]

#: chi-square(1) 95 % quantile: profile intervals are {theta_i : 2 (R - R*) / s^2 <= this}
CHI2_1_95 = 3.841458820694124
#: condition number of the relatively scaled J^T J above which parameters are weakly
#: determined: a relative perturbation of 1/sqrt(cond) in the data moves them by O(1).
COND_WARN = 1e8
REL_SE_WARN = 0.5
#: an estimate this close to a bound (relative to the bound, or to the box width for a
#: zero bound) is on it.  The NLP runs with Ipopt's ``bound_relax_factor = 0`` (no
#: relaxation: the iterates stay strictly inside the bounds, by the fraction-to-the-
#: boundary rule) and ``tol = 1e-12``, so the interior point stops at a distance of
#: about mu / |gradient| from an active bound, with mu of the order of tol: 1e-8
#: relative and less on informative data (4e-11 for beta1 on an upper bound 0.3 of the
#: shipped PH76 data), up to 1.5e-6 where the objective is flat (a bound of 2e-6 on
#: beta2, where the model barely depends on beta2).  1e-5 is above all of these and far
#: below any interval's width.
ON_BOUND_RTOL = 1e-5
#: how a Gauss-Newton interval is formed (``identify.interval``)
INTERVAL_KINDS = ("log", "linear")


def at_bound(problem: SensorProblem, theta: NDArray[np.float64]) -> dict[int, str]:
    """The parameters whose estimate sits on a bound, within :data:`ON_BOUND_RTOL`.

    Parameters
    ----------
    problem : SensorProblem
        Supplies the bounds and how many unknowns are parameters.
    theta : ndarray
        The estimate.

    Returns
    -------
    dict
        Index of the parameter -> ``"lower"`` or ``"upper"`` (an estimated initial
        state's entries are never on a bound).
    """
    out: dict[int, str] = {}
    for i in range(getattr(problem, "n_params", len(problem.names))):
        lo, hi, v = float(problem.lower[i]), float(problem.upper[i]), float(theta[i])
        for side, b in (("lower", lo), ("upper", hi)):
            if abs(v - b) <= ON_BOUND_RTOL * (abs(b) if b != 0 else hi - lo):
                out[i] = side
    return out


def _information(J: NDArray[np.float64], r: NDArray[np.float64], kp: int,
                 scale: NDArray[np.float64]) -> tuple[NDArray[np.float64], float, float, int]:
    """Gauss-Newton covariance, scaled condition, noise variance and degrees of freedom
    of the unknowns whose Jacobian columns are ``J`` (the first ``kp`` parameters)."""
    m, k = J.shape
    dof = max(m - k, 1)
    s2 = float(r @ r) / dof
    JtJ = J.T @ J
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
    except np.linalg.LinAlgError:
        cond, cov = math.inf, np.full((k, k), np.nan)
    return cov, cond, s2, dof


def _covariance(problem: SensorProblem, theta: NDArray[np.float64],
                level: float = 0.95, *, interval: str = "log") -> dict[str, Any]:
    """Gauss-Newton covariance and intervals at ``theta``.

    ``interval = "log"``: the intervals of the positive unknowns (lower bound > 0, those
    the NLP carries as logarithms) are formed in ``log theta``, whose covariance is
    ``D^-1 C D^-1`` (``D = diag(theta)``): ``theta exp(+- q se / theta)``, positive and
    asymmetric; the others' are ``theta +- q se``.  ``"linear"``: all are symmetric.
    A parameter on a bound (:func:`at_bound`) is held fixed there for the covariance
    of the others (the reduced Fisher information); its own standard error is that of
    the full information, and its interval is clipped to the bounds (one-sided: the
    bound it sits on is an end).
    """
    if interval not in INTERVAL_KINDS:
        raise ConfigError(f"identify.interval must be one of {list(INTERVAL_KINDS)}, "
                          f"got {interval!r}")
    r = problem.r(theta)
    J = problem.J(theta)
    m, k = J.shape
    kp: int = getattr(problem, "n_params", None) or k
    scale = np.where(theta != 0, np.abs(theta), 1.0)
    cov, cond, s2, dof = _information(J, r, kp, scale)
    # a singular information (relatively scaled condition above 1e15) has no errors
    ok = np.full(k, np.isfinite(cond) and cond <= 1e15)
    bound = at_bound(problem, theta)
    if bound:
        free = np.array([i for i in range(k) if i not in bound], dtype=int)
        full = cov
        cov = np.zeros((k, k))
        if free.size:
            cov_r, cond_r, s2, dof = _information(J[:, free], r, kp - len(bound),
                                                  scale[free])
            cov[np.ix_(free, free)] = cov_r
            ok[free] = np.isfinite(cond_r) and cond_r <= 1e15
        for i in bound:
            cov[i, i] = full[i, i]
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    se[~(np.isfinite(np.diag(cov)) & ok)] = np.nan
    q95 = float(student_t.ppf(0.975, dof))
    q = float(student_t.ppf(0.5 + 0.5 * level, dof))
    lower = np.asarray(problem.lower, dtype=float)[:k]
    upper = np.asarray(problem.upper, dtype=float)[:k]
    logs = np.zeros(k, dtype=bool)
    if interval == "log":
        logs = (lower > 0) & (theta > 0)
    kinds = tuple("log" if v else "linear" for v in logs)
    with np.errstate(invalid="ignore", divide="ignore"):
        se_log = np.where(logs, se / np.where(theta != 0, theta, 1.0), np.nan)

    def make(qq: float, log: NDArray[np.bool_]) -> NDArray[np.float64]:
        ci = np.column_stack([theta - qq * se, theta + qq * se])
        with np.errstate(over="ignore", invalid="ignore"):
            ci[log] = np.column_stack([theta[log] * np.exp(-qq * se_log[log]),
                                       theta[log] * np.exp(qq * se_log[log])])
        for i, side in bound.items():
            ci[i] = np.clip(ci[i], lower[i], upper[i])
            ci[i, 1 if side == "upper" else 0] = upper[i] if side == "upper" else lower[i]
        return ci

    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    for i in bound:
        corr[i, :] = corr[:, i] = np.nan
        corr[i, i] = 1.0
    return {"stderr": se, "ci95": make(q95, logs), "ci": make(q, logs),
            "ci95_linear": make(q95, np.zeros(k, dtype=bool)), "kinds": kinds,
            "stderr_log": se_log, "at_bound": bound, "quantile": q,
            "covariance": cov, "correlation": corr, "sigma": math.sqrt(s2),
            "condition": cond, "rms": math.sqrt(float(r @ r) / m), "s2": s2, "m": m}


def _warnings(problem: SensorProblem, theta: NDArray[np.float64], se: NDArray[np.float64],
              cond: float) -> tuple[str, ...]:
    out = []
    if not math.isfinite(cond) or cond > COND_WARN:
        out.append(f"J^T J is ill-conditioned (condition {cond:.2e} > {COND_WARN:.0e}): the "
                   "data determine the parameters only weakly; do not trust their digits")
    kp = getattr(problem, "n_params", len(problem.names))
    bound = at_bound(problem, theta)
    for i, (name, v, s) in enumerate(zip(problem.names[:kp], theta[:kp], se[:kp],
                                         strict=True)):
        if i in bound:
            b = problem.lower[i] if bound[i] == "lower" else problem.upper[i]
            out.append(f"{name} sits on its {bound[i]} bound {b:.6g}: its interval is "
                       "one-sided (the data favour a value outside the bounds); the "
                       f"covariance of the others is computed with {name} fixed there")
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
