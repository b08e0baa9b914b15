"""Natural frequencies of one symmetry family, by Wittrick-Williams counting.

Roots are bracketed by counting, not by sign changes: the half beam is cut into
``2^L`` equal elements whose exact dynamic stiffness follows from the transfer
matrix (:mod:`mbopt.beam.transfer`), and the Wittrick-Williams theorem gives the
number of natural frequencies below any ``omega`` as the number of negative
eigenvalues of the assembled dynamic stiffness (the elements are short enough that
none has a clamped-end frequency below ``omega``).  Bisection on that count isolates
every root, however close two roots are; isolated roots are then polished by a
safeguarded regula falsi on the half-beam determinant where it is well conditioned,
on the signed determinant of the dynamic stiffness elsewhere.  Every loop has a
fixed bound.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt.beam.transfer import expm_batch, family_det, system_matrices
from mbopt.errors import SolverError

__all__ = ["element_stiffness", "family_count", "family_roots", "grid_levels"]

log = logging.getLogger(__name__)

# (W, Psi, M, Q) -> (W, Psi, Q, M): displacements d = (W, Psi) and their
# conjugate end forces F = (Q, M)
_DF = [0, 1, 3, 2]

_EPS = float(np.finfo(float).eps)
_MAX_LEVELS = 20  # at most 2^20 elements on the half beam (never reached in range)
_MAX_DOUBLINGS = 80  # upper-bracket search: omega doubles at most this often
_MAX_BISECTIONS = 200  # per phase; 52 halvings + 7 log-steps reach 1 ulp from any bracket
_DET_LOG_GROWTH = 9.0  # half-beam determinant used only where growth <= e^9 ~ 8e3
_ELEMENT_LAMBDA_H = 4.0  # element length: |lambda| h <= 4 (growth e^4 inside an element)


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


def grid_levels(omega_max: float, alpha1: float, alpha2: float, alpha3: float) -> int:
    """Number of halvings ``L`` of the half beam needed up to ``omega_max``.

    Elements of length ``h = 2^-(L+1)`` then have no clamped-end natural frequency
    below ``omega_max`` and ``|lambda| h <= 4``.

    Clamped element (``w = psi = 0`` at both ends): by Poincare's inequality
    ``int f^2 <= (h/pi)^2 int f'^2`` for ``w`` and ``psi``, and
    ``w'^2 <= 2 (w' - psi)^2 + 2 psi^2``, the kinetic norm
    ``m = int s w^2 + alpha1 psi^2`` is at most ``max(2u, u (alpha1 + 2 s u))`` times the
    energy ``a = int s (w' - psi)^2 + psi'^2 (+ s alpha3 w^2)``, with ``u = (h/pi)^2``
    and ``s = alpha1 alpha2``.  So every clamped frequency squared is at least
    ``1 / max(2u, u (alpha1 + 2 s u))``; ``u`` is taken 10 % below the limit.

    Parameters
    ----------
    omega_max : float
        Highest frequency the grid must serve.
    alpha1, alpha2, alpha3 : float
        Nondimensional groups (see :class:`mbopt.beam.Groups`).

    Returns
    -------
    int
        ``L``: the half beam ``[0, 1/2]`` is cut into ``2^L`` elements.

    Raises
    ------
    SolverError
        If more than ``2^20`` elements would be needed (impossible inside the
        accepted ranges).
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


def element_stiffness(omega: NDArray[np.float64], h: float, alpha1: float, alpha2: float,
                      alpha3: float) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                              NDArray[np.float64]]:
    """Exact dynamic stiffness of an element of length ``h``: blocks ``K00, K01, K11``.

    End displacements ``d = (W, Psi)``, end forces ``F = (Q, M)``.  From
    ``[d1; F1] = T [d0; F0]``: ``F0 = T_dF^-1 (d1 - T_dd d0)``; the nodal forces
    (the gradient of ``a - omega^2 m``) are ``-F0`` and ``F1``.  ``K10 = K01^T``.

    Parameters
    ----------
    omega : ndarray, shape (k,)
        Nondimensional angular frequencies.
    h : float
        Element length.
    alpha1, alpha2, alpha3 : float
        Nondimensional groups (see :class:`mbopt.beam.Groups`).

    Returns
    -------
    K00, K01, K11 : ndarray, shape (k, 2, 2)
        Left-left, left-right and right-right blocks at each frequency (``K00`` and
        ``K11`` symmetric).
    """
    T = expm_batch(system_matrices(omega, alpha1, alpha2, alpha3) * h)
    T = T[..., _DF, :][..., :, _DF]
    Tdd, TdF, TFd, TFF = T[..., :2, :2], T[..., :2, 2:], T[..., 2:, :2], T[..., 2:, 2:]
    iF = _inv2(TdF)
    K00 = iF @ Tdd
    K11 = TFF @ iF
    K10 = TFd - TFF @ iF @ Tdd
    K01 = 0.5 * (-iF + np.swapaxes(K10, -1, -2))
    return _sym(K00), np.asarray(K01), _sym(K11)


