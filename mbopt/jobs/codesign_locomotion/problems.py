"""Co-design of model B (chapter 5, locomotion): leg stiffness with head forces or gains.

The leg stiffness ``alpha3`` of the quasi-static morphing (eq 5.76),
``(K_bar + alpha3 H) q = alpha3 f_q``, becomes a design variable
(:class:`mbopt.ocp.design.DesignVariables`, constant in time) of two OCPs on the
plant of :mod:`mbopt.control.passivity` (consistent variant):

* **head forces** (``mbopt follow --controller optimal``): the problem of
  :class:`mbopt.control.optimal.HeadForceOCP` with ``alpha3`` free::

      minimise  int |eta(s*) - head|^2 + w_theta (theta_eta - theta)^2 + rho |F|^2 dt
                + J_s(alpha3)
      over      F(t) (piecewise constant), alpha3 in [a_lo, a_hi]
      subject to the plant from rest at the scenario's initial placement,
                |F_i| <= F_max,i, |dF_i/dt| <= rate_i, int |F|^2 dt <= budget;

* **gains** (the path-following law, eq 5.72, with constant diagonal gains)::

      minimise  int |eta(s*) - head|^2 + rho |F_law|^2 dt + J_s(alpha3)
      over      alpha3, Lambda = diag(l_i), L = diag(L_i), all within positive bounds
      subject to the closed loop under the law from the scenario's initial placement.

Both are Radau collocation on the generic layer (exact derivatives; the closest points
are differentiated as the implicit function of the projection condition, as in the
head-force OCP). ``J_s`` is ``c alpha3`` (``"linear"``) or ``c / alpha3``
(``"inverse"``: the compliance of a soft leg, whose static sag under the body's weight
grows as ``1 / alpha3``).

The modal basis (the Timoshenko modes on springs of :class:`~mbopt.models.floating.
FloatingFrameModel`) is kept at a reference stiffness ``basis_alpha3`` (the scenario's),
a Ritz approximation: the leg stiffness enters the projection of eq 5.76, whose
matrices are exact on this basis, and the basis itself varies little with ``alpha3``
(the head deflection mode changes by a few per cent between 0.5 and 50). The same plant
(:class:`~mbopt.control.passivity.PathFollowing` with the reference model and
``alpha3`` set) is what the independent re-simulation runs.
"""

from __future__ import annotations

import logging
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt.control.passivity import PathFollowing
from mbopt.control.quasi_static import NEWTON_STEPS, SymbolicScenario
from mbopt.ocp.design import DesignVariables
from mbopt.ocp.nlp import expand_if_possible
from mbopt.ocp.parameters import Parameters
from mbopt.ocp.problem import OptimalControlProblem

__all__ = ["GAIN_NAMES", "STIFFNESS_COSTS", "closed_loop_problem", "head_force_problem",
           "leg_matrix", "leg_stiffness_deformation", "stiffness_price", "with_leg_stiffness"]

log = logging.getLogger(__name__)

#: Design variables of the gain co-design, in order.
GAIN_NAMES = ("alpha3", "Lambda1", "Lambda2", "Lambda3", "L1", "L2", "L3")

#: Forms of the stiffness price ``J_s``.
STIFFNESS_COSTS = ("linear", "inverse")


class _UnitLegs:
    """A scenario view with ``alpha3 = 1`` and ``A = I``: its symbolic deformation is
    the projected load ``f_q`` of eq 5.76 (the quadrature of the desired deflection),
    to which the leg stiffness is applied symbolically."""

    def __init__(self, follow: PathFollowing) -> None:
        self.model, self.curve, self.variant = follow.model, follow.curve, follow.variant
        self.speed, self.s0, self.alpha3 = follow.speed, follow.s0, 1.0
        self.Lambda, self.L = follow.Lambda, follow.L
        aux = follow.projection
        self._aux: dict[str, Any] = {k: aux[k] for k in ("x", "w", "W", "W1")}
        self._aux["A"] = np.eye(3 * follow.model.n)


