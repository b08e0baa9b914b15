"""The solution of an optimal control problem."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["OcpResult"]


@dataclass(frozen=True)
class OcpResult:
    """Optimal trajectory, cost and solver statistics.

    Parameters
    ----------
    t : ndarray, shape (N + 1,)
        Mesh.
    x : ndarray, shape (N + 1, nx)
        States at the mesh points.
    u : ndarray, shape (N, nu)
        Piecewise-constant controls.
    cost : float
        Optimal objective (the running cost plus the design cost).
    integrals : ndarray
        Values of the bounded integrals.
    status : str
        Solver's return status.
    iterations : int
        Solver iterations.
    wall_s : float
        Solve time.
    method : str
        Transcription.
    violations : dict
        Largest violation per constraint group.
    stats : dict
        Solver statistics.
    design : dict
        Optimal design variables by name (empty without design variables), projected
        onto their bounds.
    design_cost : float
        The design cost's part of ``cost``.
    parameters : dict
        Parameter values of this solve by name.
    integral_multipliers : ndarray
        Ipopt's multipliers of the bounded integrals (the price of each bound in the
        objective's units; zero where a bound is inactive).
    """

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    u: NDArray[np.float64]
    cost: float
    integrals: NDArray[np.float64]
    status: str
    iterations: int
    wall_s: float
    method: str
    violations: dict[str, float]
    stats: dict[str, Any] = field(repr=False, default_factory=dict)
    design: dict[str, float] = field(default_factory=dict)
    design_cost: float = 0.0
    parameters: dict[str, float] = field(default_factory=dict)
    integral_multipliers: NDArray[np.float64] = field(
        repr=False, default_factory=lambda: np.zeros(0))

    def control(self, t: ArrayLike) -> NDArray[np.float64]:
        """Piecewise-constant controls at times ``t`` (right-continuous).

        Parameters
        ----------
        t : array_like
            Times in the mesh range.

        Returns
        -------
        ndarray, shape (len(t), nu)
            Controls.
        """
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        k = np.clip(np.searchsorted(self.t, tt, side="right") - 1, 0, self.u.shape[0] - 1)
        return np.asarray(self.u[k])

    def resample(self, t: ArrayLike) -> NDArray[np.float64]:
        """States at times ``t`` by linear interpolation between mesh points.

        Parameters
        ----------
        t : array_like
            Times.

        Returns
        -------
        ndarray, shape (len(t), nx)
            Interpolated states.
        """
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        return np.column_stack([np.interp(tt, self.t, self.x[:, i])
                                for i in range(self.x.shape[1])])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary.

        Returns
        -------
        dict
            Status, cost, integrals, iterations, time, method and violations, and the
            design (with its cost) and the parameters when the problem has them.
        """
        d: dict[str, Any] = {"status": self.status, "cost": self.cost,
                             "integrals": self.integrals.tolist(),
                             "iterations": self.iterations,
                             "wall_s": self.wall_s, "method": self.method,
                             "intervals": len(self.u),
                             "violations": self.violations}
        if self.design:
            d["design"] = dict(self.design)
            d["design_cost"] = self.design_cost
        if self.parameters:
            d["parameters"] = dict(self.parameters)
        return d
