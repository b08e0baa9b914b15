"""Convex relaxation of choosing ``k`` of ``m`` candidate sensor positions (cvxpy).

Each candidate position ``x_i`` contributes its own (prior-averaged, relative)
information ``F_i`` (every channel of the design, under absolute noise, so the
contributions add).  Choosing ``k`` positions is the Boolean problem ``w_i in {0, 1},
sum w = k``; relaxing to ``w_i in [0, 1]`` makes it convex in ``F(w) = sum w_i F_i``:

* ``D``: maximise ``log_det F(w)``;
* ``A``: minimise ``trace F(w)^-1 = sum_p matrix_frac(e_p, F(w))``;
* ``E``: maximise ``lambda_min F(w)`` (a semidefinite programme).

The relaxed optimum bounds every ``k``-subset of the candidates (from above for D
and E, from below for A): the gap between it and a rounded design certifies how
far that design can be from the best subset.  The rounding takes the largest
weights, skipping any closer than ``min_spacing`` to one already taken.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import choice, count
from mbopt.errors import ConfigError, SolverError
from mbopt.identification.design import CRITERIA, criterion_value, relative_information
from mbopt.identification.experiment_design import ExperimentDesign
from mbopt.identification.fisher import FisherModel

__all__ = ["RelaxedDesign", "candidate_informations", "relaxed_design"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RelaxedDesign:
    """Relaxed weights, the bound they give and the rounded design.

    Parameters
    ----------
    candidates : ndarray
        Candidate positions.
    weights : ndarray
        Relaxed weights in ``[0, 1]`` summing to ``k``.
    bound : float
        Relaxed optimum (an upper bound for D and E, a lower bound for A).
    chosen : ndarray of int
        Indices of the rounded design (sorted by position).
    rounded : float
        Criterion of the rounded design.
    gap : float
        ``bound - rounded`` for D and E, ``rounded - bound`` for A (>= 0 up to
        the solver's tolerance).
    efficiency : float
        ``exp(-gap / 3)`` for D (the ratio of the geometric means of the
        eigenvalues), ``bound / rounded`` for A, ``rounded / bound`` for E: at least
        this fraction of the best subset's criterion.
    status : str
        The conic solver's status.
    """

    candidates: NDArray[np.float64]
    weights: NDArray[np.float64]
    bound: float
    chosen: NDArray[np.int_]
    rounded: float
    gap: float
    efficiency: float
    status: str

    @property
    def positions(self) -> tuple[float, ...]:
        """The rounded design's positions."""
        return tuple(float(v) for v in self.candidates[self.chosen])


def candidate_informations(fm: FisherModel, design: ExperimentDesign, candidates: ArrayLike,
                           thetas: ArrayLike) -> NDArray[np.float64]:
    """Relative information of one sensor at each candidate (prior average).

    Parameters
    ----------
    fm : FisherModel
        Sensitivities.
    design : ExperimentDesign
        Channels, input, absolute noise (its sensors are ignored).
    candidates : array_like
        Positions in ``[0, 1]``.
    thetas : array_like, shape (P, 3)
        Prior points.

    Returns
    -------
    ndarray, shape (m, 3, 3)
        ``F_i``.
    """
    if design.sigma is None:
        raise ConfigError("design.sigma must be given (absolute noise): the candidates' "
                          "informations must add")
    pts = np.atleast_2d(np.asarray(thetas, dtype=float))
    xs = np.asarray(candidates, dtype=float).ravel()
    out = np.zeros((xs.size, 3, 3))
    for i, x in enumerate(xs):
        d1 = replace(design, sensors=(float(x),))
        out[i] = np.mean([relative_information(fm.information(d1, th), th) for th in pts],
                         axis=0)
    return out


def _round(w: NDArray[np.float64], xs: NDArray[np.float64], k: int,
           min_spacing: float) -> NDArray[np.int_]:
    chosen: list[int] = []
    for i in np.argsort(-w, kind="stable"):
        if all(abs(xs[i] - xs[j]) >= min_spacing - 1e-12 for j in chosen):
            chosen.append(int(i))
        if len(chosen) == k:
            break
    if len(chosen) < k:
        raise ConfigError(f"cannot place {k} sensors {min_spacing:g} apart on the "
                          f"{xs.size} candidates")
    return np.asarray(sorted(chosen, key=lambda i: xs[i]), dtype=int)


def relaxed_design(Fi: ArrayLike, candidates: ArrayLike, k: int, *, criterion: str = "D",
                   min_spacing: float = 0.0) -> RelaxedDesign:
    """Solve the relaxation, round it and report the certified gap.

    Parameters
    ----------
    Fi : array_like, shape (m, 3, 3)
        Per-candidate relative informations (:func:`candidate_informations`).
    candidates : array_like, shape (m,)
        Their positions.
    k : int
        Sensors to choose (``1 <= k <= m``).
    criterion : {"D", "A", "E"}
        Criterion.
    min_spacing : float
        Least distance between chosen positions in the rounding (the relaxation
        ignores it, so its bound stays valid).

    Returns
    -------
    RelaxedDesign
        Weights, bound, rounded design, gap.

    Raises
    ------
    SolverError
        If the conic solver does not reach an optimum.
    """
    import cvxpy as cp

    choice("criterion", criterion, CRITERIA)
    F = np.asarray(Fi, dtype=float)
    xs = np.asarray(candidates, dtype=float).ravel()
    if F.ndim != 3 or F.shape[1:] != (3, 3) or F.shape[0] != xs.size:
        raise ConfigError(f"Fi must be (m, 3, 3) for m = {xs.size} candidates, got {F.shape}")
    count("sensors", k, minimum=1, maximum=xs.size)
    # scale to O(1) for the conic solver; criteria are restored below
    s = float(np.max([np.trace(f) for f in F])) / 3.0
    Fs = F / s
    w = cp.Variable(xs.size)
    Fw: Any = sum(w[i] * Fs[i] for i in range(xs.size))
    Fw = 0.5 * (Fw + Fw.T)
    cons = [w >= 0, w <= 1, cp.sum(w) == k]
    if criterion == "D":
        prob = cp.Problem(cp.Maximize(cp.log_det(Fw)), cons)
    elif criterion == "E":
        prob = cp.Problem(cp.Maximize(cp.lambda_min(Fw)), cons)
    else:
        eye = np.eye(3)
        prob = cp.Problem(cp.Minimize(sum(cp.matrix_frac(eye[:, p], Fw) for p in range(3))),
                          cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:  # pragma: no cover - solver installation issue
        raise SolverError(f"the relaxation's conic solver failed: {exc}",
                          status="solver_error") from exc
    status = str(prob.status)
    if status not in ("optimal", "optimal_inaccurate") or w.value is None:
        raise SolverError(f"the relaxation did not solve: {status}", status=status)
    wv = np.clip(np.asarray(w.value, dtype=float), 0.0, 1.0)
    val = float(prob.value)
    bound = {"D": val + 3.0 * math.log(s), "E": val * s, "A": val / s}[criterion]
    chosen = _round(wv, xs, k, min_spacing)
    rounded = criterion_value(F[chosen].sum(axis=0), criterion)
    if criterion == "A":
        gap, eff = rounded - bound, bound / rounded
    elif criterion == "D":
        gap = bound - rounded
        eff = math.exp(-gap / 3.0)
    else:
        gap, eff = bound - rounded, rounded / bound
    return RelaxedDesign(candidates=xs, weights=wv, bound=bound, chosen=chosen,
                         rounded=rounded, gap=gap, efficiency=eff, status=status)
