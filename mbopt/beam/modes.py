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
with transfer matrix ``expm(A x)``.  The modes split into those symmetric about
``x = 1/2`` (``Psi(1/2) = Q(1/2) = 0``) and antisymmetric ones
(``W(1/2) = M(1/2) = 0``), so each family is a problem on the half beam
``[0, 1/2]``.

Roots are bracketed by counting, not by sign changes: the half beam is cut into
``2^L`` equal elements whose exact dynamic stiffness follows from the transfer
matrix, and the Wittrick-Williams theorem gives the number of natural
frequencies below any ``omega`` as the number of negative eigenvalues of the
assembled dynamic stiffness (the elements are short enough that none has a
clamped-end frequency below ``omega``).  Bisection on that count isolates every
root, however close two roots are; isolated roots are then polished by a
safeguarded regula falsi on the half-beam determinant where it is well
conditioned, on the signed determinant of the dynamic stiffness elsewhere.  Every
loop has a fixed bound.  Mode shapes are the null vectors of the assembled dynamic stiffness
(nodal values, no shooting across the beam), so they stay accurate when the
evanescent solutions grow by many orders of magnitude over the beam (stiff
springs, slender beams).

Each mode carries its rigid-body share: the fraction of its kinetic
(mass-weighted) norm that lies in the span of the two rigid-body motions
(translation ``W = 1``; rotation ``W = x - 1/2``, ``Psi = 1``).  A mode is
rigid-like when that share exceeds :data:`RIGID_SHARE_THRESHOLD` (1/2), elastic
otherwise; see ``docs/theory/modes.md`` for why.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import choice, count, real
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

# State y = (W, Psi, M, Q). Free-end states at x = 0: y0 = P @ (W0, Psi0)
_P0 = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
# Rows picking the symmetry conditions at x = 1/2
_ROWS = {
    "sym": np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]),
    "anti": np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]),
}
# (W, Psi, M, Q) -> (W, Psi, Q, M): displacements d = (W, Psi) and their
# conjugate end forces F = (Q, M)
_DF = [0, 1, 3, 2]
# Dof of the node at x = 1/2 removed by the symmetry condition: Psi (sym), W (anti)
_BC_DOF = {"sym": 1, "anti": 0}

_EPS = float(np.finfo(float).eps)
_MAX_LEVELS = 20  # at most 2^20 elements on the half beam (never reached in range)
_MAX_DOUBLINGS = 80  # upper-bracket search: omega doubles at most this often
_MAX_BISECTIONS = 200  # per phase; 52 halvings + 7 log-steps reach 1 ulp from any bracket
_MAX_WINDOW_ROOTS = 4096  # rotation-like search: roots examined at most
_DET_LOG_GROWTH = 9.0  # half-beam determinant used only where growth <= e^9 ~ 8e3
_ELEMENT_LAMBDA_H = 4.0  # element length: |lambda| h <= 4 (growth e^4 inside an element)
_SHARE_GAUSS = 16  # Gauss points per element for the rigid share (exact to ~1e-16)
_GAUSS_T, _GAUSS_W = np.polynomial.legendre.leggauss(_SHARE_GAUSS)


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
    """Half-beam characteristic determinant of one family (continuous in omega)."""
    T = _expm_batch(_system_matrices(omega, alpha1, alpha2, alpha3) * 0.5)
    Mf = _ROWS[family] @ T @ _P0
    return np.asarray(Mf[..., 0, 0] * Mf[..., 1, 1] - Mf[..., 0, 1] * Mf[..., 1, 0])


# ---------------------------------------------------------------------- counting


def _lambda_bound(omega: ArrayLike, alpha1: float, alpha2: float,
                  alpha3: float) -> NDArray[np.float64]:
    """Upper bound on ``|lambda|`` over the eigenvalues ``lambda`` of ``A(omega)``.

    They solve ``lambda^4 + b lambda^2 + c = 0`` with ``b = omega^2 - alpha3 +
    alpha1 omega^2`` and ``c = alpha1 (omega^2 - alpha3)(omega^2 - alpha2)``, and
    every root of that quadratic in ``lambda^2`` has modulus ``<= |b| + sqrt|c|``.
    The solutions grow at most like ``exp(bound * x)``.
    """
    o2 = np.asarray(omega, dtype=float) ** 2
    big = np.maximum(o2, alpha3)
    return np.asarray(np.sqrt(big + alpha1 * o2 + np.sqrt(big * alpha1 * np.maximum(o2, alpha2))))


