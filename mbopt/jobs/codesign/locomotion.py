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
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray
from scipy.integrate import simpson

from mbopt.control.optimal import passivity_guess
from mbopt.control.passivity import PathFollowing
from mbopt.control.quasi_static import NEWTON_STEPS, SymbolicScenario
from mbopt.errors import ConfigError
from mbopt.jobs.report import STATUSES
from mbopt.ocp.collocation import Collocation
from mbopt.ocp.design import DesignVariables
from mbopt.ocp.ipopt import Ipopt, OcpSolver
from mbopt.ocp.nlp import expand_if_possible
from mbopt.ocp.parameters import Parameters
from mbopt.ocp.problem import OptimalControlProblem, geometric_mesh
from mbopt.ocp.result import OcpResult

__all__ = ["GAIN_NAMES", "STIFFNESS_COSTS", "LocomotionCodesignResult", "closed_loop_problem",
           "head_force_problem", "leg_matrix", "leg_stiffness_deformation",
           "run_codesign_locomotion", "stiffness_price", "with_leg_stiffness"]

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


# ---------------------------------------------------------------------------- the job
def _scan_values(bounds: tuple[float, float], k: int) -> NDArray[np.float64]:
    """``k`` log-spaced stiffnesses over the box (ends included)."""
    return np.geomspace(bounds[0], bounds[1], k) if k > 1 else np.array([bounds[0]])[:k]


def _price_value(kind: str, price: float, alpha3: float) -> float:
    """``J_s(alpha3)`` as a number."""
    if price == 0.0:
        return 0.0
    return float(price * alpha3 if kind == "linear" else price / alpha3)


def _own_basis(follow: PathFollowing, alpha3: float) -> PathFollowing:
    """The scenario with the model's modal basis rebuilt at ``alpha3`` too (what a
    ``problems/locomotion`` file with ``legs.alpha3 = alpha3`` runs)."""
    from mbopt.models.floating import FloatingFrameModel

    m = follow.model
    model = FloatingFrameModel(alpha1=m.alpha1, alpha2=m.alpha2, alpha3=float(alpha3), n=m.n,
                               delta=m.delta, frame=m.frame)
    return PathFollowing(model=model, curve=follow.curve, speed=follow.speed,
                         alpha3=float(alpha3), Lambda=follow.Lambda, L=follow.L,
                         s0=follow.s0, nodes=follow.nodes, variant=follow.variant)


