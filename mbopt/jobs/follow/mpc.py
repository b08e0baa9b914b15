"""``mbopt follow --controller mpc``: the receding-horizon head-force MPC on a follow scenario.

The controller (:class:`mbopt.mpc.head_force.HeadForceMpc`) takes its model, mesh, weights
and limits from the scenario and its ``[optimal]`` table, as ``--controller optimal``
does; the ``[mpc]`` table (:data:`mbopt.mpc.head_force.MPC_SCHEMA`) sets the horizon, the
effort budget's rule and the simulated plant's mismatch and disturbance. The passivity
law runs on the same plant beside it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt.control.follow_result import PathFollowingResult
from mbopt.control.optimal import HeadForceOCP
from mbopt.errors import ConfigError
from mbopt.io.schema import Schema
from mbopt.jobs.follow.run import follow_table
from mbopt.jobs.follow.scenario import FollowScenario
from mbopt.jobs.report import ShortRepr
from mbopt.mpc.head_force import MPC_SCHEMA, HeadForceMpc, passivity_under_disturbance
from mbopt.mpc.head_force_result import HeadForceMpcResult

__all__ = ["FollowMpcOutcome", "run_follow_mpc"]


@dataclass(frozen=True, repr=False)
class FollowMpcOutcome(ShortRepr):
    """A head-force MPC run of a follow scenario, with the passivity law beside it.

    Parameters
    ----------
    mpc : HeadForceMpcResult
        The closed loop.
    passivity : PathFollowingResult
        The passivity law on the same plant and disturbance.
    scenario : str
        Scenario name.
    """

    mpc: HeadForceMpcResult
    passivity: PathFollowingResult
    scenario: str

    def to_dict(self) -> dict[str, Any]:
        """The ``mbopt follow --controller mpc`` JSON.

        Returns
        -------
        dict
            :meth:`HeadForceMpcResult.to_dict`, the passivity numbers under
            ``"passivity"``, ``"scenario"`` and ``"controller"`` (``"mpc"``).
        """
        base = self.passivity.to_dict()
        return {**self.mpc.to_dict(), "scenario": self.scenario, "controller": "mpc",
                "passivity": {k: base[k] for k in ("max_head_error", "rms_head_error",
                                                   "max_orientation_error", "effort",
                                                   "integrated_head_error")}}

    def tables(self) -> dict[str, dict[str, NDArray[Any]]]:
        """The closed loop, its steps and the passivity baseline (``--out``).

        Returns
        -------
        dict
            ``trajectory`` and ``passivity`` (:func:`follow_table`), and ``steps``:
            per MPC step ``t, F1, F2, F3`` (the applied force), ``status,
            iterations, wall_s, objective`` (the plan's predicted cost).
        """
        st = self.mpc.steps
        f = np.array([s.force for s in st], dtype=float).reshape(len(st), 3)
        steps = {"t": np.array([s.t for s in st], dtype=float), "F1": f[:, 0],
                 "F2": f[:, 1], "F3": f[:, 2], "status": np.array([s.status for s in st]),
                 "iterations": np.array([s.iterations for s in st], dtype=int),
                 "wall_s": np.array([s.wall_s for s in st], dtype=float),
                 "objective": np.array([s.objective for s in st], dtype=float)}
        return {"trajectory": follow_table(self.mpc.run), "steps": steps,
                "passivity": follow_table(self.passivity)}


def run_follow_mpc(scenario: FollowScenario, mpc: Mapping[str, Any] | None = None
                   ) -> FollowMpcOutcome:
    """Run a follow scenario under the head-force MPC (the body of a CLI command).

    The controller's model, mesh, weights and limits are the scenario's and its
    ``[optimal]`` table's (as ``mbopt follow --controller optimal``); ``mpc`` is the
    ``[mpc]`` table (:data:`MPC_SCHEMA`).

    Parameters
    ----------
    scenario : FollowScenario
        The scenario.
    mpc : mapping, optional
        The ``[mpc]`` table as parsed (validated here).

    Returns
    -------
    FollowMpcOutcome
        The closed loop and the passivity baseline.

    Raises
    ------
    ConfigError
        If a key is invalid.
    SolverError
        If the plant's integration fails.
    """
    from mbopt.io.schema import validate

    schema: Schema = {"mpc": MPC_SCHEMA}
    # an already validated table carries None for absent optional keys
    given = {k: val for k, val in dict(mpc or {}).items() if val is not None}
    v = validate({"mpc": given}, schema)["mpc"]
    opt = {k: val for k, val in scenario.optimal.items()
           if k not in ("transcription", "substeps", "degree", "max_iter")}
    fl = scenario.controller
    if v["plant_alpha3"] is not None and fl.model.legs is not None:
        raise ConfigError(f"mpc.plant_alpha3 replaces uniform legs, but the scenario has "
                          f"{fl.model.legs.segments} leg segments")
    ocp = HeadForceOCP(follow=fl, t_end=scenario.t_end, **opt)
    bound, budget = HeadForceMpc.limits(ocp, scenario.xi0, samples=scenario.samples)
    if v["effort_budget"] is not None:
        budget = v["effort_budget"]
    horizon = math.inf if v["horizon"] == "whole" else float(v["horizon"])
    ctl = HeadForceMpc(ocp, horizon=horizon, force_bound=bound, effort_budget=budget,
                       max_iter=v["max_iter"], tol=v["tol"], budget_rule=v["budget_rule"],
                       degree=scenario.optimal.get("degree", 3))
    plant = fl
    if v["plant_alpha3"] is not None:
        a3 = v["plant_alpha3"]
        plant = replace(fl, model=replace(fl.model, alpha3=a3), alpha3=a3)
    dist = np.asarray(v["disturbance"], dtype=float)
    res = ctl.run(plant, scenario.xi0, samples=scenario.samples, disturbance=dist)
    law = passivity_under_disturbance(plant, scenario.xi0, scenario.t_end, dist,
                                      samples=scenario.samples)
    return FollowMpcOutcome(mpc=res, passivity=law, scenario=scenario.name)
