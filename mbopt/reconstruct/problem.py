"""The linear-Gaussian inverse problem shared by the static and the moving reconstruction.

Data ``y = G c + e`` with ``e ~ N(0, diag(s^2))`` and a Gaussian smoothness prior
``c ~ N(0, P^-1)``. The estimate minimises ``|(y - G c) / s|^2 + c' P c``, optionally
subject to bounds on the profile at check points, solved by cvxpy; without bounds it
is also the posterior mean ``(G' W G + P)^-1 G' W y`` (the closed form is computed
too and the two are compared). The band is the posterior standard deviation of the
profile (exact without bounds; with active bounds it is the unconstrained one, stated).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.stats
from numpy.typing import NDArray

from mbopt.errors import ConfigError, SolverError

__all__ = ["Reconstruction", "band_halfwidth", "inflation", "solve_gaussian"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Reconstruction:
    """A reconstructed profile with its uncertainty band.

    Parameters
    ----------
    x : ndarray, shape (nx,)
        Positions where the profile is reported.
    t : ndarray, shape (nt,)
        Times (one entry, ``nan``, for a static profile).
    eta : ndarray, shape (nt, nx)
        Estimate.
    band : ndarray, shape (nt, nx)
        Half-width of the pointwise credible band at ``level``.
    coefficients : ndarray, shape (nt, terms)
        Basis coefficients.
    level : float
        Credible level of ``band``.
    residual_rms : float
        Root-mean-square of the normalised residuals ``(y - G c) / s``.
    observable_rank : int
        Numerical rank of ``G``: how many independent numbers the data carry about
        the profile (at most the model's number of mode amplitudes).
    status : str
        cvxpy's status.
    closed_form_gap : float or None
        ``max |c_cvxpy - c_closed|`` relative to ``max |c|`` (``None`` with bounds).
    stats : dict
        Sizes and timings.
    """

    x: NDArray[np.float64]
    t: NDArray[np.float64]
    eta: NDArray[np.float64]
    band: NDArray[np.float64]
    coefficients: NDArray[np.float64]
    level: float
    residual_rms: float
    observable_rank: int
    status: str
    closed_form_gap: float | None
    stats: dict[str, Any] = field(default_factory=dict)

    def error_against(self, truth: NDArray[np.float64]) -> float:
        """Relative RMS error ``|eta - truth| / |truth|`` over the reported grid.

        Parameters
        ----------
        truth : ndarray, shape like ``eta``
            The true profile at the same points.

        Returns
        -------
        float
            Relative error (absolute RMS if the truth is zero).
        """
        tr = np.asarray(truth, dtype=float).reshape(self.eta.shape)
        den = float(np.sqrt(np.mean(tr**2)))
        num = float(np.sqrt(np.mean((self.eta - tr) ** 2)))
        return num / den if den > 0 else num

    def coverage_of(self, truth: NDArray[np.float64]) -> float:
        """Share of the grid points where the band contains the truth.

        Parameters
        ----------
        truth : ndarray, shape like ``eta``
            The true profile.

        Returns
        -------
        float
            In ``[0, 1]``.
        """
        tr = np.asarray(truth, dtype=float).reshape(self.eta.shape)
        return float(np.mean(np.abs(self.eta - tr) <= self.band))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary.

        Returns
        -------
        dict
            Grid, estimate, band, diagnostics.
        """
        static = self.t.size == 1 and not np.isfinite(self.t[0])
        return {
            "x": self.x.tolist(),
            "t": None if static else self.t.tolist(),
            "eta": (self.eta[0] if static else self.eta).tolist(),
            "band": (self.band[0] if static else self.band).tolist(),
            "level": self.level,
            "residual_rms": self.residual_rms,
            "observable_rank": self.observable_rank,
            "solver_status": self.status,
            "closed_form_gap": self.closed_form_gap,
            "status": "ok",
            **self.stats,
        }


def solve_gaussian(G: NDArray[np.float64], y: NDArray[np.float64], s: NDArray[np.float64],
                   P: NDArray[np.float64], *, bounds_matrix: NDArray[np.float64] | None = None,
                   lower: float | None = None, upper: float | None = None,
                   verify: bool = False,
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64], str, float | None, int]:
    """Regularised least squares with optional linear bounds, and its posterior covariance.

    Parameters
    ----------
    G : ndarray, shape (m, k)
        Forward map.
    y : ndarray, shape (m,)
        Data.
    s : ndarray, shape (m,)
        Noise standard deviations (> 0).
    P : ndarray, shape (k, k)
        Prior precision (symmetric positive definite).
    bounds_matrix : ndarray, shape (b, k), optional
        ``lower <= bounds_matrix @ c <= upper``.
    lower, upper : float, optional
        The bounds (``None``: none on that side).
    verify : bool
        Without bounds, also solve the problem with cvxpy and report the gap to the
        closed form (with bounds cvxpy is always used).

    Returns
    -------
    c : ndarray, shape (k,)
        The estimate.
    cov : ndarray, shape (k, k)
        Posterior covariance ``(G' W G + P)^-1`` (unconstrained).
    status : str
        cvxpy's status.
    gap : float or None
        Relative difference between cvxpy and the closed form (``None`` when only
        one of them was computed).
    rank : int
        Numerical rank of ``G / s``.

    Raises
    ------
    SolverError
        If cvxpy does not return an optimal solution.
    """
    import cvxpy as cp

    if np.any(s <= 0) or not np.all(np.isfinite(s)):
        raise ConfigError(f"noise standard deviations must be > 0, got min {float(s.min()):g}")
    Gs = G / s[:, None]
    ys = y / s
    H = Gs.T @ Gs + P
    H = 0.5 * (H + H.T)
    cho = sla.cho_factor(H)
    c_closed = sla.cho_solve(cho, Gs.T @ ys)
    cov = sla.cho_solve(cho, np.eye(H.shape[0]))
    ev = np.linalg.eigvalsh(Gs.T @ Gs)  # squared singular values of Gs
    top = float(ev[-1]) if ev.size else 0.0
    rank = int(np.sum(ev > top * 1e-16)) if top > 0 else 0
    has_bounds = bounds_matrix is not None and (lower is not None or upper is not None)
    if not has_bounds and not verify:
        return c_closed, cov, "closed_form", None, rank
    # scale the unknowns by the prior so the cone solver sees a well-conditioned problem
    Lp = np.linalg.cholesky(0.5 * (P + P.T))
    c = cp.Variable(G.shape[1])
    obj = cp.sum_squares(Gs @ c - ys) + cp.sum_squares(Lp.T @ c)
    cons = []
    if bounds_matrix is not None:
        if lower is not None:
            cons.append(bounds_matrix @ c >= lower)
        if upper is not None:
            cons.append(bounds_matrix @ c <= upper)
    prob = cp.Problem(cp.Minimize(obj), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:  # pragma: no cover - solver installation issue
        raise SolverError(f"cvxpy failed: {exc}", status="solver_error") from exc
    if prob.status not in ("optimal", "optimal_inaccurate") or c.value is None:
        raise SolverError(f"reconstruction problem {prob.status} (bounds lower={lower}, "
                          f"upper={upper} may be inconsistent with the data)",
                          status=str(prob.status))
    cv = np.asarray(c.value, dtype=float)
    gap = None
    if not cons:
        scale = max(float(np.max(np.abs(c_closed))), 1e-300)
        gap = float(np.max(np.abs(cv - c_closed)) / scale)
        cv = c_closed  # the exact minimiser; cvxpy's agrees to its tolerance (gap)
    return cv, cov, str(prob.status), gap, rank


def band_halfwidth(V: NDArray[np.float64], cov: NDArray[np.float64],
                   level: float) -> NDArray[np.float64]:
    """Pointwise half-width ``z sqrt(diag(V cov V'))`` of a Gaussian band.

    Parameters
    ----------
    V : ndarray, shape (p, k)
        Evaluation matrix.
    cov : ndarray, shape (k, k)
        Covariance.
    level : float
        Two-sided level in ``(0, 1)``.

    Returns
    -------
    ndarray, shape (p,)
        Half-widths.
    """
    z = float(scipy.stats.norm.ppf(0.5 + 0.5 * level))
    var = np.einsum("ij,jk,ik->i", V, cov, V)
    return np.asarray(z * np.sqrt(np.maximum(var, 0.0)))


def inflation(residual_rms: float, inflate: bool) -> float:
    """Band factor ``max(1, residual_rms)`` (or 1 when ``inflate`` is off).

    Parameters
    ----------
    residual_rms : float
        RMS of the normalised residuals.
    inflate : bool
        Whether to widen the band.

    Returns
    -------
    float
        The factor.
    """
    return max(1.0, residual_rms) if inflate else 1.0
