"""Per-segment leg stiffness of model B: ``alpha3(X1)`` on ``K`` segments of the body.

The field ``alpha3(X1) = sum_k c_k phi_k(X1)`` uses model A's design basis
(:class:`mbopt.design.segments.SegmentDesign`: indicators of ``K`` equal segments, or
``K`` B-splines), so the breakpoints and basis functions have one definition. Model B's
legs enter the quasi-static morphing of eq 5.76 through ``H`` and ``f_q``; with a field
they are ``H(c) = sum_k c_k H^(k)``, ``H^(k) = int phi_k Phi Phi^T dX1`` (block diagonal
over ``u, w, psi``), and ``f_q(c) = int alpha3(X1) W(X1) w_d(X1) dX1``
(:mod:`mbopt.models.floating` has the derivation). :class:`LegMatrices` computes every
``H^(k)`` once, by composite Gauss quadrature on the pieces between breakpoints (exact
to rounding: the basis is a polynomial on each piece and the modes are smooth; the
panels are doubled once and the change must stay below ``1e-11``), and the frame's
moments ``int phi_k (X1 - delta)^p dX1``, ``p = 0, 1, 2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

from mbopt.beam.modes import ModalBasis
from mbopt.beam.quadrature import gauss_legendre
from mbopt.errors import ConfigError, SolverError

if TYPE_CHECKING:
    from mbopt.design.segments import SegmentDesign

__all__ = ["LegField", "LegMatrices", "piece_nodes"]

Parametrisation = Literal["constant", "bspline"]


def piece_nodes(breakpoints: NDArray[np.float64], *, panels: int, order: int
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Composite Gauss-Legendre nodes and weights on every piece between breakpoints.

    Parameters
    ----------
    breakpoints : ndarray
        Increasing ends of the pieces, from 0 to 1.
    panels : int
        Panels per piece.
    order : int
        Points per panel.

    Returns
    -------
    x, w : ndarray
        Nodes (increasing) and weights; on one piece ``[0, 1]`` these are
        :func:`mbopt.beam.quadrature.gauss_legendre`'s.
    """
    xq, wq = gauss_legendre(panels=panels, order=order)
    bp = np.asarray(breakpoints, dtype=float)
    if bp.size == 2 and bp[0] == 0.0 and bp[1] == 1.0:
        return np.array(xq), np.array(wq)
    h = np.diff(bp)
    return ((bp[:-1, None] + h[:, None] * xq[None, :]).ravel(),
            (h[:, None] * wq[None, :]).ravel())


