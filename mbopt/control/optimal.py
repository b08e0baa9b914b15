"""Optimal head forces for path following: trajectory optimisation with Ipopt.

The plant is the one the passivity law of :mod:`mbopt.control.passivity` acts on: the
rigid coordinates ``xi = (d1, d2, theta)`` obey ``mu_Mx xi'' + mu_Cx xi' = F`` with
the quasi-static deformation of eq 5.76 in the mass matrix and in the head position.
Here the deformation is written symbolically: the closest points ``s_bar(X1)`` of the
quadrature nodes are ``newton_steps`` safeguarded Newton iterations on
``(eta(s) - P) . eta'(s) = 0`` started from the target ``s*(t)`` shifted back along
the body, so Ipopt sees exact derivatives of the head error with respect to the frame.
The derivatives are those of the implicit function the optimality condition defines
(the converged iterate is frozen and two Newton steps are differentiated,
:meth:`PathFollowing.quasi_static`), not of the iterations, and the dynamics and the
running cost are one function of the OCP (:attr:`OptimalControlProblem.shared`), so
each collocation point computes the closest points once. The OCP::

    minimise   int_0^T |eta(s*) - head|^2 + w_theta (theta_eta(s*) - theta)^2
                       + rho |F|^2 dt
    subject to the plant, rest at t = 0 at the scenario's initial placement,
               |F_i| <= F_max,i, |dF_i/dt| <= rate_i,
               int_0^T |F|^2 dt <= budget

with ``F`` piecewise constant on a mesh refined at ``t = 0`` (the initial error
decays on the passivity loop's time scale). The default budget is the passivity
controller's effort on the same scenario, so the optimum has equal or lower effort by
construction; the forces are then replayed open loop on the numerical plant
(:meth:`PathFollowing.replay`) and scored exactly as the passivity law is. The solver
starts from the passivity trajectory.

On horizons longer than ``window`` the OCP is solved on the initial transient only,
ending on the turnpike (the head held on the path, :mod:`mbopt.control.steady_follow`),
which gives the rest of the mesh; where the turnpike has a kink the OCP is solved again
between turnpike states at the window's price of effort. The cost then hardly grows
with the horizon, for the same optimum (``tests/test_optimal_window.py``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt._validate import count, float_array, nonnegative, positive
from mbopt.control.passivity import PathFollowing, PathFollowingResult, Progress
from mbopt.errors import ConfigError, SolverError
from mbopt.ocp.collocation import Collocation
from mbopt.ocp.ipopt import Ipopt, OcpSolver, Transcription, solve_ocp
from mbopt.ocp.nlp import expand_if_possible
from mbopt.ocp.problem import OptimalControlProblem, geometric_mesh
from mbopt.ocp.result import OcpResult

__all__ = ["HeadForceOCP", "OptimalFollowResult", "passivity_guess", "quasi_static_function"]

log = logging.getLogger(__name__)

# Shares of HeadForceOCP.solve's progress: the baseline run ends at _BASELINE, the OCP
# at _SOLVED (its CPU time dominates), the execution of the plan at 1.
_BASELINE, _SOLVED = 0.05, 0.95


def _phase(progress: Progress | None, lo: float, hi: float) -> Progress | None:
    """``progress`` rescaled to ``[lo, hi]`` (``None`` stays ``None``)."""
    if progress is None:
        return None
    return lambda f: progress(lo + (hi - lo) * f)


def quasi_static_function(follow: PathFollowing, *, newton_steps: int = 6,
                          derivatives: str = "implicit") -> ca.Function:
    """Symbolic quasi-static deformation and head position, ``(xi, s*) -> (q, head)``.

    The same function the fused plant of :meth:`PathFollowing.simulate` is built on
    (:meth:`PathFollowing.quasi_static`, cached on the scenario).

    Parameters
    ----------
    follow : PathFollowing
        Scenario (model, curve, leg stiffness, quadrature nodes).
    newton_steps : int
        Newton iterations for each closest point, from ``s* + (X1 - delta) / |eta'|``.
    derivatives : {"implicit", "unrolled"}
        Derivatives of the implicit closest points (default) or of the iterations.

    Returns
    -------
    casadi.Function
        ``q`` (amplitudes ``(q_u, q_w, q_psi)``, eq 5.76) and the head position.
    """
    return follow.quasi_static(newton_steps=newton_steps, derivatives=derivatives)


def passivity_guess(base: PathFollowingResult, mesh: NDArray[np.float64]
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Initial guess for the head-force OCP from a passivity run.

    Parameters
    ----------
    base : PathFollowingResult
        The passivity run; its output times must contain the mesh.
    mesh : ndarray
        Control mesh.

    Returns
    -------
    X, U : ndarray
        States ``(xi, xi')`` at the mesh (rates by finite differences, rest at t = 0)
        and the interval-mean forces.
    """
    idx = np.searchsorted(base.t, mesh)
    X = np.c_[base.xi[idx], np.gradient(base.xi, base.t, axis=0)[idx]]
    X[0, 3:] = 0.0
    return X, 0.5 * (base.force[idx[:-1]] + base.force[idx[1:]])