def leg_matrix(follow: PathFollowing) -> NDArray[np.float64]:
    """The leg matrix ``H`` of eq 5.76 (block diagonal Gram matrices of the modes).

    Parameters
    ----------
    follow : PathFollowing
        Scenario (its model's shapes and quadrature weights).

    Returns
    -------
    ndarray, shape (3 n, 3 n)
        ``H``; ``(K_bar + alpha3 H)^-1`` is the scenario's projection matrix ``A``.
    """
    m = follow.model
    n = m.n
    H = np.zeros((3 * n, 3 * n))
    for j, Phi in enumerate(m.shapes):
        H[j * n:(j + 1) * n, j * n:(j + 1) * n] = (Phi * m.weights) @ Phi.T
    return H


def with_leg_stiffness(follow: PathFollowing, alpha3: float, *,
                       Lambda: Any = None, L: Any = None) -> PathFollowing:
    """The scenario with another leg stiffness (and gains), on the same model and basis.

    Parameters
    ----------
    follow : PathFollowing
        Reference scenario.
    alpha3 : float
        Leg stiffness.
    Lambda, L : array_like, optional
        Gains (default the scenario's); a 3-vector is a diagonal.

    Returns
    -------
    PathFollowing
        A new scenario (the reference is unchanged).
    """
    def gain(v: Any, default: NDArray[np.float64]) -> NDArray[np.float64]:
        if v is None:
            return np.array(default)
        a = np.asarray(v, dtype=float)
        return np.diag(a) if a.ndim == 1 else a

    return PathFollowing(model=follow.model, curve=follow.curve, speed=follow.speed,
                         alpha3=float(alpha3), Lambda=gain(Lambda, follow.Lambda),
                         L=gain(L, follow.L), s0=follow.s0, nodes=follow.nodes,
                         variant=follow.variant)


def leg_stiffness_deformation(follow: PathFollowing, *, newton_steps: int = NEWTON_STEPS
                              ) -> ca.Function:
    """Quasi-static deformation and head position with a symbolic leg stiffness.

    ``(xi, s*, alpha3) -> (q, head)``: the closest points and the projected load of
    :class:`~mbopt.control.quasi_static.SymbolicScenario` (implicit derivatives), then
    ``q = (K_bar + alpha3 H)^-1 alpha3 f_q`` and the head ``d + u(1) e1 + w(1) e2``.
    At ``alpha3 = follow.alpha3`` it equals :meth:`PathFollowing.quasi_static`.

    Parameters
    ----------
    follow : PathFollowing
        Scenario (consistent variant).
    newton_steps : int
        Closest-point iterations.

    Returns
    -------
    casadi.Function
        Inputs ``xi`` (3), ``s_star``, ``alpha3``; outputs ``q``, ``head``.
    """
    m = follow.model
    n = m.n
    sym = SymbolicScenario(_UnitLegs(follow))  # type: ignore[arg-type]
    xi, s_star, a3 = ca.MX.sym("xi", 3), ca.MX.sym("s_star"), ca.MX.sym("alpha3")
    f, _, _ = sym.deformation(xi, s_star, newton_steps, implicit=True)
    Kb, H = ca.DM(m.stiffness), ca.DM(leg_matrix(follow))
    q = ca.solve(Kb + a3 * H, a3 * f, "symbolicqr")
    th = xi[2]
    e1 = ca.vertcat(ca.cos(th), ca.sin(th))
    e2 = ca.vertcat(-ca.sin(th), ca.cos(th))
    u1 = ca.dot(ca.DM(np.cos(np.arange(1, n + 1) * np.pi)), q[:n])
    w1 = ca.dot(ca.DM(follow.projection["W1"]), q[n:2 * n])
    head = sym.position(xi) + u1 * e1 + w1 * e2
    fun = ca.Function("leg_deformation", [xi, s_star, a3], [q, head],
                      ["xi", "s_star", "alpha3"], ["q", "head"])
    return expand_if_possible(fun)


def stiffness_price(kind: str, price: float, size: int) -> ca.Function | None:
    """The design cost ``J_s`` on the first design variable (``alpha3``).

    Parameters
    ----------
    kind : {"linear", "inverse"}
        ``price * alpha3`` or ``price / alpha3``.
    price : float
        Weight (0: no price).
    size : int
        Number of design variables.

    Returns
    -------
    casadi.Function or None
        ``p -> J_s``, or ``None`` when ``price == 0``.
    """
    if price == 0.0:
        return None
    p = ca.SX.sym("p", size)
    J = price * p[0] if kind == "linear" else price / p[0]
    return ca.Function("stiffness_price", [p], [J], ["p"], ["J"])


