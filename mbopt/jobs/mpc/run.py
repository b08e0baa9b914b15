"""The ``mbopt mpc`` job: build a scenario's controller and plant, run the closed loop.

:func:`build` turns an :class:`~mbopt.jobs.mpc.scenario.MpcScenario` into the controller's
model, the controller, the simulated plant and the plant's cost; :func:`run_mpc` runs
the closed loop and returns an :class:`MpcResult` whose ``to_dict()`` is the JSON
contract (``status`` is ``"failed"`` only when every step's QP failed). With
``[estimator] kind = "kalman"`` or ``"mhe"`` the linear loop is closed through output
feedback (:class:`~mbopt.estimation.output_feedback.LinearOutputFeedback`): ``w`` and ``psi`` of the
plant at the sensors, with noise, and the modal state estimated on the controller's
model.

With ``[controller] kind = "nmpc"`` or ``"rti"`` the scenario is the nonlinear MPC of
model A with the leg stiffnesses as controls (:mod:`mbopt.mpc.nmpc`,
:mod:`mbopt.mpc.rti`): :func:`build_nonlinear` makes the :class:`NmpcProblem` and the
controller, :func:`run_mpc` runs :func:`mbopt.mpc.rti.simulate_closed_loop` (state
feedback, or output feedback through the time-varying Kalman filter with ``[estimator]
kind = "kalman"`` or the moving-horizon estimator with ``kind = "mhe"`` and ``window``,
:func:`mbopt.mpc.nonlinear_loop.loop_estimator`) and returns a
:class:`NonlinearMpcResult` whose ``to_dict()`` has the same contract keys:
``closed_loop_cost`` is then the NLP's stage cost summed on the plant (tracking cost
scaled by the cost of the beam at rest over one horizon, plus the gains'
regularisation), ``max_constraint_violation`` the largest violation of the gains' box
and rate bounds by the applied gains, ``backend`` ``"ipopt"`` or ``"rti-<qp>"``.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt.errors import ConfigError, SolverError
from mbopt.estimation.output_feedback import LinearOutputFeedback
from mbopt.jobs.mpc.scenario import MpcScenario, load_mpc_scenario
from mbopt.jobs.report import ShortRepr
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.mpc import rti as rti_mod
from mbopt.mpc.actuators import Actuator
from mbopt.mpc.closed_loop import (
    VIOLATION_FLOOR,
    ClosedLoopResult,
    plot_closed_loop,
    run_closed_loop,
)
from mbopt.mpc.cost import FieldCost, point_outputs
from mbopt.mpc.nmpc import ControlStep, NmpcProblem, NonlinearMpc
from mbopt.mpc.nonlinear_loop import controller_state_indices
from mbopt.mpc.plant import ModelAPlant
from mbopt.mpc.qp import ModelAMpc, MpcSettings
from mbopt.mpc.reference import Reference
from mbopt.profiles.profile import Profile

__all__ = ["MpcBuild", "MpcResult", "NonlinearBuild", "NonlinearMpcResult", "build",
           "build_nonlinear", "run_mpc"]

log = logging.getLogger(__name__)


def _failure(steps: int, failed: int, cost: float, statuses: list[str]) -> str | None:
    """The failure of a closed-loop run: every step failed, or the loop diverged."""
    if steps and failed == steps:
        return f"every one of the {steps} MPC steps failed ({', '.join(statuses)})"
    if not math.isfinite(cost):
        return (f"the closed loop diverged: closed-loop cost {cost} is not finite "
                f"({failed} of {steps} steps failed)")
    return None


def _raise(failure: str | None, statuses: list[str]) -> None:
    if failure is not None:
        status = statuses[0] if failure.startswith("every") and statuses else "diverged"
        raise SolverError(failure, status=status)


@dataclass(frozen=True)
class MpcBuild:
    """The pieces of a scenario.

    Parameters
    ----------
    model : ModelAPlant
        The controller's model.
    controller : ModelAMpc
        The MPC.
    plant : ModelAPlant
        The simulated plant (``model`` itself without mismatch).
    cost : FieldCost
        Stage cost on the plant.
    """

    model: ModelAPlant
    controller: ModelAMpc
    plant: ModelAPlant
    cost: FieldCost


def _actuators(a: dict[str, Any]) -> tuple[Actuator, ...]:
    acts = [Actuator("force", position=x) for x in a["forces"]]
    acts += [Actuator("torque", position=x) for x in a["torques"]]
    acts += [Actuator("force_pattern", pattern=g) for g in a["force_patterns"]]
    acts += [Actuator("torque_pattern", pattern=g) for g in a["torque_patterns"]]
    return tuple(acts)


def _plant(sc: MpcScenario, modes: int, gain_scale: float) -> ModelAPlant:
    b, g, r = sc["beam"], sc["gains"], sc["reference"]
    m = ShapeTrackingModel(alpha1=b["alpha1"], alpha2=b["alpha2"], n=modes,
                           normalization=b["normalization"], antisymmetric=b["antisymmetric"],
                           variant=b["variant"], rigid=b["rigid"])
    gains = {"alpha3": g["alpha3"] * gain_scale, "alpha4": g["alpha4"] * gain_scale,
             "alpha_w": g["alpha_w"], "alpha_psi": g["alpha_psi"]}
    if g["omega_star"] != "fundamental":
        gains["omega_star"] = float(g["omega_star"])
    p = m.parameters(**gains)
    ref = Reference(shape=r["shape"], amplitude=r["amplitude"], temporal=r["temporal"],
                    frequency=r["frequency"])
    return ModelAPlant(m, p, _actuators(sc["actuators"]), ref)


def build(scenario: MpcScenario, *, backend: str | None = None) -> MpcBuild:
    """Build the controller and the plant of a scenario.

    Parameters
    ----------
    scenario : MpcScenario
        The scenario.
    backend : str, optional
        Override ``mpc.backend``.

    Returns
    -------
    MpcBuild
        Model, controller, plant and cost.
    """
    sc = scenario
    mp, cons, pt = sc["mpc"], sc["constraints"], sc["plant"]
    model = _plant(sc, sc["beam"]["modes"], 1.0)
    mismatch = pt["modes"] not in (0, sc["beam"]["modes"]) or pt["gain_scale"] != 1.0
    plant = _plant(sc, pt["modes"] or sc["beam"]["modes"], pt["gain_scale"]) \
        if mismatch else model
    cost_m = FieldCost(model, input_weight=mp["input_weight"])
    pos = cons["positions"]
    settings = MpcSettings(
        horizon=mp["horizon"], u_lower=-sc.input_bound(), u_upper=sc.input_bound(),
        du_max=mp["du_max"] or None,
        output_C=point_outputs(model, pos) if pos else None,
        y_lower=cons["y_lower"] if pos else None, y_upper=cons["y_upper"] if pos else None,
        soft_penalty=cons["penalty"], terminal=mp["terminal"])
    ctrl = ModelAMpc(model.discretise(mp["dt"]), cost_m.Q, cost_m.R, settings,
                     backend=backend or mp["backend"], eps=mp["eps"])
    cost_p = cost_m if plant is model else FieldCost(plant, input_weight=mp["input_weight"])
    return MpcBuild(model=model, controller=ctrl, plant=plant, cost=cost_p)


@dataclass(frozen=True, repr=False)
class MpcResult(ShortRepr):
    """Outcome of :func:`run_mpc`.

    Parameters
    ----------
    scenario : MpcScenario
        What was run.
    build : MpcBuild
        Its pieces.
    loop : ClosedLoopResult
        Per-step records.
    setup_time : float
        Seconds to build the model and the QP.
    """

    scenario: MpcScenario
    build: MpcBuild
    loop: ClosedLoopResult
    setup_time: float

    @property
    def status(self) -> str:
        """``"failed"`` when every step's QP failed or the closed loop diverged (its cost
        not finite), else ``"ok"``."""
        return "failed" if self.failure is not None else "ok"

    @property
    def failure(self) -> str | None:
        """Why the run failed (:attr:`status`), ``None`` if it did not."""
        lp = self.loop
        return _failure(int(lp.u.shape[0]), lp.failed_steps, lp.closed_loop_cost,
                        sorted(set(lp.status)))

    def raise_if_failed(self) -> None:
        """Raise the run's failure (:attr:`failure`) as a :class:`SolverError`.

        Raises
        ------
        SolverError
            If :attr:`status` is ``"failed"``.
        """
        _raise(self.failure, sorted(set(self.loop.status)))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the ``mbopt mpc --json`` contract).

        Returns
        -------
        dict
            ``per_step_median_s, per_step_max_s, closed_loop_cost,
            max_constraint_violation, failed_steps, backend, status`` and context;
            ``estimator``, ``estimation_rms`` (RMS over the steps of the norm of the
            modal state's estimation error against the plant's state projected on the
            controller's model) and ``estimator_median_s``.
        """
        sc = self.scenario
        lp = self.loop
        st = sorted(set(lp.status))
        umax = sc.input_bound()
        active = int(np.sum(np.any(np.abs(lp.u) >= umax[None, :] * (1 - 1e-6), axis=1)))
        return {
            **lp.to_dict(),
            "status": self.status,
            "scenario": sc.name,
            "modes": sc["beam"]["modes"],
            "plant_modes": self.build.plant.model.n,
            "horizon": sc["mpc"]["horizon"],
            "dt": sc["mpc"]["dt"],
            "inputs": [a.label for a in self.build.model.actuators],
            "input_bound_active_steps": active,
            "solver_statuses": st,
            "setup_s": self.setup_time,
        }

    def tables(self) -> dict[str, dict[str, NDArray[Any]]]:
        """Steps, inputs, states, outputs (``--out``; see
        :func:`~mbopt.jobs.mpc.tables.linear_tables`).

        Returns
        -------
        dict
            ``table -> column -> values``.
        """
        from mbopt.jobs.mpc.tables import linear_tables

        return linear_tables(self)

    def plot(self, path: str | Path) -> Path:
        """Draw the run (see :func:`~mbopt.mpc.closed_loop.plot_closed_loop`).

        Parameters
        ----------
        path : str or Path
            Figure file.

        Returns
        -------
        Path
            The file written.
        """
        labels = [a.kind.replace("_", " ") + (f" x={a.position:g}" if a.position is not None
                                              else f" {a.pattern}")
                  for a in self.build.model.actuators]
        return plot_closed_loop(self.loop, path, cost=self.build.cost, input_labels=labels)


