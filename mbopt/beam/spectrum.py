"""The roots of the free-free Timoshenko eigenproblem, classified: rigid-like or elastic.

Each mode carries its rigid-body share: the fraction of its kinetic (mass-weighted)
norm that lies in the span of the two rigid-body motions (translation ``W = 1``;
rotation ``W = x - 1/2``, ``Psi = 1``).  A mode is rigid-like when that share exceeds
:data:`RIGID_SHARE_THRESHOLD` (1/2), elastic otherwise; see ``docs/theory/modes.md``
for why. :func:`search_roots` walks the roots of both symmetry families
(:mod:`mbopt.beam.roots`) until ``n`` are elastic; :func:`complete_rigid` adds the
rigid-like ones above them; :class:`ModalSpectrum` is what
:meth:`mbopt.beam.modes.ModalBasis.spectrum` returns.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from mbopt.beam.roots import family_count, family_roots, grid_levels
from mbopt.beam.shapes import mode_nodes, rigid_body_share
from mbopt.errors import SolverError

__all__ = ["RIGID_SHARE_THRESHOLD", "ModalSpectrum", "Mode", "complete_rigid", "free_rotation",
           "root_mode", "search_roots", "translation"]

log = logging.getLogger(__name__)

ModeKind = Literal["rigid", "elastic"]

#: A mode whose rigid-body share exceeds this is rigid-like, otherwise elastic.
RIGID_SHARE_THRESHOLD: float = 0.5

_MAX_WINDOW_ROOTS = 4096  # rotation-like search: roots examined at most


@dataclass
class Mode:
    """One root with its shape on a half-beam grid.

    Parameters
    ----------
    omega : float
        The root.
    symmetric : bool
        Whether ``W`` is even about ``x = 1/2``.
    share : float
        Rigid-body share.
    nodes : ndarray
        ``(W, Psi, M, Q)`` at the ``2^levels + 1`` nodes of the half beam.
    levels : int
        Grid levels.
    """

    omega: float
    symmetric: bool
    share: float
    nodes: NDArray[np.float64]  # (2^levels + 1, 4): (W, Psi, M, Q) at the nodes
    levels: int

    @property
    def kind(self) -> ModeKind:
        """``"rigid"`` when the share exceeds :data:`RIGID_SHARE_THRESHOLD`."""
        return "rigid" if self.share > RIGID_SHARE_THRESHOLD else "elastic"


def translation(omega: float) -> Mode:
    """``W = 1``, ``Psi = 0``: exact at ``omega = sqrt(alpha3)`` (and 0 on a free beam).

    Parameters
    ----------
    omega : float
        ``sqrt(alpha3)``.

    Returns
    -------
    Mode
        The translation.
    """
    return Mode(omega, True, 1.0, np.array([[1.0, 0.0, 0.0, 0.0]] * 2), 0)


def free_rotation() -> Mode:
    """``W = x - 1/2``, ``Psi = 1`` at ``omega = 0`` on a free beam (exact).

    Returns
    -------
    Mode
        The rotation.
    """
    return Mode(0.0, False, 1.0, np.array([[-0.5, 1.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]]), 0)


@dataclass(frozen=True)
class ModalSpectrum:
    """Every root found by :meth:`mbopt.beam.modes.ModalBasis.spectrum`, ascending, with
    its classification.

    Parameters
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
    >>> from mbopt.beam.modes import ModalBasis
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


def root_mode(omega: float, symmetric: bool, L: int,
              groups: tuple[float, float, float]) -> Mode:
    """Shape and rigid share of the root ``omega`` of one family.

    Parameters
    ----------
    omega : float
        The root.
    symmetric : bool
        Its family.
    L : int
        Grid levels at least (more where ``omega`` needs them).
    groups : tuple of float
        ``(alpha1, alpha2, alpha3)``.

    Returns
    -------
    Mode
        The root with its shape and share.
    """
    if symmetric and groups[2] > 0.0 and omega == math.sqrt(groups[2]):
        return translation(omega)
    fam = "sym" if symmetric else "anti"
    L = max(L, grid_levels(omega, *groups))
    nodes = mode_nodes(omega, fam, L, *groups)
    share = rigid_body_share(omega, symmetric, nodes, L, *groups)
    return Mode(omega, symmetric, share, nodes, L)

