"""The outcomes of the ``mbopt mpc`` job: :class:`MpcResult` (linear MPC) and
:class:`NonlinearMpcResult` (NMPC / RTI), whose ``to_dict()`` is the JSON contract
(``docs/schemas/mpc.schema.json``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt.errors import SolverError
from mbopt.jobs.mpc.build import MpcBuild, NonlinearBuild
from mbopt.jobs.mpc.scenario import MpcScenario
from mbopt.jobs.report import ShortRepr
from mbopt.mpc import rti as rti_mod
from mbopt.mpc.closed_loop import VIOLATION_FLOOR, ClosedLoopResult, plot_closed_loop
from mbopt.mpc.nmpc import NmpcProblem
from mbopt.mpc.nonlinear_loop import controller_state_indices

__all__ = ["MpcResult", "NonlinearMpcResult"]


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
            max_constraint_violation, failed_steps, backend, status`` and context
            (``backend_reason``: why that formulation and solver);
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
            "backend_reason": self.build.controller.backend_reason,
            "status": self.status,
            "scenario": sc.name,
            "modes": sc.beam.modes,
            "plant_modes": self.build.plant.model.n,
            "horizon": sc.mpc.horizon,
            "dt": sc.mpc.dt,
            "inputs": [a.label for a in self.build.model.actuators],
            "input_bound_active_steps": active,
            "solver_statuses": st,
            "setup_s": self.setup_time,
        }

    def tables(self) -> dict[str, dict[str, NDArray[Any]]]:
        """Steps, inputs, states, outputs (``--out``; see
        :func:`~mbopt.jobs.mpc.trajectories.linear_tables`).

        Returns
        -------
        dict
            ``table -> column -> values``.
        """
        from mbopt.jobs.mpc.trajectories import linear_tables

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
        est = sc.estimator.kind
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
            "backend": "ipopt" if sc.controller.kind == "nmpc" else lp.controller,
            "backend_reason": (f"controller.kind = {sc.controller.kind!r}"
                               + ("" if sc.controller.kind == "nmpc"
                                  else f", controller.qp = {sc.controller.qp!r}")),
            "status": self.status,
            "controller": sc.controller.kind,
            "estimator": est,
            "estimation_rms": float(np.sqrt(np.mean(np.sum(err ** 2, axis=1)))),
            "estimator_median_s": (float(np.median(lp.estimator_s)) if lp.estimator_s.size
                                   else None),
            "scenario": sc.name,
            "modes": sc.beam.modes,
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
        :func:`~mbopt.jobs.mpc.trajectories.nonlinear_tables`).

        Returns
        -------
        dict
            ``table -> column -> values``.
        """
        from mbopt.jobs.mpc.trajectories import nonlinear_tables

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