# ------------------------------------------------------------------ NMPC / RTI
@dataclass(frozen=True)
class NonlinearBuild:
    """The pieces of an NMPC or RTI scenario.

    Parameters
    ----------
    problem : NmpcProblem
        The receding-horizon problem (controller model, profile, bounds, weights).
    controller : NonlinearMpc or RealTimeIteration
        The controller.
    plant : ShapeTrackingModel
        The simulated plant (the controller's model or one with more modes).
    feedback : OutputFeedback or None
        Output feedback (``None``: state feedback).
    """

    problem: NmpcProblem
    controller: Any
    plant: ShapeTrackingModel
    feedback: rti_mod.OutputFeedback | None


def _model(sc: MpcScenario, modes: int) -> ShapeTrackingModel:
    b = sc["beam"]
    return ShapeTrackingModel(alpha1=b["alpha1"], alpha2=b["alpha2"], n=modes,
                              normalization=b["normalization"],
                              antisymmetric=b["antisymmetric"], variant=b["variant"],
                              rigid=b["rigid"])


def _profile(r: dict[str, Any]) -> Profile:
    expr = f"({float(r['amplitude'])!r}) * ({r['shape']})"
    if r["temporal"] == "sin":
        expr += f" * sin(({float(r['frequency'])!r}) * t)"
    return Profile(expr, name="reference")


