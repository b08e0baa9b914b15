"""Receding-horizon head-force control of model B (MPC on the quasi-static plant).

At each sampling instant ``t_k`` (the points of the head-force OCP's control mesh,
:attr:`mbopt.control.optimal.HeadForceOCP.mesh`) the controller solves the head-force
OCP of :mod:`mbopt.control.optimal` over the mesh intervals that start in
``[t_k, t_k + H)`` from the plant's current state ``(xi, xi')``, applies the first
interval's force to the plant (the fused CVODES plant that ``mbopt follow`` scores its
runs on, :class:`mbopt.control.fused_plant.FusedPlant`), and repeats::

    minimise   sum_i int_{t_i}^{t_i + h_i} |eta(s*) - head|^2
                        + w_theta (theta_eta(s*) - theta)^2 + rho |F|^2 dt
    subject to the quasi-static plant from (xi, xi')(t_k),
               |F_i| <= F_max,i,  |F_{i+1} - F_i| <= rate (h_i + h_{i+1}) / 2
               (F_{-1}: the force applied on the previous interval),
               sum_i int |F|^2 dt <= b_k   (b_k: a share of B - spent, budget_rule)

The NLP (:class:`~mbopt.mpc.head_force_nlp.HeadForceHorizon`, in
:mod:`mbopt.mpc.head_force_nlp`) is Radau collocation (the interval function of
:class:`mbopt.ocp.collocation.Collocation` on :meth:`HeadForceOCP.problem`'s dynamics
and cost) over ``N`` slots, built ONCE: the current state, the interval lengths ``h_i``
(absolute times ``t_k + sum h``), the previous force and the horizon's effort budget are
its parameters. Windows shorter than ``N`` intervals (near the end, or with the whole
remaining time as horizon: a shrinking horizon) pad the NLP with intervals of zero
length, whose states are held and whose forces are pinned to the last live force (by the
rate limit, and a ``1e-6 |F|^2`` term). Each step is warm-started from the shifted
previous solution (primal and dual); a failed step applies the previous plan shifted.
With ``horizon = inf`` and no mismatch, the closed loop is the open-loop optimum
re-solved along its own trajectory (Bellman's principle), so it reproduces ``mbopt
follow --controller optimal`` to the transcription accuracy.
:func:`mbopt.jobs.follow.mpc.run_follow_mpc` is the body of a follow command with an
``[mpc]`` table (:data:`MPC_SCHEMA`), model mismatch and disturbance included.
"""

from __future__ import annotations

import logging
import math
from dataclasses import replace
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt._validate import choice, count, float_array, positive
from mbopt.control.follow_result import PathFollowingResult, ProgressReporter
from mbopt.control.fused_plant import P_FF, FusedPlant
from mbopt.control.optimal import HeadForceOCP, passivity_guess
from mbopt.control.passivity import PathFollowing
from mbopt.errors import ConfigError, SolverError
from mbopt.io.schema import Key
from mbopt.mpc.head_force_nlp import HeadForceHorizon
from mbopt.mpc.head_force_result import (
    REPLAY_TOLERANCE,
    HeadForceMpcResult,
    MpcStep,
    executed_objective,
)
from mbopt.ocp.ipopt import IPOPT_SUCCESS, run_nlpsol

__all__ = ["BUDGET_RULES", "MPC_SCHEMA", "HeadForceHorizon", "HeadForceMpc",
           "passivity_under_disturbance"]

log = logging.getLogger(__name__)

#: Effort bounds of a window (:class:`HeadForceMpc`).
BUDGET_RULES = ("pro-rata", "remaining", "none")

