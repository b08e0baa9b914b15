"""The pieces of an MPC scenario: :func:`build` (the linear MPC: controller's model, the
QP controller, the simulated plant, the plant's cost) and :func:`build_nonlinear` (the
NMPC or RTI of the leg stiffnesses: :class:`~mbopt.mpc.nmpc.NmpcProblem`, controller,
plant, output feedback).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

from mbopt.errors import ConfigError
from mbopt.jobs.mpc.scenario import MpcScenario
from mbopt.jobs.mpc.tables import Actuators, Reference
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.mpc import rti as rti_mod
from mbopt.mpc.actuators import Actuator
from mbopt.mpc.cost import FieldCost, point_outputs
from mbopt.mpc.nmpc import NmpcProblem, NonlinearMpc
from mbopt.mpc.plant import ModelAPlant
from mbopt.mpc.qp import ModelAMpc, MpcSettings
from mbopt.mpc.reference import Reference as ModelReference
from mbopt.profiles.profile import Profile

__all__ = ["MpcBuild", "NonlinearBuild", "build", "build_nonlinear"]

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


def _actuators(a: Actuators) -> tuple[Actuator, ...]:
    acts = [Actuator("force", position=x) for x in a.forces]
    acts += [Actuator("torque", position=x) for x in a.torques]
    acts += [Actuator("force_pattern", pattern=g) for g in a.force_patterns]
    acts += [Actuator("torque_pattern", pattern=g) for g in a.torque_patterns]
    return tuple(acts)


def _plant(sc: MpcScenario, modes: int, gain_scale: float) -> ModelAPlant:
    b, g, r = sc.beam, sc.gains, sc.reference
    m = ShapeTrackingModel(alpha1=b.alpha1, alpha2=b.alpha2, n=modes,
                           normalization=b.normalization, antisymmetric=b.antisymmetric,
                           variant=b.variant, rigid=b.rigid)
    gains: dict[str, Any] = {"alpha3": g.alpha3 * gain_scale, "alpha4": g.alpha4 * gain_scale,
             "alpha_w": g.alpha_w, "alpha_psi": g.alpha_psi}
    if g.omega_star != "fundamental":
        gains["omega_star"] = float(g.omega_star)
    p = m.parameters(**gains)
    ref = ModelReference(shape=r.shape, amplitude=r.amplitude, temporal=r.temporal,
                    frequency=r.frequency)
    return ModelAPlant(m, p, _actuators(sc.actuators), ref)


def build(scenario: MpcScenario) -> MpcBuild:
    """Build the controller and the plant of a scenario.

    Parameters
    ----------
    scenario : MpcScenario
        The scenario (its ``mpc.formulation`` and ``mpc.solver``, ``"auto"`` resolved
        by :func:`mbopt.mpc.formulation.choose_qp` in :class:`~mbopt.mpc.qp.ModelAMpc`).

    Returns
    -------
    MpcBuild
        Model, controller, plant and cost.
    """
    sc = scenario
    mp, cons, pt = sc.mpc, sc.constraints, sc.plant
    model = _plant(sc, sc.beam.modes, 1.0)
    mismatch = pt.modes not in (0, sc.beam.modes) or pt.gain_scale != 1.0
    plant = _plant(sc, pt.modes or sc.beam.modes, pt.gain_scale) \
        if mismatch else model
    cost_m = FieldCost(model, input_weight=mp.input_weight)
    pos = cons.positions
    settings = MpcSettings(
        horizon=mp.horizon, u_lower=-sc.input_bound(), u_upper=sc.input_bound(),
        du_max=mp.du_max or None,
        output_C=point_outputs(model, pos) if pos else None,
        y_lower=cons.y_lower if pos else None, y_upper=cons.y_upper if pos else None,
        soft_penalty=cons.penalty, terminal=mp.terminal)
    ctrl = ModelAMpc(model.discretise(mp.dt), cost_m.Q, cost_m.R, settings,
                     formulation=mp.formulation, solver=mp.solver, eps=mp.eps)
    cost_p = cost_m if plant is model else FieldCost(plant, input_weight=mp.input_weight)
    return MpcBuild(model=model, controller=ctrl, plant=plant, cost=cost_p)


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
    b = sc.beam
    return ShapeTrackingModel(alpha1=b.alpha1, alpha2=b.alpha2, n=modes,
                              normalization=b.normalization,
                              antisymmetric=b.antisymmetric, variant=b.variant,
                              rigid=b.rigid)


def _profile(r: Reference) -> Profile:
    expr = f"({float(r.amplitude)!r}) * ({r.shape})"
    if r.temporal == "sin":
        expr += f" * sin(({float(r.frequency)!r}) * t)"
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
    c, g, est = sc.controller, sc.gains, sc.estimator
    if c.kind not in ("nmpc", "rti"):
        raise ConfigError(f"build_nonlinear needs controller.kind 'nmpc' or 'rti', got "
                          f"{c.kind!r}")
    model = _model(sc, sc.beam.modes)
    pm = sc.plant.modes
    plant = _model(sc, pm) if pm not in (0, sc.beam.modes) else model
    ws = model.omega1 if g.omega_star == "fundamental" else float(g.omega_star)
    problem = NmpcProblem(
        model=model, profile=_profile(sc.reference), horizon=c.horizon, h=c.h,
        substeps=c.substeps, alpha3_bounds=c.alpha3_bounds,
        alpha4_bounds=c.alpha4_bounds, alpha3_rate=c.alpha3_rate,
        alpha4_rate=c.alpha4_rate, alpha_w=g.alpha_w, alpha_psi=g.alpha_psi,
        omega_star=ws, weight_psi=c.weight_psi, weight_u=c.weight_u,
        weight_du=c.weight_du, alpha_nominal=c.alpha_nominal)
    ctl: Any
    if c.kind == "nmpc":
        ctl = NonlinearMpc(problem, max_iter=c.iterations or 200)
    else:
        ctl = rti_mod.RealTimeIteration(problem, qp=c.qp, iterations=c.iterations or 1)
    fb = (rti_mod.OutputFeedback(positions=tuple(est.sensors), noise_std=est.noise_std,
                                 process_std=est.process_std, seed=est.seed,
                                 kind=est.kind, window=est.window)
          if est.kind != "state" else None)
    return NonlinearBuild(problem=problem, controller=ctl, plant=plant, feedback=fb)