def build_nonlinear(scenario: MpcScenario) -> NonlinearBuild:
    """Build the NMPC or RTI controller and the plant of a scenario.

    Parameters
    ----------
    scenario : MpcScenario
        A scenario with ``controller.kind`` ``"nmpc"`` or ``"rti"``.

    Returns
    -------
    NonlinearBuild
        Problem, controller, plant and feedback.

    Raises
    ------
    ConfigError
        If ``controller.kind`` is ``"linear"``.
    """
    sc = scenario
    c, g, est = sc["controller"], sc["gains"], sc["estimator"]
    if c["kind"] not in ("nmpc", "rti"):
        raise ConfigError(f"build_nonlinear needs controller.kind 'nmpc' or 'rti', got "
                          f"{c['kind']!r}")
    model = _model(sc, sc["beam"]["modes"])
    pm = sc["plant"]["modes"]
    plant = _model(sc, pm) if pm not in (0, sc["beam"]["modes"]) else model
    ws = model.omega1 if g["omega_star"] == "fundamental" else float(g["omega_star"])
    problem = NmpcProblem(
        model=model, profile=_profile(sc["reference"]), horizon=c["horizon"], h=c["h"],
        substeps=c["substeps"], alpha3_bounds=tuple(c["alpha3_bounds"]),
        alpha4_bounds=tuple(c["alpha4_bounds"]), alpha3_rate=c["alpha3_rate"],
        alpha4_rate=c["alpha4_rate"], alpha_w=g["alpha_w"], alpha_psi=g["alpha_psi"],
        omega_star=ws, weight_psi=c["weight_psi"], weight_u=c["weight_u"],
        weight_du=c["weight_du"], alpha_nominal=tuple(c["alpha_nominal"]))
    ctl: Any
    if c["kind"] == "nmpc":
        ctl = NonlinearMpc(problem, max_iter=c["iterations"] or 200)
    else:
        ctl = rti_mod.RealTimeIteration(problem, qp=c["qp"], iterations=c["iterations"] or 1)
    fb = (rti_mod.OutputFeedback(positions=tuple(est["sensors"]), noise_std=est["noise_std"],
                                 process_std=est["process_std"], seed=est["seed"],
                                 kind=est["kind"], window=est["window"])
          if est["kind"] != "state" else None)
    return NonlinearBuild(problem=problem, controller=ctl, plant=plant, feedback=fb)