class HeadForceMpc:
    """Receding-horizon head-force control on the quasi-static plant.

    Parameters
    ----------
    ocp : HeadForceOCP
        The controller's model (its scenario), mesh, weights and limits.
    horizon : float
        ``H`` in time units; ``inf``: the whole remaining time (shrinking horizon).
    force_bound : array_like, shape (3,)
        ``F_max`` (resolve the OCP's default with :meth:`limits`).
    effort_budget : float
        ``B``, the bound on the run's effort.
    max_iter : int
        Ipopt iterations per step.
    tol : float
        Ipopt tolerance.
    warm_start : bool
        Warm-start Ipopt from the shifted primal and dual solution.
    budget_rule : {"pro-rata", "remaining", "none"}
        Effort bound of a window: ``(B - spent) (t_end_window - t_k) / (T - t_k)``
        (default), ``B - spent``, or none (only the ``rho |F|^2`` term). The first two
        are equal for the shrinking horizon. ``"remaining"`` guarantees a run's effort
        at most ``B``, but a short horizon spends the budget early and then cannot
        follow (the plant needs force to move against its damping).
    degree : int
        Radau collocation degree.
    """

    def __init__(self, ocp: HeadForceOCP, *, horizon: float, force_bound: Any,
                 effort_budget: float, max_iter: int = 200, tol: float = 1e-8,
                 warm_start: bool = True, budget_rule: str = "pro-rata",
                 degree: int = 3) -> None:
        self.budget_rule = choice("budget_rule", budget_rule, BUDGET_RULES)
        if not isinstance(ocp, HeadForceOCP):
            raise ConfigError(f"ocp must be a HeadForceOCP, got {type(ocp).__name__}")
        self.horizon = float(horizon)
        if not self.horizon > 0:
            raise ConfigError(f"horizon must be positive (inf: shrinking), got {horizon!r}")
        self.ocp, self.mesh = ocp, ocp.mesh
        self.budget = positive("effort_budget", effort_budget)
        h = np.diff(self.mesh)
        self.windows = [self._window(k) for k in range(h.size)]
        N = max(len(w) for w in self.windows)
        self.nlp = HeadForceHorizon(ocp, intervals=N, force_bound=np.asarray(
            force_bound, dtype=float), degree=degree)
        self.warm_start = warm_start
        opts: dict[str, Any] = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                                "ipopt.max_iter": count("max_iter", max_iter),
                                "ipopt.tol": positive("tol", tol)}
        self.cold = ca.nlpsol("head_force_mpc_cold", "ipopt", self.nlp.nlp, opts)
        opts.update({"ipopt.warm_start_init_point": "yes",
                     "ipopt.warm_start_bound_push": 1e-9,
                     "ipopt.warm_start_bound_frac": 1e-9,
                     "ipopt.warm_start_slack_bound_push": 1e-9,
                     "ipopt.warm_start_slack_bound_frac": 1e-9,
                     "ipopt.warm_start_mult_bound_push": 1e-9, "ipopt.mu_init": 1e-5})
        self.warm = ca.nlpsol("head_force_mpc", "ipopt", self.nlp.nlp, opts) \
            if warm_start else self.cold

    @staticmethod
    def limits(ocp: HeadForceOCP, xi0: NDArray[np.float64], *, samples: int = 301
               ) -> tuple[NDArray[np.float64], float]:
        """The force bound and effort budget :meth:`HeadForceOCP.solve` would use.

        Parameters
        ----------
        ocp : HeadForceOCP
            The OCP (explicit ``force_bound``/``effort_budget`` are returned as given).
        xi0 : ndarray
            Initial rigid coordinates.
        samples : int
            Output samples of the passivity baseline (as in ``solve``).

        Returns
        -------
        force_bound, effort_budget
            ``F_max`` and ``B``.
        """
        x0 = np.asarray(xi0, dtype=float)
        # the two baseline runs of HeadForceOCP.solve: output times, then the mesh
        base = ocp.follow.simulate(ocp.t_end, xi0=x0,
                                   t_eval=np.linspace(0.0, ocp.t_end, samples))
        at_mesh = ocp.follow.simulate(ocp.t_end, xi0=x0, t_eval=ocp.mesh)
        bound = ocp.force_bound if ocp.force_bound is not None else \
            np.maximum(np.abs(base.force).max(axis=0), np.abs(at_mesh.force).max(axis=0))
        budget = float(ocp.effort_budget if ocp.effort_budget is not None
                       else (1.0 - ocp.effort_margin) * base.effort)
        return np.asarray(bound, dtype=float), budget

    def _window_budget(self, k: int, n: int, spent: float) -> float:
        tm, left = self.mesh, max(self.budget - spent, 0.0)
        if self.budget_rule == "none":
            return 1e20
        if self.budget_rule == "remaining":
            return left
        return left * min(1.0, float(tm[k + n] - tm[k]) / float(tm[-1] - tm[k]))

    def _window(self, k: int) -> NDArray[np.float64]:
        tm = self.mesh
        j = int(np.searchsorted(tm, tm[k] + self.horizon * (1 + 1e-12), side="right")) - 1
        return np.diff(tm[k:max(j, k + 1) + 1])

    def run(self, plant: PathFollowing, xi0: NDArray[np.float64], *,
            samples: int = 301, rtol: float = 1e-9,
            guess: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
            disturbance: Any = None) -> HeadForceMpcResult:
        """Close the loop on ``plant`` from rest at ``xi0``.

        Parameters
        ----------
        plant : PathFollowing
            The simulated plant (the controller's scenario, or a mismatched one).
        xi0 : ndarray
            Initial rigid coordinates.
        samples : int
            Output samples of the scored run.
        rtol : float
            Integrator tolerance (as :meth:`PathFollowing.replay`).
        guess : (X, U), optional
            Node states ``(N + 1, 6)`` and forces ``(N, 3)`` on the whole mesh for the
            first solve (default: the controller's passivity run).
        disturbance : array_like, shape (3,), optional
            Constant force added to the applied force on the plant (not known to the
            controller); the result's ``effort`` is the controller's ``int |F|^2 dt``.

        Returns
        -------
        HeadForceMpcResult
            The run, its steps and numbers.

        Raises
        ------
        ConfigError
            If the plant, the initial state, the guess or the disturbance is invalid.
        SolverError
            If the plant's integration fails, or the plant leaves the branch of the
            symbolic closest points (checked after every step against a Newton polish
            and a scan of the curve, :meth:`FusedPlant.projection_defect`).
        """
        if not isinstance(plant, PathFollowing) or plant.variant != "consistent":
            raise ConfigError("plant must be a consistent-variant PathFollowing")
        nlp, tm = self.nlp, self.mesh
        dist = np.zeros(3) if disturbance is None else float_array(
            "disturbance", disturbance).ravel()
        if dist.shape != (3,) or not np.all(np.isfinite(dist)):
            raise ConfigError(f"disturbance must be 3 finite numbers, got {dist.tolist()}")
        xi_start = float_array("xi0", xi0).ravel()
        if xi_start.shape != (3,) or not np.all(np.isfinite(xi_start)):
            raise ConfigError(f"xi0 must be 3 finite numbers, got {xi_start.tolist()}")
        x_start = np.r_[xi_start, 0.0, 0.0, 0.0]
        if guess is None:
            base = self.ocp.follow.simulate(self.ocp.t_end, xi0=x_start[:3],
                                            t_eval=np.union1d(tm, np.linspace(
                                                0, self.ocp.t_end, 11)))
            guess = passivity_guess(base, tm)
        Xg, Ug = (np.asarray(a, dtype=float) for a in guess)
        if Xg.shape != (tm.size, 6) or Ug.shape != (tm.size - 1, 3):
            raise ConfigError(f"guess must be node states ({tm.size}, 6) and forces "
                              f"({tm.size - 1}, 3), got {Xg.shape} and {Ug.shape}")
        fused = FusedPlant(plant)
        plant_fun = fused.plant()
        y = np.r_[x_start, 0.0, 0.0]
        u_prev, h_prev, spent = np.zeros(3), math.inf, 0.0
        z = lam_g = lam_x = None
        forces, steps, ys = [], [], [y.copy()]
        for k, hw in enumerate(self.windows):
            n = len(hw)
            t0 = float(tm[k])
            p = nlp.parameters(y[:6], t0, hw, h_prev=h_prev, u_prev=u_prev,
                               budget=self._window_budget(k, n, spent))
            if z is None:
                idx = np.r_[np.arange(k, k + n + 1), np.full(nlp.N - n, k + n)]
                z0 = nlp.pack(Xg[idx], Ug[np.minimum(idx[:-1], len(Ug) - 1)])
            args: dict[str, Any] = {"x0": z0 if z is None else z, "p": p, "lbx": nlp.lbx,
                                    "ubx": nlp.ubx, "lbg": nlp.lbg, "ubg": nlp.ubg}
            solver = self.cold
            if z is not None and self.warm_start and lam_g is not None:
                args.update(lam_g0=lam_g, lam_x0=lam_x)
                solver = self.warm
            sol, st, status, wall = run_nlpsol(solver, **args)
            zs = np.asarray(sol["x"]).ravel()
            ok = status in IPOPT_SUCCESS and bool(np.all(np.isfinite(zs)))
            if ok:
                z, lam_g, lam_x = zs, np.asarray(sol["lam_g"]).ravel(), \
                    np.asarray(sol["lam_x"]).ravel()
                obj = float(sol["f"])
            else:
                log.warning("head-force MPC step at t=%.4g failed (%s): applying the "
                            "previous plan", t0, status)
                z = np.asarray(args["x0"], dtype=float)
                lam_g = lam_x = None
                obj = float("nan")
            F = np.clip(nlp.unpack(z)[1][0], -nlp.force_bound, nlp.force_bound)
            steps.append(MpcStep(t=t0, force=F.copy(), status="ok" if ok else "failed",
                                 solver_status=status, iterations=int(st.get("iter_count", -1)),
                                 wall_s=wall, objective=obj, intervals=n))
            forces.append(F)
            # apply the first force over [t_k, t_k+1] on the plant
            t1 = float(tm[k + 1])
            P = FusedPlant.law_params("replay", np.array([t0, t1]), (F + dist)[None, :])
            try:
                y = np.asarray(fused.cvodes(rtol, rtol * 1e-3, 1)(
                    x0=y, p=np.r_[t0, t1 - t0, P[0]])["xf"]).ravel()
            except RuntimeError as exc:
                raise SolverError(f"integration of the plant failed on [{t0:g}, {t1:g}]: "
                                  f"{str(exc).strip()[-200:]}",
                                  status="integrator_failed") from None
            s_bar = np.asarray(plant_fun(t1, y, P[0])[5]).reshape(1, -1)
            if fused.projection_defect(y[None, :3], s_bar) is not None:
                raise SolverError(f"the plant left the closest branch of the symbolic "
                                  f"closest points at t = {t1:g} (the state is off the "
                                  "path); the MPC run is not scored",
                                  status="projection_failed")
            ys.append(y.copy())
            spent += float(F @ F) * (t1 - t0)
            u_prev, h_prev = F, t1 - t0
            if lam_g is not None and lam_x is not None:
                z, lam_g, lam_x = nlp.shift(z, lam_g, lam_x)
            else:
                z = nlp.shift(z, np.zeros(nlp.lbg.size), np.zeros(nlp.lbx.size))[0]
        U = np.array(forces)
        out_t = np.union1d(np.linspace(0.0, float(tm[-1]), count("samples", samples,
                                                                 minimum=2)), tm)
        run, defect = self._score(fused, tm, U + dist, ys, out_t, rtol)
        effort = float(np.sum(np.sum(U**2, axis=1) * np.diff(tm)))  # exact: U is constant
        run = replace(run, effort=effort, force=run.force - dist)
        if defect > REPLAY_TOLERANCE:
            log.warning("the output integration departs from the step-by-step closed "
                        "loop by %.3g", defect)
        return HeadForceMpcResult(run=run, mesh=tm.copy(), forces=U, steps=tuple(steps),
                                  horizon=float(self.horizon),
                                  objective=executed_objective(run, self.ocp), replay_defect=defect)


    @staticmethod
    def _score(fused: FusedPlant, tm: NDArray[np.float64], F: NDArray[np.float64],
               ys: list[NDArray[np.float64]], out_t: NDArray[np.float64], rtol: float
               ) -> tuple[PathFollowingResult, float]:
        """The closed loop at the output times: each mesh interval integrated again from
        the plant state the controller saw (an open-loop replay of the applied forces
        would not be the controlled run: on long runs it drifts from it), and the
        largest ``|xi|`` gap between the interval ends and the next states."""
        parts, gap = [], 0.0
        for k in range(tm.size - 1):
            ts = out_t[(out_t >= tm[k]) & (out_t <= tm[k + 1])]
            P = FusedPlant.law_params("replay", tm[k:k + 2], F[k:k + 1])
            res, _ = fused.run(ts, tm[k:k + 2], P, ys[k], rtol=rtol, atol=rtol * 1e-3,
                               controller="mpc", progress=ProgressReporter(None, 1.0))
            gap = max(gap, float(np.abs(res.xi[-1] - ys[k + 1][:3]).max()))
            parts.append(res if k == 0 else res.subset(np.arange(1, ts.size)))
        last = parts[-1]
        run = PathFollowingResult(
            t=np.concatenate([r.t for r in parts]), xi=np.vstack([r.xi for r in parts]),
            head_error=np.concatenate([r.head_error for r in parts]),
            orientation_error=np.concatenate([r.orientation_error for r in parts]),
            force=np.vstack([r.force for r in parts]),
            lyapunov=np.concatenate([r.lyapunov for r in parts]), effort=last.effort,
            integrated_head_error=last.integrated_head_error, controller="mpc")
        return run, gap


