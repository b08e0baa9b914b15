"""The records of a receding-horizon head-force run
(:class:`mbopt.mpc.head_force.HeadForceMpc`): one per step, and the closed-loop run
scored on the plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt.control.follow_result import PathFollowingResult
from mbopt.control.optimal import HeadForceOCP

__all__ = ["REPLAY_TOLERANCE", "HeadForceMpcResult", "MpcStep", "executed_objective"]

#: Largest replay defect of a run scored ``"ok"`` (1000 times the default tolerance of
#: the plant's integration).
REPLAY_TOLERANCE = 1e-6


@dataclass(frozen=True)
class MpcStep:
    """One receding-horizon step.

    Parameters
    ----------
    t : float
        Step start.
    force : ndarray, shape (3,)
        Applied force.
    status : str
        ``"ok"``, or ``"failed"`` (the previous plan, shifted, was applied).
    solver_status : str
        Ipopt's status.
    iterations : int
        Ipopt iterations.
    wall_s : float
        Solve time.
    objective : float
        Predicted cost of the plan (``nan`` on failure).
    intervals : int
        Live intervals of the window.
    """

    t: float
    force: NDArray[np.float64]
    status: str
    solver_status: str
    iterations: int
    wall_s: float
    objective: float
    intervals: int


@dataclass(frozen=True)
class HeadForceMpcResult:
    """A closed-loop MPC run, scored on the plant.

    Parameters
    ----------
    run : PathFollowingResult
        The plant under the applied forces (``controller = "mpc"``).
    mesh : ndarray
        Sampling instants.
    forces : ndarray, shape (N, 3)
        Applied forces.
    steps : tuple of MpcStep
        Per-step records.
    horizon : float
        ``H`` (``inf``: shrinking horizon).
    objective : float
        The OCP's cost of the executed run (head error, orientation and effort terms,
        the orientation term by the trapezoidal rule on the output samples).
    replay_defect : float
        Largest ``|xi|`` difference at the mesh points between the step-by-step plant
        states the controller saw and the scored output integration (about
        the integrator tolerance; large if the replay left the symbolic plant).
    """

    run: PathFollowingResult
    mesh: NDArray[np.float64]
    forces: NDArray[np.float64]
    steps: tuple[MpcStep, ...]
    horizon: float
    objective: float
    replay_defect: float = 0.0

    @property
    def failed_steps(self) -> int:
        """Steps that applied the shifted previous plan."""
        return sum(s.status != "ok" for s in self.steps)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary.

        Returns
        -------
        dict
            The follow numbers of :meth:`PathFollowingResult.to_dict`, plus
            ``head_error_cost`` (``int |e_head|^2 dt``), ``objective``, ``horizon``
            (``None`` for the shrinking horizon), ``steps``, ``failed_steps``,
            ``iterations``, ``replay_defect``, ``per_step_median_s``, ``per_step_max_s``
            and ``status`` (``"ok"`` when no step failed and the replay defect is at
            most :data:`REPLAY_TOLERANCE`).
        """
        wall = np.array([s.wall_s for s in self.steps])
        d = self.run.to_dict()
        d.update(head_error_cost=self.run.integrated_head_error, objective=self.objective,
                 horizon=None if math.isinf(self.horizon) else self.horizon,
                 steps=len(self.steps), failed_steps=self.failed_steps,
                 replay_defect=self.replay_defect,
                 iterations=int(sum(s.iterations for s in self.steps)),
                 per_step_median_s=float(np.median(wall)),
                 per_step_max_s=float(wall.max()),
                 status="ok" if self.failed_steps == 0
                 and self.replay_defect <= REPLAY_TOLERANCE else "failed")
        return d


def executed_objective(run: PathFollowingResult, ocp: HeadForceOCP) -> float:
    """The head-force OCP's cost of an executed run.

    Parameters
    ----------
    run : PathFollowingResult
        The plant's run.
    ocp : HeadForceOCP
        The OCP whose weights score it.

    Returns
    -------
    float
        Integrated squared head error, plus the weighted orientation term (trapezoidal
        rule on the output samples) and effort.
    """
    e = run.orientation_error
    trap = float(np.sum(0.5 * (e[1:] ** 2 + e[:-1] ** 2) * np.diff(run.t)))
    return (run.integrated_head_error + ocp.weight_orientation * trap
            + ocp.weight_effort * run.effort)