class _Reporting:
    """A controller that calls ``callback(k)`` after its ``k``-th step (progress)."""

    def __init__(self, inner: Any, callback: Any) -> None:
        self.inner = inner
        self.nlp = inner.nlp
        self.callback = callback
        self.k = 0

    def reset(self, alpha: Any = None) -> None:
        self.inner.reset(alpha)
        self.k = 0

    def step(self, x0: Any, t0: float) -> ControlStep:
        c: ControlStep = self.inner.step(x0, t0)
        if self.callback is not None:
            self.callback(self.k)
        self.k += 1
        return c


def _gain_violation(problem: NmpcProblem, controls: NDArray[np.float64]) -> float:
    """Largest violation of the box and rate bounds by the applied gains."""
    if controls.size == 0:
        return 0.0
    prev = np.vstack([np.asarray(problem.alpha_nominal, dtype=float), controls[:-1]])
    v = np.concatenate([(problem.lower - controls).ravel(), (controls - problem.upper).ravel(),
                        (np.abs(controls - prev) - problem.max_step).ravel()])
    worst = float(max(0.0, v.max()))
    return worst if worst > VIOLATION_FLOOR else 0.0


@dataclass(frozen=True, repr=False)
class NonlinearMpcResult(ShortRepr):
    """Outcome of :func:`run_mpc` for an NMPC or RTI scenario.

    Parameters
    ----------
    scenario : MpcScenario
        What was run.
    build : NonlinearBuild
        Its pieces.
    loop : mbopt.mpc.rti.ClosedLoopResult
        Per-step records.
    setup_time : float
        Seconds to build the NLP and the controller.
    """

    scenario: MpcScenario
    build: NonlinearBuild
    loop: rti_mod.ClosedLoopResult
    setup_time: float

    @property
    def status(self) -> str:
        """``"failed"`` when every step failed or the closed loop diverged, else
        ``"ok"`` (as the linear MPC)."""
        return "failed" if self.failure is not None else "ok"

    @property
    def failure(self) -> str | None:
        """Why the run failed (:attr:`status`), ``None`` if it did not."""
        lp = self.loop
        return _failure(len(lp.statuses), lp.n_failed, lp.cost,
                        sorted(set(lp.solver_statuses)))

    def raise_if_failed(self) -> None:
        """Raise the run's failure (:attr:`failure`) as a :class:`SolverError`.

        Raises
        ------
        SolverError
            If :attr:`status` is ``"failed"``.
        """
        _raise(self.failure, sorted(set(self.loop.solver_statuses)))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the ``mbopt mpc --json`` contract).

        Returns
        -------
        dict
            ``per_step_median_s, per_step_max_s, closed_loop_cost,
            max_constraint_violation, failed_steps, backend, status`` and context
            (``estimation_rms``: RMS over the steps of the norm of the estimate's
            error against the plant's leading modes; ``estimator_median_s``: median
            seconds per step in the estimator, ``None`` under state feedback).
        """
        sc, lp, pb = self.scenario, self.loop, self.build.problem
        at = np.isclose(lp.controls, pb.lower, rtol=0, atol=1e-6 * (pb.upper - pb.lower)) | \
            np.isclose(lp.controls, pb.upper, rtol=0, atol=1e-6 * (pb.upper - pb.lower))
        est = sc["estimator"]["kind"]
        idx = controller_state_indices(self.build.plant, pb.model)
        err = lp.estimates - lp.states[:-1, idx]
        return {
            "steps": len(lp.statuses),
            "closed_loop_cost": lp.cost,
            "per_step_median_s": float(np.median(lp.solve_s)),
            "per_step_max_s": float(np.max(lp.solve_s)),
            "max_constraint_violation": _gain_violation(pb, lp.controls),
            "failed_steps": lp.n_failed,
            "iterations_median": float(np.median(lp.iterations)),
            "backend": "ipopt" if sc["controller"]["kind"] == "nmpc" else lp.controller,
            "status": self.status,
            "controller": sc["controller"]["kind"],
            "estimator": est,
            "estimation_rms": float(np.sqrt(np.mean(np.sum(err ** 2, axis=1)))),
            "estimator_median_s": (float(np.median(lp.estimator_s)) if lp.estimator_s.size
                                   else None),
            "scenario": sc.name,
            "modes": sc["beam"]["modes"],
            "plant_modes": self.build.plant.n,
            "horizon": pb.horizon,
            "dt": pb.h,
            "inputs": ["alpha3", "alpha4"],
            "input_bound_active_steps": int(np.sum(np.any(at, axis=1))),
            "solver_statuses": sorted(set(lp.solver_statuses)),
            "tracking_cost": lp.tracking_cost,
            "alpha_final": lp.controls[-1].tolist(),
            "setup_s": self.setup_time,
        }

    def tables(self) -> dict[str, dict[str, NDArray[Any]]]:
        """Steps, inputs, states, estimates (``--out``; see
        :func:`~mbopt.jobs.mpc.tables.nonlinear_tables`).

        Returns
        -------
        dict
            ``table -> column -> values``.
        """
        from mbopt.jobs.mpc.tables import nonlinear_tables

        return nonlinear_tables(self)

    def plot(self, path: str | Path) -> Path:
        """Draw the gains, the stage cost and the solve times over the run.

        Parameters
        ----------
        path : str or Path
            Figure file (``.png``, ``.pdf``, ``.svg``), written atomically.

        Returns
        -------
        Path
            The file written.
        """
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from mbopt.io.atomic import save_figure

        lp = self.loop
        tk = lp.t[:-1]
        fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
        # the last gain held to the end of its interval
        ax[0].step(lp.t, np.vstack([lp.controls, lp.controls[-1:]]), where="post")
        ax[0].legend(["alpha3", "alpha4"])
        ax[0].set_ylabel("gains")
        ax[1].plot(tk, lp.stage_cost)
        ax[1].set_ylabel("stage cost")
        ax[2].semilogy(tk, np.maximum(lp.solve_s, 1e-7) * 1e3)
        ax[2].set_ylabel("solve time [ms]")
        ax[2].set_xlabel("t")
        fig.suptitle(f"{self.scenario.name}: {self.to_dict()['backend']}")
        try:
            return save_figure(fig, path)
        finally:
            plt.close(fig)


def _run_nonlinear(sc: MpcScenario, callback: Any) -> NonlinearMpcResult:
    t0 = time.perf_counter()
    b = build_nonlinear(sc)
    setup = time.perf_counter() - t0
    loop = rti_mod.simulate_closed_loop(
        _Reporting(b.controller, callback), steps=sc["mpc"]["steps"], plant=b.plant,
        feedback=b.feedback,
        name="nmpc" if sc["controller"]["kind"] == "nmpc" else f"rti-{sc['controller']['qp']}")
    log.info("%s %s: J = %.6g, %d failed steps", sc["controller"]["kind"].upper(), sc.name,
             loop.cost, loop.n_failed)
    return NonlinearMpcResult(scenario=sc, build=b, loop=loop, setup_time=setup)


def run_mpc(scenario: MpcScenario | str | Path, *, steps: int | None = None,
            backend: str | None = None, callback: Any = None
            ) -> MpcResult | NonlinearMpcResult:
    """Run an MPC scenario in closed loop.

    Parameters
    ----------
    scenario : MpcScenario or path
        The scenario or its TOML file.
    steps : int, optional
        Override ``mpc.steps``.
    backend : str, optional
        Override ``mpc.backend`` (linear MPC only).
    callback : callable, optional
        Called with the step index after each step (progress).

    Returns
    -------
    MpcResult or NonlinearMpcResult
        Closed-loop records and summary (:class:`NonlinearMpcResult` for
        ``controller.kind`` ``"nmpc"`` or ``"rti"``).
    """
    sc = scenario if isinstance(scenario, MpcScenario) else load_mpc_scenario(scenario)
    sc = sc.with_steps(steps, backend)
    if sc["controller"]["kind"] != "linear":
        return _run_nonlinear(sc, callback)
    t0 = time.perf_counter()
    b = build(sc)
    setup = time.perf_counter() - t0
    pt, cons, est = sc["plant"], sc["constraints"], sc["estimator"]
    pos = cons["positions"]
    fb = None if est["kind"] == "state" else LinearOutputFeedback(
        kind=est["kind"], sensors=tuple(est["sensors"]), noise_std=est["noise_std"],
        process_std=est["process_std"], window=est["window"], seed=est["seed"])
    loop = run_closed_loop(
        b.controller, b.model, cost=b.cost, steps=sc["mpc"]["steps"], plant=b.plant,
        noise_std=pt["noise_std"], input_disturbance=pt["input_disturbance"] or None,
        delay=pt["delay"], seed=pt["seed"], output_positions=pos or None,
        y_lower=cons["y_lower"] if pos else None, y_upper=cons["y_upper"] if pos else None,
        feedback=fb, callback=callback)
    log.info("MPC %s: J = %.6g, %d failed steps", sc.name, loop.closed_loop_cost,
             loop.failed_steps)
    return MpcResult(scenario=sc, build=b, loop=loop, setup_time=setup)
