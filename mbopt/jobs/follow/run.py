"""Run a path-following scenario (the ``mbopt follow`` job): the passivity law, or
optimal head forces executed on the plant with the passivity baseline beside them."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt.control.passivity import PathFollowingResult
from mbopt.errors import ConfigError
from mbopt.jobs.follow.scenario import FollowScenario
from mbopt.jobs.report import ShortRepr

__all__ = ["CONTROLLERS", "FollowOutcome", "follow_table", "run_follow"]

CONTROLLERS = ("passivity", "optimal")


def follow_table(run: PathFollowingResult) -> dict[str, NDArray[Any]]:
    """A path-following run as one table: a row per output time.

    Parameters
    ----------
    run : PathFollowingResult
        The run.

    Returns
    -------
    dict
        ``t``, the rigid coordinates ``d1, d2, theta``, ``head_error``,
        ``orientation_error``, the head forces ``F1, F2`` and torque ``F3``, and
        ``lyapunov``.
    """
    xi, f = np.asarray(run.xi), np.asarray(run.force)
    return {"t": run.t, "d1": xi[:, 0], "d2": xi[:, 1], "theta": xi[:, 2],
            "head_error": run.head_error, "orientation_error": run.orientation_error,
            "F1": f[:, 0], "F2": f[:, 1], "F3": f[:, 2], "lyapunov": run.lyapunov}


@dataclass(frozen=True, repr=False)
class FollowOutcome(ShortRepr):
    """Outcome of :func:`run_follow`.

    Parameters
    ----------
    scenario : FollowScenario
        What was run.
    result : PathFollowingResult
        The executed run of the chosen controller.
    baseline : PathFollowingResult or None
        The passivity law's run (``controller = "optimal"`` only).
    summary : dict
        JSON-ready numbers (see :meth:`to_dict`).
    solver_status : str or None
        Ipopt's status (``controller = "optimal"`` only).
    """

    scenario: FollowScenario
    result: PathFollowingResult
    baseline: PathFollowingResult | None
    summary: dict[str, Any]
    solver_status: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """The ``mbopt follow --json`` fields.

        Returns
        -------
        dict
            ``max_head_error, rms_head_error, integrated_head_error,
            max_orientation_error, effort, t_end, controller`` and, for the optimal
            controller, the passivity numbers under ``"passivity"`` and the solver's.
        """
        return {**self.summary, "scenario": self.scenario.name}

    def tables(self) -> dict[str, dict[str, NDArray[Any]]]:
        """The executed run and, for the optimal forces, the passivity baseline
        (``--out``).

        Returns
        -------
        dict
            ``trajectory`` (:func:`follow_table`) and ``passivity`` (the same columns)
            when there is a baseline.
        """
        out = {"trajectory": follow_table(self.result)}
        if self.baseline is not None:
            out["passivity"] = follow_table(self.baseline)
        return out


def run_follow(scenario: FollowScenario, *, controller: str = "passivity",
               transcription: str | None = None,
               progress: Callable[[float], None] | None = None) -> FollowOutcome:
    """Run the passivity law, or optimise and execute head forces.

    Parameters
    ----------
    scenario : FollowScenario
        The scenario.
    controller : {"passivity", "optimal"}
        Which controller drives the head.
    transcription : {"collocation", "multiple-shooting"}, optional
        Overrides ``[optimal] transcription``.
    progress : callable, optional
        Called with the fraction of the run done (a progress bar's hook).

    Returns
    -------
    FollowOutcome
        The run and its numbers.

    Raises
    ------
    SolverError
        If Ipopt or the integrator fails.
    """
    if controller not in CONTROLLERS:
        raise ConfigError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    ctl = scenario.controller
    if controller == "passivity":
        res = ctl.simulate(scenario.t_end, samples=scenario.samples, xi0=scenario.xi0,
                           progress=progress)
        return FollowOutcome(scenario, res, None, res.to_dict())
    from mbopt.control.optimal import HeadForceOCP
    from mbopt.ocp import Collocation, Ipopt, MultipleShooting

    opt = dict(scenario.optimal)
    kind = transcription or opt.pop("transcription")
    opt.pop("transcription", None)
    substeps, degree, max_iter = opt.pop("substeps"), opt.pop("degree"), opt.pop("max_iter")
    if kind not in ("collocation", "multiple-shooting"):
        raise ConfigError("transcription must be 'collocation' or 'multiple-shooting', got "
                          f"{kind!r}")
    from mbopt.jobs.follow.memory import check_memory

    check_memory(t_end=scenario.t_end, optimal=scenario.optimal, transcription=kind)
    method = Collocation(degree=degree) if kind == "collocation" else \
        MultipleShooting(substeps=substeps)
    ocp = HeadForceOCP(follow=ctl, t_end=scenario.t_end, **opt)
    # the adaptive barrier rule: 14-17 iterations from the passivity warm start against
    # 19-22 for the monotone one, to the same optimum (tests/test_optimal.py)
    out = ocp.solve(scenario.xi0, method=method,
                    solver=Ipopt(max_iter=max_iter, mu_strategy="adaptive"),
                    samples=scenario.samples, progress=progress)
    d = out.to_dict()
    status = d.pop("solver_status", None)
    return FollowOutcome(scenario, out.replay, out.passivity, d, solver_status=status)
