"""Free-free Timoshenko modes, optionally on distributed springs: the public API.

The spatial eigenproblem (thesis sections 3.2.1 and 4.5.1, plus the spring
``alpha3 w`` of eq 5.51b) is, on ``x in [0, 1]``::

    W'' + (omega^2 - alpha3) W - Psi' = 0
    Psi'' + alpha1 omega^2 Psi + alpha1 alpha2 (W' - Psi) = 0
    W'(x) - Psi(x) = 0,  Psi'(x) = 0   at x = 0 and x = 1   (free ends)

It is solved as a boundary-value problem, one symmetry family (about ``x = 1/2``)
at a time on the half beam: the first-order system and its transfer matrices are in
:mod:`mbopt.beam.transfer`, the root finder (Wittrick-Williams counts, bisection,
Illinois polishing) in :mod:`mbopt.beam.roots`, the mode shapes on the half-beam
grid in :mod:`mbopt.beam.shapes`.  This module holds the accepted ranges of the
groups, the classification of the roots and the basis built from them.

Each mode carries its rigid-body share: the fraction of its kinetic
(mass-weighted) norm that lies in the span of the two rigid-body motions
(translation ``W = 1``; rotation ``W = x - 1/2``, ``Psi = 1``).  A mode is
rigid-like when that share exceeds :data:`RIGID_SHARE_THRESHOLD` (1/2), elastic
otherwise; see ``docs/theory/modes.md`` for why.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import choice, count, real
from mbopt.beam.roots import family_count, family_roots, grid_levels
from mbopt.beam.shapes import half_states, mode_nodes, rigid_body_share
from mbopt.beam.transfer import transfer_matrix
from mbopt.errors import ConfigError, SolverError

__all__ = ["ALPHA1_RANGE", "ALPHA2_RANGE", "ALPHA3_RANGE", "ALPHA123_MAX",
           "RIGID_SHARE_THRESHOLD", "ModalBasis", "ModalSpectrum", "axial_modes",
           "natural_frequencies", "transfer_matrix"]

log = logging.getLogger(__name__)

Normalization = Literal["midpoint", "max", "mass"]
AntisymmetricRule = Literal["end", "psi_mid", "max"]
ModeKind = Literal["rigid", "elastic"]
_NORMALIZATIONS: tuple[str, ...] = ("midpoint", "max", "mass")
_ANTISYM: tuple[str, ...] = ("end", "psi_mid", "max")

#: Accepted ``alpha1 = kG/E``: from strongly orthotropic fibre composites
#: (E/G ~ 100-1000) to auxetic foams (Poisson ratio near -1, G/E up to ~5, k <= 1).
ALPHA1_RANGE: tuple[float, float] = (1e-3, 1e1)
#: Accepted ``alpha2 = A l^2/I = (l/r)^2``: from a stubby body (slenderness l/r ~ 3,
#: a rectangle with l/h ~ 1) to a filament with l/r ~ 3e4 (Euler-Bernoulli limit).
ALPHA2_RANGE: tuple[float, float] = (1e1, 1e9)
#: Accepted ``alpha3 = kappa l^2/(kGA)``: 0 (free beam) up to 1e4 times the stiffest
#: legs of the thesis (alpha3 = 100 in chapter 4).
ALPHA3_RANGE: tuple[float, float] = (0.0, 1e6)
#: Accepted ``alpha1 alpha2 alpha3 = kappa l^4/(EI)``, the springs' stiffness over the
#: body's bending stiffness (1e4 in chapter 4).  Beyond ~1e7 the springs' length scale
#: ``l (EI/(kappa l^4))^(1/4)`` drops below l/56: the ends decouple, modes localised at
#: the free ends appear, and the thesis's ``W(1/2) = 1`` normalisation breaks down.
ALPHA123_MAX: float = 1e7
#: A mode whose rigid-body share exceeds this is rigid-like, otherwise elastic.
RIGID_SHARE_THRESHOLD: float = 0.5

_MAX_WINDOW_ROOTS = 4096  # rotation-like search: roots examined at most


def _format_bound(v: float) -> str:
    if v == 0.0:
        return "0"
    e = round(math.log10(v))
    return f"1e{e}" if abs(v - 10.0**e) <= 1e-12 * v and abs(e) > 2 else f"{v:g}"


def _in_range(name: str, value: object, bounds: tuple[float, float], *,
              zero_ok: bool) -> float:
    """``value`` as a float in ``bounds``, else :class:`ConfigError` naming both."""
    v = real(name, value)
    lo, hi = bounds
    rng = f"[{_format_bound(lo)}, {_format_bound(hi)}]"
    if not zero_ok and not v > 0.0:
        raise ConfigError(f"{name} must be > 0 (accepted range {rng}), got {v:g}")
    if zero_ok and v < 0.0:
        raise ConfigError(f"{name} must be >= 0 (accepted range {rng}), got {v:g}")
    if not lo <= v <= hi:
        raise ConfigError(f"{name} must be in {rng}, got {v:g}")
    return v


@dataclass
class _Mode:
    """One root with its shape on a half-beam grid (internal)."""

    omega: float
    symmetric: bool
    share: float
    nodes: NDArray[np.float64]  # (2^levels + 1, 4): (W, Psi, M, Q) at the nodes
    levels: int

    @property
    def kind(self) -> ModeKind:
        return "rigid" if self.share > RIGID_SHARE_THRESHOLD else "elastic"


def _translation(omega: float) -> _Mode:
    """``W = 1``, ``Psi = 0``: exact at ``omega = sqrt(alpha3)`` (and 0 on a free beam)."""
    return _Mode(omega, True, 1.0, np.array([[1.0, 0.0, 0.0, 0.0]] * 2), 0)


def _free_rotation() -> _Mode:
    """``W = x - 1/2``, ``Psi = 1`` at ``omega = 0`` on a free beam (exact)."""
    return _Mode(0.0, False, 1.0, np.array([[-0.5, 1.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]]), 0)


@dataclass(frozen=True)
class ModalSpectrum:
    """Every root found by :meth:`ModalBasis.spectrum`, ascending, with its classification.

    Attributes
    ----------
    omega : ndarray of float
        Natural frequencies, ascending (ties: symmetric first).
    symmetric : ndarray of bool
        Whether each mode's ``W`` is even about ``x = 1/2``.
    rigid_share : ndarray of float
        Fraction in ``[0, 1]`` of each mode's kinetic norm
        ``int W^2 + Psi^2/alpha2 dx`` lying in the span of the rigid-body motions
        (translation ``W = 1``; rotation ``W = x - 1/2``, ``Psi = 1``).
    kind : tuple of {"rigid", "elastic"}
        ``"rigid"`` (rigid-like) when ``rigid_share > threshold``, else ``"elastic"``.
    threshold : float
        The classification threshold, :data:`RIGID_SHARE_THRESHOLD` (1/2).

    Examples
    --------
    >>> sp = ModalBasis(alpha1=0.1, alpha2=1000.0, alpha3=100.0, n=2).spectrum()
    >>> [(round(float(w), 4), k) for w, k in zip(sp.omega, sp.kind)]
    [(9.9279, 'rigid'), (9.9968, 'elastic'), (10.0, 'rigid'), (10.8841, 'elastic')]
    """

    omega: NDArray[np.float64]
    symmetric: NDArray[np.bool_]
    rigid_share: NDArray[np.float64]
    kind: tuple[ModeKind, ...]
    threshold: float = RIGID_SHARE_THRESHOLD

    def __len__(self) -> int:
        return len(self.omega)

    @property
    def is_rigid(self) -> NDArray[np.bool_]:
        """Whether each root is rigid-like (``kind == "rigid"``)."""
        return np.array([k == "rigid" for k in self.kind], dtype=bool)

    def elastic(self) -> NDArray[np.float64]:
        """Frequencies of the elastic roots, ascending.

        Returns
        -------
        ndarray
            ``omega`` where ``kind == "elastic"``.
        """
        return np.asarray(self.omega[~self.is_rigid])


@dataclass(frozen=True)
class ModalBasis:
    """Free-free Timoshenko modes (optionally on springs ``alpha3``), ascending.

    Parameters
    ----------
    alpha1 : float
        ``kG/E``, in :data:`ALPHA1_RANGE` = ``[1e-3, 10]``.
    alpha2 : float
        ``A l^2/I``, in :data:`ALPHA2_RANGE` = ``[10, 1e9]``.
    alpha3 : float
        Stiffness of the distributed springs the beam rests on, in
        :data:`ALPHA3_RANGE` = ``[0, 1e6]``; 0 gives the free beam of chapter 4,
        0.5 and 20 the bases of chapter 5.
    n : int
        Number of elastic modes (1 to 200).
    rigid : bool
        Prepend the rigid-like modes (see :meth:`spectrum`): on a free beam the
        translation and rotation at ``omega = 0``; on springs the translation at
        ``sqrt(alpha3)`` and the rotation-like mode, if one has a rigid share above
        1/2 (for very stiff springs the rotation can be shared out among several
        modes, none of them rigid-like).  The thesis's basis leaves them out, so the
        default is ``False``.
    normalization : {"midpoint", "max", "mass"}
        ``"midpoint"``: ``W(1/2) = 1`` for modes symmetric about ``x = 1/2``
        (the thesis's rule), ``antisymmetric`` decides the others.
        ``"max"``: ``max |W| = 1``. ``"mass"``: orthonormal in the kinetic
        inner product ``int W_i W_j + Psi_i Psi_j / alpha2 dx``.
        Signs: symmetric modes have ``W(1/2) > 0``, antisymmetric ``W(1) > 0``.
    antisymmetric : {"end", "psi_mid", "max"}
        Rule for antisymmetric modes under ``"midpoint"`` (the thesis does not
        state one): ``W(1) = 1``, ``Psi(1/2) = 1``, or ``max |W| = 1``.

    Attributes
    ----------
    omega : ndarray
        Natural frequencies: the ``n`` lowest elastic ones, ascending, preceded
        with ``rigid`` by the rigid-like ones, ascending.
    symmetric : ndarray of bool
        Whether each mode's ``W`` is even about ``x = 1/2``.
    is_rigid : ndarray of bool
        Whether each mode is rigid-like (``rigid_share > 1/2``).
    rigid_share : ndarray of float
        Each mode's rigid-body share (see :class:`ModalSpectrum`).

    Raises
    ------
    ConfigError
        If a group is not finite or outside its accepted range, or an option is
        unknown.
    SolverError
        If the mode search fails (not observed inside the accepted ranges).

    Examples
    --------
    >>> b = ModalBasis(alpha1=0.1, alpha2=1000.0, n=3)
    >>> [round(float(w), 4) for w in b.omega]
    [2.0705, 4.9567, 8.3227]
    """

    alpha1: float
    alpha2: float
    alpha3: float = 0.0
    n: int = 7
    rigid: bool = False
    normalization: Normalization = "midpoint"
    antisymmetric: AntisymmetricRule = "end"
    omega: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    symmetric: NDArray[np.bool_] = field(init=False, repr=False, compare=False)
    is_rigid: NDArray[np.bool_] = field(init=False, repr=False, compare=False)
    rigid_share: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _nodes: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _levels: int = field(init=False, repr=False, compare=False)
    _cache: dict[str, object] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        a1 = _in_range("alpha1", self.alpha1, ALPHA1_RANGE, zero_ok=False)
        a2 = _in_range("alpha2", self.alpha2, ALPHA2_RANGE, zero_ok=False)
        a3 = _in_range("alpha3", self.alpha3, ALPHA3_RANGE, zero_ok=True)
        if a1 * a2 * a3 > ALPHA123_MAX:
            raise ConfigError(f"alpha1*alpha2*alpha3 (= kappa l^4/(EI)) must be <= "
                              f"{_format_bound(ALPHA123_MAX)}, got {a1 * a2 * a3:g} (alpha1="
                              f"{a1:g}, alpha2={a2:g}, alpha3={a3:g})")
        n = count("n", self.n, minimum=1, maximum=200)
        object.__setattr__(self, "alpha1", a1)
        object.__setattr__(self, "alpha2", a2)
        object.__setattr__(self, "alpha3", a3)
        object.__setattr__(self, "n", n)
        if not isinstance(self.rigid, bool):
            raise ConfigError(f"rigid must be True or False, got {self.rigid!r}")
        choice("normalization", self.normalization, _NORMALIZATIONS)
        choice("antisymmetric", self.antisymmetric, _ANTISYM)
        object.__setattr__(self, "_cache", self._search())
        if self.rigid:
            self._complete_rigid()
        modes = self._modes()
        rig = sorted((m for m in modes if m.kind == "rigid"),
                     key=lambda m: (m.omega, not m.symmetric)) if self.rigid else []
        el = sorted((m for m in modes if m.kind == "elastic"), key=lambda m: m.omega)[:n]
        sel = rig + el
        L = max(m.levels for m in sel)
        omega = np.array([m.omega for m in sel])
        sym = np.array([m.symmetric for m in sel])
        nodes = np.stack([self._resample(m, L) for m in sel])
        nodes = self._normalize(omega, sym, nodes, L)
        for name, val in (("omega", omega), ("symmetric", sym),
                          ("is_rigid", np.array([m.kind == "rigid" for m in sel])),
                          ("rigid_share", np.array([m.share for m in sel])), ("_nodes", nodes)):
            val.setflags(write=False)
            object.__setattr__(self, name, val)
        object.__setattr__(self, "_levels", L)

    # ------------------------------------------------------------------ solving
    @property
    def _groups(self) -> tuple[float, float, float]:
        return self.alpha1, self.alpha2, self.alpha3

    def _modes(self) -> list[_Mode]:
        modes = self._cache["modes"]
        assert isinstance(modes, list)
        return modes

    def _mode(self, omega: float, symmetric: bool, L: int) -> _Mode:
        """Shape and rigid share of the root ``omega`` of one family."""
        if symmetric and self.alpha3 > 0.0 and omega == math.sqrt(self.alpha3):
            return _translation(omega)
        fam = "sym" if symmetric else "anti"
        L = max(L, grid_levels(omega, *self._groups))
        nodes = mode_nodes(omega, fam, L, *self._groups)
        share = rigid_body_share(omega, symmetric, nodes, L, *self._groups)
        return _Mode(omega, symmetric, share, nodes, L)

    def _search(self) -> dict[str, object]:
        """Roots of both families, classified in ascending order until ``n`` are elastic.

        At most one mode per family is rigid-like (the shares of a family's modes sum
        to 1), so the ``n`` lowest elastic modes are among the first ``n + 1`` roots of
        each family (``n`` after the zero root on a free beam).  All roots up to the
        ``n``-th elastic one are kept, whatever their kind.
        """
        a3, n = self.alpha3, self.n
        free = a3 == 0.0
        ks = np.arange(2, n + 2) if free else np.arange(1, n + 2)
        roots = {fam: family_roots(fam, ks, *self._groups) for fam in ("sym", "anti")}
        if not free:  # W = 1 solves the BVP at sqrt(alpha3) exactly
            t = math.sqrt(a3)
            j = int(np.argmin(np.abs(roots["sym"] - t)))
            if abs(roots["sym"][j] - t) <= 1e-11 * t:
                roots["sym"][j] = t
        cands = sorted(((float(w), fam == "sym") for fam in roots for w in roots[fam]),
                       key=lambda c: (c[0], not c[1]))
        L = grid_levels(cands[-1][0], *self._groups)
        modes: list[_Mode] = [_translation(0.0), _free_rotation()] if free else []
        n_el, walked = 0, 0
        for w, sym in cands:
            if n_el == n:
                break
            md = self._mode(w, sym, L)
            modes.append(md)
            walked += 1
            n_el += md.kind == "elastic"
        if n_el < n:  # pragma: no cover - impossible by the argument above
            raise SolverError(f"found {n_el} of {n} elastic modes", status="scan_exhausted")
        log.debug("modes alpha=(%g, %g, %g): %d roots kept, %d elastic", *self._groups,
                  len(modes), n_el)
        return {"modes": modes, "rest": cands[walked:], "anti_last": float(roots["anti"][-1]),
                "anti_k": int(ks[-1]), "complete": free}

    def _complete_rigid(self) -> None:
        """Add the rigid-like modes above the ``n``-th elastic one (once)."""
        if self._cache["complete"]:
            return
        modes = self._modes()
        if not any(m.symmetric and m.kind == "rigid" for m in modes):
            modes.append(_translation(math.sqrt(self.alpha3)))
        if not any(not m.symmetric and m.kind == "rigid" for m in modes):
            rot = self._find_rotation()
            if rot is not None:
                modes.append(rot)
        self._cache["complete"] = True

    def _find_rotation(self) -> _Mode | None:
        """The antisymmetric mode with rigid share > 1/2 above the searched roots, if any.

        Write the normalised rotation ``r = (x - 1/2, 1)`` in the mass-orthonormal
        antisymmetric modes, ``r = sum c_k u_k``.  Then ``sum c_k^2 = 1``,
        ``sum c_k^2 lam_k = R = alpha3 alpha2 / (alpha2 + 12)`` (its Rayleigh quotient)
        and ``sum c_k^2 (lam_k - R)^2 = sigma^2 = R (alpha3 - R)`` (its operator image
        is ``(alpha3 (x - 1/2), 0)``).  A share ``c_k^2 > 1/2`` therefore needs
        ``(lam_k - R)^2 < 2 sigma^2`` and ``lam_k < 2 R``: only that window is searched.
        """
        a2, a3 = self.alpha2, self.alpha3
        R = a3 * a2 / (a2 + 12.0)
        sig = math.sqrt(R * (a3 - R))
        w_lo = math.sqrt(max(R - math.sqrt(2.0) * sig, 0.0))
        w_hi = math.sqrt(min(R + math.sqrt(2.0) * sig, 2.0 * R))
        rest = self._cache["rest"]
        assert isinstance(rest, list)
        for w, sym in rest:
            if not sym and w_lo < w < w_hi:
                md = self._mode(w, False, 0)
                if md.kind == "rigid":
                    return md
        last = self._cache["anti_last"]
        k_last = self._cache["anti_k"]
        assert isinstance(last, float) and isinstance(k_last, int)
        if w_hi <= last:
            return None
        a = w_lo if w_lo > last else 0.0  # never a bracket end on a known root
        c_a, c_b = (int(v) for v in family_count(np.array([a, w_hi]), "anti",
                                                  *self._groups)[0])
        k_first = max(c_a + 1, k_last + 1)
        if c_b < k_first:
            return None
        if c_b - k_first + 1 > _MAX_WINDOW_ROOTS:  # pragma: no cover - not within range
            raise SolverError(f"{c_b - k_first + 1} antisymmetric roots between omega = "
                              f"{a:g} and {w_hi:g}: too many to classify",
                              status="scan_exhausted")
        ws = family_roots("anti", np.arange(k_first, c_b + 1), *self._groups,
                          bracket=(a, w_hi))
        for w in ws:
            md = self._mode(float(w), False, 0)
            if md.kind == "rigid":
                return md
        return None

    def spectrum(self) -> ModalSpectrum:
        """Every root up to the ``n``-th elastic one, and the rigid-like ones above it.

        Classification rule: a mode is rigid-like when its rigid-body share (the
        fraction of its kinetic norm ``int W^2 + Psi^2/alpha2 dx`` in the span of the
        translation ``W = 1`` and the rotation ``W = x - 1/2``, ``Psi = 1``) exceeds
        :data:`RIGID_SHARE_THRESHOLD` = 1/2, elastic otherwise.  The shares of one
        symmetry family sum to 1, so at most one mode per family is rigid-like: the
        translation (always, share 1: ``W = 1`` is exact at ``sqrt(alpha3)``) and at
        most one rotation-like mode.  Elastic modes may lie below the rigid-like ones
        on stiff springs.

        Returns
        -------
        ModalSpectrum
            Ascending ``omega`` with ``symmetric``, ``rigid_share`` and ``kind``.  All
            roots of both families in ``[0, omega_n]`` are listed, ``omega_n`` the
            ``n``-th elastic frequency (``self.elastic()[-1]``), followed by any
            rigid-like root above ``omega_n`` (roots between ``omega_n`` and such a
            root are not listed).

        Examples
        --------
        >>> sp = ModalBasis(alpha1=0.1, alpha2=1000.0, alpha3=200.0, n=1).spectrum()
        >>> [round(float(w), 4) for w in sp.omega], sp.kind
        ([13.9337, 14.0068, 14.1421], ('elastic', 'rigid', 'rigid'))
        """
        self._complete_rigid()
        modes = sorted(self._modes(), key=lambda m: (m.omega, not m.symmetric))
        out = ModalSpectrum(omega=np.array([m.omega for m in modes]),
                            symmetric=np.array([m.symmetric for m in modes], dtype=bool),
                            rigid_share=np.array([m.share for m in modes]),
                            kind=tuple(m.kind for m in modes))
        for arr in (out.omega, out.symmetric, out.rigid_share):
            arr.setflags(write=False)
        return out

    def _resample(self, mode: _Mode, L: int) -> NDArray[np.float64]:
        """A mode's nodal states on the grid of ``2^L`` elements (``L >= mode.levels``)."""
        if mode.levels == L:
            return mode.nodes
        xr = np.linspace(0.0, 0.5, 2**L + 1)
        return half_states(np.array([mode.omega]), mode.nodes[None], mode.levels, xr,
                           *self._groups)[0]

    def _raw_state(self, omega: NDArray[np.float64], sym: NDArray[np.bool_],
                   nodes: NDArray[np.float64], L: int,
                   x: NDArray[np.float64]) -> NDArray[np.float64]:
        """States (W, W', Psi, Psi') of each mode at x: shape (modes, len(x), 4).

        ``x > 1/2`` is mapped to ``1 - x`` by the family's parity: symmetric modes
        have ``W``, ``Psi'`` even and ``W'``, ``Psi`` odd about 1/2, antisymmetric ones
        the opposite.
        """
        y = half_states(omega, nodes, L, np.minimum(x, 1.0 - x), *self._groups)
        out = np.empty_like(y)
        out[..., 0] = y[..., 0]
        out[..., 1] = y[..., 1] + y[..., 3] / (self.alpha1 * self.alpha2)
        out[..., 2] = y[..., 1]
        out[..., 3] = y[..., 2]
        parity = np.where(sym[:, None], [1.0, -1.0, -1.0, 1.0], [-1.0, 1.0, 1.0, -1.0])
        mirror = (x > 0.5)[None, :, None]
        return np.asarray(np.where(mirror, out * parity[:, None, :], out))

    def _normalize(self, omega: NDArray[np.float64], sym: NDArray[np.bool_],
                   nodes: NDArray[np.float64], L: int) -> NDArray[np.float64]:
        probe = np.array([0.5, 1.0])
        st = self._raw_state(omega, sym, nodes, L, probe)
        grid = np.linspace(0.0, 1.0, 2001)
        need_grid = self.normalization != "midpoint" or self.antisymmetric == "max"
        dense = self._raw_state(omega, sym, nodes, L, grid) if need_grid else None
        scale = np.ones(len(omega))
        for i in range(len(omega)):
            sign_ref = st[i, 0, 0] if sym[i] else st[i, 1, 0]  # W(1/2) or W(1)
            sgn = 1.0 if sign_ref >= 0 else -1.0
            if self.normalization == "midpoint":
                if sym[i]:
                    s = abs(st[i, 0, 0])
                elif self.antisymmetric == "end":
                    s = abs(st[i, 1, 0])
                elif self.antisymmetric == "psi_mid":
                    s = abs(st[i, 0, 2])  # sign still fixed by W(1) > 0
                else:
                    s = float(np.max(np.abs(dense[i, :, 0])))  # type: ignore[index]
            elif self.normalization == "max":
                s = float(np.max(np.abs(dense[i, :, 0])))  # type: ignore[index]
            else:
                w = dense[i, :, 0]  # type: ignore[index]
                p = dense[i, :, 2]  # type: ignore[index]
                s = float(np.sqrt(np.trapezoid(w**2 + p**2 / self.alpha2, grid)))
            if not s > 1e-12:
                raise SolverError(f"mode {i + 1} cannot be normalised by rule "
                                  f"{self.normalization}/{self.antisymmetric}: "
                                  f"reference value {s:g}", status="degenerate_mode")
            scale[i] = sgn / s
        out = nodes * scale[:, None, None]
        if self.normalization == "mass":
            # trapezoid on 2001 points is only ~1e-7 accurate: finish with Gauss.
            from mbopt.beam.quadrature import gauss_legendre
            xq, wq = gauss_legendre(panels=16, order=16)
            stq = self._raw_state(omega, sym, out, L, xq)
            nrm = np.sqrt(np.einsum("q,iq->i", wq, stq[:, :, 0] ** 2
                                    + stq[:, :, 2] ** 2 / self.alpha2))
            out = out / nrm[:, None, None]
        return np.asarray(out)

    # ------------------------------------------------------------------ evaluation
    @property
    def size(self) -> int:
        """Number of basis functions (``n``, plus 2 with ``rigid``)."""
        return len(self.omega)

    def state(self, x: ArrayLike) -> NDArray[np.float64]:
        """Evaluate ``(W, W', Psi, Psi')`` of every mode.

        Parameters
        ----------
        x : array_like
            Positions in ``[0, 1]`` (scalars are accepted).

        Returns
        -------
        ndarray, shape (size, len(x), 4)
            Last axis: ``W, dW/dx, Psi, dPsi/dx``.
        """
        xa = np.atleast_1d(np.asarray(x, dtype=float))
        if xa.ndim != 1 or not np.all(np.isfinite(xa)) or xa.min() < -1e-12 \
                or xa.max() > 1 + 1e-12:
            raise ConfigError(f"positions must be finite and in [0, 1], got range "
                              f"[{np.nanmin(xa):g}, {np.nanmax(xa):g}]")
        return self._raw_state(self.omega, self.symmetric, self._nodes, self._levels, xa)

    def W(self, x: ArrayLike) -> NDArray[np.float64]:
        """Deflection shapes, shape ``(size, len(x))``.

        Parameters
        ----------
        x : array_like
            Positions in ``[0, 1]``.

        Returns
        -------
        ndarray
            ``W_i(x_j)``.
        """
        return self.state(x)[:, :, 0]

    def dW(self, x: ArrayLike) -> NDArray[np.float64]:
        """Slopes ``dW/dx``, shape ``(size, len(x))``.

        Parameters
        ----------
        x : array_like
            Positions in ``[0, 1]``.

        Returns
        -------
        ndarray
            ``W_i'(x_j)``.
        """
        return self.state(x)[:, :, 1]

    def Psi(self, x: ArrayLike) -> NDArray[np.float64]:
        """Rotation shapes, shape ``(size, len(x))``.

        Parameters
        ----------
        x : array_like
            Positions in ``[0, 1]``.

        Returns
        -------
        ndarray
            ``Psi_i(x_j)``.
        """
        return self.state(x)[:, :, 2]

    def dPsi(self, x: ArrayLike) -> NDArray[np.float64]:
        """Rotation derivatives ``dPsi/dx``, shape ``(size, len(x))``.

        Parameters
        ----------
        x : array_like
            Positions in ``[0, 1]``.

        Returns
        -------
        ndarray
            ``Psi_i'(x_j)``.
        """
        return self.state(x)[:, :, 3]

    def elastic(self) -> NDArray[np.float64]:
        """Frequencies of the elastic modes only, ascending.

        Returns
        -------
        ndarray
            ``omega`` without the rigid-body modes.
        """
        return np.asarray(self.omega[~self.is_rigid])


def natural_frequencies(alpha1: float, alpha2: float, alpha3: float = 0.0,
                        n: int = 7) -> NDArray[np.float64]:
    """First ``n`` elastic natural frequencies of the free-free Timoshenko beam.

    Parameters
    ----------
    alpha1, alpha2 : float
        Beam groups (chapter-4 convention).
    alpha3 : float
        Distributed spring stiffness (0: free beam).
    n : int
        Number of elastic frequencies.

    Returns
    -------
    ndarray
        Ascending nondimensional frequencies.

    Examples
    --------
    >>> [round(float(w), 4) for w in natural_frequencies(0.1, 1000.0, 0.5, n=3)]
    [2.1836, 5.0041, 8.3508]
    """
    return ModalBasis(alpha1=alpha1, alpha2=alpha2, alpha3=alpha3, n=n).elastic()


def axial_modes(x: ArrayLike, n: int) -> NDArray[np.float64]:
    """Free-free axial modes ``U_i(x) = cos(i pi x)``, ``i = 1..n`` (eq 3.21).

    Their frequencies are ``i pi / sqrt(alpha1)`` for eq 3.14.

    Parameters
    ----------
    x : array_like
        Positions in ``[0, 1]``.
    n : int
        Number of modes (>= 1).

    Returns
    -------
    ndarray, shape (n, len(x))
        Mode values, normalised to a maximum of 1.
    """
    n = count("n", n)
    xa = np.atleast_1d(np.asarray(x, dtype=float))
    i = np.arange(1, n + 1)[:, None]
    return np.asarray(np.cos(i * np.pi * xa[None, :]))
