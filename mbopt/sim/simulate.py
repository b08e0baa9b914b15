"""Simulation of model A: exact discretisation or a CasADi integrator."""

from __future__ import annotations

import logging
from typing import Any, Literal

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt.errors import ConfigError, SolverError
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.numerics.lti import simulate_foh
from mbopt.profiles.profile import Profile
from mbopt.sim.result import SimulationResult

__all__ = ["simulate"]

log = logging.getLogger(__name__)

Method = Literal["expm", "cvodes", "idas", "rk"]


def _grid(t: ArrayLike) -> NDArray[np.float64]:
    ta = np.asarray(t, dtype=float).ravel()
    if ta.size < 2 or not np.all(np.isfinite(ta)) or np.any(np.diff(ta) <= 0):
        raise ConfigError("t must hold at least two finite, strictly increasing times")
    return ta


def simulate(model: ShapeTrackingModel, profile: Profile, t: ArrayLike, *,
             p: ArrayLike | ca.Function, x0: ArrayLike | None = None,
             method: Method = "expm", allow_unstable: bool = False,
             rtol: float = 1e-10, atol: float = 1e-12) -> SimulationResult:
    """Simulate model A driven by a substrate profile.

    Parameters
    ----------
    model : ShapeTrackingModel
        The reduced-order model.
    profile : Profile
        Substrate profile ``eta(x, t)``.
    t : array_like
        Output times (the first is the initial time).
    p : array_like of shape (5,) or casadi.Function
        Fixed gains, or a schedule ``t -> p(t)`` (for example leg stiffness
        ``alpha3(t), alpha4(t)``); a schedule needs an integrator method.
    x0 : array_like, optional
        Initial state (default: undeformed and at rest, as in the thesis).
    method : {"expm", "cvodes", "idas", "rk"}
        ``"expm"``: exact discretisation of the linear system, exact for the
        input interpolated linearly between output times (exact for static
        profiles). Others: CasADi integrators with the profile evaluated
        continuously.
    allow_unstable : bool
        Simulate unstable fixed gains anyway (for studying divergence).
    rtol, atol : float
        Integrator tolerances.

    Returns
    -------
    SimulationResult
        States, inputs and error measures.

    Raises
    ------
    UnstableError
        For unstable fixed gains, unless ``allow_unstable``.
    SolverError
        If the integrator fails.
    """
    ta = _grid(t)
    nx = model.nx
    x_init = np.zeros(nx) if x0 is None else np.asarray(x0, dtype=float).ravel()
    if x_init.shape != (nx,) or not np.all(np.isfinite(x_init)):
        raise ConfigError(f"x0 must hold {nx} finite numbers, got shape {x_init.shape}")
    ufun = model.input_function(profile)
    U = np.asarray(ufun.map(len(ta))(ta[None, :])).T
    pfun: ca.Function | None = p if isinstance(p, ca.Function) else None
    scheduled = pfun is not None
    if pfun is not None:
        if pfun.n_in() != 1 or pfun.size1_out(0) != 5:
            raise ConfigError("a gain schedule must be a casadi.Function t -> p (5 entries)")
        P = np.asarray(pfun.map(len(ta))(ta[None, :])).T
        if not np.all(np.isfinite(P)) or np.any(P[:, :4] < 0) or np.any(P[:, 4] <= 0):
            raise ConfigError("gain schedule gives negative gains or omega_star <= 0")
    else:
        pv = model.check_gains(np.asarray(p, dtype=float))
        P = np.tile(pv, (len(ta), 1))
        if not allow_unstable:
            model.require_stable(pv)
    if method == "expm":
        if scheduled:
            raise ConfigError("method 'expm' needs fixed gains; use 'cvodes' for schedules")
        A, B = model.state_space(P[0])
        X = simulate_foh(A, B, ta, U, x_init)
        ndt = len(np.unique(np.round(np.diff(ta), 12)))
        return SimulationResult(model, ta, X, U, P, "expm", {"steps": len(ta) - 1,
                                                             "distinct_dt": ndt})
    if method not in ("cvodes", "idas", "rk"):
        raise ConfigError(f"method must be 'expm', 'cvodes', 'idas' or 'rk', got {method!r}")
    x = ca.SX.sym("x", nx)
    ts = ca.SX.sym("t")
    pt = pfun(ts) if pfun is not None else ca.DM(P[0])
    ode = model.dynamics(x, ufun(ts), pt)
    opts: dict[str, Any] = ({"number_of_finite_elements": 20} if method == "rk"
                            else {"reltol": rtol, "abstol": atol})
    F = ca.integrator("sim", method, {"x": x, "t": ts, "ode": ode}, float(ta[0]),
                      list(ta[1:]), opts)
    try:
        out = F(x0=x_init)
    except RuntimeError as exc:
        raise SolverError(f"integrator {method} failed: {exc}".splitlines()[0],
                          status="integrator_failed") from None
    X = np.vstack([x_init, np.asarray(out["xf"]).T])
    st = F.stats()
    stats = {k: float(v) for k, v in st.items() if isinstance(v, (int, float))}
    return SimulationResult(model, ta, X, U, P, method, stats)