def family_count(omega: NDArray[np.float64], family: str, alpha1: float, alpha2: float,
                 alpha3: float, levels: int | None = None
                 ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Number of natural frequencies of one family strictly below each ``omega``.

    Wittrick-Williams: ``J = J0 + s{K}``, with ``s{K}`` the number of negative
    eigenvalues of the half beam's assembled dynamic stiffness ``K`` (free at 0, the
    family's condition at 1/2) and ``J0`` the clamped-element count.  The base
    elements have ``J0 = 0`` (:func:`grid_levels`; ``levels`` may only be larger than
    what it asks for ``max(omega)``); the assembly is done by ``L`` doublings, each
    condensing the shared node of two equal segments, whose clamped count is
    ``J0(2 seg) = 2 J0(seg) + s{K_mid}`` (Haynsworth inertia).

    Also returns ``log |det K|``, from the same condensation (``det K`` is the product
    of the condensed ``det K_mid``, each to the power of its number of copies, and of
    the last 3x3 determinant).  For a fixed ``levels``, ``(-1)^J |det K|`` is analytic
    in ``omega`` and vanishes exactly at the family's natural frequencies.

    Parameters
    ----------
    omega : ndarray
        Nondimensional angular frequencies.
    family : {"sym", "anti"}
        Symmetric or antisymmetric modes.
    alpha1, alpha2, alpha3 : float
        Nondimensional groups (see :class:`mbopt.beam.Groups`).
    levels : int, optional
        Grid level ``L`` (default: :func:`grid_levels` at ``max(omega)``).

    Returns
    -------
    count : ndarray of int, shape (len(omega),)
        Number of the family's natural frequencies strictly below each ``omega``.
    logdet : ndarray, shape (len(omega),)
        ``log |det K|`` (NaN where the assembly is not finite).
    """
    om = np.atleast_1d(np.asarray(omega, dtype=float))
    L = grid_levels(float(om.max()), alpha1, alpha2, alpha3) if levels is None else levels
    K00, K01, K11 = element_stiffness(om, 0.5 / 2**L, alpha1, alpha2, alpha3)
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
        c, _ = family_count(mid, family, *groups)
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


def family_roots(family: str, ks: NDArray[np.int64], alpha1: float, alpha2: float,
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

    Parameters
    ----------
    family : {"sym", "anti"}
        Symmetric or antisymmetric modes.
    ks : ndarray of int
        Root numbers, 1-based, counting every root of the family from
        ``omega = 0`` (the zero root of a free beam is number 1).
    alpha1, alpha2, alpha3 : float
        Nondimensional groups (see :class:`mbopt.beam.Groups`).
    bracket : tuple of float, optional
        ``(a, b)`` known to contain every requested root in ``(a, b]``.

    Returns
    -------
    ndarray, shape ks.shape
        The roots, to about one ulp.

    Raises
    ------
    SolverError
        If the search does not converge (not observed inside the accepted ranges).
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
            c_b = int(family_count(np.array([b]), family, *groups)[0][0])
            if c_b >= kmax:
                break
            b *= 2.0
        else:  # pragma: no cover - the count grows at least like omega / pi
            raise SolverError(f"mode search passed omega = {b:g} with only {c_b} of {kmax} "
                              f"{family} roots", status="scan_exhausted")
    else:
        a, b = bracket
        c_a, c_b = (int(v) for v in family_count(np.array([a, b]), family, *groups)[0])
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
        d = family_det(x, family, *groups)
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
        L = grid_levels(float(hi[by_count].max()), *groups)

        def count_f(x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
            c, logdet = family_count(x, family, *groups, levels=L)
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