@dataclass(frozen=True)
class LegField:
    """Leg stiffness along the body: ``alpha3(X1) = sum_k c_k phi_k(X1)``.

    Parameters
    ----------
    values : tuple of float
        The ``K`` coefficients ``c_k`` (``K = 1 .. 4096``), finite and ``>= 0`` (a
        segment without legs is allowed) with a positive mean. For
        ``"constant"`` they are the stiffness of the segments
        ``[k / K, (k + 1) / K)`` from the tail (``X1 = 0``) to the head (``X1 = 1``).
    parametrisation : {"constant", "bspline"}
        Piecewise constant or B-spline field (:class:`mbopt.design.segments.SegmentDesign`).
    degree : int
        B-spline degree (``"bspline"`` only; ``K >= degree + 1``).
    allow_unresolved : bool
        Accept more coefficients than the modal basis resolves (see
        :attr:`LegMatrices.rank`); refused otherwise.

    Attributes
    ----------
    design : SegmentDesign
        The basis (its ``alpha3`` field holds the values as its start).
    """

    values: tuple[float, ...]
    parametrisation: Parametrisation = "constant"
    degree: int = 3
    allow_unresolved: bool = False
    design: SegmentDesign = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # model A's design basis; imported here so that model B loads without mbopt.design
        from mbopt.design.segments import MAX_SEGMENTS, FieldDesign, SegmentDesign

        raw = self.values
        if isinstance(raw, (int, float)) or not hasattr(raw, "__len__"):
            raise ConfigError(f"legs.alpha3 must be a list of numbers (one per segment), "
                              f"got {raw!r}")
        k = len(raw)
        if not 1 <= k <= MAX_SEGMENTS:
            raise ConfigError(f"legs.alpha3 must have 1 to {MAX_SEGMENTS} values (one per "
                              f"segment), got {k}")
        vals: list[float] = []
        for i, v in enumerate(raw):
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise ConfigError(f"legs.alpha3[{i}] must be a number, got {v!r}")
            if not math.isfinite(float(v)):
                raise ConfigError(f"legs.alpha3[{i}] must be finite, got {v!r}")
            if float(v) < 0:
                raise ConfigError(f"legs.alpha3[{i}] must be >= 0 (a leg stiffness), got "
                                  f"{float(v):g}")
            vals.append(float(v))
        if max(vals) <= 0:
            raise ConfigError(f"legs.alpha3 must be positive somewhere (the legs hold the "
                              f"body), got {k} zeros")
        if self.parametrisation not in ("constant", "bspline"):
            raise ConfigError(f"legs.parametrisation must be 'constant' or 'bspline', got "
                              f"{self.parametrisation!r}")
        if self.parametrisation == "bspline":
            if isinstance(self.degree, bool) or not isinstance(self.degree, int) or not \
                    1 <= self.degree <= 5:
                raise ConfigError(f"legs.degree must be an integer in [1, 5], got "
                                  f"{self.degree!r}")
            if k < self.degree + 1:
                raise ConfigError(f"legs.alpha3 needs at least degree + 1 = "
                                  f"{self.degree + 1} B-spline coefficients, got {k}")
        if not isinstance(self.allow_unresolved, bool):
            raise ConfigError(f"legs.allow_unresolved must be true or false, got "
                              f"{self.allow_unresolved!r}")
        arr = np.array(vals)
        top = float(arr.max())
        design = SegmentDesign(
            segments=k, parametrisation=self.parametrisation, degree=self.degree,
            alpha3=FieldDesign("alpha3", k, lower=0.0, upper=top, start=arr),
            alpha4=FieldDesign("alpha4", k, lower=0.0, upper=0.0))
        object.__setattr__(self, "values", tuple(vals))
        object.__setattr__(self, "design", design)

    @classmethod
    def uniform(cls, alpha3: float, *, segments: int = 1,
                parametrisation: Parametrisation = "constant", degree: int = 3,
                allow_unresolved: bool = False) -> LegField:
        """All coefficients equal: uniform legs written on ``segments`` coefficients.

        Parameters
        ----------
        alpha3 : float
            The stiffness.
        segments : int
            Number of coefficients.
        parametrisation : {"constant", "bspline"}
            Basis.
        degree : int
            B-spline degree.
        allow_unresolved : bool
            As in the class.

        Returns
        -------
        LegField
            The field ``alpha3(X1) = alpha3`` (both bases sum to 1).
        """
        if isinstance(segments, bool) or not isinstance(segments, int) or segments < 1:
            raise ConfigError(f"segments must be an integer >= 1, got {segments!r}")
        return cls(values=(float(alpha3),) * segments, parametrisation=parametrisation,
                   degree=degree, allow_unresolved=allow_unresolved)

    @property
    def segments(self) -> int:
        """Number of coefficients ``K``."""
        return len(self.values)

    @property
    def coefficients(self) -> NDArray[np.float64]:
        """The coefficients as an array (a copy)."""
        return np.array(self.values)

    @property
    def breakpoints(self) -> NDArray[np.float64]:
        """Ends of the pieces on which the field is a polynomial."""
        return self.design.breakpoints

    @property
    def is_uniform(self) -> bool:
        """Whether every coefficient is the same (the field is then constant)."""
        return len(set(self.values)) == 1

    @property
    def mean(self) -> float:
        """``int_0^1 alpha3(X1) dX1`` (exact; the value of a uniform field)."""
        if self.is_uniform:
            return self.values[0]
        return float(self.coefficients @ self.design.gram()[1])

    def __call__(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``alpha3(x)``.

        Parameters
        ----------
        x : ndarray
            Positions ``X1`` in ``[0, 1]``.

        Returns
        -------
        ndarray
            The field's values.
        """
        return self.design.field_values(self.coefficients, np.asarray(x, dtype=float))


@dataclass(frozen=True)
class LegMatrices:
    """Each leg coefficient's share of model B's leg terms (computed once).

    Parameters
    ----------
    basis : ModalBasis
        The deflection and rotation modes ``W, P`` (the axial modes are
        ``cos(i pi X1)``).
    legs : LegField
        The field's basis.
    delta : float
        Position of the frame origin on the axis.
    order : int
        Gauss points per panel.

    Attributes
    ----------
    H : ndarray, shape (K, 3 n, 3 n)
        ``H^(k)``: block diagonal ``int phi_k Phi Phi^T`` for ``Phi = U, W, P``.
    frame : ndarray, shape (K, 3)
        ``int phi_k (X1 - delta)^p dX1`` for ``p = 0, 1, 2``.
    loads : ndarray, shape (K, n, 3)
        ``int phi_k W_i (X1 - delta)^p dX1``: the load ``f_q`` of a desired deflection
        ``(X1 - delta)^p`` (an offset, a turn and a bend of the substrate).
    rank : int
        Independent combinations of the coefficients that ``H(c)`` and these loads see
        (singular values above ``1e-8`` of the largest).
    quadrature_error : float
        Largest change of an entry on doubling the panels, relative to the largest
        whole-body entry.
    """

    basis: ModalBasis
    legs: LegField
    delta: float = 1.0
    order: int = 16
    H: NDArray[np.float64] = field(init=False, repr=False)
    frame: NDArray[np.float64] = field(init=False, repr=False)
    loads: NDArray[np.float64] = field(init=False, repr=False)
    rank: int = field(init=False)
    quadrature_error: float = field(init=False)

    def __post_init__(self) -> None:
        from mbopt.design.matrices import RANK_TOLERANCE

        pieces = self.legs.breakpoints.size - 1
        panels = max(1, -(-2 * max(8, self.basis.n) // pieces))
        coarse = self._compute(panels)
        fine = self._compute(2 * panels)
        err = 0.0
        for c, f in zip(coarse, fine, strict=True):
            scale = max(float(np.abs(f.sum(axis=0)).max()), 1.0)
            err = max(err, float(np.abs(f - c).max()) / scale)
        if err > 1e-11:
            raise SolverError(f"leg segment quadrature not converged: relative change "
                              f"{err:.2e} > 1e-11 with {2 * panels} panels per piece",
                              status="quadrature_not_converged")
        H, frame, loads = fine
        k, n = self.legs.segments, self.basis.n
        iu = np.triu_indices(n)
        cols = [H[:, j * n:(j + 1) * n, j * n:(j + 1) * n][:, iu[0], iu[1]] for j in range(3)]
        cols.append(loads.reshape(k, -1))
        s = np.linalg.svd(np.concatenate(cols, axis=1), compute_uv=False)
        object.__setattr__(self, "H", H)
        object.__setattr__(self, "frame", frame)
        object.__setattr__(self, "loads", loads)
        object.__setattr__(self, "rank", int(np.sum(s > RANK_TOLERANCE * s[0])))
        object.__setattr__(self, "quadrature_error", err)

    def _compute(self, panels: int) -> tuple[NDArray[np.float64], ...]:
        n = self.basis.n
        x, w = piece_nodes(self.legs.breakpoints, panels=panels, order=self.order)
        st = self.basis.state(x)
        ii = np.arange(1, n + 1)[:, None]
        shapes = (np.cos(ii * np.pi * x[None, :]), st[:, :, 0], st[:, :, 2])
        wphi = self.legs.design.basis(x) * w  # (K, nodes)
        k = wphi.shape[0]
        H = np.zeros((k, 3 * n, 3 * n))
        for j, S in enumerate(shapes):
            H[:, j * n:(j + 1) * n, j * n:(j + 1) * n] = np.einsum(
                "kq,iq,jq->kij", wphi, S, S, optimize=True)
        pw = (x - self.delta)[None, :] ** np.arange(3)[:, None]  # (3, nodes)
        frame = wphi @ pw.T
        loads = np.einsum("kq,iq,pq->kip", wphi, shapes[1], pw, optimize=True)
        return H, frame, loads

    def stiffness(self, coefficients: NDArray[np.float64] | None = None
                  ) -> NDArray[np.float64]:
        """``H(c) = sum_k c_k H^(k)``, the leg stiffness of eq 5.76.

        Parameters
        ----------
        coefficients : ndarray, optional
            ``c`` (default: the field's values).

        Returns
        -------
        ndarray, shape (3 n, 3 n)
            For a uniform field ``alpha3 H`` with the whole-body ``H``.
        """
        c = self.legs.coefficients if coefficients is None else np.asarray(
            coefficients, dtype=float).ravel()
        if c.shape != (self.legs.segments,):
            raise ConfigError(f"coefficients must have {self.legs.segments} entries, got "
                              f"{c.size}")
        return np.asarray(np.einsum("k,kij->ij", c, self.H))

    def frame_resultant(self, offset: float, angle: float = 0.0, *,
                        about: float = 0.5) -> tuple[float, float]:
        """Leg force and moment on the undeformed body beside a straight substrate.

        The body is straight (``q = 0``) and the substrate lies at the desired
        deflection ``w_d(X1) = offset + angle (X1 - delta)`` (an offset along ``e2``
        at the frame origin and a small turn). The legs' lateral force density is
        ``alpha3(X1) w_d(X1)`` along ``e2`` (they pull the body onto the substrate).

        Parameters
        ----------
        offset : float
            Substrate's offset along ``e2`` at ``X1 = delta``.
        angle : float
            Its small angle to the body axis.
        about : float
            Axial position ``X1`` of the moment's reference point.

        Returns
        -------
        force, moment : float
            ``int alpha3 w_d dX1`` (along ``e2``) and
            ``int (X1 - about) alpha3 w_d dX1`` (counter-clockwise positive).
        """
        c = self.legs.coefficients
        m0, m1, m2 = (float(c @ self.frame[:, p]) for p in range(3))
        r = self.delta - about  # X1 - about = (X1 - delta) + r
        force = offset * m0 + angle * m1
        moment = offset * (m1 + r * m0) + angle * (m2 + r * m1)
        return force, moment