@dataclass(frozen=True)
class LocomotionCodesignResult:
    """Outcome of :func:`run_codesign_locomotion`.

    Parameters
    ----------
    name : str
        Problem label.
    t_end : float
        Horizon.
    head_force : dict or None
        The head-force co-design (``alpha3`` with the force trajectory): design, cost
        split, thesis stiffnesses, scan, re-simulation check.
    gains : dict or None
        The gain co-design (``alpha3, Lambda, L``): the same, plus the front.
    status : str
        ``"ok"``.
    wall_s : float
        Wall time of the whole job.
    """

    name: str
    t_end: float
    head_force: dict[str, Any] | None
    gains: dict[str, Any] | None
    status: str = "ok"
    wall_s: float = 0.0

    def __post_init__(self) -> None:
        if self.head_force is None and self.gains is None:
            raise ConfigError("a co-design result needs the head_force or the gains stage")
        if self.status not in STATUSES:
            raise ConfigError(f"status must be one of {STATUSES}, got {self.status!r}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the ``mbopt codesign`` JSON for a model-B file).

        Returns
        -------
        dict
            ``model, scenario, t_end, design, tracking_cost, effort_cost,
            stiffness_cost, cost, thesis_designs, status, solver_status, iterations,
            wall_s`` of the gain co-design (of the head-force one if the gains are
            disabled), and both stages in full under ``"gains"`` and
            ``"head_force"``.
        """
        main = self.gains if self.gains is not None else self.head_force
        if main is None:
            raise ConfigError("the result holds neither stage")
        keys = ("design", "tracking_cost", "effort_cost", "stiffness_cost", "cost",
                "thesis_designs", "solver_status", "iterations")
        return {"model": "B", "scenario": self.name, "t_end": self.t_end,
                "stage": "gains" if self.gains is not None else "head_force",
                **{k: main[k] for k in keys}, "status": self.status,
                "wall_s": self.wall_s, "gains": self.gains, "head_force": self.head_force}


def _head_force_stage(problem: Any, fl: PathFollowing, mesh: NDArray[np.float64],
                      base: Any, t_all: NDArray[np.float64], guess: tuple[Any, Any],
                      method: Collocation, solver: Ipopt) -> dict[str, Any]:
    """Head forces with ``alpha3`` designed; fixed-stiffness solves for the thesis's
    values and the scan (one NLP with ``alpha3`` a parameter); the tracked execution of
    the optimum on the plant."""
    sc, s = problem.scenario, problem.settings
    hf, dz = s["head_force"], s["design"]
    opt = sc.optimal
    bound = np.asarray(opt["force_bound"], dtype=float) if opt.get("force_bound") \
        is not None else np.abs(base.force).max(axis=0)
    bound = np.broadcast_to(bound, (3,)).copy()
    rate = None if opt.get("force_rate") is None else \
        np.broadcast_to(np.asarray(opt["force_rate"], dtype=float), (3,)).copy()
    budget = (1.0 - float(opt.get("effort_margin", 1e-3))) * base.effort \
        if hf["budget"] == "passivity" else np.inf
    box = tuple(dz["alpha3_bounds"])
    kind, c = dz["stiffness_cost"], dz["stiffness_price"]
    common = {"mesh": mesh, "xi0": sc.xi0, "force_bound": bound, "force_rate": rate,
              "budget": budget, "weight_orientation": hf["weight_orientation"],
              "weight_effort": hf["weight_effort"]}
    rho, w_th = hf["weight_effort"], hf["weight_orientation"]

    def split(r: OcpResult, a3: float) -> dict[str, Any]:
        eff, track, orient = (float(v) for v in r.integrals)
        js = _price_value(kind, c, a3)
        return {"design": {"alpha3": a3}, "tracking_cost": track,
                "orientation_cost": w_th * orient, "effort_cost": rho * eff,
                "effort": eff, "stiffness_cost": js,
                "cost": track + w_th * orient + rho * eff + js,
                "solver_status": r.status, "iterations": r.iterations}

    fixed = OcpSolver(head_force_problem(fl, alpha3_bounds=None, **common), method, solver)
    thesis = [split(fixed.solve(guess, parameter_values={"alpha3": a, "weight_effort": rho}),
                    float(a)) for a in dz["thesis_alpha3"]]
    scan = []
    for a in _scan_values(box, s["evidence"]["scan_points"]):
        r = fixed.solve(guess, parameter_values={"alpha3": float(a), "weight_effort": rho})
        scan.append(split(r, float(a)))
    a_ref = float(np.clip(fl.alpha3, *box))
    ocp = head_force_problem(fl, alpha3_bounds=box, alpha3_guess=a_ref,
                             price=stiffness_price(kind, c, 1), **common)
    r = OcpSolver(ocp, method, solver).solve((*guess, [a_ref]))
    a3 = float(r.design["alpha3"])
    out = split(r, a3)
    out.update(nlp_cost=r.cost, thesis_designs=thesis,
               scan=[{"alpha3": p["design"]["alpha3"], "cost": p["cost"]} for p in scan],
               effort_budget=float(budget) if np.isfinite(budget) else None,
               force_bound=bound.tolist(), wall_s=r.wall_s)
    # independent check: execute the plan on the plant (mbopt follow's default
    # execution: feedforward plus the passivity law around the plan), score it
    run = with_leg_stiffness(fl, a3).track(r.t, r.x, r.u, xi0=sc.xi0, t_eval=t_all)
    orient = float(simpson(run.orientation_error**2, x=run.t))  # samples: no integral
    sim_cost = (run.integrated_head_error + w_th * orient + rho * run.effort
                + out["stiffness_cost"])
    out["resimulation"] = {"tracking_cost": run.integrated_head_error,
                           "effort_cost": rho * run.effort, "cost": sim_cost,
                           "relative_difference": abs(sim_cost - out["cost"]) / out["cost"]}
    return out


def _gains_stage(problem: Any, fl: PathFollowing, mesh: NDArray[np.float64],
                 t_all: NDArray[np.float64], guess: tuple[Any, Any], method: Collocation,
                 solver: Ipopt) -> dict[str, Any]:
    """``(alpha3, Lambda, L)`` designed on the closed loop; the thesis's designs, the
    scan of ``alpha3`` at the optimal gains and the re-simulation are simulated."""
    sc, s = problem.scenario, problem.settings
    dz, rho = s["design"], s["gains"]["weight_effort"]
    kind, c = dz["stiffness_cost"], dz["stiffness_price"]
    box = np.array([dz["alpha3_bounds"]] + [dz["Lambda_bounds"]] * 3 + [dz["L_bounds"]] * 3)

    def simulated(f: PathFollowing, weight: float) -> dict[str, Any]:
        run = f.simulate(problem.t_end, xi0=sc.xi0, t_eval=t_all)
        js = _price_value(kind, c, f.alpha3)
        return {"design": {"alpha3": f.alpha3, "Lambda": np.diag(f.Lambda).tolist(),
                           "L": np.diag(f.L).tolist()},
                "tracking_cost": run.integrated_head_error, "effort_cost": weight * run.effort,
                "effort": run.effort, "stiffness_cost": js,
                "cost": run.integrated_head_error + weight * run.effort + js}

    thesis = []
    for a in dz["thesis_alpha3"]:
        d = simulated(with_leg_stiffness(fl, float(a)), rho)
        own = simulated(_own_basis(fl, float(a)), rho)
        d["own_basis"] = {k: own[k] for k in ("tracking_cost", "effort_cost", "cost")}
        thesis.append(d)
    start = np.clip(np.r_[fl.alpha3, np.diag(fl.Lambda), np.diag(fl.L)], box[:, 0], box[:, 1])
    ocp = closed_loop_problem(fl, mesh=mesh, xi0=sc.xi0, weight_effort=rho, bounds=box,
                              guess=start, price=stiffness_price(kind, c, len(GAIN_NAMES)))
    nlp = OcpSolver(ocp, method, solver)
    r = nlp.solve((*guess, start), parameter_values={"weight_effort": rho})

    def split(res: OcpResult, weight: float) -> dict[str, Any]:
        v = np.array([res.design[k] for k in GAIN_NAMES])
        eff, track = (float(x) for x in res.integrals)
        js = _price_value(kind, c, float(v[0]))
        return {"design": {"alpha3": float(v[0]), "Lambda": v[1:4].tolist(),
                           "L": v[4:7].tolist()},
                "tracking_cost": track, "effort_cost": weight * eff, "effort": eff,
                "stiffness_cost": js, "cost": track + weight * eff + js,
                "nlp_cost": res.cost, "solver_status": res.status,
                "iterations": res.iterations, "wall_s": res.wall_s}

    out = split(r, rho)
    v = np.array([r.design[k] for k in GAIN_NAMES])
    sim = simulated(with_leg_stiffness(fl, v[0], Lambda=v[1:4], L=v[4:7]), rho)
    out["resimulation"] = {k: sim[k] for k in ("tracking_cost", "effort_cost", "cost")}
    out["resimulation"]["relative_difference"] = abs(sim["cost"] - out["cost"]) / out["cost"]
    out["thesis_designs"] = thesis
    out["scan"] = [{"alpha3": float(a), "cost": simulated(
        with_leg_stiffness(fl, float(a), Lambda=v[1:4], L=v[4:7]), rho)["cost"]}
        for a in _scan_values(tuple(dz["alpha3_bounds"]), s["evidence"]["scan_points"])]
    front, warm = [], r
    for w in s["evidence"]["front_weights"]:
        warm = nlp.solve(warm, parameter_values={"weight_effort": float(w)})
        p = split(warm, float(w))
        front.append({"weight_effort": float(w), "design": p["design"],
                      "tracking_cost": p["tracking_cost"], "effort": p["effort"],
                      "solver_status": p["solver_status"]})
    out["front"] = front
    return out


def run_codesign_locomotion(problem: Any, *, progress: Any = None
                            ) -> LocomotionCodesignResult:
    """Run the model-B co-design of a :class:`~mbopt.jobs.codesign.locomotion_scenario.
    LocomotionCodesign` problem.

    Parameters
    ----------
    problem : LocomotionCodesign
        The problem (:func:`~mbopt.jobs.codesign.locomotion_scenario.
        load_codesign_locomotion`).
    progress : callable, optional
        Called with the fraction of the stages done.

    Returns
    -------
    LocomotionCodesignResult
        Designs, costs, the thesis's stiffnesses, scans, front and checks.

    Raises
    ------
    SolverError
        If Ipopt (status in the error) or an integrator fails.
    """
    t0 = time.perf_counter()
    sc, s = problem.scenario, problem.settings
    fl, T, cd = sc.controller, problem.t_end, s["codesign"]
    mesh = geometric_mesh(T, dt_max=cd["dt_max"], dt_min=cd["dt_min"], growth=cd["growth"])
    t_all = np.union1d(np.linspace(0.0, T, 201), mesh)
    method = Collocation(degree=cd["degree"])
    solver = Ipopt(max_iter=cd["max_iter"])
    base = fl.simulate(T, xi0=sc.xi0, t_eval=t_all)
    X, U = passivity_guess(base, mesh)
    if progress is not None:
        progress(0.05)
    head = gains = None
    if s["head_force"]["enabled"]:
        head = _head_force_stage(problem, fl, mesh, base, t_all, (X, U), method, solver)
        log.info("head-force co-design: alpha3 = %.4g", head["design"]["alpha3"])
    if progress is not None:
        progress(0.5)
    if s["gains"]["enabled"]:
        gains = _gains_stage(problem, fl, mesh, t_all, (X, np.zeros((len(mesh) - 1, 1))),
                             method, solver)
        log.info("gain co-design: %s", gains["design"])
    if progress is not None:
        progress(1.0)
    return LocomotionCodesignResult(name=problem.name, t_end=T, head_force=head,
                                    gains=gains, wall_s=time.perf_counter() - t0)