def _frame(follow: PathFollowing, dyn: Any, t: Any, xi: Any, dxi: Any, a3: Any
           ) -> tuple[Any, Any, Any, Any]:
    """Rigid blocks and the head's target error at symbolic ``(t, xi, xi', alpha3)``."""
    s_star = follow.s0 + follow.speed * t
    q, head = dyn(xi, s_star, a3)
    Mx, Cx = follow.model.rigid_blocks()(ca.vertcat(xi, q), dxi)
    ev = follow.curve.function(s_star)
    return Mx, Cx, ev[0] - head, ev[3] - xi[2]


def head_force_problem(follow: PathFollowing, *, mesh: NDArray[np.float64],
                       xi0: NDArray[np.float64], force_bound: NDArray[np.float64],
                       force_rate: NDArray[np.float64] | None, budget: float,
                       weight_orientation: float, weight_effort: float,
                       alpha3_bounds: tuple[float, float] | None,
                       alpha3_guess: float | None = None, price: ca.Function | None = None,
                       newton_steps: int = NEWTON_STEPS) -> OptimalControlProblem:
    """The head-force OCP with the leg stiffness a design variable (or a parameter).

    Parameters
    ----------
    follow : PathFollowing
        Scenario (reference model and basis).
    mesh : ndarray
        Control mesh.
    xi0 : ndarray
        Initial rigid coordinates (at rest).
    force_bound : ndarray
        ``F_max``.
    force_rate : ndarray or None
        Largest ``|dF_i/dt|``.
    budget : float
        Bound on ``int |F|^2 dt`` (``inf``: none).
    weight_orientation, weight_effort : float
        ``w_theta`` and ``rho`` (``rho`` is a parameter ``weight_effort`` of the NLP,
        changeable between solves).
    alpha3_bounds : (float, float) or None
        Design box; ``None`` makes ``alpha3`` a parameter (default ``follow.alpha3``,
        before ``weight_effort``), for fixed-stiffness solves with one built NLP.
    alpha3_guess : float, optional
        Initial guess of the design.
    price : casadi.Function, optional
        Stiffness price (:func:`stiffness_price`).
    newton_steps : int
        Closest-point iterations.

    Returns
    -------
    OptimalControlProblem
        Integrals ``(int |F|^2, int |e_head|^2, int e_theta^2)``, the first bounded by
        ``budget``.
    """
    dyn = leg_stiffness_deformation(follow, newton_steps=newton_steps)
    x, F, t, p = ca.MX.sym("x", 6), ca.MX.sym("F", 3), ca.MX.sym("t"), ca.MX.sym("p", 2)
    xi, dxi = x[:3], x[3:]
    Mx, Cx, e, eth = _frame(follow, dyn, t, xi, dxi, p[0])
    ddxi = ca.solve(Mx, F - ca.mtimes(Cx, dxi), "symbolicqr")
    track, orient, eff = ca.sumsqr(e), eth**2, ca.sumsqr(F)
    cost = track + weight_orientation * orient + p[1] * eff
    plant = expand_if_possible(ca.Function(
        "plant_cost_alpha3", [x, F, t, p], [ca.vertcat(dxi, ddxi), cost],
        ["x", "u", "t", "p"], ["xdot", "l"]))
    ints = expand_if_possible(ca.Function(
        "effort_error", [x, F, t, p], [ca.vertcat(eff, track, orient)],
        ["x", "u", "t", "p"], ["c"]))
    design = params = None
    if alpha3_bounds is None:
        params = Parameters(names=["alpha3", "weight_effort"],
                            values=[follow.alpha3, weight_effort])
    else:
        params = Parameters(names=["weight_effort"], values=[weight_effort])
        design = DesignVariables(names=["alpha3"], lower=[alpha3_bounds[0]],
                                 upper=[alpha3_bounds[1]],
                                 guess=None if alpha3_guess is None else [alpha3_guess],
                                 cost=price)
    return OptimalControlProblem(
        dynamics=plant, running_cost=None, mesh=mesh, x0=np.r_[xi0, 0, 0, 0],
        u_lower=-force_bound, u_upper=force_bound, u_rate=force_rate, integrals=ints,
        integral_upper=[budget, np.inf, np.inf], design=design, parameters=params,
        name="head_forces_alpha3")


