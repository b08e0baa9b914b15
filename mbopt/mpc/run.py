"""The ``mbopt mpc`` job: build a scenario's controller and plant, run the closed loop.

:func:`build` turns an :class:`~mbopt.mpc.scenario.MpcScenario` into the controller's
model, the controller, the simulated plant and the plant's cost; :func:`run_mpc` runs
the closed loop and returns an :class:`MpcResult` whose ``to_dict()`` is the JSON
contract (``status`` is ``"failed"`` only when every step's QP failed).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.mpc.actuators import Actuator
from mbopt.mpc.closed_loop import ClosedLoopResult, plot_closed_loop, run_closed_loop
from mbopt.mpc.cost import FieldCost, point_outputs
from mbopt.mpc.plant import ModelAPlant
from mbopt.mpc.qp import ModelAMpc, MpcSettings
from mbopt.mpc.reference import Reference
from mbopt.mpc.scenario import MpcScenario, load_mpc_scenario

__all__ = ["MpcBuild", "MpcResult", "build", "run_mpc"]

log = logging.getLogger(__name__)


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
        horizon=mp["horizon"], u_lower=-mp["u_max"], u_upper=mp["u_max"],
        du_max=mp["du_max"] or None,
        output_C=point_outputs(model, pos) if pos else None,
        y_lower=cons["y_lower"] if pos else None, y_upper=cons["y_upper"] if pos else None,
        soft_penalty=cons["penalty"], terminal=mp["terminal"])
    ctrl = ModelAMpc(model.discretise(mp["dt"]), cost_m.Q, cost_m.R, settings,
                     backend=backend or mp["backend"], eps=mp["eps"])
    cost_p = cost_m if plant is model else FieldCost(plant, input_weight=mp["input_weight"])
    return MpcBuild(model=model, controller=ctrl, plant=plant, cost=cost_p)


@dataclass(frozen=True)
class MpcResult:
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
        """``"failed"`` when every step's QP failed, else ``"ok"``."""
        return "failed" if self.loop.failed_steps == self.loop.u.shape[0] else "ok"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the ``mbopt mpc --json`` contract).

        Returns
        -------
        dict
            ``per_step_median_s, per_step_max_s, closed_loop_cost,
            max_constraint_violation, failed_steps, backend, status`` and context.
        """
        sc = self.scenario
        lp = self.loop
        st = sorted(set(lp.status))
        umax = sc["mpc"]["u_max"]
        active = int(np.sum(np.any(np.abs(lp.u) >= umax * (1 - 1e-6), axis=1)))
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
        return plot_closed_loop(self.loop, path, cost=self.build.cost)


def run_mpc(scenario: MpcScenario | str | Path, *, steps: int | None = None,
            backend: str | None = None, callback: Any = None) -> MpcResult:
    """Run an MPC scenario in closed loop.

    Parameters
    ----------
    scenario : MpcScenario or path
        The scenario or its TOML file.
    steps : int, optional
        Override ``mpc.steps``.
    backend : str, optional
        Override ``mpc.backend``.
    callback : callable, optional
        Called with the step index after each step (progress).

    Returns
    -------
    MpcResult
        Closed-loop records and summary.
    """
    sc = scenario if isinstance(scenario, MpcScenario) else load_mpc_scenario(scenario)
    sc = sc.with_steps(steps, backend)
    t0 = time.perf_counter()
    b = build(sc)
    setup = time.perf_counter() - t0
    pt, cons = sc["plant"], sc["constraints"]
    pos = cons["positions"]
    loop = run_closed_loop(
        b.controller, b.model, cost=b.cost, steps=sc["mpc"]["steps"], plant=b.plant,
        noise_std=pt["noise_std"], input_disturbance=pt["input_disturbance"] or None,
        delay=pt["delay"], seed=pt["seed"], output_positions=pos or None,
        y_lower=cons["y_lower"] if pos else None, y_upper=cons["y_upper"] if pos else None,
        callback=callback)
    log.info("MPC %s: J = %.6g, %d failed steps", sc.name, loop.closed_loop_cost,
             loop.failed_steps)
    return MpcResult(scenario=sc, build=b, loop=loop, setup_time=setup)
