"""The record of an identification: estimates, their uncertainty, the solver's path."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt.identification.multistart import (
    MINIMUM_ATOL,
    MINIMUM_LOG_TOL,
    MINIMUM_RTOL,
    Minimum,
)

__all__ = ["IdentificationResult"]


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
        Student-t 95 % Gauss-Newton intervals, of the kind :attr:`interval_kind` says
        (log: ``theta exp(+- t se / theta)``; linear: ``theta +- t se``), clipped to the
        bounds for a parameter in :attr:`at_bound`.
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
        Number of local solves (starting points tried).
    objective : float
        The objective ``R = 1/2 ||r||^2`` at the estimate (the best of all starts).
    converged : int
        Starts whose solve converged.
    minima : tuple of Minimum
        The distinct minima the converged starts reached, best first (clustered with
        :data:`MINIMUM_RTOL` and :data:`MINIMUM_LOG_TOL`); ``Minimum.starts`` counts the
        solves that reached each.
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
    screened : int
        Points whose objective ranked the starts (the initial point and
        ``identify.screen`` Sobol points); 0: no screen, every start was solved.
    found_by : int
        The local solve (1-based, in the order they ran) that first reached the
        winning minimum.
    interval_kind : tuple of str
        Per unknown, ``"log"`` or ``"linear"``: how its Gauss-Newton intervals are formed
        (``identify.interval``; empty: all linear).
    ci95_linear : ndarray or None
        The symmetric 95 % intervals ``theta +- t se`` (clipped like :attr:`ci95`).
    at_bound : dict
        Parameter -> ``"lower"`` or ``"upper"``: the estimates on a bound.  Their
        intervals are one-sided (the bound is an end), their correlations NaN, and the
        covariance of the other unknowns is that of the reduced Fisher information,
        with these fixed on their bounds.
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
    level: float = 0.95
    ci: NDArray[np.float64] | None = None
    profile_ci: NDArray[np.float64] | None = None
    n_params: int | None = None
    physical: dict[str, Any] | None = None
    screened: int = 0
    found_by: int = 1
    interval_kind: tuple[str, ...] = ()
    ci95_linear: NDArray[np.float64] | None = None
    at_bound: dict[str, str] = field(default_factory=dict)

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
            wall_s`` and more; the globalisation as ``screened`` (points ranked by
            their objective, 0 without a screen), ``solved`` (= ``starts``, the local
            solves), ``converged_starts, distinct_minima, objective`` (the best),
            ``basin`` (the winning minimum: its index in ``minima``, objective, the
            solves that reached it and the first of them), ``minima`` (each distinct
            minimum's objective, estimates and number of solves, best first) and
            ``minimum_tolerance`` (the clustering tolerances); ``interval`` (per unknown,
            ``log`` or ``linear``: how ``ci95`` and ``ci`` are formed), ``ci95_linear``
            (the symmetric intervals), ``at_bound`` (parameter -> ``lower``/``upper``)
            and ``covariance`` (``full``, or ``reduced`` with the parameters it holds
            fixed on their bounds).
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
            "screened": self.screened,
            "solved": self.starts,
            "basin": {"index": 0, "objective": fl(self.objective),
                      "solves": self.minima[0].starts if self.minima else self.converged,
                      "found_by_solve": self.found_by},
            "minima": [{"objective": fl(m.objective), "starts": m.starts,
                        "solves": m.starts,
                        "estimates": {k: float(v) for k, v in zip(self.names, m.theta,
                                                                  strict=True)}}
                       for m in self.minima],
            "minimum_tolerance": {"objective_rtol": MINIMUM_RTOL,
                                  "objective_atol_of_zero_model": MINIMUM_ATOL,
                                  "log_parameter": MINIMUM_LOG_TOL},
        }
        kinds = self.interval_kind or ("linear",) * len(self.names)
        d["interval"] = dict(zip(self.names, kinds, strict=True))
        if self.ci95_linear is not None:
            d["ci95_linear"] = {k: [fl(lo), fl(hi)] for k, (lo, hi)
                                in zip(self.names, self.ci95_linear, strict=True)}
        d["at_bound"] = dict(self.at_bound)
        d["covariance"] = {"kind": "reduced" if self.at_bound else "full",
                           "fixed": sorted(self.at_bound)}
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