def _levels(omega_max: float, alpha1: float, alpha2: float, alpha3: float) -> int:
    """Number of halvings ``L`` of ``[0, 1/2]`` so that elements of length ``h = 2^-(L+1)``
    have no clamped-end natural frequency below ``omega_max`` and ``|lambda| h <= 4``.

    Clamped element (``w = psi = 0`` at both ends): by Poincare's inequality
    ``int f^2 <= (h/pi)^2 int f'^2`` for ``w`` and ``psi``, and
    ``w'^2 <= 2 (w' - psi)^2 + 2 psi^2``, the kinetic norm
    ``m = int s w^2 + alpha1 psi^2`` is at most ``max(2u, u (alpha1 + 2 s u))`` times the
    energy ``a = int s (w' - psi)^2 + psi'^2 (+ s alpha3 w^2)``, with ``u = (h/pi)^2``
    and ``s = alpha1 alpha2``.  So every clamped frequency squared is at least
    ``1 / max(2u, u (alpha1 + 2 s u))``; ``u`` is taken 10 % below the limit.
    """
    om2 = max(float(omega_max), 1e-300) ** 2
    s = alpha1 * alpha2
    u1 = 1.0 / (2.0 * om2)
    u2 = 2.0 / (om2 * (alpha1 + math.sqrt(alpha1 * alpha1 + 8.0 * s / om2)))
    h_clamped = math.pi * math.sqrt(0.9 * min(u1, u2))
    h_growth = _ELEMENT_LAMBDA_H / float(_lambda_bound(omega_max, alpha1, alpha2, alpha3))
    h = min(h_clamped, h_growth, 0.125)
    L = max(0, math.ceil(math.log2(0.5 / h)))
    if L > _MAX_LEVELS:  # pragma: no cover - impossible inside the accepted ranges
        raise SolverError(f"mode search at omega = {omega_max:g} needs 2^{L} elements",
                          status="scan_exhausted")
    return L


def _inv2(S: NDArray[np.float64]) -> NDArray[np.float64]:
    det = S[..., 0, 0] * S[..., 1, 1] - S[..., 0, 1] * S[..., 1, 0]
    out = np.empty_like(S)
    out[..., 0, 0] = S[..., 1, 1]
    out[..., 1, 1] = S[..., 0, 0]
    out[..., 0, 1] = -S[..., 0, 1]
    out[..., 1, 0] = -S[..., 1, 0]
    return np.asarray(out / det[..., None, None])


def _negatives2(S: NDArray[np.float64]) -> NDArray[np.int64]:
    """Number of negative eigenvalues of each symmetric 2x2 matrix."""
    det = S[..., 0, 0] * S[..., 1, 1] - S[..., 0, 1] * S[..., 1, 0]
    tr = S[..., 0, 0] + S[..., 1, 1]
    return np.where(det < 0, 1, np.where(tr < 0, 2, 0)).astype(np.int64)


def _sym(S: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.asarray(0.5 * (S + np.swapaxes(S, -1, -2)))


def _element_stiffness(omega: NDArray[np.float64], h: float, alpha1: float, alpha2: float,
                       alpha3: float) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                               NDArray[np.float64]]:
    """Exact dynamic stiffness of an element of length ``h``: blocks ``K00, K01, K11``.

    End displacements ``d = (W, Psi)``, end forces ``F = (Q, M)``.  From
    ``[d1; F1] = T [d0; F0]``: ``F0 = T_dF^-1 (d1 - T_dd d0)``; the nodal forces
    (the gradient of ``a - omega^2 m``) are ``-F0`` and ``F1``.  ``K10 = K01^T``.
    """
    T = _expm_batch(_system_matrices(omega, alpha1, alpha2, alpha3) * h)
    T = T[..., _DF, :][..., :, _DF]
    Tdd, TdF, TFd, TFF = T[..., :2, :2], T[..., :2, 2:], T[..., 2:, :2], T[..., 2:, 2:]
    iF = _inv2(TdF)
    K00 = iF @ Tdd
    K11 = TFF @ iF
    K10 = TFd - TFF @ iF @ Tdd
    K01 = 0.5 * (-iF + np.swapaxes(K10, -1, -2))
    return _sym(K00), np.asarray(K01), _sym(K11)


