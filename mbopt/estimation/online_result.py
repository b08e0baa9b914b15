"""The record of an online estimation run, and its summary measures.

:func:`mbopt.estimation.online.track_substrate` returns an :class:`OnlineResult`:
the true and estimated substrate parameters :data:`ESTIMATED` after each sample, the
solver statuses and the time per step. Its measures are the lag after the change (how
long until the estimate stays within a tolerance of the truth) and the settled RMS
relative error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["ESTIMATED", "OnlineResult"]

#: The substrate parameters estimated online, in this order.
ESTIMATED = ("beta1", "beta2", "beta_mu")


@dataclass(frozen=True)
class OnlineResult:
    """An online estimation run on a changing substrate.

    Parameters
    ----------
    t : ndarray, shape (K,)
        Sample times.
    truth : ndarray, shape (K, 3)
        True ``(beta1, beta2, beta_mu)``.
    estimate : ndarray, shape (K, 3)
        Estimates after each sample.
    status : list of str
        ``"ok"`` or ``"failed"`` per step (the estimator's,
        :meth:`mbopt.estimation.online.WindowEstimator.step`).
    step_s : ndarray, shape (K,)
        Wall time per step.
    change_time : float
        When the substrate changed.
    settle_after : float
        Time after the change from which :meth:`to_dict` reports the settled error.
    stats : dict
        Settings.
    """

    t: NDArray[np.float64]
    truth: NDArray[np.float64]
    estimate: NDArray[np.float64]
    status: list[str]
    step_s: NDArray[np.float64]
    change_time: float
    settle_after: float = 0.0
    stats: dict[str, Any] = field(default_factory=dict)

    def lag(self, *, parameter: int = 0, within: float = 0.1) -> float:
        """Time after the change until the estimate stays within ``within`` of the truth.

        Parameters
        ----------
        parameter : int
            Index into :data:`ESTIMATED`.
        within : float
            Relative tolerance.

        Returns
        -------
        float
            The lag (``inf`` if it never settles).
        """
        rel = np.abs(self.estimate[:, parameter] / self.truth[:, parameter] - 1.0)
        after = self.t >= self.change_time
        bad = np.nonzero(after & (rel > within))[0]
        if bad.size == 0:
            return 0.0
        last = int(bad[-1])
        return math.inf if last == self.t.size - 1 else float(self.t[last + 1]
                                                              - self.change_time)

    def settled_error(self, *, parameter: int = 0, after: float) -> float:
        """RMS relative error of the estimate from ``change_time + after`` on.

        Parameters
        ----------
        parameter : int
            Index into :data:`ESTIMATED`.
        after : float
            Time after the change.

        Returns
        -------
        float
            The error (``nan`` if the run ends before).
        """
        sel = self.t >= self.change_time + after
        if not np.any(sel):
            return math.nan
        rel = self.estimate[sel, parameter] / self.truth[sel, parameter] - 1.0
        return float(np.sqrt(np.mean(rel**2)))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary.

        Returns
        -------
        dict
            Lag per parameter (``None`` if it never settles within 10 %), settled RMS
            relative error from ``change_time + settle_after`` on, failed steps and
            per-step times.
        """
        lag = {n: self.lag(parameter=i) for i, n in enumerate(ESTIMATED)}
        return {"lag": {n: (v if math.isfinite(v) else None) for n, v in lag.items()},
                "settled_error": {n: _finite(self.settled_error(parameter=i,
                                                                after=self.settle_after))
                                  for i, n in enumerate(ESTIMATED)},
                "settle_after": self.settle_after,
                "failed_steps": sum(s not in _OK for s in self.status),
                "steps": len(self.status),
                "per_step_median_s": float(np.median(self.step_s)),
                "per_step_max_s": float(np.max(self.step_s)),
                "status": "ok", **self.stats}


_OK = ("ok",)


def _finite(v: float) -> float | None:
    return v if math.isfinite(v) else None
