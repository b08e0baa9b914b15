"""Distributed leg design: ``alpha3(x)``, ``alpha4(x)`` (and, optionally, the leg damping
``alpha_w(x)``, ``alpha_psi(x)``) on ``K`` segments of the body.

A design field ``alpha(x) = sum_k c_k phi_k(x)`` has ``K`` coefficients ``c_k`` on
a basis of ``[0, 1]``:

* ``parametrisation = "constant"``: ``phi_k`` is the indicator of the segment
  ``[k / K, (k + 1) / K)`` (piecewise constant legs);
* ``parametrisation = "bspline"``: ``phi_k`` are the ``K`` B-splines of degree
  ``degree`` on a uniform open knot vector (``K >= degree + 1``). They are
  non-negative and sum to 1, so coefficients inside ``[lower, upper]`` give a field
  inside ``[lower, upper]`` everywhere, and a uniform design is all coefficients equal.

Both are written as *pieces* (the knot spans, where every ``phi_k`` is a polynomial)
so that quadrature over each piece is exact to machine precision on smooth mode
shapes (:mod:`mbopt.design.matrices`).

Prices follow the co-design's stiffness cost, as integrals over the body so that a
uniform design costs what the co-design charges for it:
``rho_s int alpha3^2 + alpha4^2 dx`` (``"quadratic"``) or ``rho_s int alpha3 + alpha4
dx`` (``"linear"``), evaluated exactly on the coefficients (Gram matrix of the basis).
The smoothness penalty is ``mu sum_k (Delta^d c)_k^2`` with ``d = 1`` or ``2``, on
every field. Designed damping is priced like the trajectory co-design's
``weight_damping (alpha_w^2 + alpha_psi^2)``: ``rho_d int alpha_w^2 + alpha_psi^2 dx``
(:func:`regularisation_terms` assembles the three terms, numerically or in CasADi).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import casadi as ca
import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import BSpline

from mbopt.errors import ConfigError

__all__ = ["ALL_FIELDS", "DAMPING_FIELDS", "FIELDS", "MAX_SEGMENTS", "FieldDesign",
           "SegmentDesign", "quadratic_hessians", "regularisation_terms"]

#: Largest number of coefficients of one field.
MAX_SEGMENTS = 4096
#: The design fields, in the order of the design vector.
FIELDS: tuple[str, ...] = ("alpha3", "alpha4")
#: The optional damping fields (``[design] damping = true``), after :data:`FIELDS`.
DAMPING_FIELDS: tuple[str, ...] = ("alpha_w", "alpha_psi")
#: Every field a design may have, in the order of the design vector.
ALL_FIELDS: tuple[str, ...] = FIELDS + DAMPING_FIELDS

Parametrisation = Literal["constant", "bspline"]


def _finite(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ConfigError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(f"{name} must be finite, got {value!r}")
    return v


def _per_segment(name: str, value: object, k: int) -> NDArray[np.float64]:
    arr = np.array(value, dtype=float).ravel() if not isinstance(value, (int, float)) else \
        np.array([float(value)])
    if arr.size == 1:
        arr = np.full(k, float(arr[0]))
    if arr.shape != (k,):
        raise ConfigError(f"{name} must be one number (shared) or {k} numbers (one per "
                          f"segment), got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must be finite, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class FieldDesign:
    """Bounds and start of one designed field (``alpha3``, ``alpha4``, ``alpha_w``,
    ``alpha_psi``).

    Parameters
    ----------
    name : str
        One of :data:`ALL_FIELDS`.
    segments : int
        Number of coefficients ``K``.
    lower, upper : float or array_like
        Bounds, shared (one number) or per segment (``K`` numbers); stiffness and
        damping are non-negative.
    start : float or array_like, optional
        Start coefficients (default: the middle of the bounds).
    """

    name: str
    segments: int
    lower: float | NDArray[np.float64] = 0.0
    upper: float | NDArray[np.float64] = 100.0
    start: float | NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        if self.name not in ALL_FIELDS:
            raise ConfigError(f"field name must be one of {ALL_FIELDS}, got {self.name!r}")
        k = self.segments
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not \
                1 <= k <= MAX_SEGMENTS:
            raise ConfigError(f"design.segments must be an integer in [1, {MAX_SEGMENTS}], "
                              f"got {k!r}")
        lo = _per_segment(f"design.{self.name}_lower", self.lower, int(k))
        hi = _per_segment(f"design.{self.name}_upper", self.upper, int(k))
        if np.any(lo < 0):
            what = "a leg stiffness" if self.name in FIELDS else "a leg damping"
            raise ConfigError(f"design.{self.name}_lower must be >= 0 ({what}), got "
                              f"{float(lo.min())}")
        bad = np.flatnonzero(lo > hi)
        if bad.size:
            i = int(bad[0])
            raise ConfigError(f"design.{self.name} bounds must satisfy lower <= upper, got "
                              f"lower {lo[i]} > upper {hi[i]} on segment {i}")
        st = (lo + hi) / 2 if self.start is None else _per_segment(
            f"design.{self.name}_start", self.start, int(k))
        if np.any(st < lo) or np.any(st > hi):
            raise ConfigError(f"design.{self.name}_start must lie inside the bounds, got "
                              f"{st.tolist()[:4]}... for [{lo.min()}, {hi.max()}]")
        object.__setattr__(self, "segments", int(k))
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        object.__setattr__(self, "start", np.array(st, dtype=float))


@dataclass(frozen=True)
class SegmentDesign:
    """The distributed design: ``alpha3(x)``, ``alpha4(x)`` (and optionally ``alpha_w(x)``,
    ``alpha_psi(x)``) on one segment basis.

    Parameters
    ----------
    segments : int
        Coefficients per field ``K`` (``1 .. 4096``).
    parametrisation : {"constant", "bspline"}
        Piecewise constant or B-spline fields (see the module docstring).
    degree : int
        B-spline degree (``"bspline"`` only; ``K >= degree + 1``).
    alpha3, alpha4 : FieldDesign
        Bounds and start of each field (``segments`` must match).
    price : float
        ``rho_s`` of the stiffness price.
    price_form : {"quadratic", "linear"}
        ``rho_s int alpha^2 dx`` or ``rho_s int alpha dx`` (summed over both fields).
    smoothness : float
        ``mu`` of the smoothness penalty (0: none).
    smoothness_order : {1, 2}
        First or second differences of the coefficients (every field).
    alpha_w, alpha_psi : FieldDesign, optional
        The leg damping fields (both or neither): designed damping.
    damping_price : float
        ``rho_d`` of the damping price ``rho_d int alpha_w^2 + alpha_psi^2 dx``.

    Attributes
    ----------
    names : tuple of str
        ``alpha3[0] ... alpha3[K-1], alpha4[0] ...`` (then ``alpha_w[0] ...``,
        ``alpha_psi[0] ...`` with damping; the bare field names for ``K = 1``).
    """

    segments: int
    alpha3: FieldDesign
    alpha4: FieldDesign
    parametrisation: Parametrisation = "constant"
    degree: int = 3
    price: float = 0.0
    price_form: str = "quadratic"
    smoothness: float = 0.0
    smoothness_order: int = 2
    alpha_w: FieldDesign | None = None
    alpha_psi: FieldDesign | None = None
    damping_price: float = 0.0
    names: tuple[str, ...] = field(init=False)

    def __post_init__(self) -> None:
        k = self.segments
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not \
                1 <= k <= MAX_SEGMENTS:
            raise ConfigError(f"design.segments must be an integer in [1, {MAX_SEGMENTS}], "
                              f"got {k!r}")
        if self.parametrisation not in ("constant", "bspline"):
            raise ConfigError(f"design.parametrisation must be 'constant' or 'bspline', got "
                              f"{self.parametrisation!r}")
        if self.parametrisation == "bspline":
            if isinstance(self.degree, bool) or not isinstance(self.degree, int) or not \
                    1 <= self.degree <= 5:
                raise ConfigError(f"design.degree must be an integer in [1, 5], got "
                                  f"{self.degree!r}")
            if k < self.degree + 1:
                raise ConfigError(f"design.segments must be >= degree + 1 = "
                                  f"{self.degree + 1} for B-splines, got {k}")
        if (self.alpha_w is None) != (self.alpha_psi is None):
            raise ConfigError("design damping needs both fields alpha_w and alpha_psi, got "
                              f"alpha_w {self.alpha_w is not None}, alpha_psi "
                              f"{self.alpha_psi is not None}")
        for want, f in zip(ALL_FIELDS, self.fields, strict=False):
            if not isinstance(f, FieldDesign) or f.segments != k or f.name != want:
                raise ConfigError(f"design field {want!r} must be a FieldDesign named "
                                  f"{want!r} with {k} segments, got {f!r}")
        if _finite("design.damping_price", self.damping_price) < 0:
            raise ConfigError(f"design.damping_price must be >= 0, got {self.damping_price}")
        if _finite("design.price", self.price) < 0:
            raise ConfigError(f"design.price must be >= 0, got {self.price}")
        if self.price_form not in ("quadratic", "linear"):
            raise ConfigError(f"design.price_form must be 'quadratic' or 'linear', got "
                              f"{self.price_form!r}")
        if _finite("design.smoothness", self.smoothness) < 0:
            raise ConfigError(f"design.smoothness must be >= 0, got {self.smoothness}")
        if self.smoothness_order not in (1, 2):
            raise ConfigError(f"design.smoothness_order must be 1 or 2, got "
                              f"{self.smoothness_order!r}")
        object.__setattr__(self, "segments", int(k))
        names = self.field_names
        object.__setattr__(self, "names", names if k == 1 else tuple(
            f"{f}[{i}]" for f in names for i in range(int(k))))

    # ------------------------------------------------------------------ layout
    @property
    def damped(self) -> bool:
        """Whether the leg damping is designed too (fields ``alpha_w``, ``alpha_psi``)."""
        return self.alpha_w is not None

    @property
    def fields(self) -> tuple[FieldDesign, ...]:
        """The designed fields, in the order of the design vector."""
        extra = (self.alpha_w, self.alpha_psi) if self.alpha_w is not None else ()
        return (self.alpha3, self.alpha4, *(f for f in extra if f is not None))

    @property
    def field_names(self) -> tuple[str, ...]:
        """Names of the designed fields (:data:`FIELDS`, then :data:`DAMPING_FIELDS`)."""
        return ALL_FIELDS if self.damped else FIELDS

    @property
    def size(self) -> int:
        """Length ``F K`` of the design vector (``F`` = 2 fields, 4 with damping)."""
        return len(self.field_names) * self.segments

    def split(self, x: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        """One array of ``K`` coefficients per field (copies).

        Parameters
        ----------
        x : ndarray, shape (size,)
            Design vector.

        Returns
        -------
        dict
            ``{field name: ndarray (K,)}`` in the order of the design vector.
        """
        xv = np.asarray(x, dtype=float).ravel()
        k = self.segments
        return {n: xv[j * k:(j + 1) * k].copy() for j, n in enumerate(self.field_names)}

    @property
    def lower(self) -> NDArray[np.float64]:
        """Lower bounds of the design vector."""
        return np.concatenate([np.asarray(f.lower) for f in self.fields])

    @property
    def upper(self) -> NDArray[np.float64]:
        """Upper bounds of the design vector."""
        return np.concatenate([np.asarray(f.upper) for f in self.fields])

    @property
    def start(self) -> NDArray[np.float64]:
        """Start of the design vector."""
        return np.concatenate([np.asarray(f.start) for f in self.fields])

    def uniform(self, alpha3: float, alpha4: float, alpha_w: float | None = None,
                alpha_psi: float | None = None) -> NDArray[np.float64]:
        """Design vector of uniform legs.

        Parameters
        ----------
        alpha3, alpha4 : float
            Uniform stiffnesses.
        alpha_w, alpha_psi : float, optional
            Uniform damping of a damped design (default: the damping fields' start).

        Returns
        -------
        ndarray, shape (size,)
            All coefficients of a field equal (for both parametrisations the field is
            then uniform).
        """
        k = self.segments
        out = [np.full(k, float(alpha3)), np.full(k, float(alpha4))]
        for val, f in zip((alpha_w, alpha_psi), self.fields[2:], strict=False):
            out.append(np.asarray(f.start, dtype=float).copy() if val is None else
                       np.full(k, float(val)))
        return np.concatenate(out)

    # ------------------------------------------------------------------ basis
    @property
    def breakpoints(self) -> NDArray[np.float64]:
        """Ends of the pieces on which every basis function is a polynomial."""
        spans = self.segments if self.parametrisation == "constant" else \
            self.segments - self.degree
        return np.linspace(0.0, 1.0, spans + 1)

    def basis(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Values of the ``K`` basis functions at ``x``.

        Parameters
        ----------
        x : ndarray
            Positions in ``[0, 1]``.

        Returns
        -------
        ndarray, shape (K, len(x))
            ``phi_k(x)``.
        """
        xa = np.clip(np.asarray(x, dtype=float).ravel(), 0.0, 1.0)
        k = self.segments
        if self.parametrisation == "constant":
            idx = np.minimum((xa * k).astype(int), k - 1)
            out = np.zeros((k, xa.size))
            out[idx, np.arange(xa.size)] = 1.0
            return out
        p = self.degree
        inner = self.breakpoints
        knots = np.concatenate([np.zeros(p), inner, np.ones(p)])
        out = np.empty((k, xa.size))
        for j in range(k):
            c = np.zeros(k)
            c[j] = 1.0
            out[j] = BSpline(knots, c, p, extrapolate=False)(xa)
        return np.nan_to_num(out)

    def field_values(self, coefficients: NDArray[np.float64],
                     x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``alpha(x)`` of one field's coefficients.

        Parameters
        ----------
        coefficients : ndarray, shape (K,)
            One field's coefficients.
        x : ndarray
            Positions.

        Returns
        -------
        ndarray
            ``sum_k c_k phi_k(x)``.
        """
        return np.asarray(np.asarray(coefficients, dtype=float) @ self.basis(x))

    def gram(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``G = int phi phi^T dx`` and ``g = int phi dx`` (exact Gauss quadrature).

        Returns
        -------
        G : ndarray, shape (K, K)
        g : ndarray, shape (K,)
        """
        t, wt = np.polynomial.legendre.leggauss(8)
        bp = self.breakpoints
        x = ((bp[:-1, None] + bp[1:, None]) / 2 + np.diff(bp)[:, None] / 2 * t).ravel()
        w = (np.diff(bp)[:, None] / 2 * wt).ravel()
        B = self.basis(x)
        return np.asarray((B * w) @ B.T), np.asarray(B @ w)

    def difference_matrix(self) -> NDArray[np.float64]:
        """The ``d``-th difference operator on one field's coefficients.

        Returns
        -------
        ndarray, shape (K - d, K)
            Empty (0 rows) when ``K <= d``.
        """
        d = np.eye(self.segments)
        for _ in range(self.smoothness_order):
            d = np.diff(d, axis=0)
        return np.asarray(d)


def regularisation_terms(design: SegmentDesign, c: NDArray[np.float64] | ca.MX,
                         G: NDArray[np.float64], g: NDArray[np.float64],
                         D: NDArray[np.float64]) -> tuple[Any, Any, Any]:
    """The unweighted price and smoothness measures of a design vector.

    Parameters
    ----------
    design : SegmentDesign
        The design (fields, price form).
    c : ndarray or casadi.MX
        Design vector (numeric: floats are returned; symbolic: expressions).
    G, g : ndarray
        :meth:`SegmentDesign.gram`.
    D : ndarray
        The scaled difference operator of one field.

    Returns
    -------
    stiffness, damping, smoothness
        ``int alpha3^2 + alpha4^2 dx`` (or ``int alpha3 + alpha4 dx`` for a linear
        price), ``int alpha_w^2 + alpha_psi^2 dx`` (0 without damping) and
        ``sum_fields |D c_field|^2``.
    """
    k = design.segments
    nf = len(design.field_names)
    quad: list[Any]
    lin: Any
    smooth: Any
    damp: Any
    if isinstance(c, (ca.MX, ca.SX)):
        Gs, gs, Ds = ca.DM(G), ca.DM(g), ca.DM(D)
        parts = [c[j * k:(j + 1) * k] for j in range(nf)]
        quad = [ca.bilin(Gs, u, u) for u in parts]
        lin = ca.dot(gs, parts[0] + parts[1])
        smooth = sum((ca.sumsqr(ca.mtimes(Ds, u)) for u in parts), ca.MX(0))
        damp = quad[2] + quad[3] if nf == 4 else ca.MX(0)
    else:
        cv = np.asarray(c, dtype=float).ravel()
        parts_n = [cv[j * k:(j + 1) * k] for j in range(nf)]
        quad = [float(u @ G @ u) for u in parts_n]
        lin = float(g @ (parts_n[0] + parts_n[1]))
        smooth = float(sum(float(np.sum((D @ u) ** 2)) for u in parts_n))
        damp = quad[2] + quad[3] if nf == 4 else 0.0
    stiff = quad[0] + quad[1] if design.price_form == "quadratic" else lin
    return stiff, damp, smooth


def quadratic_hessians(design: SegmentDesign, G: NDArray[np.float64],
                       D: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """Constant Hessians of the three terms of :func:`regularisation_terms`.

    Parameters
    ----------
    design : SegmentDesign
        The design.
    G : ndarray
        Gram matrix of the basis.
    D : ndarray
        The scaled difference operator of one field.

    Returns
    -------
    stiffness, damping, smoothness : ndarray, shape (size, size)
        Unweighted (the stiffness one is 0 for a linear price).
    """
    k, n = design.segments, design.size
    Hp, Hd, Hs = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
    for j in range(len(design.field_names)):
        sl = slice(j * k, (j + 1) * k)
        Hs[sl, sl] = 2.0 * (D.T @ D)
        if j < 2 and design.price_form == "quadratic":
            Hp[sl, sl] = 2.0 * G
        elif j >= 2:
            Hd[sl, sl] = 2.0 * G
    return Hp, Hd, Hs
