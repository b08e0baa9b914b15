"""Optimal experiment design for the substrate identification (Ipopt).

The design variables are the sensor positions ``x_s`` in ``[0, 1]`` (ordered, at
least ``min_spacing`` apart) and, optionally, the input's piecewise-constant levels
``u_j`` in ``[-1, 1]`` (times the amplitude bound).  The information is that of
:class:`mbopt.identification.fisher.FisherModel`, taken in relative terms,

    F_rel = diag(theta) F diag(theta)     (the information on log theta),

so the criteria do not depend on the units of the parameters; with several prior
points the relative informations are averaged (a robust design):

* ``D``: maximise ``log det F_rel`` (the volume of the confidence ellipsoid);
* ``A``: minimise ``trace F_rel^-1``, the sum of the squared relative standard errors;
* ``E``: maximise ``lambda_min(F_rel)``, the worst relative standard error's
  direction; smooth epigraph form ``max t`` s.t. ``F_rel - t I`` positive
  semidefinite, written as "every principal minor of ``F_rel - t I`` is >= 0"
  (seven polynomial inequalities for ``3 x 3``, exactly PSD-ness).

The noise must be absolute (``design.sigma``): a sensor's noise floor does not
change with where it is put.  Ipopt gets exact derivatives: ``F`` is a polynomial
in the output rows of the sensors (Chebyshev fits of the mode shapes) and in the
input levels.  The NLP is nonconvex, so it is solved from several starts and the
best is kept.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import choice, count
from mbopt.errors import ConfigError, SolverError
from mbopt.identification.experiment_design import ExperimentDesign
from mbopt.identification.fisher import FisherModel
from mbopt.ocp.ipopt import IPOPT_SUCCESS, Ipopt, make_nlpsol, run_nlpsol

__all__ = ["CRITERIA", "DesignOptimum", "better", "criterion_value", "optimise_design",
           "relative_information"]

log = logging.getLogger(__name__)

CRITERIA = ("D", "A", "E")


def relative_information(F: ArrayLike, theta: ArrayLike) -> NDArray[np.float64]:
    """``diag(theta) F diag(theta)``: the information on ``log theta``.

    Parameters
    ----------
    F : array_like, shape (3, 3)
        Fisher information on ``theta``.
    theta : array_like, shape (3,)
        Where it was taken.

    Returns
    -------
    ndarray, shape (3, 3)
        Relative information (its inverse's diagonal: squared relative errors).
    """
    th = np.asarray(theta, dtype=float)
    return np.asarray(F, dtype=float) * np.outer(th, th)


def criterion_value(F_rel: ArrayLike, criterion: str) -> float:
    """The criterion in its natural sense (bigger is better for D and E, smaller for A).

    Parameters
    ----------
    F_rel : array_like, shape (k, k)
        Relative information.
    criterion : {"D", "A", "E"}
        ``log det F``, ``trace F^-1`` or ``lambda_min(F)``.

    Returns
    -------
    float
        The value (``-inf``/``inf`` for a singular ``F``).
    """
    choice("criterion", criterion, CRITERIA)
    Fa = np.asarray(F_rel, dtype=float)
    Fa = 0.5 * (Fa + Fa.T)
    lam = np.linalg.eigvalsh(Fa)
    if criterion == "E":
        return float(lam[0])
    if lam[0] <= 0:
        return -math.inf if criterion == "D" else math.inf
    if criterion == "D":
        return float(np.sum(np.log(lam)))
    return float(np.sum(1.0 / lam))


def better(a: float, b: float, criterion: str) -> bool:
    """Whether criterion value ``a`` is strictly better than ``b``.

    Parameters
    ----------
    a, b : float
        Values of :func:`criterion_value`.
    criterion : {"D", "A", "E"}
        The criterion.

    Returns
    -------
    bool
        ``a < b`` for A, ``a > b`` otherwise.
    """
    return a < b if criterion == "A" else a > b


@dataclass(frozen=True)
class DesignOptimum:
    """An optimised design.

    Parameters
    ----------
    design : ExperimentDesign
        The design (sensors sorted; levels optimised or kept).
    criterion : str
        ``"D"``, ``"A"`` or ``"E"``.
    value : float
        :func:`criterion_value` of the (prior-averaged) relative information.
    information : ndarray
        That relative information.
    status : str
        Ipopt's status of the best start.
    starts : int
        Starts tried.
    converged : int
        Starts that converged.
    """

    design: ExperimentDesign
    criterion: str
    value: float
    information: NDArray[np.float64]
    status: str
    starts: int
    converged: int


def _minors(M: ca.MX) -> list[ca.MX]:
    """Every principal minor of a symbolic 3 x 3 matrix (all >= 0 <=> PSD)."""
    out = [M[i, i] for i in range(3)]
    for i, j in ((0, 1), (0, 2), (1, 2)):
        out.append(M[i, i] * M[j, j] - M[i, j] * M[j, i])
    out.append(ca.det(M))
    return out


class _Builder:
    """The symbolic relative information of a design as a function of (x, u)."""

    def __init__(self, fm: FisherModel, design: ExperimentDesign,
                 thetas: NDArray[np.float64], optimise_input: bool) -> None:
        if design.sigma is None:
            raise ConfigError("design.sigma must be given (absolute noise) to optimise a "
                              "design: a relative noise level moves with the sensors")
        sig = dict(design.sigma)
        nq, nl = fm.nq, fm.n_levels
        self.nl = nl
        S = len(design.sensors)
        x = ca.MX.sym("x", S)
        u = ca.MX.sym("u", nl) if optimise_input else ca.MX(np.asarray(design.levels))
        rows = [fm.shapes.symbolic(x[s]) for s in range(S)]
        F = ca.MX.zeros(3, 3)
        for c in design.channels:
            # prior average of the relative moment tensors (linear in F)
            # (relative: the (p, r) axes scaled by theta_p theta_r)
            acc = np.mean([fm.moment_tensor(design, th, with_input=optimise_input)[c]
                           * np.outer(th, th) for th in thetas], axis=0) / sig[c] ** 2
            mask = np.zeros(nq, dtype=bool)
            mask[slice(0, fm.nw) if c == "w" else slice(fm.nw, nq)] = True
            idx = np.flatnonzero(mask)
            for r in rows:
                rr = ca.vec(ca.mtimes(r[:, idx.tolist()].T, r[:, idx.tolist()]))
                for p in range(3):
                    for q in range(p, 3):
                        if optimise_input:
                            K = acc[:, :, idx][:, :, :, idx][..., p, q]  # (nl, nl, m, n)
                            Kf = K.transpose(0, 1, 3, 2).reshape(nl * nl, -1)
                            G = ca.reshape(ca.mtimes(ca.DM(Kf), rr), nl, nl)
                            val = ca.mtimes(ca.mtimes(u.T, G), u)
                        else:
                            Mpq = acc[idx][:, idx][..., p, q]
                            val = ca.mtimes(ca.DM(Mpq.T.reshape(1, -1)), rr)
                        F[p, q] = F[p, q] + val
                        if q != p:
                            F[q, p] = F[q, p] + val
        self.x, self.u, self.F = x, u, F
        self.optimise_input = optimise_input
        self.info = ca.Function("relative_information",
                                [x, u] if optimise_input else [x], [F])

    def solver(self, criterion: str, min_spacing: float, max_iter: int) -> tuple[Any, ...]:
        x, u, F = self.x, self.u, self.F
        S = x.shape[0]
        t = ca.MX.sym("t")
        g = [x[s + 1] - x[s] for s in range(S - 1)]
        nsp = len(g)
        if criterion == "D":
            f = -ca.log(ca.det(F))
            g.append(ca.det(F))  # keep det > 0 along the way
        elif criterion == "A":
            f = ca.trace(ca.solve(F, ca.MX.eye(3)))
            g.append(ca.det(F))
        else:
            f = -t
            g += _minors(F - t * ca.MX.eye(3))
        z = [x] + ([u] if self.optimise_input else []) + ([t] if criterion == "E" else [])
        nlp = {"x": ca.vertcat(*z), "f": f, "g": ca.vertcat(*g)}
        opts = Ipopt(max_iter=max_iter, tol=1e-10).options()
        sol = make_nlpsol(f"design_{criterion}", nlp, opts)
        lbg = [min_spacing] * nsp + [1e-300 if criterion != "E" else 0.0] * (len(g) - nsp)
        ubg = [math.inf] * len(g)
        return sol, lbg, ubg


def optimise_design(fm: FisherModel, design: ExperimentDesign, *, criterion: str = "D",
                    thetas: ArrayLike, min_spacing: float = 0.05,
                    optimise_input: bool = False, starts: ArrayLike | None = None,
                    max_iter: int = 500) -> DesignOptimum:
    """Sensor positions (and optionally the input levels) optimal for a criterion.

    Parameters
    ----------
    fm : FisherModel
        Sensitivities on the design's sampling grid.
    design : ExperimentDesign
        The starting design: channels, sampling, input and absolute noise
        (``sigma``); the number of sensors is that of ``design.sensors``.
    criterion : {"D", "A", "E"}
        Optimality criterion on the relative information.
    thetas : array_like, shape (P, 3)
        Prior points (one row: a locally optimal design).
    min_spacing : float
        Least distance between neighbouring sensors (>= 0, at most ``1 / (S - 1)``).
    optimise_input : bool
        Also choose the input levels in ``[-1, 1]``.
    starts : array_like, shape (n, S), optional
        Start layouts (default: the design's own, evenly spread ones and a few
        scrambled Sobol ones).
    max_iter : int
        Ipopt iteration limit per start.

    Returns
    -------
    DesignOptimum
        The best design over the starts.

    Raises
    ------
    ConfigError
        For a bad criterion, spacing or a design without absolute noise.
    SolverError
        If no start converges.
    """
    choice("criterion", criterion, CRITERIA)
    S = len(design.sensors)
    count("max_iter", max_iter, minimum=1)
    if not (isinstance(min_spacing, (int, float)) and min_spacing >= 0
            and (S == 1 or min_spacing * (S - 1) <= 1.0)):
        raise ConfigError(f"min_spacing must be in [0, 1/(sensors-1)] = "
                          f"[0, {1.0 / max(S - 1, 1):g}], got {min_spacing!r}")
    pts = np.atleast_2d(np.asarray(thetas, dtype=float))
    if pts.shape[1] != 3 or pts.shape[0] < 1:
        raise ConfigError(f"thetas must be (P, 3) prior points, got shape {pts.shape}")
    b = _Builder(fm, design, pts, optimise_input)
    solver, lbg, ubg = b.solver(criterion, float(min_spacing), max_iter)
    x0s = _start_layouts(design, S, min_spacing, starts)
    best: tuple[float, NDArray[np.float64], NDArray[np.float64], str] | None = None
    converged = 0
    last = "not run"
    u0 = np.asarray(design.levels, dtype=float)
    for x0 in x0s:
        z0: list[float] = list(x0)
        lbx = [0.0] * S
        ubx = [1.0] * S
        if optimise_input:
            z0 += list(u0)
            lbx += [-1.0] * b.nl
            ubx += [1.0] * b.nl
        if criterion == "E":
            F0 = np.asarray(b.info(x0, u0) if optimise_input else b.info(x0))
            z0.append(0.5 * float(np.linalg.eigvalsh(0.5 * (F0 + F0.T))[0]))
            lbx.append(-math.inf)
            ubx.append(math.inf)
        sol, _, last, _ = run_nlpsol(solver, x0=z0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        if last not in IPOPT_SUCCESS:
            continue
        converged += 1
        z = np.asarray(sol["x"]).ravel()
        xs = np.clip(z[:S], 0.0, 1.0)
        us = np.clip(z[S:S + b.nl], -1.0, 1.0) if optimise_input else u0
        F = np.asarray(b.info(xs, us) if optimise_input else b.info(xs))
        val = criterion_value(F, criterion)
        if best is None or better(val, best[0], criterion):
            best = (val, xs, us, last)
    if best is None:
        raise SolverError(f"the design NLP did not converge from {len(x0s)} start(s): {last}",
                          status=last)
    val, xs, us, status = best
    order = np.argsort(xs)
    xs = _distinct(xs[order])
    new = replace(design, sensors=tuple(float(v) for v in xs),
                  levels=tuple(float(v) for v in us))
    F = np.asarray(b.info(xs, us) if optimise_input else b.info(xs))
    return DesignOptimum(design=new, criterion=criterion, value=criterion_value(F, criterion),
                         information=0.5 * (F + F.T), status=status, starts=len(x0s),
                         converged=converged)


def _distinct(xs: NDArray[np.float64]) -> NDArray[np.float64]:
    """Nudge coinciding positions (a zero spacing) apart by 1e-9 within [0, 1]."""
    out = xs.copy()
    for i in range(1, out.size):
        if out[i] <= out[i - 1]:
            out[i] = min(1.0, out[i - 1] + 1e-9)
    for i in range(out.size - 2, -1, -1):
        if out[i] >= out[i + 1]:
            out[i] = out[i + 1] - 1e-9
    return out


def _start_layouts(design: ExperimentDesign, S: int, min_spacing: float,
                   starts: ArrayLike | None) -> list[NDArray[np.float64]]:
    if starts is not None:
        arr = np.atleast_2d(np.asarray(starts, dtype=float))
        if arr.shape[1] != S:
            raise ConfigError(f"starts must have {S} positions per row, got {arr.shape[1]}")
        return [np.sort(np.clip(r, 0.0, 1.0)) for r in arr]
    from scipy.stats import qmc

    out = [np.sort(np.asarray(design.sensors, dtype=float))]
    out.append(np.linspace(0.0, 1.0, S) if S > 1 else np.array([0.5]))
    out.append((np.arange(S) + 0.5) / S)
    for r in qmc.Sobol(S, scramble=True, seed=0).random(4):
        out.append(np.sort(r))
    return out
