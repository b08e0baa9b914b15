"""Steady following after the initial transient: the head held on the path.

On the chapter-5 scenarios the optimum of :class:`mbopt.control.optimal.HeadForceOCP`
has two phases. While the initial offset decays (a few tens of time units, the
passivity loop's time scale) the forces trade head error against effort; after it the
head stays on the path (its error is 1e-7 against 1e-3 for the passivity law on
``a3_20_v0.03``) and the forces are the passivity law's to 3e-7. With three forces on
three rigid coordinates the head error and the orientation error can both be zero: the
rigid coordinates ``xi*(t)`` solve::

    head(xi, q(xi, s*)) = eta(s*),   theta = theta_eta(s*)

(the quasi-static deformation ``q`` of eq 5.76), and the plant is inverted along them,
``F*(t) = mu_Mx xi*'' + mu_Cx xi*'``, with ``xi*'`` and ``xi*''`` by implicit
differentiation of the same equations (exact second derivatives of the closest points:
:meth:`mbopt.control.follow_plant.FollowPlant.quasi_static`). This trajectory is the
turnpike of the OCP: the running cost on it is ``rho |F*|^2`` alone, and the effort
budget only sets how the transient is shaped.

:func:`steady_tail` evaluates it on the mesh points after the transient window and
gives the piecewise-constant forces of those intervals (Simpson's rule of ``F*`` on
each interval) and their effort; :class:`HeadForceOCP` then solves the OCP on the
window only, ending on the turnpike with the rest of the budget. Its cost is the
window's (fixed) plus one mapped evaluation per tail point, so the optimal following
grows with the horizon as the passivity run does.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt.errors import SolverError
from mbopt.ocp.nlp import expand_if_possible

__all__ = ["SteadyTail", "steady_tail", "turnpike_function"]

log = logging.getLogger(__name__)


def turnpike_function(follow: Any, *, newton_steps: int = 6) -> ca.Function:
    """``(xi_guess, t) -> (xi*, xi*', F*, residual)``: the head on the path at time ``t``.

    Built once (a Newton rootfinder on the three equations of the module docstring,
    then the implicit rates and the inverse dynamics); map it over times.

    Parameters
    ----------
    follow : PathFollowing
        Scenario (consistent variant).
    newton_steps : int
        Closest-point iterations of the symbolic deformation.

    Returns
    -------
    casadi.Function
        Rigid coordinates on the turnpike, their rates, the force that holds the plant
        on it, and the largest residual of the equations there.
    """
    fl, m = follow, follow.model
    qs = fl.quasi_static(newton_steps=newton_steps)
    xi, t = ca.MX.sym("xi", 3), ca.MX.sym("t")
    s = fl.s0 + fl.speed * t
    q, head = qs(xi, s)
    ev = fl.curve.function(s)
    r = ca.vertcat(head - ev[0], xi[2] - ev[3])
    residual = expand_if_possible(ca.Function("turnpike_residual", [xi, t], [r]))
    J = ca.jacobian(r, xi)
    dxi = -ca.solve(J, ca.jacobian(r, t), "symbolicqr")
    ddxi = ca.jtimes(dxi, xi, dxi) + ca.jacobian(dxi, t)
    Mx, Cx = m.rigid_blocks()(ca.vertcat(xi, q), dxi)
    F = ca.mtimes(Mx, ddxi) + ca.mtimes(Cx, dxi)
    rates = expand_if_possible(ca.Function("turnpike_rates", [xi, t], [dxi, F, r]))
    root = ca.rootfinder("turnpike", "newton", residual,
                         {"abstol": 1e-13, "max_iter": 30, "error_on_fail": False})
    g, tt = ca.MX.sym("g", 3), ca.MX.sym("t")
    x = root(g, tt)
    d, f, res = rates(x, tt)
    return ca.Function("turnpike", [g, tt], [x, d, f, ca.mmax(ca.fabs(res))],
                       ["xi_guess", "t"], ["xi", "dxi", "F", "residual"])


@dataclass(frozen=True)
class SteadyTail:
    """The turnpike on the mesh points after the window.

    Parameters
    ----------
    t : ndarray, shape (K + 1,)
        Mesh points from the end of the window to the horizon.
    x : ndarray, shape (K + 1, 6)
        ``(xi*, xi*')`` at them.
    u : ndarray, shape (K, 3)
        Piecewise-constant forces (Simpson's rule of ``F*`` on each interval).
    effort : float
        ``sum |u_k|^2 h_k``.
    residual : float
        Largest residual of the turnpike equations.
    kink : ndarray, shape (K,)
        ``max_i |F*_i(a) - 2 F*_i(m) + F*_i(b)|`` on each interval ``[a, b]`` (midpoint
        ``m``): ``h^2 |F*''| / 4`` where ``F*`` is smooth, of the size of its jump
        where it is not (where the body passes a curvature jump of the path, the
        turnpike needs a jump of ``xi''`` that forces held constant on the interval
        cannot give: :meth:`HeadForceOCP.solve` re-solves the OCP there).
    """

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    u: NDArray[np.float64]
    effort: float
    residual: float
    kink: NDArray[np.float64]

    def spans(self, *, pad: float, rtol: float = 1e-3) -> list[tuple[int, int]]:
        """Runs of intervals whose :attr:`kink` exceeds ``rtol max |u|``, widened by
        ``pad`` on each side and merged.

        Parameters
        ----------
        pad : float
            Time added before and after each run (the decay of the response).
        rtol : float
            Threshold relative to the largest force.

        Returns
        -------
        list of (int, int)
            Mesh-point indices ``(a, b)`` into :attr:`t`, ``a < b``.
        """
        bad = np.flatnonzero(self.kink > rtol * float(np.abs(self.u).max(initial=0.0)))
        out: list[tuple[int, int]] = []
        for k in bad:
            a = int(np.searchsorted(self.t, self.t[k] - pad, side="right")) - 1
            b = int(np.searchsorted(self.t, self.t[k + 1] + pad))
            a, b = max(a, 0), min(b, self.t.size - 1)
            if out and a <= out[-1][1]:
                out[-1] = (out[-1][0], max(b, out[-1][1]))
            else:
                out.append((a, b))
        return out


def steady_tail(turnpike: ca.Function, t: NDArray[np.float64],
                guess: NDArray[np.float64]) -> SteadyTail:
    """The turnpike at the mesh points ``t`` and its forces on the intervals between.

    Parameters
    ----------
    turnpike : casadi.Function
        :func:`turnpike_function`.
    t : ndarray, shape (K + 1,)
        Mesh points (increasing).
    guess : ndarray, shape (K + 1, 3)
        Starting rigid coordinates (the passivity run at the mesh points).

    Returns
    -------
    SteadyTail
        States, forces and effort.

    Raises
    ------
    SolverError
        If the rootfinder leaves a residual above 1e-9 (status ``turnpike_failed``).
    """
    tm = np.asarray(t, dtype=float)
    g = np.asarray(guess, dtype=float)
    mid = 0.5 * (tm[:-1] + tm[1:])
    pts = np.r_[tm, mid]
    gs = np.r_[g, 0.5 * (g[:-1] + g[1:])]
    xi, dxi, F, res = (np.asarray(v) for v in turnpike.map(pts.size)(gs.T, pts[None, :]))
    worst = float(np.max(res))
    if not worst <= 1e-9:
        raise SolverError(f"the steady following did not converge: residual {worst:.2e} "
                          "of the head-on-path equations, expected at most 1e-9",
                          status="turnpike_failed")
    k = tm.size
    Fn, Fm = F[:, :k], F[:, k:]
    u = ((Fn[:, :-1] + 4.0 * Fm + Fn[:, 1:]) / 6.0).T
    effort = float(np.sum(np.sum(u**2, axis=1) * np.diff(tm)))
    x = np.c_[xi[:, :k].T, dxi[:, :k].T]
    kink = np.abs(Fn[:, :-1] - 2.0 * Fm + Fn[:, 1:]).max(axis=0)
    log.debug("steady tail: %d intervals, effort %.6g, residual %.1e", k - 1, effort, worst)
    return SteadyTail(t=tm, x=x, u=u, effort=effort, residual=worst, kink=kink)