def search_roots(groups: tuple[float, float, float], n: int) -> dict[str, object]:
    """Roots of both families, classified in ascending order until ``n`` are elastic.

    At most one mode per family is rigid-like (the shares of a family's modes sum
    to 1), so the ``n`` lowest elastic modes are among the first ``n + 1`` roots of
    each family (``n`` after the zero root on a free beam).  All roots up to the
    ``n``-th elastic one are kept, whatever their kind.

    Parameters
    ----------
    groups : tuple of float
        ``(alpha1, alpha2, alpha3)``.
    n : int
        Elastic modes wanted.

    Returns
    -------
    dict
        ``modes`` (list of :class:`Mode`), and what :func:`complete_rigid` needs:
        ``rest`` (the roots not classified), ``anti_last``, ``anti_k``, ``complete``.
    """
    a3 = groups[2]
    free = a3 == 0.0
    ks = np.arange(2, n + 2) if free else np.arange(1, n + 2)
    roots = {fam: family_roots(fam, ks, *groups) for fam in ("sym", "anti")}
    if not free:  # W = 1 solves the BVP at sqrt(alpha3) exactly
        t = math.sqrt(a3)
        j = int(np.argmin(np.abs(roots["sym"] - t)))
        if abs(roots["sym"][j] - t) <= 1e-11 * t:
            roots["sym"][j] = t
    cands = sorted(((float(w), fam == "sym") for fam in roots for w in roots[fam]),
                   key=lambda c: (c[0], not c[1]))
    L = grid_levels(cands[-1][0], *groups)
    modes: list[Mode] = [translation(0.0), free_rotation()] if free else []
    n_el, walked = 0, 0
    for w, sym in cands:
        if n_el == n:
            break
        md = root_mode(w, sym, L, groups)
        modes.append(md)
        walked += 1
        n_el += md.kind == "elastic"
    if n_el < n:  # pragma: no cover - impossible by the argument above
        raise SolverError(f"found {n_el} of {n} elastic modes", status="scan_exhausted")
    log.debug("modes alpha=(%g, %g, %g): %d roots kept, %d elastic", *groups,
              len(modes), n_el)
    return {"modes": modes, "rest": cands[walked:], "anti_last": float(roots["anti"][-1]),
            "anti_k": int(ks[-1]), "complete": free}

def complete_rigid(found: dict[str, object], groups: tuple[float, float, float]) -> None:
    """Add the rigid-like modes above the ``n``-th elastic one to a search (once).

    Parameters
    ----------
    found : dict
        What :func:`search_roots` returned; its ``modes`` are extended in place.
    groups : tuple of float
        ``(alpha1, alpha2, alpha3)``.
    """
    if found["complete"]:
        return
    modes = found["modes"]
    assert isinstance(modes, list)
    if not any(m.symmetric and m.kind == "rigid" for m in modes):
        modes.append(translation(math.sqrt(groups[2])))
    if not any(not m.symmetric and m.kind == "rigid" for m in modes):
        rot = _find_rotation(found, groups)
        if rot is not None:
            modes.append(rot)
    found["complete"] = True

def _find_rotation(found: dict[str, object], groups: tuple[float, float, float]
                   ) -> Mode | None:
    """The antisymmetric mode with rigid share > 1/2 above the searched roots, if any.

    Write the normalised rotation ``r = (x - 1/2, 1)`` in the mass-orthonormal
    antisymmetric modes, ``r = sum c_k u_k``.  Then ``sum c_k^2 = 1``,
    ``sum c_k^2 lam_k = R = alpha3 alpha2 / (alpha2 + 12)`` (its Rayleigh quotient)
    and ``sum c_k^2 (lam_k - R)^2 = sigma^2 = R (alpha3 - R)`` (its operator image
    is ``(alpha3 (x - 1/2), 0)``).  A share ``c_k^2 > 1/2`` therefore needs
    ``(lam_k - R)^2 < 2 sigma^2`` and ``lam_k < 2 R``: only that window is searched.
    """
    a2, a3 = groups[1], groups[2]
    R = a3 * a2 / (a2 + 12.0)
    sig = math.sqrt(R * (a3 - R))
    w_lo = math.sqrt(max(R - math.sqrt(2.0) * sig, 0.0))
    w_hi = math.sqrt(min(R + math.sqrt(2.0) * sig, 2.0 * R))
    rest = found["rest"]
    assert isinstance(rest, list)
    for w, sym in rest:
        if not sym and w_lo < w < w_hi:
            md = root_mode(w, False, 0, groups)
            if md.kind == "rigid":
                return md
    last = found["anti_last"]
    k_last = found["anti_k"]
    assert isinstance(last, float) and isinstance(k_last, int)
    if w_hi <= last:
        return None
    a = w_lo if w_lo > last else 0.0  # never a bracket end on a known root
    c_a, c_b = (int(v) for v in family_count(np.array([a, w_hi]), "anti",
                                              *groups)[0])
    k_first = max(c_a + 1, k_last + 1)
    if c_b < k_first:
        return None
    if c_b - k_first + 1 > _MAX_WINDOW_ROOTS:  # pragma: no cover - not within range
        raise SolverError(f"{c_b - k_first + 1} antisymmetric roots between omega = "
                          f"{a:g} and {w_hi:g}: too many to classify",
                          status="scan_exhausted")
    ws = family_roots("anti", np.arange(k_first, c_b + 1), *groups,
                      bracket=(a, w_hi))
    for w in ws:
        md = root_mode(float(w), False, 0, groups)
        if md.kind == "rigid":
            return md
    return None
