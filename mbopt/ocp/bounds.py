"""Whether a converged solve meets its inequality bounds relative to their size.

Ipopt's convergence test is absolute: a constraint bound ``g <= b`` counts as met when
the (scaled) violation is below ``tol``, and Ipopt relaxes every bound by
``bound_relax_factor`` (1e-8) times ``max(1, |b|)`` before it starts. A bound far
from unit size can then be "met" by orders of magnitude: an effort budget of 1e-12
solved to an effort of 1e-8. :func:`check_bounds` holds every inequality bound to

    g <= b + rtol |b| + atol,    rtol = max(100 tol, 10 bound_relax_factor),
                                 atol = 1e-4 tol

(1e-6 and 1e-12 with the default ``tol = 1e-8``). The factor 100 is Ipopt's
``nlp_scaling_max_gradient``: the gradient-based scaling may divide a constraint by up
to 100, so a scaled violation of ``tol`` is an unscaled one of up to ``100 tol`` on a
unit-size constraint, which scales with the bound. A tighter ``tol`` cannot demand
less than Ipopt's own relaxation of bounds of size one and more (1e-8 relative), hence
the second term. The absolute floor, ``1e-4 tol``
(``tol`` times Ipopt's default ``constr_viol_tol`` of 1e-4), only absorbs rounding;
it is far below Ipopt's own absolute limit (``constr_viol_tol``). A bound of exactly
zero states no size (``int (u^2 - e) dt <= 0``: the size is that of the terms), so it
is held to ``rtol`` absolute, as a unit-size bound would be. Equality rows
(``lbg == ubg``: dynamics defects) are left to Ipopt.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mbopt.errors import SolverError

__all__ = ["BOUND_RELAX_FACTOR", "CONSTRAINT_VIOLATED", "bound_tolerance", "check_bounds"]

#: The :class:`~mbopt.errors.SolverError` status of a bound not met relative to its size.
CONSTRAINT_VIOLATED = "constraint_violated"


#: Ipopt's default ``bound_relax_factor``.
BOUND_RELAX_FACTOR = 1e-8


def bound_tolerance(tol: float) -> tuple[float, float]:
    """The relative and absolute slack of :func:`check_bounds` for Ipopt's ``tol``.

    Parameters
    ----------
    tol : float
        Ipopt's convergence tolerance.

    Returns
    -------
    rtol, atol : float
        ``max(100 tol, 10 bound_relax_factor)`` and ``1e-4 tol`` (a zero bound gets
        ``rtol`` absolute).
    """
    return max(100.0 * tol, 10.0 * BOUND_RELAX_FACTOR), 1e-4 * tol


def check_bounds(g: ArrayLike, lbg: ArrayLike, ubg: ArrayLike, *, tol: float, what: str,
                 groups: dict[str, Any] | None = None) -> None:
    """Raise unless every inequality bound holds relative to its size.

    Parameters
    ----------
    g : array_like
        Constraint values at the solution.
    lbg, ubg : array_like
        Their bounds (broadcast to ``g``); rows with ``lbg == ubg`` are skipped.
    tol : float
        Ipopt's ``tol`` (see :func:`bound_tolerance`).
    what : str
        The problem, for the message.
    groups : dict, optional
        Group name -> slice of ``g``, to name the constraint (default: its index).

    Raises
    ------
    SolverError
        Status :data:`CONSTRAINT_VIOLATED`; the message names the constraint, its
        value, the bound and the tolerance.
    """
    gv = np.asarray(g, dtype=float).ravel()
    lo = np.broadcast_to(np.asarray(lbg, dtype=float), gv.shape)
    hi = np.broadcast_to(np.asarray(ubg, dtype=float), gv.shape)
    rtol, atol = bound_tolerance(tol)
    ineq = lo != hi
    def slack(b: np.ndarray) -> np.ndarray:
        return np.where(b == 0.0, rtol, rtol * np.abs(b) + atol)

    with np.errstate(invalid="ignore"):
        over = ineq & np.isfinite(hi) & (gv > hi + slack(hi))
        under = ineq & np.isfinite(lo) & (gv < lo - slack(lo))
    bad = np.flatnonzero(over | under)
    if not bad.size:
        return
    excess = np.where(over, gv - hi, lo - gv)
    bound = np.where(over, hi, lo)
    j = int(bad[np.argmax(excess[bad] / slack(bound[bad]))])
    name = f"constraint {j}"
    for key, s in (groups or {}).items():
        idx = np.arange(gv.size)[s]
        if j in idx:
            name = f"{key} constraint {int(np.flatnonzero(idx == j)[0])}"
            break
    side = "above its upper" if over[j] else "below its lower"
    raise SolverError(
        f"{what}: {name} is {gv[j]:.6g}, {side} bound {bound[j]:.6g} by {excess[j]:.2e} "
        f"(allowed {float(slack(bound[j:j + 1])[0]):.1e}: {rtol:.0e} of the bound + "
        f"{atol:.0e}; Ipopt's tolerances are absolute: rescale the constraint)",
        status=CONSTRAINT_VIOLATED)