def passivity_under_disturbance(plant: PathFollowing, xi0: NDArray[np.float64], t_end: float,
                                disturbance: Any, *, samples: int = 301, rtol: float = 1e-7
                                ) -> PathFollowingResult:
    """The passivity law (eq 5.72) on ``plant`` with a constant force added to its output.

    The baseline of a disturbed MPC run: the fused plant of
    :meth:`PathFollowing.simulate` with the disturbance as its feedforward input.

    Parameters
    ----------
    plant : PathFollowing
        The plant and the law's gains.
    xi0 : ndarray
        Initial rigid coordinates (at rest).
    t_end : float
        Horizon.
    disturbance : array_like, shape (3,)
        Constant force added to the law's.
    samples : int
        Output samples.
    rtol : float
        Integrator tolerance (as :meth:`PathFollowing.simulate`).

    Returns
    -------
    PathFollowingResult
        The run; ``force`` is the law's and ``effort`` the law's ``int |F|^2 dt`` by the
        trapezoidal rule on the output samples.

    Raises
    ------
    SolverError
        If CVODES fails.
    """
    dist = float_array("disturbance", disturbance).ravel()
    if dist.shape != (3,) or not np.all(np.isfinite(dist)):
        raise ConfigError(f"disturbance must be 3 finite numbers, got {dist.tolist()}")
    ts = np.linspace(0.0, positive("t_end", t_end), count("samples", samples, minimum=2))
    P = FusedPlant.law_params("passivity")
    P[0, P_FF:P_FF + 3] = dist
    y0 = np.r_[np.asarray(xi0, dtype=float), np.zeros(5)]
    res, _ = FusedPlant(plant).run(ts, np.array([0.0, t_end]), P, y0, rtol=rtol,
                                   atol=rtol * 1e-2, controller="passivity",
                                   progress=ProgressReporter(None, t_end))
    F = res.force - dist
    f2 = np.sum(F**2, axis=1)
    effort = float(np.sum(0.5 * (f2[1:] + f2[:-1]) * np.diff(ts)))
    return replace(res, force=F, effort=effort)


#: The keys of the ``[mpc]`` table of a follow scenario (:func:`run_follow_mpc`).
MPC_SCHEMA: dict[str, Key] = {
    "horizon": Key("float_or_choice", 10.0, minimum=0.0, strict=True, maximum=1e5,
                   choices=("whole",), doc="H; \"whole\": the remaining time"),
    "budget_rule": Key("str", "pro-rata", choices=BUDGET_RULES),
    "effort_budget": Key("float", None, minimum=0.0, strict=True, maximum=1e12,
                         doc="default: the [optimal] budget"),
    "max_iter": Key("int", 200, minimum=1, maximum=100_000),
    "tol": Key("float", 1e-8, minimum=0.0, strict=True, maximum=1.0),
    "plant_alpha3": Key("float", None, minimum=0.0, strict=True, maximum=1e4,
                        doc="leg stiffness of the simulated plant (model mismatch)"),
    "disturbance": Key("floats", (0.0, 0.0, 0.0), minimum=-1e3, maximum=1e3, length=(3,),
                       doc="constant force added on the plant"),
}