@dataclass(frozen=True)
class OptimalFollowResult:
    """Optimised forces, their open-loop replay and the passivity baseline.

    Parameters
    ----------
    replay : PathFollowingResult
        The plant under the optimised forces (``controller = "optimal"``), tracked or
        open loop (``execution``).
    passivity : PathFollowingResult
        The passivity law on the same scenario (warm start and baseline).
    ocp : OcpResult
        Solver output: mesh, node states, forces, status, iterations, time.
    budget : float
        The effort bound used.
    replay_defect : float
        Largest ``|xi|`` difference between the OCP's mesh states and the executed run
        at the mesh times.
    execution : str
        ``"tracking"`` or ``"open-loop"``.
    """

    replay: PathFollowingResult
    passivity: PathFollowingResult
    ocp: OcpResult
    budget: float
    replay_defect: float
    execution: str = "tracking"

    def to_dict(self) -> dict[str, Any]:
        """The ``mbopt follow --controller optimal`` JSON.

        Returns
        -------
        dict
            The follow contract for the optimised forces, the solver status, and the
            passivity baseline's numbers under ``"passivity"``.
        """
        d = self.replay.to_dict()
        d["solver_status"] = self.ocp.status
        base = self.passivity.to_dict()
        d.update(passivity={k: base[k] for k in ("max_head_error", "rms_head_error",
                                                  "max_orientation_error", "effort",
                                                  "integrated_head_error")},
                 effort_budget=self.budget, transcription=self.ocp.method,
                 intervals=len(self.ocp.u), iterations=self.ocp.iterations,
                 solve_s=self.ocp.wall_s, replay_defect=self.replay_defect,
                 execution=self.execution)
        return d


