"""Result of a simulation of model A."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt.errors import ConfigError

if TYPE_CHECKING:
    from mbopt.models.shape_tracking import ShapeTrackingModel

__all__ = ["SimulationResult"]


@dataclass(frozen=True)
class SimulationResult:
    """States of model A on a time grid, with the thesis's error measures.

    Parameters
    ----------
    model : ShapeTrackingModel
        The model simulated.
    t : ndarray, shape (N,)
        Times.
    x : ndarray, shape (N, nx)
        States ``(a, b, a', b')``.
    u : ndarray, shape (N, nq)
        Inputs ``(F_w, F_psi)``.
    p : ndarray, shape (N, 5)
        Gains at each time (constant rows for fixed gains).
    method : str
        ``"expm"`` (exact discretisation) or the CasADi integrator's name.
    stats : dict
        Solver statistics (steps, function evaluations) when available.
    """

    model: ShapeTrackingModel
    t: NDArray[np.float64]
    x: NDArray[np.float64]
    u: NDArray[np.float64]
    p: NDArray[np.float64]
    method: str
    stats: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("t", "x", "u", "p"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def a(self) -> NDArray[np.float64]:
        """Deflection amplitudes, shape ``(N, n)``."""
        return self.x[:, : self.model.nw]

    @property
    def b(self) -> NDArray[np.float64]:
        """Rotation amplitudes, shape ``(N, n)``."""
        return self.x[:, self.model.nw: self.model.nq]

    @property
    def eps_w(self) -> NDArray[np.float64]:
        """``||F_w - M1 a||`` at each time."""
        return self.model.tracking_errors(self.x, self.u)[0]

    @property
    def eps_psi(self) -> NDArray[np.float64]:
        """``||F_psi - K3 b||`` at each time."""
        return self.model.tracking_errors(self.x, self.u)[1]

    def fields(self, xpos: ArrayLike) -> tuple[NDArray[np.float64], ...]:
        """``w, w_x, psi, psi_x`` at positions ``xpos`` for every time.

        Parameters
        ----------
        xpos : array_like
            Positions in ``[0, 1]``.

        Returns
        -------
        tuple of ndarray
            Each of shape ``(N, len(xpos))``.
        """
        return self.model.fields(self.x, xpos)

    def resample(self, t_new: ArrayLike) -> SimulationResult:
        """Linearly interpolate onto a new time grid inside ``[t0, t_end]``.

        Parameters
        ----------
        t_new : array_like
            Increasing times within the simulated interval.

        Returns
        -------
        SimulationResult
            A new result (this one is unchanged).
        """
        tn = np.asarray(t_new, dtype=float).ravel()
        if tn.size == 0 or np.any(np.diff(tn) <= 0) or tn[0] < self.t[0] - 1e-12 \
                or tn[-1] > self.t[-1] + 1e-12:
            raise ConfigError(f"t_new must increase within [{self.t[0]:g}, {self.t[-1]:g}]")

        def interp(arr: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.column_stack([np.interp(tn, self.t, arr[:, j])
                                    for j in range(arr.shape[1])])

        return SimulationResult(self.model, tn, interp(self.x), interp(self.u),
                                interp(self.p), self.method, dict(self.stats))
