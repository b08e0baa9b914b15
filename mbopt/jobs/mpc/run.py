"""The ``mbopt mpc`` job: build a scenario's controller and plant, run the closed loop.

:func:`~mbopt.jobs.mpc.build.build` turns an :class:`~mbopt.jobs.mpc.scenario.MpcScenario`
into the controller's model, the controller, the simulated plant and the plant's cost;
:func:`run_mpc` runs the closed loop and returns an
:class:`~mbopt.jobs.mpc.result.MpcResult` whose ``to_dict()`` is the JSON
contract (``status`` is ``"failed"`` only when every step's QP failed). With
``[estimator] kind = "kalman"`` or ``"mhe"`` the linear loop is closed through output
feedback (:class:`~mbopt.estimation.output_feedback.LinearOutputFeedback`): ``w`` and ``psi`` of the
plant at the sensors, with noise, and the modal state estimated on the controller's
model.

With ``[controller] kind = "nmpc"`` or ``"rti"`` the scenario is the nonlinear MPC of
model A with the leg stiffnesses as controls (:mod:`mbopt.mpc.nmpc`,
:mod:`mbopt.mpc.rti`): :func:`~mbopt.jobs.mpc.build.build_nonlinear` makes the
:class:`~mbopt.mpc.nmpc.NmpcProblem` and the controller, :func:`run_mpc` runs
:func:`mbopt.mpc.rti.simulate_closed_loop` (state feedback, or output feedback through
the time-varying Kalman filter with ``[estimator] kind = "kalman"`` or the
moving-horizon estimator with ``kind = "mhe"`` and ``window``,
:func:`mbopt.mpc.nonlinear_loop.loop_estimator`) and returns a
:class:`~mbopt.jobs.mpc.result.NonlinearMpcResult` whose ``to_dict()`` has the same
contract keys: ``closed_loop_cost`` is then the NLP's stage cost summed on the plant
(tracking cost scaled by the cost of the beam at rest over one horizon, plus the gains'
regularisation), ``max_constraint_violation`` the largest violation of the gains' box
and rate bounds by the applied gains, ``backend`` ``"ipopt"`` or ``"rti-<qp>"``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mbopt.estimation.output_feedback import LinearOutputFeedback
from mbopt.jobs.mpc.build import build, build_nonlinear
from mbopt.jobs.mpc.result import MpcResult, NonlinearMpcResult
from mbopt.jobs.mpc.scenario import MpcScenario
from mbopt.mpc import rti as rti_mod
from mbopt.mpc.closed_loop import run_closed_loop
from mbopt.mpc.nmpc import ControlStep

__all__ = ["run_mpc", "with_overrides"]

log = logging.getLogger(__name__)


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


def _run_nonlinear(sc: MpcScenario, callback: Any) -> NonlinearMpcResult:
    t0 = time.perf_counter()
    b = build_nonlinear(sc)
    setup = time.perf_counter() - t0
    loop = rti_mod.simulate_closed_loop(
        _Reporting(b.controller, callback), steps=sc.mpc.steps, plant=b.plant,
        feedback=b.feedback,
        name="nmpc" if sc.controller.kind == "nmpc" else f"rti-{sc.controller.qp}")
    log.info("%s %s: J = %.6g, %d failed steps", sc.controller.kind.upper(), sc.name,
             loop.cost, loop.n_failed)
    return NonlinearMpcResult(scenario=sc, build=b, loop=loop, setup_time=setup)


def with_overrides(scenario: MpcScenario | str | Path,
                   overrides: Mapping[str, Any] | None = None) -> MpcScenario:
    """A scenario (or its file) with dotted-key overrides, through the registry's one
    override path (:func:`mbopt.jobs.overrides.apply_overrides`, then validation).

    Parameters
    ----------
    scenario : MpcScenario or path
        The scenario or its TOML file.
    overrides : mapping, optional
        ``"table.key" -> value`` (``{"mpc.steps": 40, "mpc.solver": "osqp"}``).

    Returns
    -------
    MpcScenario
        The scenario itself without overrides, else the validated new one.
    """
    from mbopt.jobs.registry import job

    if not isinstance(scenario, MpcScenario):
        return job("mpc").load(scenario, overrides=overrides)  # type: ignore[no-any-return]
    if not overrides:
        return scenario
    out: MpcScenario = job("mpc").from_dict(scenario.document(), overrides=overrides,
                                            name=scenario.name)
    return out


def run_mpc(scenario: MpcScenario | str | Path, *,
            overrides: Mapping[str, Any] | None = None, callback: Any = None
            ) -> MpcResult | NonlinearMpcResult:
    """Run an MPC scenario in closed loop.

    Parameters
    ----------
    scenario : MpcScenario or path
        The scenario or its TOML file.
    overrides : mapping, optional
        Dotted keys to replace first (:func:`with_overrides`), e.g.
        ``{"mpc.steps": 40}``.
    callback : callable, optional
        Called with the step index after each step (progress).

    Returns
    -------
    MpcResult or NonlinearMpcResult
        Closed-loop records and summary (:class:`NonlinearMpcResult` for
        ``controller.kind`` ``"nmpc"`` or ``"rti"``).
    """
    sc = with_overrides(scenario, overrides)
    if sc.controller.kind != "linear":
        return _run_nonlinear(sc, callback)
    t0 = time.perf_counter()
    b = build(sc)
    setup = time.perf_counter() - t0
    pt, cons, est = sc.plant, sc.constraints, sc.estimator
    pos = cons.positions
    fb = None if est.kind == "state" else LinearOutputFeedback(
        kind=est.kind, sensors=tuple(est.sensors), noise_std=est.noise_std,
        process_std=est.process_std, window=est.window, seed=est.seed)
    loop = run_closed_loop(
        b.controller, b.model, cost=b.cost, steps=sc.mpc.steps, plant=b.plant,
        noise_std=pt.noise_std, input_disturbance=pt.input_disturbance or None,
        delay=pt.delay, seed=pt.seed, output_positions=pos or None,
        y_lower=cons.y_lower if pos else None, y_upper=cons.y_upper if pos else None,
        feedback=fb, callback=callback)
    log.info("MPC %s: J = %.6g, %d failed steps", sc.name, loop.closed_loop_cost,
             loop.failed_steps)
    return MpcResult(scenario=sc, build=b, loop=loop, setup_time=setup)