def _family_count(omega: NDArray[np.float64], family: str, alpha1: float, alpha2: float,
                  alpha3: float, levels: int | None = None
                  ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Number of natural frequencies of one family strictly below each ``omega``.

    Wittrick-Williams: ``J = J0 + s{K}``, with ``s{K}`` the number of negative
    eigenvalues of the half beam's assembled dynamic stiffness ``K`` (free at 0, the
    family's condition at 1/2) and ``J0`` the clamped-element count.  The base
    elements have ``J0 = 0`` (:func:`_levels`; ``levels`` may only be larger than
    what it asks for ``max(omega)``); the assembly is done by ``L`` doublings, each
    condensing the shared node of two equal segments, whose clamped count is
    ``J0(2 seg) = 2 J0(seg) + s{K_mid}`` (Haynsworth inertia).

    Also returns ``log |det K|``, from the same condensation (``det K`` is the product
    of the condensed ``det K_mid``, each to the power of its number of copies, and of
    the last 3x3 determinant).  For a fixed ``levels``, ``(-1)^J |det K|`` is analytic
    in ``omega`` and vanishes exactly at the family's natural frequencies.
    """
    om = np.atleast_1d(np.asarray(omega, dtype=float))
    L = _levels(float(om.max()), alpha1, alpha2, alpha3) if levels is None else levels
    K00, K01, K11 = _element_stiffness(om, 0.5 / 2**L, alpha1, alpha2, alpha3)
    J0 = np.zeros(om.shape, dtype=np.int64)
    logdet = np.zeros(om.shape)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for level in range(L):
            Km = K11 + K00
            J0 = 2 * J0 + _negatives2(Km)
            logdet += 2.0 ** (L - 1 - level) * np.log(np.abs(
                Km[..., 0, 0] * Km[..., 1, 1] - Km[..., 0, 1] * Km[..., 1, 0]))
            iKm = _inv2(Km)
            K10 = np.swapaxes(K01, -1, -2)
            K00, K01, K11 = (_sym(K00 - K01 @ iKm @ K10), -K01 @ iKm @ K01,
                             _sym(K11 - K10 @ iKm @ K01))
        keep = [0, 1, 2] if family == "sym" else [0, 1, 3]  # drop Psi(1/2) or W(1/2)
        K = np.concatenate([np.concatenate([K00, K01], axis=-1),
                            np.concatenate([np.swapaxes(K01, -1, -2), K11], axis=-1)],
                           axis=-2)
        K3 = K[..., keep, :][..., :, keep]
        good = np.all(np.isfinite(K3), axis=(-1, -2))
        ev = np.linalg.eigvalsh(np.where(good[..., None, None], K3, 0.0))
        logdet += np.log(np.abs(ev)).sum(axis=-1)
    neg = (ev < 0).sum(axis=-1)
    return np.asarray(J0 + neg, dtype=np.int64), np.where(good, logdet, np.nan)


# ---------------------------------------------------------------------- roots


def _converged(lo: NDArray[np.float64], hi: NDArray[np.float64]) -> NDArray[np.bool_]:
    return np.asarray(hi - lo <= 2.0 * _EPS * hi)


def _split(lo: NDArray[np.float64], hi: NDArray[np.float64]) -> NDArray[np.float64]:
    """Bisection point: geometric while ``0 < 4 lo < hi``, so that a root at any scale
    (rigid roots of very soft springs) is reached in a few steps; arithmetic otherwise."""
    with np.errstate(invalid="ignore"):
        return np.asarray(np.where((lo > 0.0) & (hi > 4.0 * lo), np.sqrt(lo * hi),
                                   0.5 * (lo + hi)))


def _count_bisect(lo: NDArray[np.float64], hi: NDArray[np.float64], clo: NDArray[np.int64],
                  chi: NDArray[np.int64], ks: NDArray[np.int64], family: str,
                  groups: tuple[float, float, float], until_isolated: bool) -> None:
    """Bisect every bracket on the count, in place: root ``k`` stays in ``(lo, hi]`` with
    ``clo < k <= chi``.  Stops when each bracket isolates its root (``until_isolated``:
    ``clo = k - 1``, ``chi = k``) or is one ulp wide."""
    for _ in range(_MAX_BISECTIONS):
        done = _converged(lo, hi)
        if until_isolated:
            done |= (clo == ks - 1) & (chi == ks)
        act = np.nonzero(~done)[0]
        if act.size == 0:
            return
        mid = 0.5 * (lo[act] + hi[act])
        c, _ = _family_count(mid, family, *groups)
        up = c >= ks[act]
        hi[act[up]], chi[act[up]] = mid[up], c[up]
        lo[act[~up]], clo[act[~up]] = mid[~up], c[~up]
    raise SolverError(f"{family} root bisection did not converge in {_MAX_BISECTIONS} "
                      "steps", status="not_converged")  # pragma: no cover


Signed = Callable[[NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64]]]


def _illinois(lo: NDArray[np.float64], hi: NDArray[np.float64], f: Signed) -> NDArray[np.bool_]:
    """Refine isolating brackets in place with the Illinois (modified regula falsi) method.

    ``f(x)`` returns ``(sign, log|value|)`` of a function continuous on each bracket
    with a single simple zero inside.  Safeguards: a secant point is kept at least
    ``1.5 eps hi`` inside the bracket (so an endpoint that already is the root to an
    ulp closes the bracket on the next step); after such a clipped step that did not
    close the bracket, or after three steps in a row that did not halve it, the next
    step is a bisection (:func:`_split`).  So the bracket at least halves every four
    steps whatever ``f`` does, and for a smooth ``f`` the convergence is superlinear
    (order 1.44), to one ulp in about 8-15 steps.  Returns which brackets had a sign
    change and converged within ``_MAX_BISECTIONS`` steps; the others are left
    unchanged, for the caller to bisect on the count.
    """
    lo0, hi0 = lo.copy(), hi.copy()
    sa, la = f(lo)
    sb, lb = f(hi)
    ok = (sa * sb < 0) & np.isfinite(la) & np.isfinite(lb)
    last = np.zeros(lo.shape, dtype=np.int64)  # +1: lo moved last, -1: hi moved last
    ref = hi - lo  # width when the current streak of non-halving steps began
    streak = np.zeros(lo.shape, dtype=np.int64)
    force = np.zeros(lo.shape, dtype=bool)
    for _ in range(_MAX_BISECTIONS):
        act = np.nonzero(ok & ~_converged(lo, hi))[0]
        if act.size == 0:
            return np.asarray(ok)
        a, b = lo[act], hi[act]
        t = 1.0 / (1.0 + np.exp(np.clip(lb[act] - la[act], -700.0, 700.0)))
        x_sec = a + (b - a) * t
        pad = 1.5 * _EPS * b
        x = np.clip(x_sec, a + pad, b - pad)
        clipped = x != x_sec
        bis = force[act] | (streak[act] >= 3) | ~(x > a) | ~(x < b)
        x = np.where(bis, _split(a, b), x)
        sx, lx = f(x)
        exact = (sx == 0) | (lx == -np.inf)  # a NaN value makes the next step a bisection
        to_lo = (sx == sa[act]) & ~exact
        to_hi = ~to_lo & ~exact
        # Illinois: the endpoint kept twice in a row has its value halved
        lb[act] = np.where(to_lo & (last[act] == 1), lb[act] - math.log(2.0), lb[act])
        la[act] = np.where(to_hi & (last[act] == -1), la[act] - math.log(2.0), la[act])
        lo[act] = np.where(to_lo | exact, x, a)
        la[act] = np.where(to_lo, lx, la[act])
        hi[act] = np.where(to_hi | exact, x, b)
        lb[act] = np.where(to_hi, lx, lb[act])
        last[act] = np.where(to_lo, 1, np.where(to_hi, -1, 0))
        width = hi[act] - lo[act]
        halved = bis | (width <= 0.5 * ref[act])
        ref[act] = np.where(halved, width, ref[act])
        streak[act] = np.where(halved, 0, streak[act] + 1)
        force[act] = clipped & ~bis & ~_converged(lo[act], hi[act])
    bad = ~_converged(lo, hi)  # pragma: no cover - not observed
    lo[bad], hi[bad] = lo0[bad], hi0[bad]
    return np.asarray(ok & ~bad)


def _family_roots(family: str, ks: NDArray[np.int64], alpha1: float, alpha2: float,
                  alpha3: float, bracket: tuple[float, float] | None = None
                  ) -> NDArray[np.float64]:
    """Roots number ``ks`` (1-based, ascending) of one symmetry family.

    ``bracket = (a, b)``: the roots are known to lie in ``(a, b]``; otherwise the
    upper end is found by doubling from an Euler-Bernoulli-like estimate.

    1. Bisection on the count until each bracket holds exactly its root.
    2. Illinois refinement of each isolated root on the half-beam determinant where
       the half-beam solutions grow by at most ``e^9`` (exact at any scale of omega,
       also for the rigid-like roots of very soft springs), on the signed dynamic
       stiffness determinant ``(-1)^J |det K|`` elsewhere.
    3. Brackets without a sign change (or not converged) are bisected on the count
       to one ulp.
    """
    groups = (alpha1, alpha2, alpha3)
    ks = np.asarray(ks, dtype=np.int64)
    kmax = int(ks.max())
    if bracket is None:
        w_est = min(2.0, 22.37 / math.sqrt(alpha1 * alpha2), math.pi / math.sqrt(1.0 + alpha1))
        a, c_a = 0.0, 0
        # 15/7: no bisection point b m / 2^j is ever exactly sqrt(alpha3), the one root
        # that is a "round" number (the count is ambiguous at a root itself)
        b = 15.0 / 7.0 * max(math.sqrt(alpha3), w_est)
        for _ in range(_MAX_DOUBLINGS):
            c_b = int(_family_count(np.array([b]), family, *groups)[0][0])
            if c_b >= kmax:
                break
            b *= 2.0
        else:  # pragma: no cover - the count grows at least like omega / pi
            raise SolverError(f"mode search passed omega = {b:g} with only {c_b} of {kmax} "
                              f"{family} roots", status="scan_exhausted")
    else:
        a, b = bracket
        c_a, c_b = (int(v) for v in _family_count(np.array([a, b]), family, *groups)[0])
        if a == 0.0:
            c_a = 0
    lo = np.full(ks.shape, a)
    hi = np.full(ks.shape, b)
    clo = np.full(ks.shape, c_a, dtype=np.int64)
    chi = np.full(ks.shape, c_b, dtype=np.int64)
    _count_bisect(lo, hi, clo, chi, ks, family, groups, until_isolated=True)
    todo = (clo == ks - 1) & (chi == ks) & ~_converged(lo, hi)
    by_det = todo & (0.5 * _lambda_bound(hi, *groups) <= _DET_LOG_GROWTH)

    def det_f(x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        d = _family_det(x, family, *groups)
        with np.errstate(divide="ignore"):
            return np.sign(d), np.log(np.abs(d))

    def refine(sel: NDArray[np.bool_], f: Signed) -> NDArray[np.bool_]:
        idx = np.nonzero(sel)[0]
        l2, h2 = lo[idx].copy(), hi[idx].copy()
        ok = _illinois(l2, h2, f) if idx.size else np.zeros(0, dtype=bool)
        lo[idx[ok]], hi[idx[ok]] = l2[ok], h2[ok]
        failed = np.zeros(ks.shape, dtype=bool)
        failed[idx[~ok]] = True
        return failed

    failed = refine(by_det, det_f)
    by_count = (todo & ~by_det) | failed
    if by_count.any():
        L = _levels(float(hi[by_count].max()), *groups)

        def count_f(x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
            c, logdet = _family_count(x, family, *groups, levels=L)
            return np.where(c % 2 == 0, 1.0, -1.0), logdet

        failed = refine(by_count, count_f)
    if failed.any():
        log.debug("%s: %d brackets without a sign change, bisecting the count", family,
                  int(failed.sum()))
        idx = np.nonzero(failed)[0]
        sub = (lo[idx], hi[idx], clo[idx], chi[idx])
        _count_bisect(*sub, ks[idx], family, groups, until_isolated=False)
        lo[idx], hi[idx] = sub[0], sub[1]
    return np.asarray(0.5 * (lo + hi))


# ---------------------------------------------------------------------- shapes


def _mode_nodes(omega: float, family: str, L: int, alpha1: float, alpha2: float,
                alpha3: float) -> NDArray[np.float64]:
    """States ``(W, Psi, M, Q)`` of one mode at the ``2^L + 1`` nodes of ``[0, 1/2]``.

    The nodal displacements are the null vector of the assembled dynamic stiffness
    at ``omega`` (inverse iteration with a banded LU), the end forces of each element
    follow from its stiffness.  Unlike a shooting solution from ``x = 0`` nothing
    grows faster than ``exp(|lambda| h)``, ``h`` the element length.
    """
    from scipy.linalg import solve_banded

    m = 2**L
    h = 0.5 / m
    K00, K01, K11 = (k[0] for k in _element_stiffness(np.array([omega]), h, alpha1, alpha2,
                                                      alpha3))
    N = 2 * (m + 1)
    D = np.zeros((m + 1, 2, 2))
    D[:-1] += K00
    D[1:] += K11
    ab = np.zeros((7, N))  # LAPACK band storage, 3 sub- and 3 super-diagonals
    node = np.arange(m + 1)
    for p in range(2):
        for q in range(2):
            i, j = 2 * node + p, 2 * node + q
            ab[3 + i - j, j] += D[:, p, q]
            i, j = 2 * node[:-1] + p, 2 * node[1:] + q
            ab[3 + i - j, j] += K01[p, q]
            ab[3 + j - i, i] += K01[p, q]
    bc = 2 * m + _BC_DOF[family]
    ab[:, bc] = 0.0
    for col in range(max(0, bc - 3), min(N, bc + 4)):
        ab[3 + bc - col, col] = 0.0
    ab[3, bc] = 1.0
    scale = float(np.abs(ab).max())

    def apply(x: NDArray[np.float64]) -> NDArray[np.float64]:
        d = x.reshape(m + 1, 2)
        r = np.einsum("ipq,iq->ip", D, d)
        r[:-1] += d[1:] @ K01.T
        r[1:] += d[:-1] @ K01
        out = r.ravel()
        out[bc] = 0.0
        return out

    x = np.random.default_rng(0).standard_normal(N)  # fixed start: reproducible shapes
    x[bc] = 0.0
    band = ab
    for _ in range(3):  # inverse iteration; the null direction gains ~1/eps per solve
        try:
            y = solve_banded((3, 3), band, x, check_finite=False)
        except np.linalg.LinAlgError:  # exactly singular: shift off the eigenvalue
            band = ab.copy()
            band[3] -= 64.0 * _EPS * scale
            band[3, bc] = 1.0
            continue
        y[bc] = 0.0
        x = y / np.abs(y).max()
    res = float(np.abs(apply(x)).max()) / scale
    if not res < 1e-8:
        raise SolverError(f"{family} mode at omega = {omega:.10g}: nodal residual {res:.1e}",
                          status="degenerate_mode")
    d = x.reshape(m + 1, 2)
    F = np.empty_like(d)  # (Q, M) at every node
    F[:-1] = -(d[:-1] @ K00.T + d[1:] @ K01.T)
    F[-1] = d[-2] @ K01 + K11 @ d[-1]
    return np.column_stack([d[:, 0], d[:, 1], F[:, 1], F[:, 0]])


def _half_states(omega: NDArray[np.float64], nodes: NDArray[np.float64], L: int,
                 xr: NDArray[np.float64], alpha1: float, alpha2: float,
                 alpha3: float) -> NDArray[np.float64]:
    """States ``(W, Psi, M, Q)`` at ``xr`` in ``[0, 1/2]`` of modes stored on the grid of
    ``2^L`` elements: ``T(omega, x - x_e)`` applied to the state at the element's left
    node.  Shape ``(modes, len(xr), 4)``."""
    m = 2**L
    h = 0.5 / m
    e = np.clip(np.floor(xr / h).astype(int), 0, m - 1)
    xi = xr - e * h
    A = _system_matrices(omega, alpha1, alpha2, alpha3)
    T = _expm_batch(A[:, None, :, :] * xi[None, :, None, None])
    return np.asarray(np.einsum("mpjk,mpk->mpj", T, nodes[:, e, :]))


def _rigid_share(omega: float, symmetric: bool, nodes: NDArray[np.float64], L: int,
                 alpha1: float, alpha2: float, alpha3: float) -> float:
    """Fraction of the mode's kinetic norm ``int W^2 + Psi^2/alpha2`` in the rigid span.

    By parity a symmetric mode can only project on the translation ``(1, 0)`` and an
    antisymmetric one on the rotation ``(x - 1/2, 1)``, whose squared norm is
    ``1/12 + 1/alpha2``.  Gauss quadrature, 16 points on each element of the half beam.
    """
    m = 2**L
    h = 0.5 / m
    xi = 0.5 * h * (_GAUSS_T + 1.0)
    w = 0.5 * h * _GAUSS_W
    A = _system_matrices(np.array([omega]), alpha1, alpha2, alpha3)[0]
    T = _expm_batch(A[None, :, :] * xi[:, None, None])
    y = np.einsum("qjk,ek->eqj", T, nodes[:-1])  # (elements, points, 4)
    W, P = y[..., 0], y[..., 1]
    norm = 2.0 * float(np.sum(w * (W * W + P * P / alpha2)))
    if symmetric:
        proj, rr = 2.0 * float(np.sum(w * W)), 1.0
    else:
        x = h * np.arange(m)[:, None] + xi[None, :]
        proj = 2.0 * float(np.sum(w * (W * (x - 0.5) + P / alpha2)))
        rr = 1.0 / 12.0 + 1.0 / alpha2
    return proj * proj / (norm * rr)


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
        L = max(L, _levels(omega, *self._groups))
        nodes = _mode_nodes(omega, fam, L, *self._groups)
        return _Mode(omega, symmetric, _rigid_share(omega, symmetric, nodes, L, *self._groups),
                     nodes, L)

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
        roots = {fam: _family_roots(fam, ks, *self._groups) for fam in ("sym", "anti")}
        if not free:  # W = 1 solves the BVP at sqrt(alpha3) exactly
            t = math.sqrt(a3)
            j = int(np.argmin(np.abs(roots["sym"] - t)))
            if abs(roots["sym"][j] - t) <= 1e-11 * t:
                roots["sym"][j] = t
        cands = sorted(((float(w), fam == "sym") for fam in roots for w in roots[fam]),
                       key=lambda c: (c[0], not c[1]))
        L = _levels(cands[-1][0], *self._groups)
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
        c_a, c_b = (int(v) for v in _family_count(np.array([a, w_hi]), "anti",
                                                   *self._groups)[0])
        k_first = max(c_a + 1, k_last + 1)
        if c_b < k_first:
            return None
        if c_b - k_first + 1 > _MAX_WINDOW_ROOTS:  # pragma: no cover - not within range
            raise SolverError(f"{c_b - k_first + 1} antisymmetric roots between omega = "
                              f"{a:g} and {w_hi:g}: too many to classify",
                              status="scan_exhausted")
        ws = _family_roots("anti", np.arange(k_first, c_b + 1), *self._groups,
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
        return _half_states(np.array([mode.omega]), mode.nodes[None], mode.levels, xr,
                            *self._groups)[0]

    def _raw_state(self, omega: NDArray[np.float64], sym: NDArray[np.bool_],
                   nodes: NDArray[np.float64], L: int,
                   x: NDArray[np.float64]) -> NDArray[np.float64]:
        """States (W, W', Psi, Psi') of each mode at x: shape (modes, len(x), 4).

        ``x > 1/2`` is mapped to ``1 - x`` by the family's parity: symmetric modes
        have ``W``, ``Psi'`` even and ``W'``, ``Psi`` odd about 1/2, antisymmetric ones
        the opposite.
        """
        y = _half_states(omega, nodes, L, np.minimum(x, 1.0 - x), *self._groups)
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
