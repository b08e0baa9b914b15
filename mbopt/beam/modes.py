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
grid in :mod:`mbopt.beam.shapes`, the accepted ranges of the groups in
:mod:`mbopt.beam.ranges`, the classification of the roots in
:mod:`mbopt.beam.spectrum`.  This module holds the basis built from them: the modes
selected, normalised and evaluated.

Each mode carries its rigid-body share: the fraction of its kinetic
(mass-weighted) norm that lies in the span of the two rigid-body motions
(translation ``W = 1``; rotation ``W = x - 1/2``, ``Psi = 1``).  A mode is
rigid-like when that share exceeds
:data:`mbopt.beam.spectrum.RIGID_SHARE_THRESHOLD` (1/2), elastic
otherwise; see ``docs/theory/modes.md`` for why.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import choice, count
from mbopt.beam.ranges import (
    ALPHA1_RANGE,
    ALPHA2_RANGE,
    ALPHA3_RANGE,
    ALPHA123_MAX,
    format_bound,
    in_range,
)
from mbopt.beam.shapes import half_states
from mbopt.beam.spectrum import ModalSpectrum, Mode, complete_rigid, search_roots
from mbopt.errors import ConfigError, SolverError

__all__ = ["ModalBasis", "axial_modes", "natural_frequencies"]

log = logging.getLogger(__name__)

Normalization = Literal["midpoint", "max", "mass"]
AntisymmetricRule = Literal["end", "psi_mid", "max"]
_NORMALIZATIONS: tuple[str, ...] = ("midpoint", "max", "mass")
_ANTISYM: tuple[str, ...] = ("end", "psi_mid", "max")


@dataclass(frozen=True)
class ModalBasis:
    """Free-free Timoshenko modes (optionally on springs ``alpha3``), ascending.

    Parameters
    ----------
    alpha1 : float
        ``kG/E``, in :data:`~mbopt.beam.ranges.ALPHA1_RANGE` = ``[1e-3, 10]``.
    alpha2 : float
        ``A l^2/I``, in :data:`~mbopt.beam.ranges.ALPHA2_RANGE` = ``[10, 1e9]``.
    alpha3 : float
        Stiffness of the distributed springs the beam rests on, in
        :data:`~mbopt.beam.ranges.ALPHA3_RANGE` = ``[0, 1e6]``; 0 gives the free beam of chapter 4,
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
        Each mode's rigid-body share (see :class:`~mbopt.beam.spectrum.ModalSpectrum`).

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
        a1 = in_range("alpha1", self.alpha1, ALPHA1_RANGE, zero_ok=False)
        a2 = in_range("alpha2", self.alpha2, ALPHA2_RANGE, zero_ok=False)
        a3 = in_range("alpha3", self.alpha3, ALPHA3_RANGE, zero_ok=True)
        if a1 * a2 * a3 > ALPHA123_MAX:
            raise ConfigError(f"alpha1*alpha2*alpha3 (= kappa l^4/(EI)) must be <= "
                              f"{format_bound(ALPHA123_MAX)}, got {a1 * a2 * a3:g} (alpha1="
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
        object.__setattr__(self, "_cache", search_roots(self._groups, n))
        if self.rigid:
            complete_rigid(self._cache, self._groups)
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

    def _modes(self) -> list[Mode]:
        modes = self._cache["modes"]
        assert isinstance(modes, list)
        return modes

    def spectrum(self) -> ModalSpectrum:
        """Every root up to the ``n``-th elastic one, and the rigid-like ones above it.

        Classification rule: a mode is rigid-like when its rigid-body share (the
        fraction of its kinetic norm ``int W^2 + Psi^2/alpha2 dx`` in the span of the
        translation ``W = 1`` and the rotation ``W = x - 1/2``, ``Psi = 1``) exceeds
        :data:`~mbopt.beam.spectrum.RIGID_SHARE_THRESHOLD` = 1/2, elastic otherwise.
        The shares of one symmetry family sum to 1, so at most one mode per family is
        rigid-like: the translation (always, share 1: ``W = 1`` is exact at
        ``sqrt(alpha3)``) and at most one rotation-like mode.  Elastic modes may lie
        below the rigid-like ones on stiff springs.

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
        complete_rigid(self._cache, self._groups)
        modes = sorted(self._modes(), key=lambda m: (m.omega, not m.symmetric))
        out = ModalSpectrum(omega=np.array([m.omega for m in modes]),
                            symmetric=np.array([m.symmetric for m in modes], dtype=bool),
                            rigid_share=np.array([m.share for m in modes]),
                            kind=tuple(m.kind for m in modes))
        for arr in (out.omega, out.symmetric, out.rigid_share):
            arr.setflags(write=False)
        return out

    def _resample(self, mode: Mode, L: int) -> NDArray[np.float64]:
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
