"""Free-free Timoshenko modes, optionally on distributed springs.

The spatial eigenproblem (thesis sections 3.2.1 and 4.5.1, plus the spring
``alpha3 w`` of eq 5.51b) is, on ``x in [0, 1]``::

    W'' + (omega^2 - alpha3) W - Psi' = 0
    Psi'' + alpha1 omega^2 Psi + alpha1 alpha2 (W' - Psi) = 0
    W'(x) - Psi(x) = 0,  Psi'(x) = 0   at x = 0 and x = 1   (free ends)

It is solved as a boundary-value problem.  With the bending moment
``M = Psi'`` and the shear force ``Q = alpha1 alpha2 (W' - Psi)`` the state
``y = (W, Psi, M, Q)`` obeys ``y' = A(omega) y``::

    W' = Psi + Q / (alpha1 alpha2)      Psi' = M
    M' = -alpha1 omega^2 Psi - Q         Q' = -alpha1 alpha2 (omega^2 - alpha3) W

(this scaling keeps ``A`` well conditioned in the Euler-Bernoulli limit
``alpha1 alpha2 -> infinity``, where the state ``(W, W', Psi, Psi')`` is not),
with transfer matrix ``expm(A x)``.  Free ends are ``M = Q = 0``, so the
admissible states at ``x = 0`` are ``(W0, Psi0, 0, 0)``.  The modes split into
those symmetric about ``x = 1/2`` (``Psi(1/2) = Q(1/2) = 0``) and antisymmetric
ones (``W(1/2) = M(1/2) = 0``); each family has its own 2x2 determinant, whose
sign changes are scanned on a fine grid and polished by vectorised bisection.  This
is valid for every omega, including ``omega^2 > alpha2`` where the thesis's
closed form (eq 3.13/4.11, which is wrong anyway: see docs/reproduction.md)
changes form.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import choice, count, nonnegative, positive
from mbopt.errors import SolverError

__all__ = ["ModalBasis", "axial_modes", "natural_frequencies", "transfer_matrix"]

log = logging.getLogger(__name__)

Normalization = Literal["midpoint", "max", "mass"]
AntisymmetricRule = Literal["end", "psi_mid", "max"]
_NORMALIZATIONS: tuple[str, ...] = ("midpoint", "max", "mass")
_ANTISYM: tuple[str, ...] = ("end", "psi_mid", "max")

# State y = (W, Psi, M, Q). Free-end states at x = 0: y0 = P @ (W0, Psi0)
_P0 = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
# Rows picking the symmetry conditions at x = 1/2
_ROWS = {
    "sym": np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]),
    "anti": np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]),
}


def _system_matrices(omega: NDArray[np.float64], alpha1: float, alpha2: float,
                     alpha3: float) -> NDArray[np.float64]:
    """Stack of first-order system matrices A(omega), shape (len(omega), 4, 4)."""
    om2 = np.asarray(omega, dtype=float) ** 2
    s = alpha1 * alpha2
    A = np.zeros((*om2.shape, 4, 4))
    A[..., 0, 1] = 1.0
    A[..., 0, 3] = 1.0 / s
    A[..., 1, 2] = 1.0
    A[..., 2, 1] = -alpha1 * om2
    A[..., 2, 3] = -1.0
    A[..., 3, 0] = -s * (om2 - alpha3)
    return A


def _expm_batch(A: NDArray[np.float64]) -> NDArray[np.float64]:
    """Matrix exponential of a stack of small matrices, vectorised.

    Scaling and squaring with a degree-16 Taylor polynomial: after scaling,
    ``||A / 2^s||_inf <= 1/2``, where the truncation error is below
    ``0.5^17 / 17! < 1e-19`` relative.  Checked against ``scipy.linalg.expm``
    in the tests.
    """
    A = np.asarray(A, dtype=float)
    norm = np.abs(A).sum(axis=-1).max(axis=-1)
    s = np.maximum(0, np.ceil(np.log2(np.maximum(norm, 1e-300) / 0.5))).astype(int)
    B = A / (2.0 ** s)[..., None, None]
    eye = np.broadcast_to(np.eye(A.shape[-1]), A.shape)
    T = eye.copy()
    for k in range(16, 0, -1):  # Horner: I + B/1 (I + B/2 (I + ...))
        T = eye + (B @ T) / k
    smax = int(s.max()) if s.size else 0
    for j in range(smax):
        sq = T @ T
        todo = (s > j)[..., None, None]
        T = np.where(todo, sq, T)
    return T


def transfer_matrix(omega: float, x: float, *, alpha1: float, alpha2: float,
                    alpha3: float = 0.0) -> NDArray[np.float64]:
    """Transfer matrix ``expm(A(omega) x)`` of the state ``(W, Psi, M, Q)``.

    ``M = Psi'`` is the bending moment and ``Q = alpha1 alpha2 (W' - Psi)`` the
    shear force, both nondimensional (see the module docstring).

    Parameters
    ----------
    omega : float
        Nondimensional angular frequency.
    x : float
        Position along the beam.
    alpha1, alpha2, alpha3 : float
        Nondimensional groups (see :class:`mbopt.beam.Groups`).

    Returns
    -------
    ndarray, shape (4, 4)
        The transfer matrix.
    """
    A = _system_matrices(np.array([omega]), alpha1, alpha2, alpha3)[0]
    return np.asarray(_expm_batch(A * x))


def _family_det(omega: NDArray[np.float64], family: str, alpha1: float, alpha2: float,
                alpha3: float) -> NDArray[np.float64]:
    T = _expm_batch(_system_matrices(omega, alpha1, alpha2, alpha3) * 0.5)
    Mf = _ROWS[family] @ T @ _P0
    return np.asarray(Mf[..., 0, 0] * Mf[..., 1, 1] - Mf[..., 0, 1] * Mf[..., 1, 0])


def _bisect(lo: NDArray[np.float64], hi: NDArray[np.float64], family: str, alpha1: float,
            alpha2: float, alpha3: float) -> NDArray[np.float64]:
    """Vectorised bisection of all sign-change brackets at once, to ~1 ulp."""
    flo = np.sign(_family_det(lo, family, alpha1, alpha2, alpha3))
    for _ in range(64):
        mid = 0.5 * (lo + hi)
        fm = np.sign(_family_det(mid, family, alpha1, alpha2, alpha3))
        left = fm == flo
        lo = np.where(left, mid, lo)
        hi = np.where(left, hi, mid)
        if np.all(hi - lo <= 2 * np.finfo(float).eps * np.maximum(np.abs(hi), 1.0)):
            break
    return 0.5 * (lo + hi)


def _family_roots(family: str, count_needed: int, alpha1: float, alpha2: float,
                  alpha3: float, start: float, step: float) -> list[float]:
    """First ``count_needed`` roots omega > start of one symmetry family."""
    lows: list[float] = []
    highs: list[float] = []
    lo = start
    chunk = 400
    while len(lows) < count_needed:
        grid = np.asarray(lo + step * np.arange(chunk + 1), dtype=np.float64)
        d = _family_det(grid, family, alpha1, alpha2, alpha3)
        idx = np.nonzero(np.sign(d[:-1]) * np.sign(d[1:]) < 0)[0]
        lows.extend(grid[idx].tolist())
        highs.extend(grid[idx + 1].tolist())
        lo = float(grid[-1])
        if lo > 1e5:  # pragma: no cover - guards against a non-terminating scan
            raise SolverError(f"mode search passed omega = {lo:g} with only {len(lows)} "
                              f"of {count_needed} {family} roots", status="scan_exhausted")
    r = _bisect(np.array(lows[:count_needed]), np.array(highs[:count_needed]), family,
                alpha1, alpha2, alpha3)
    return [float(v) for v in r]


def _null_vector(omega: float, family: str, alpha1: float, alpha2: float,
                 alpha3: float) -> NDArray[np.float64]:
    T = _expm_batch(_system_matrices(np.array([omega]), alpha1, alpha2, alpha3)[0] * 0.5)
    Mf = _ROWS[family] @ T @ _P0
    return np.asarray(np.linalg.svd(Mf)[2][-1])


@dataclass(frozen=True)
class ModalBasis:
    """Free-free Timoshenko modes (optionally on springs ``alpha3``), ascending.

    Parameters
    ----------
    alpha1 : float
        ``kG/E`` (> 0).
    alpha2 : float
        ``A l^2/I`` (> 0).
    alpha3 : float
        Stiffness of the distributed springs the beam rests on (>= 0);
        0 gives the free beam of chapter 4, 0.5 and 20 the bases of chapter 5.
    n : int
        Number of elastic modes (>= 1).
    rigid : bool
        Prepend the two rigid-body modes (translation, rotation). The thesis's
        basis leaves them out, so the default is ``False``.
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
        Natural frequencies, ascending (rigid ones first when ``rigid``).
    symmetric : ndarray of bool
        Whether each mode's ``W`` is even about ``x = 1/2``.
    is_rigid : ndarray of bool
        Whether each mode is a rigid-body mode.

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
    _init: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        a1 = positive("alpha1", self.alpha1)
        a2 = positive("alpha2", self.alpha2)
        a3 = nonnegative("alpha3", self.alpha3)
        n = count("n", self.n, minimum=1, maximum=200)
        object.__setattr__(self, "alpha1", a1)
        object.__setattr__(self, "alpha2", a2)
        object.__setattr__(self, "alpha3", a3)
        object.__setattr__(self, "n", n)
        if not isinstance(self.rigid, bool):
            from mbopt.errors import ConfigError
            raise ConfigError(f"rigid must be True or False, got {self.rigid!r}")
        choice("normalization", self.normalization, _NORMALIZATIONS)
        choice("antisymmetric", self.antisymmetric, _ANTISYM)
        omega, sym, rig, init = self._solve()
        for name, val in (("omega", omega), ("symmetric", sym), ("is_rigid", rig),
                          ("_init", init)):
            val.setflags(write=False)
            object.__setattr__(self, name, val)

    # ------------------------------------------------------------------ solving
    def _solve(self) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_],
                              NDArray[np.float64]]:
        a1, a2, a3 = self.alpha1, self.alpha2, self.alpha3
        free_rigid = a3 < 1e-14
        # rigid-body modes: at omega = 0 on a free beam, else the lowest root of
        # each family (they tend to 0 with alpha3).
        # Euler-Bernoulli estimate of the first elastic frequency sets the scale
        # of the scan, so very flexible beams are not stepped over.
        w_est = min(2.0, 22.37 / np.sqrt(a1 * a2), np.pi / np.sqrt(1.0 + a1))
        step = 0.01 * w_est
        start = 0.02 * w_est if free_rigid else min(0.02 * w_est, 0.01 * np.sqrt(a3))
        extra = 0 if free_rigid else 1
        cand: list[tuple[float, str, bool]] = []
        # n elastic modes are among the first n of each family.
        for fam in ("sym", "anti"):
            roots = _family_roots(fam, self.n + extra, a1, a2, a3, start, step)
            for j, r in enumerate(roots):
                cand.append((r, fam, extra == 1 and j == 0))
        rigid = [c for c in cand if c[2]]
        elastic = sorted((c for c in cand if not c[2]), key=lambda c: c[0])[: self.n]
        modes: list[tuple[float, str, bool]] = []
        inits: list[NDArray[np.float64]] = []
        if self.rigid:
            if free_rigid:
                modes += [(0.0, "sym", True), (0.0, "anti", True)]
                inits += [np.array([1.0, 0.0]), np.array([-0.5, 1.0])]
            else:
                for c in sorted(rigid, key=lambda c: c[0]):
                    modes.append(c)
                    inits.append(_null_vector(c[0], c[1], a1, a2, a3))
        for c in elastic:
            modes.append(c)
            inits.append(_null_vector(c[0], c[1], a1, a2, a3))
        omega = np.array([m[0] for m in modes])
        sym = np.array([m[1] == "sym" for m in modes])
        rig = np.array([m[2] for m in modes])
        init = np.array(inits)
        init = self._normalize(omega, sym, init)
        return omega, sym, rig, init

    def _raw_state(self, omega: NDArray[np.float64], init: NDArray[np.float64],
                   x: NDArray[np.float64]) -> NDArray[np.float64]:
        """States (W, W', Psi, Psi') of each mode at x: shape (modes, len(x), 4)."""
        A = _system_matrices(omega, self.alpha1, self.alpha2, self.alpha3)
        y0 = init @ _P0.T  # (modes, 4)
        T = _expm_batch(A[:, None, :, :] * x[None, :, None, None])
        y = np.einsum("imjk,ik->imj", T, y0)  # (W, Psi, M, Q)
        out = np.empty_like(y)
        out[..., 0] = y[..., 0]
        out[..., 1] = y[..., 1] + y[..., 3] / (self.alpha1 * self.alpha2)
        out[..., 2] = y[..., 1]
        out[..., 3] = y[..., 2]
        return out

    def _normalize(self, omega: NDArray[np.float64], sym: NDArray[np.bool_],
                   init: NDArray[np.float64]) -> NDArray[np.float64]:
        probe = np.array([0.5, 1.0])
        st = self._raw_state(omega, init, probe)
        grid = np.linspace(0.0, 1.0, 2001)
        need_grid = self.normalization != "midpoint" or self.antisymmetric == "max"
        dense = self._raw_state(omega, init, grid) if need_grid else None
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
                    s = abs(st[i, 0, 2])
                    sgn = sgn  # sign still fixed by W(1) > 0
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
        out = init * scale[:, None]
        if self.normalization == "mass":
            # trapezoid on 2001 points is only ~1e-7 accurate: finish with Gauss.
            from mbopt.beam.quadrature import gauss_legendre
            xq, wq = gauss_legendre(panels=16, order=16)
            stq = self._raw_state(omega, out, xq)
            nrm = np.sqrt(np.einsum("q,iq->i", wq, stq[:, :, 0] ** 2
                                    + stq[:, :, 2] ** 2 / self.alpha2))
            out = out / nrm[:, None]
        return out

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
            from mbopt.errors import ConfigError
            raise ConfigError(f"positions must be finite and in [0, 1], got range "
                              f"[{np.nanmin(xa):g}, {np.nanmax(xa):g}]")
        return self._raw_state(self.omega, self._init, xa)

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
