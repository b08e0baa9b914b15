"""Run a shape-tracking scenario end to end (the ``mbopt track`` job)."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt.jobs.report import ShortRepr
from mbopt.jobs.track.scenario import TrackScenario
from mbopt.models.shape_tracking import GAIN_NAMES
from mbopt.sim.result import SimulationResult
from mbopt.sim.simulate import simulate

__all__ = ["TrackingOutcome", "run_tracking"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, repr=False)
class TrackingOutcome(ShortRepr):
    """Outcome of :func:`run_tracking`.

    Parameters
    ----------
    scenario : TrackScenario
        What was run.
    stable : bool
        Whether the closed loop is asymptotically stable.
    max_real : float
        Largest real part of the closed-loop eigenvalues.
    p : ndarray
        Gains used, ``omega_star`` resolved.
    result : SimulationResult or None
        The simulation (``None`` when unstable: no result is returned then).
    steady : tuple of float or None
        Exact steady-state ``(eps_w, eps_psi)`` for time-invariant profiles.
    """

    scenario: TrackScenario
    stable: bool
    max_real: float
    p: np.ndarray
    result: SimulationResult | None
    steady: tuple[float, float] | None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the ``mbopt track --json`` contract).

        Returns
        -------
        dict
            ``eps_w``, ``eps_psi`` (at ``t_end``; ``None`` when unstable),
            ``stable``, ``t_end`` and context.
        """
        r = self.result
        out: dict[str, Any] = {
            "eps_w": None if r is None else float(r.eps_w[-1]),
            "eps_psi": None if r is None else float(r.eps_psi[-1]),
            "stable": self.stable,
            "t_end": self.scenario.t_end,
            "max_real_eigenvalue": self.max_real,
            "eps_w_steady": None if self.steady is None else self.steady[0],
            "eps_psi_steady": None if self.steady is None else self.steady[1],
            "gains": dict(zip(GAIN_NAMES, map(float, self.p), strict=True)),
            "modes": self.scenario.modes,
            "profile": self.scenario.profile_kind,
            "scenario": self.scenario.name,
        }
        return out

    def tables(self) -> dict[str, dict[str, NDArray[Any]]]:
        """The simulated trajectories (``--out``), none when unstable.

        Returns
        -------
        dict
            ``errors`` (``t, eps_w, eps_psi``), ``modal`` (one row per time and modal
            coordinate: ``t, component`` (``"w"`` or ``"psi"``), ``mode, amplitude,
            rate, force``) and ``gains`` (``t`` and the five gains).
        """
        r = self.result
        if r is None:
            return {}
        nw, nq = r.model.nw, r.model.nq
        n_t = r.t.shape[0]
        comp = np.array(["w"] * nw + ["psi"] * (nq - nw))
        mode = np.concatenate([np.arange(1, nw + 1), np.arange(1, nq - nw + 1)])
        modal = {"t": np.repeat(r.t, nq), "component": np.tile(comp, n_t),
                 "mode": np.tile(mode, n_t), "amplitude": r.x[:, :nq].ravel(),
                 "rate": r.x[:, nq:].ravel(), "force": r.u.ravel()}
        gains = {"t": r.t, **{g: r.p[:, j] for j, g in enumerate(GAIN_NAMES)}}
        return {"errors": {"t": r.t, "eps_w": r.eps_w, "eps_psi": r.eps_psi},
                "modal": modal, "gains": gains}


def run_tracking(scenario: TrackScenario) -> TrackingOutcome:
    """Simulate a scenario, or report it unstable without a result.

    Parameters
    ----------
    scenario : TrackScenario
        The scenario.

    Returns
    -------
    TrackingOutcome
        Stability, errors at ``t_end`` and the simulation.
    """
    g = scenario.groups
    model = scenario.model()
    p = model.parameters(g)
    lam = model.eigenvalues(p)[0]
    stable = model.is_stable(p)
    profile = scenario.profile()
    if not stable:
        log.info("unstable gains: eigenvalue %s", lam)
        return TrackingOutcome(scenario, False, float(lam.real), p, None, None)
    steps = round(scenario.t_end / scenario.dt)
    t = np.linspace(0.0, scenario.t_end, steps + 1)
    res = simulate(model, profile, t, p=p, method=scenario.method)  # type: ignore[arg-type]
    steady = None
    if not profile.time_varying:
        u = res.u[0]
        q = model.steady_state(p, u)
        ew, ep = model.tracking_errors(q, u)
        steady = (float(ew), float(ep))
    return TrackingOutcome(scenario, True, float(lam.real), p, res, steady)