@dataclass(frozen=True)
class HeadForceOCP:
    """Head-force trajectory optimisation on a path-following scenario.

    Parameters
    ----------
    follow : PathFollowing
        Scenario and plant.
    t_end : float
        Horizon.
    dt_max : float
        Longest control interval.
    dt_min : float
        First control interval (the mesh grows geometrically from it).
    growth : float
        Ratio of consecutive intervals in the refined part.
    force_bound : array_like, optional
        ``F_max`` per component (default: the passivity run's peak ``|F_i|``).
    force_rate : array_like, optional
        Largest ``|dF_i/dt|`` (default unbounded).
    weight_orientation : float
        ``w_theta``.
    weight_effort : float
        ``rho``.
    effort_budget : float, optional
        Bound on ``int |F|^2 dt`` (default: the passivity run's effort).
    newton_steps : int
        Closest-point iterations in the symbolic deformation.
    execution : {"tracking", "open-loop"}
        How the optimised forces are applied to the plant: as feedforward with the
        passivity law around the optimal trajectory (:meth:`PathFollowing.track`; the
        feedback vanishes on the plan and removes the drift of an open-loop run), or
        open loop (:meth:`PathFollowing.replay`).
    effort_margin : float
        The default budget is ``(1 - effort_margin)`` times the passivity effort, which
        leaves room for the tracking feedback.
    window : float
        Length of the transient the OCP is solved on; after it the head is held on the
        path (:mod:`mbopt.control.steady_follow`), so the cost does not grow with the
        horizon beyond one evaluation per mesh point. ``0``, or a horizon that ends
        within two intervals of the window, solves the OCP on the whole horizon.
    """

    follow: PathFollowing
    t_end: float
    dt_max: float = 2.5
    dt_min: float = 0.02
    growth: float = 1.2
    force_bound: Any = None
    force_rate: Any = None
    weight_orientation: float = 0.1
    weight_effort: float = 1e-3
    effort_budget: float | None = None
    newton_steps: int = 6
    execution: str = "tracking"
    effort_margin: float = 1e-3
    window: float = 60.0

    def __post_init__(self) -> None:
        from mbopt._validate import choice, real

        choice("execution", self.execution, ("tracking", "open-loop"))
        real("effort_margin", self.effort_margin, minimum=0.0)
        if self.effort_margin >= 1.0:
            raise ConfigError(f"effort_margin must be below 1, got {self.effort_margin}")
        if not isinstance(self.follow, PathFollowing):
            raise ConfigError("follow must be a PathFollowing scenario")
        if self.follow.variant != "consistent":
            raise ConfigError("the head-force OCP is built on the consistent (fixed-frame) "
                              f"plant, got variant {self.follow.variant!r}")
        positive("t_end", self.t_end)
        nonnegative("window", self.window)
        positive("dt_max", self.dt_max)
        positive("dt_min", self.dt_min)
        nonnegative("weight_orientation", self.weight_orientation)
        nonnegative("weight_effort", self.weight_effort)
        if self.effort_budget is not None:
            positive("effort_budget", self.effort_budget)
        count("newton_steps", self.newton_steps, minimum=1, maximum=50)
        for name in ("force_bound", "force_rate"):
            v = getattr(self, name)
            if v is not None:
                a = float_array(name, v).ravel()
                if a.size == 1:
                    a = np.full(3, a[0])
                if a.shape != (3,) or np.any(~(a > 0)):
                    raise ConfigError(f"{name} must be 3 positive numbers, got {v!r}")
                object.__setattr__(self, name, a)

    @property
    def mesh(self) -> NDArray[np.float64]:
        """Control mesh, refined at ``t = 0``."""
        return geometric_mesh(self.t_end, dt_max=self.dt_max, dt_min=self.dt_min,
                              growth=self.growth)

    def problem(self, xi0: NDArray[np.float64], *, force_bound: NDArray[np.float64],
                budget: float, shared: bool = True, derivatives: str = "implicit",
                mesh: NDArray[np.float64] | None = None,
                x_final: NDArray[np.float64] | None = None,
                dxi0: NDArray[np.float64] | None = None) -> OptimalControlProblem:
        """The OCP from rest at ``xi0``.

        Parameters
        ----------
        xi0 : ndarray
            Initial rigid coordinates.
        force_bound : ndarray
            ``F_max``.
        budget : float
            Effort bound.
        shared : bool
            One function ``(x, u, t) -> (x', l)`` for the dynamics and the running
            cost, which evaluates the closest points once (default), or two functions
            that evaluate them each (the earlier formulation, for benchmarks).
        derivatives : {"implicit", "unrolled"}
            Closest-point derivatives (:meth:`PathFollowing.quasi_static`).
        mesh : ndarray, optional
            Control mesh (default :attr:`mesh`; the transient window's part of it).
        x_final : ndarray, optional
            Final state ``(xi, xi')`` to end on (default free).
        dxi0 : ndarray, optional
            Initial rates (default rest).

        Returns
        -------
        OptimalControlProblem
            Dynamics ``(xi, xi') -> (xi', xi'')``, cost and effort integral.
        """
        fl, m = self.follow, self.follow.model
        qs = quasi_static_function(fl, newton_steps=self.newton_steps,
                                   derivatives=derivatives)
        x = ca.MX.sym("x", 6)
        F = ca.MX.sym("F", 3)
        t = ca.MX.sym("t")
        xi, dxi = x[:3], x[3:]
        s_star = fl.s0 + fl.speed * t
        q, head = qs(xi, s_star)
        z = ca.vertcat(xi, q)
        Mx, Cx = m.rigid_blocks()(z, dxi)
        ddxi = ca.solve(Mx, F - ca.mtimes(Cx, dxi), "symbolicqr")
        ev = fl.curve.function(s_star)
        cost = (ca.sumsqr(ev[0] - head) + self.weight_orientation * (ev[3] - xi[2]) ** 2
                + self.weight_effort * ca.sumsqr(F))
        eff = expand_if_possible(ca.Function("effort", [x, F, t], [ca.sumsqr(F)], ["x", "u", "t"],
                                    ["e"]))
        run: ca.Function | None
        if shared:
            dyn = expand_if_possible(ca.Function(
                "plant_cost", [x, F, t], [ca.vertcat(dxi, ddxi), cost], ["x", "u", "t"],
                ["xdot", "l"]))
            run = None
        else:
            dyn = expand_if_possible(ca.Function(
                "plant", [x, F, t], [ca.vertcat(dxi, ddxi)], ["x", "u", "t"], ["xdot"]))
            run = expand_if_possible(ca.Function("cost", [x, F, t], [cost], ["x", "u", "t"],
                                                 ["l"]))
        return OptimalControlProblem(
            dynamics=dyn, running_cost=run, mesh=self.mesh if mesh is None else mesh,
            x0=np.r_[xi0, np.zeros(3) if dxi0 is None else dxi0], xf_lower=x_final,
            xf_upper=x_final,
            u_lower=-force_bound, u_upper=force_bound, u_rate=self.force_rate,
            integrals=eff, integral_upper=[budget], name="head_forces")

    def solve(self, xi0: NDArray[np.float64] | None = None, *,
              method: Transcription | None = None, solver: Ipopt | None = None,
              samples: int = 301, progress: Progress | None = None
              ) -> OptimalFollowResult:
        """Run the passivity baseline, optimise the forces from it, replay them.

        Parameters
        ----------
        xi0 : ndarray, optional
            Initial rigid coordinates (default on the target), at rest.
        method : MultipleShooting or Collocation, optional
            Transcription (default Radau collocation of degree 3: on the full
            a3_20_v0.03 scenario Ipopt takes 1.3 s against 5.4 s for shooting with 4
            RK4 steps, because each shooting interval nests 16 evaluations of the
            symbolic closest points against 3 for collocation).
        solver : Ipopt, optional
            Options (default: Ipopt's adaptive barrier rule, which takes fewer
            iterations from the passivity warm start).
        samples : int
            Output times of both runs.
        progress : callable, optional
            Called with the fraction of the work done (increasing, ending at 1): the
            passivity baseline up to 0.05, the OCP from 0.05 to 0.95 (reported when it
            starts and ends), the execution of the plan up to 1. Cheap, for a progress
            bar.

        Returns
        -------
        OptimalFollowResult
            Optimised and baseline trajectories and numbers.

        Raises
        ------
        SolverError
            If Ipopt or an integrator fails (status and the violated constraint group).
        """
        fl = self.follow
        x0 = fl.target(0.0)[0] if xi0 is None else np.asarray(xi0, dtype=float)
        method = method or Collocation()
        mesh = self.mesh
        out_t = np.linspace(0.0, self.t_end, count("samples", samples, minimum=2))
        t_all = np.union1d(out_t, mesh)
        # the baseline as two runs, on the output times (the numbers of ``mbopt follow``)
        # and on the mesh (the warm start): each is a few CVODES calls (equal steps
        # share one), where their union, unevenly spaced, restarts CVODES at every time
        base = fl.simulate(self.t_end, xi0=x0, t_eval=out_t,
                           progress=_phase(progress, 0.0, _BASELINE / 2))
        at_mesh = fl.simulate(self.t_end, xi0=x0, t_eval=mesh,
                              progress=_phase(progress, _BASELINE / 2, _BASELINE))
        bound = self.force_bound if self.force_bound is not None else \
            np.maximum(np.abs(base.force).max(axis=0), np.abs(at_mesh.force).max(axis=0))
        budget = float(self.effort_budget if self.effort_budget is not None
                       else (1.0 - self.effort_margin) * base.effort)
        # warm start: the passivity trajectory at the mesh and its interval-mean force
        idx = np.searchsorted(t_all, mesh)
        Xg, Ug = passivity_guess(at_mesh, mesh)
        solver = solver or Ipopt(mu_strategy="adaptive")
        res = self._windowed(x0, mesh, at_mesh, Xg, Ug, method=method, solver=solver,
                             bound=bound, budget=budget)
        if res is None:
            log.info("head-force OCP: %d intervals, %s", len(mesh) - 1, method.name)
            ocp = self.problem(x0, force_bound=bound, budget=budget)
            res = solve_ocp(ocp, method, guess=(Xg, Ug), solver=solver)
        if progress is not None:
            progress(_SOLVED)
        execute = _phase(progress, _SOLVED, 1.0)
        if self.execution == "tracking":
            replay = fl.track(res.t, res.x, res.u, xi0=x0, t_eval=t_all, progress=execute)
        else:
            replay = fl.replay(res.t, res.u, xi0=x0, t_eval=t_all, progress=execute)
        defect = float(np.abs(replay.xi[idx] - res.x[:, :3]).max())
        keep = np.searchsorted(t_all, out_t)
        return OptimalFollowResult(replay=replay.subset(keep), passivity=base,
                                   ocp=res, budget=budget, replay_defect=defect,
                                   execution=self.execution)

    def _windowed(self, x0: NDArray[np.float64], mesh: NDArray[np.float64],
                  base: PathFollowingResult, Xg: NDArray[np.float64],
                  Ug: NDArray[np.float64], *, method: Transcription, solver: Ipopt,
                  bound: NDArray[np.float64], budget: float) -> OcpResult | None:
        """The OCP on the transient window ending on the turnpike, then the steady
        tail (:mod:`mbopt.control.steady_follow`); ``None`` when the horizon is within
        the window or the tail does not meet the bounds (then the whole horizon is
        solved)."""
        from dataclasses import replace

        from mbopt.control.steady_follow import steady_tail, turnpike_function

        j = int(np.searchsorted(mesh, self.window - 1e-9 * self.t_end))
        if self.window <= 0.0 or j >= mesh.size - 2:
            return None
        try:
            tail = steady_tail(turnpike_function(self.follow, newton_steps=self.newton_steps),
                               mesh[j:], base.xi[j:])
        except SolverError as exc:
            log.info("%s: solving the whole horizon", exc)
            return None
        h = np.diff(mesh)
        if not (np.all(np.abs(tail.u) <= bound) and tail.effort < budget):
            log.info("the steady tail breaks a force bound or the budget: solving the "
                     "whole horizon")
            return None
        prob = self.problem(x0, force_bound=bound, budget=budget - tail.effort,
                            mesh=mesh[:j + 1], x_final=tail.x[0])
        log.info("head-force OCP on the window [0, %g]: %d intervals, %s; steady tail: "
                 "%d intervals", mesh[j], j, method.name, tail.u.shape[0])
        window = OcpSolver(prob, method, solver)
        res = window.solve((Xg[:j + 1], Ug[:j]))
        X, U = np.r_[res.x, tail.x[1:]], np.r_[res.u, tail.u]
        iters, wall = res.iterations, res.wall_s
        # where the turnpike has a kink, the OCP again between turnpike states at the
        # window's price of effort (the multiplier of its budget): the conditions of
        # optimality of the whole horizon there, with the budget's term priced in
        nu = max(float(res.integral_multipliers[0]), 0.0) if res.integral_multipliers.size \
            else 0.0
        # the priced problem is built once; each span is the same graphs on its mesh
        priced = replace(self, weight_effort=self.weight_effort + nu).problem(
            x0, force_bound=bound, budget=np.inf)
        tail_cost = self.weight_effort * tail.effort
        for a, b in tail.spans(pad=self.window / 3.0):
            ga, gb = a + j, b + j
            e_ab = float(np.sum(U[ga:gb] ** 2 * h[ga:gb, None]))
            end = X[gb] if gb < mesh.size - 1 else None
            local = replace(priced, mesh=mesh[ga:gb + 1], x0=X[ga].copy(), xf_lower=end,
                            xf_upper=end)
            log.info("head-force OCP at a kink of the turnpike: [%g, %g], %d intervals",
                     mesh[ga], mesh[gb], gb - ga)
            r = solve_ocp(local, method, guess=(X[ga:gb + 1], U[ga:gb]), solver=solver)
            e_new = float(r.integrals[0])
            tail_cost += r.cost - nu * e_new - self.weight_effort * e_ab
            iters, wall = iters + r.iterations, wall + r.wall_s
            X[ga:gb + 1], U[ga:gb] = r.x, r.u
        e_tail = float(np.sum(U[j:] ** 2 * h[j:, None]))
        log.info("steady tail effort %.10g (%.10g before the kinks), price %.3g", e_tail,
                 tail.effort, nu)
        if abs(e_tail - tail.effort) > 1e-9 * budget:
            # the kinks moved the tail's effort: the window again with the rest
            if not e_tail < budget:
                return None
            # (the built solver, with the budget's bound moved, from its optimum)
            tr = window.transcribed
            ubg = tr.ubg.copy()
            ubg[tr.groups["integral bounds"]] *= (budget - e_tail) / (budget - tail.effort)
            window.transcribed = replace(tr, ubg=ubg)
            res = window.solve(res)
            iters, wall = iters + res.iterations, wall + res.wall_s
            X[:j + 1], U[:j] = res.x, res.u
        cost = res.cost + tail_cost
        if self.force_rate is not None:
            lim = self.force_rate * (0.5 * (h[:-1] + h[1:]))[:, None]
            if np.any(np.abs(np.diff(U, axis=0)) > lim * (1.0 + 1e-6) + 1e-12):
                log.info("the steady tail breaks the rate limit: solving the whole horizon")
                return None
        return replace(res, t=mesh.copy(), x=X, u=U, cost=cost, iterations=iters,
                       wall_s=wall,
                       integrals=np.array([float(np.sum(U**2 * h[:, None]))]),
                       method=f"{res.method}+steady")
