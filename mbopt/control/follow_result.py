"""The result of a path-following run, and the progress reports of its integration.

:class:`PathFollowingResult` is what :meth:`mbopt.control.passivity.PathFollowing.simulate`,
``replay`` and ``track`` return, whichever integrator produced it;
:class:`ProgressReporter` turns an integrator's time into the fractions a
:data:`Progress` hook receives.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["PathFollowingResult", "Progress", "ProgressReporter"]

#: A progress hook: called with the fraction of the run done, in ``[0, 1]``.
Progress = Callable[[float], None]


class ProgressReporter:
    """Forwards the fraction of ``[0, t_end]`` done to a progress hook.

    Called with the integrator's current time, it reports increasing fractions, at most
    every half per cent, and 1 at the end.

    Parameters
    ----------
    progress : Progress or None
        The hook (``None``: report nothing).
    t_end : float
        The time that counts as the whole run.
    """

    def __init__(self, progress: Progress | None, t_end: float) -> None:
        self.fn, self.t_end, self.last = progress, float(t_end), -1.0

    def __call__(self, t: float) -> None:
        if self.fn is None:
            return
        f = min(max(float(t) / self.t_end, 0.0), 1.0)
        if f >= self.last + 0.005 or (f == 1.0 and self.last < 1.0):
            self.last = f
            self.fn(f)


@dataclass(frozen=True)
class PathFollowingResult:
    """Closed-loop trajectory and its error measures.

    Parameters
    ----------
    t : ndarray
        Times.
    xi : ndarray, shape (N, 3)
        Rigid coordinates ``(d1, d2, theta)``.
    head_error : ndarray
        ``|eta(s*) - head|`` (head: the deformed axis point at ``X1 = delta = 1``).
    orientation_error : ndarray
        ``theta_eta(s*) - theta``.
    force : ndarray, shape (N, 3)
        Head forces and torque ``F`` of eq 5.72.
    lyapunov : ndarray
        Eq 5.77 along the run.
    effort : float
        ``int |F|^2 dt``, integrated with the state (not from the output samples).
    integrated_head_error : float
        ``int |e_head|^2 dt``, integrated with the state.
    controller : str
        ``"passivity"`` or ``"optimal"`` (open-loop replay of optimised forces).
    """

    t: NDArray[np.float64]
    xi: NDArray[np.float64]
    head_error: NDArray[np.float64]
    orientation_error: NDArray[np.float64]
    force: NDArray[np.float64]
    lyapunov: NDArray[np.float64]
    effort: float
    integrated_head_error: float
    controller: str = "passivity"

    def subset(self, index: ArrayLike) -> PathFollowingResult:
        """The same run at a subset of its output times (integrals unchanged).

        Parameters
        ----------
        index : array_like of int
            Output indices to keep.

        Returns
        -------
        PathFollowingResult
            A new result.
        """
        i = np.asarray(index, dtype=int)
        return replace(self, t=self.t[i], xi=self.xi[i], head_error=self.head_error[i],
                       orientation_error=self.orientation_error[i], force=self.force[i],
                       lyapunov=self.lyapunov[i])

    def to_dict(self) -> dict[str, Any]:
        """The ``mbopt follow`` JSON contract.

        Returns
        -------
        dict
            ``max_head_error, rms_head_error, max_orientation_error, effort, t_end``,
            plus ``integrated_head_error`` and ``controller``.
        """
        return {"max_head_error": float(self.head_error.max()),
                "rms_head_error": float(np.sqrt(np.mean(self.head_error**2))),
                "max_orientation_error": float(np.abs(self.orientation_error).max()),
                "effort": self.effort, "t_end": float(self.t[-1]),
                "integrated_head_error": self.integrated_head_error,
                "controller": self.controller}