def closed_loop_problem(follow: PathFollowing, *, mesh: NDArray[np.float64],
                        xi0: NDArray[np.float64], weight_effort: float,
                        bounds: NDArray[np.float64] | None,
                        guess: NDArray[np.float64] | None = None,
                        price: ca.Function | None = None,
                        newton_steps: int = NEWTON_STEPS) -> OptimalControlProblem:
    """The closed loop under the law of eq 5.72 with ``(alpha3, Lambda, L)`` designed.

    ``F = mu_Mx (xi_d'' + Lambda gamma') + mu_Cx (xi_d' + Lambda gamma)
    + L (gamma' + Lambda gamma)`` with diagonal gains, ``gamma = xi_d - xi`` (angle
    wrapped to ``(-pi, pi]``), the target of :meth:`PathFollowing.target`. The problem
    has one control, held at 0 (the law is the only force).

    Parameters
    ----------
    follow : PathFollowing
        Scenario (reference model and basis).
    mesh : ndarray
        Mesh.
    xi0 : ndarray
        Initial rigid coordinates (at rest).
    weight_effort : float
        ``rho`` (a parameter ``weight_effort`` of the NLP, changeable between solves).
    bounds : ndarray, shape (7, 2), or None
        Design box of :data:`GAIN_NAMES`; ``None`` makes them parameters (default
        the scenario's values), for fixed-design solves.
    guess : ndarray, shape (7,), optional
        Initial design.
    price : casadi.Function, optional
        Stiffness price.
    newton_steps : int
        Closest-point iterations.

    Returns
    -------
    OptimalControlProblem
        Integrals ``(int |F|^2, int |e_head|^2)`` (unbounded).
    """
    dyn = leg_stiffness_deformation(follow, newton_steps=newton_steps)
    sym = SymbolicScenario(follow)
    x, u, t, p = ca.MX.sym("x", 6), ca.MX.sym("u"), ca.MX.sym("t"), ca.MX.sym("p", 8)
    xi, dxi = x[:3], x[3:]
    Mx, Cx, e, _ = _frame(follow, dyn, t, xi, dxi, p[0])
    xd, dxd, ddxd, _ = sym.target(t, xi[2])
    g = xd - xi
    g = ca.vertcat(g[:2], g[2] - 2 * np.pi * ca.floor((g[2] + np.pi) / (2 * np.pi)))
    dg = dxd - dxi
    lam, L = ca.diag(p[1:4]), ca.diag(p[4:7])
    F = (ca.mtimes(Mx, ddxd + lam @ dg) + ca.mtimes(Cx, dxd + lam @ g)
         + L @ (dg + lam @ g))
    ddxi = ca.solve(Mx, F - ca.mtimes(Cx, dxi), "symbolicqr")
    track, eff = ca.sumsqr(e), ca.sumsqr(F)
    plant = expand_if_possible(ca.Function(
        "closed_loop", [x, u, t, p], [ca.vertcat(dxi, ddxi), track + p[7] * eff],
        ["x", "u", "t", "p"], ["xdot", "l"]))
    ints = expand_if_possible(ca.Function(
        "effort_error", [x, u, t, p], [ca.vertcat(eff, track)], ["x", "u", "t", "p"], ["c"]))
    start = np.r_[follow.alpha3, np.diag(follow.Lambda), np.diag(follow.L)]
    design = params = None
    if bounds is None:
        params = Parameters(names=[*GAIN_NAMES, "weight_effort"],
                            values=np.r_[start, weight_effort])
    else:
        params = Parameters(names=["weight_effort"], values=[weight_effort])
        b = np.asarray(bounds, dtype=float)
        design = DesignVariables(names=list(GAIN_NAMES), lower=b[:, 0], upper=b[:, 1],
                                 guess=start if guess is None else guess, cost=price)
    return OptimalControlProblem(
        dynamics=plant, running_cost=None, mesh=mesh, x0=np.r_[xi0, 0, 0, 0],
        u_lower=[0.0], u_upper=[0.0], integrals=ints, design=design, parameters=params,
        name="gains_alpha3")
