"""How the design NLPs use a margin constraint: its bounds, its share between
scenarios, and the sensitivity of the optimum to the margin."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt.design.margin import PairedMargin

__all__ = ["margin_bounds", "margin_sensitivity", "shared_constraints"]


def shared_constraints(problems: Sequence[Any]) -> list[tuple[Any, float, int]]:
    """One margin constraint per distinct ``A_i(c)`` of several design problems
    (:class:`PairedMargin`, or the sorted
    :class:`~mbopt.design.certificate.AbscissaConstraint` for ``eigenvalues >= 1``),
    with the largest margin any of them asks.

    Parameters
    ----------
    problems : sequence of DesignProblem
        The scenarios (those without a margin are skipped).

    Returns
    -------
    list of (constraint, margin, entries)
    """
    from mbopt.design.certificate import AbscissaConstraint

    groups: dict[tuple[bytes, bytes, int], list[Any]] = {}
    for p in problems:
        if p.margin is None:
            continue
        key = (p.system.A0.tobytes(), p.system.LA.tobytes(), p.eigenvalues)
        if key in groups:
            groups[key][1] = max(groups[key][1], p.margin)
        else:
            groups[key] = [p, p.margin]
    out: list[tuple[Any, float, int]] = []
    for p, margin in groups.values():
        con: Any = (PairedMargin(p.system, margin) if p.eigenvalues == 0 else
                    AbscissaConstraint(p.system, p.eigenvalues))
        out.append((con, margin, con.count))
    return out


def margin_bounds(con: Any, margin: float) -> NDArray[np.float64]:
    """Upper bounds of a margin constraint's entries (all ``-inf`` below).

    A :class:`PairedMargin` is ``g <= 0`` backed off by ``2e-8 max(1, margin)`` (sums,
    in units of ``Re lambda``) or ``2e-8`` (products, bound 0): twice Ipopt's bound
    relaxation, so that the returned design meets the margin. The sorted real parts
    of :class:`~mbopt.design.certificate.AbscissaConstraint` are bounded by
    ``-margin`` backed off the same way.

    Parameters
    ----------
    con : PairedMargin or AbscissaConstraint
        The constraint.
    margin : float
        The margin.

    Returns
    -------
    ndarray, shape (con.count,)
    """
    backoff = 2e-8 * max(1.0, margin)
    if isinstance(con, PairedMargin):
        return np.where(con.is_product, -2e-8, -backoff)
    return np.full(con.count, -margin - backoff)


def margin_sensitivity(con: Any, x: NDArray[np.float64], scale: float,
                       lam_g: NDArray[np.float64]) -> float:
    """``d objective* / d margin`` from the constraint's multipliers.

    Parameters
    ----------
    con : PairedMargin or AbscissaConstraint or None
        The constraint (``None``: no margin, 0).
    x : ndarray
        The solution.
    scale : float
        The objective's scale in the NLP.
    lam_g : ndarray
        The constraint's multipliers.

    Returns
    -------
    float
    """
    if con is None or lam_g.size == 0:
        return 0.0
    lam = np.maximum(lam_g, 0.0)
    if isinstance(con, PairedMargin):
        return float(scale * lam @ con.margin_derivative(x))
    return float(scale * np.sum(lam))
