"""Planar substrate curves eta(s) with tangent angle, curvature and closest point.

A curve is a CasADi expression ``s -> (X, Z)`` on ``[s_min, s_max]`` (built once;
derivatives are exact), made from an expression, from the thesis's
parabola-plus-line (eq 5.80, piecewise and exact: it is C1 at s = 10), or from
sampled points (a cubic spline, reparametrised by arclength).

:meth:`PlanarCurve.closest` solves the projection ``s_bar(X) = argmin_s |eta(s) - X|``
of eq 5.63 robustly: a global scan over the whole parameter range picks the right
branch (a local Newton method started from the previous solution can jump to a
wrong local minimum, for instance across the centre of a circle), then safeguarded
Newton steps polish it, falling back to bisection of the stationarity condition.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import real
from mbopt.errors import ConfigError, SolverError

__all__ = ["PlanarCurve"]

_S = ca.SX.sym("s")


def _curve_function(s: Any, e: Any) -> ca.Function:
    """``s -> (eta, eta', eta'', theta, kappa, speed)`` for an SX or MX expression."""
    d1 = ca.jacobian(e, s)
    d2 = ca.jacobian(d1, s)
    speed = ca.norm_2(d1)
    theta = ca.atan2(d1[1], d1[0])
    kappa = (d1[0] * d2[1] - d1[1] * d2[0]) / speed**3
    return ca.Function("curve", [s], [e, d1, d2, theta, kappa, speed],
                       ["s"], ["eta", "deta", "d2eta", "theta", "kappa", "speed"])


@dataclass(frozen=True)
class PlanarCurve:
    """A planar curve ``eta(s) = (X(s), Z(s))``, ``s in [s_min, s_max]``.

    Parameters
    ----------
    expression : casadi.SX
        2x1 expression in :attr:`PlanarCurve.s`.
    s_min, s_max : float
        Parameter range.
    name : str
        Label.

    Examples
    --------
    >>> c = PlanarCurve.circle(radius=2.0)
    >>> round(float(c.curvature(1.0)[0]), 12)
    0.5
    """

    expression: Any
    s_min: float
    s_max: float
    name: str = "curve"
    _fun: ca.Function = field(init=False, repr=False, compare=False)

    s = _S

    def __post_init__(self) -> None:
        e = self.expression
        if not isinstance(e, ca.SX) or e.shape != (2, 1):
            raise ConfigError("a curve needs a 2x1 casadi.SX expression in PlanarCurve.s")
        lo, hi = real("s_min", self.s_min), real("s_max", self.s_max)
        if not hi > lo:
            raise ConfigError(f"s_max must be > s_min = {lo}, got {hi}")
        f = _curve_function(_S, e)
        object.__setattr__(self, "_fun", f)
        probe = np.linspace(lo, hi, 64)
        sp = np.asarray(f.map(64)(probe[None, :])[5]).ravel()
        if not np.all(np.isfinite(sp)) or np.any(sp <= 0):
            raise ConfigError(f"curve {self.name!r} must be regular (|eta'(s)| > 0) on "
                              f"[{lo}, {hi}]")

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_expression(cls, X: Any, Z: Any, *, s_min: float, s_max: float,
                        name: str = "curve") -> PlanarCurve:
        """Curve from two expressions (CasADi SX in ``PlanarCurve.s``, or text in ``s``).

        Parameters
        ----------
        X, Z : casadi.SX or str
            Coordinates.
        s_min, s_max : float
            Range.
        name : str
            Label.

        Returns
        -------
        PlanarCurve
            The curve.
        """
        from mbopt.profiles.profile import parse_expression

        def conv(v: Any) -> ca.SX:
            if isinstance(v, str):
                return parse_expression(v, symbols={"s": _S})
            return ca.SX(v) if not isinstance(v, ca.SX) else v

        return cls(ca.vertcat(conv(X), conv(Z)), s_min, s_max, name)

    @classmethod
    def line(cls, *, slope: float = 0.0, s_max: float = 10.0) -> PlanarCurve:
        """Straight line ``(s, slope s)``.

        Parameters
        ----------
        slope : float
            dZ/dX.
        s_max : float
            End of the range (start 0).

        Returns
        -------
        PlanarCurve
            The line.
        """
        return cls(ca.vertcat(_S, real("slope", slope) * _S), 0.0, s_max, "line")

    @classmethod
    def circle(cls, *, radius: float = 1.0) -> PlanarCurve:
        """Circle of given radius about the origin, arclength parameter.

        Parameters
        ----------
        radius : float
            Radius (> 0).

        Returns
        -------
        PlanarCurve
            Counter-clockwise circle, ``s in [0, 2 pi R]``.
        """
        R = real("radius", radius, minimum=0.0, strict=True)
        return cls(ca.vertcat(R * ca.cos(_S / R), R * ca.sin(_S / R)), 0.0, 2 * np.pi * R,
                   "circle")

    @classmethod
    def thesis_path(cls, *, s_max: float = 20.0) -> PlanarCurve:
        """Eq 5.80: ``eta(s) = s E1 + 0.1 (s - 10)^2 (H(s) - H(s - 10)) E2``.

        The step functions are handled piecewise and exactly: the parabola meets
        the line at ``s = 10`` with equal value and slope (C1; the curvature jumps
        from 0.2 to 0).

        Parameters
        ----------
        s_max : float
            End of the range (the thesis runs the head to s = 15).

        Returns
        -------
        PlanarCurve
            The curve on ``[0, s_max]``.
        """
        z = ca.if_else(_S < 10.0, 0.1 * (_S - 10.0) ** 2, 0.0)
        return cls(ca.vertcat(_S, z), 0.0, s_max, "thesis_5_80")

    @classmethod
    def from_points(cls, points: ArrayLike, *, name: str = "sampled") -> PlanarCurve:
        """Smooth cubic spline through sampled points, parametrised by arclength.

        Parameters
        ----------
        points : array_like, shape (N, 2)
            Points in order along the curve (N >= 4, no repeated points).
        name : str
            Label.

        Returns
        -------
        PlanarCurve
            The spline; ``s`` is its arclength (to quadrature accuracy).
        """
        from scipy.integrate import cumulative_trapezoid
        from scipy.interpolate import CubicSpline

        P = np.asarray(points, dtype=float)
        if P.ndim != 2 or P.shape[1] != 2 or P.shape[0] < 4 or not np.all(np.isfinite(P)):
            raise ConfigError(f"points must be a finite (N >= 4, 2) array, got {P.shape}")
        chord = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))]
        if np.any(np.diff(chord) <= 0):
            raise ConfigError("points must not repeat")
        sp = CubicSpline(chord, P)
        u = np.linspace(0, chord[-1], 40 * len(P))
        arc = cumulative_trapezoid(np.linalg.norm(sp(u, 1), axis=1), u, initial=0.0)
        s_knots = np.linspace(0, arc[-1], 8 * len(P))
        u_of_s = np.interp(s_knots, arc, u)
        XY = sp(u_of_s)
        bx = ca.interpolant("bx", "bspline", [s_knots], XY[:, 0])
        bz = ca.interpolant("bz", "bspline", [s_knots], XY[:, 1])
        return _SplineCurve.make(bx, bz, float(s_knots[-1]), name)

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, s: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """Point, derivatives, tangent angle, curvature and speed at ``s``.

        Parameters
        ----------
        s : array_like
            Parameter values.

        Returns
        -------
        dict
            ``eta`` (N, 2), ``deta`` (N, 2), ``theta`` (N,), ``kappa`` (N,), ``speed`` (N,).
        """
        sa = np.atleast_1d(np.asarray(s, dtype=float))
        out = self._mapped(sa.size)(sa[None, :])
        return {"eta": np.asarray(out[0]).T, "deta": np.asarray(out[1]).T,
                "theta": np.asarray(out[3]).ravel(), "kappa": np.asarray(out[4]).ravel(),
                "speed": np.asarray(out[5]).ravel()}

    def _mapped(self, k: int) -> ca.Function:
        """``function`` mapped over ``k`` parameters, built once per ``k`` and cached."""
        maps: dict[int, ca.Function] = self.__dict__.setdefault("_maps", {})
        if k not in maps:
            if len(maps) > 64:  # many distinct sizes (grids): do not grow without bound
                maps.clear()
            maps[k] = self._fun.map(k)
        return maps[k]

    def point(self, s: ArrayLike) -> NDArray[np.float64]:
        """Points ``eta(s)``, shape (N, 2).

        Parameters
        ----------
        s : array_like
            Parameter values.

        Returns
        -------
        ndarray
            Points.
        """
        return self.evaluate(s)["eta"]

    def tangent_angle(self, s: ArrayLike) -> NDArray[np.float64]:
        """Tangent angle ``theta_eta(s) = atan2(Z', X')``.

        Parameters
        ----------
        s : array_like
            Parameter values.

        Returns
        -------
        ndarray
            Angles in radians.
        """
        return self.evaluate(s)["theta"]

    def curvature(self, s: ArrayLike) -> NDArray[np.float64]:
        """Signed curvature ``(X' Z'' - Z' X'') / |eta'|^3``.

        Parameters
        ----------
        s : array_like
            Parameter values.

        Returns
        -------
        ndarray
            Curvatures.
        """
        return self.evaluate(s)["kappa"]

    @property
    def function(self) -> ca.Function:
        """``casadi.Function`` ``s -> (eta, eta', eta'', theta, kappa, speed)``."""
        return self._fun

    def _newton_many(self, P: NDArray[np.float64], s0: NDArray[np.float64], tol: float,
                     max_iter: int) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Local Newton on the stationarity condition for every row of ``P`` at once.

        Returns the iterates and which of them converged to a local minimum within 0.1
        of the parameter range of their start (the others must use the global scan).
        """
        k = P.shape[0]
        fm = self._mapped(k)
        s = np.clip(s0, self.s_min, self.s_max)
        conv = np.zeros(k, dtype=bool)
        bad = np.zeros(k, dtype=bool)
        for _ in range(max_iter):
            e, d1, dd = (np.asarray(v) for v in fm(s)[:3])
            r = e - P.T
            g = np.sum(r * d1, axis=0)
            gp = np.sum(d1 * d1, axis=0) + np.sum(r * dd, axis=0)
            bad |= gp <= 0
            step = np.where(bad, 0.0, -g / np.where(gp > 0, gp, 1.0))
            s_new = np.clip(s + step, self.s_min, self.s_max)
            conv = np.abs(s_new - s) <= tol * np.maximum(1.0, np.abs(s))
            s = s_new
            if np.all(conv | bad):
                break
        good = conv & ~bad & (np.abs(s - s0) <= 0.1 * (self.s_max - self.s_min))
        return s, good

    def closest_many(self, points: ArrayLike, *, start: ArrayLike, tol: float = 1e-12,
                     max_iter: int = 50) -> NDArray[np.float64]:
        """Warm-started closest points of many points at once (vectorised Newton).

        Every point runs Newton from its own start in one mapped CasADi call per
        iteration; a point whose iteration does not converge to a local minimum within
        0.1 of the parameter range of its start falls back to :meth:`closest` (global
        scan), exactly as a warm-started :meth:`closest` would.

        Parameters
        ----------
        points : array_like, shape (k, 2)
            The points.
        start : array_like, shape (k,)
            Warm starts (the previous solutions along a trajectory).
        tol : float
            Tolerance on the Newton step.
        max_iter : int
            Newton iterations.

        Returns
        -------
        ndarray, shape (k,)
            ``s_bar`` for every point.
        """
        P = np.asarray(points, dtype=float).reshape(-1, 2)
        s0 = np.asarray(start, dtype=float).ravel()
        if s0.shape != (P.shape[0],) or not np.all(np.isfinite(P)):
            raise ConfigError("closest_many needs finite points and one start per point")
        s, good = self._newton_many(P, s0, tol, max_iter)
        for i in np.flatnonzero(~good):
            s[i] = self.closest(P[i])
        return s

    def closest(self, point: ArrayLike, *, scan: int = 2001, tol: float = 1e-12,
                max_iter: int = 50, start: float | None = None) -> float:
        """Parameter of the closest point of the curve to ``point`` (eq 5.63's ``s_bar``).

        Parameters
        ----------
        point : array_like, shape (2,)
            The point.
        scan : int
            Points of the global scan that selects the branch.
        tol : float
            Tolerance on the Newton step.
        max_iter : int
            Newton iterations before falling back to bisection.
        start : float, optional
            Warm start (the previous solution along a trajectory): Newton from there,
            accepted only if it converges to a local minimum within 0.1 of the range of
            ``s`` from the start; otherwise the global scan runs.

        Returns
        -------
        float
            ``s_bar`` in ``[s_min, s_max]`` (an end point if the minimum is there).

        Raises
        ------
        SolverError
            If the polishing does not converge (reported, never returned).
        """
        P = np.asarray(point, dtype=float).ravel()
        if P.shape != (2,) or not np.all(np.isfinite(P)):
            raise ConfigError(f"point must be 2 finite numbers, got {point!r}")
        if start is not None:
            s_w, good = self._newton_many(P[None, :], np.array([float(start)]), tol, max_iter)
            if good[0]:
                return float(s_w[0])
        grid = np.linspace(self.s_min, self.s_max, scan)
        ev = self.evaluate(grid)
        d2 = np.sum((ev["eta"] - P) ** 2, axis=1)
        k = int(np.argmin(d2))
        h = grid[1] - grid[0]
        lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, scan - 1)]

        def g(s: float) -> tuple[float, float]:
            o = self._fun(s)
            e, d1, dd = (np.asarray(v).ravel() for v in o[:3])
            r = e - P
            return float(r @ d1), float(d1 @ d1 + r @ dd)  # d/ds (|r|^2 / 2) and its slope

        s = float(grid[k])
        for _ in range(max_iter):
            f, fp = g(s)
            if fp <= 0:  # not convex here: Newton would head for a maximum
                break
            step = -f / fp
            s_new = min(max(s + step, lo), hi)
            if abs(s_new - s) <= tol * max(1.0, abs(s)):
                return s_new
            s = s_new
        # safeguard: bisection of the stationarity condition inside the bracket
        flo, fhi = g(lo)[0], g(hi)[0]
        if flo >= 0 and lo == self.s_min:
            return float(lo)
        if fhi <= 0 and hi == self.s_max:
            return float(hi)
        if flo * fhi > 0:
            raise SolverError(f"closest point on {self.name!r} not bracketed near s = "
                              f"{grid[k]:.6g} (scan step {h:.3g}); increase scan",
                              status="not_bracketed")
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            fm = g(mid)[0]
            if (fm < 0) == (flo < 0):
                lo, flo = mid, fm
            else:
                hi = mid
            if hi - lo <= tol * max(1.0, abs(mid)):
                return 0.5 * (lo + hi)
        raise SolverError("closest-point bisection did not converge",  # pragma: no cover
                          status="not_converged")


class _SplineCurve(PlanarCurve):
    """A :class:`PlanarCurve` whose coordinates are CasADi B-spline interpolants."""

    @classmethod
    def make(cls, bx: ca.Function, bz: ca.Function, length: float, name: str) -> PlanarCurve:
        s = ca.MX.sym("s")
        e = ca.vertcat(bx(s), bz(s))
        f = _curve_function(s, e)
        obj = object.__new__(cls)
        object.__setattr__(obj, "expression", e)
        object.__setattr__(obj, "s_min", 0.0)
        object.__setattr__(obj, "s_max", length)
        object.__setattr__(obj, "name", name)
        object.__setattr__(obj, "_fun", f)
        return obj
