"""The receding-horizon problem of the nonlinear MPC of model A, and its exact interval.

:class:`NmpcProblem` holds what defines the problem of every step (model A with the leg
stiffnesses ``alpha = (alpha3, alpha4)`` as controls, the substrate profile, the
horizon, the control bounds and rates, the damping and the weights);
:func:`shooting_interval` is the exact discretisation of one interval with the gains as
input, in residual form (the plant of the closed loop and the second method of the
collocation NLP, :class:`mbopt.mpc.nmpc.HorizonNlp`); :class:`ControlStep` is what a
controller returns at each step. These names are also importable from
:mod:`mbopt.mpc.nmpc`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt._validate import count, nonnegative, positive
from mbopt.errors import ConfigError
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.numerics.lti import foh_rollout, foh_step_mx, step_norm_bound
from mbopt.ocp.nlp import expand_if_possible
from mbopt.profiles.profile import Profile

__all__ = ["ControlStep", "NmpcProblem", "shooting_interval"]

#: Exact intervals already built: (problem, model, function) by their ids and sub-steps
#: (the expanded matrix exponential takes seconds to build).
_INTERVALS: dict[tuple[int, int, int], tuple[Any, Any, ca.Function]] = {}


def shooting_interval(model: ShapeTrackingModel, *, h: float, substeps: int,
                      damping: tuple[float, float], omega_star: float, weight_psi: float,
                      max_gain: float) -> ca.Function:
    """One exact interval of model A with the gains as input, in residual form.

    Parameters
    ----------
    model : ShapeTrackingModel
        Model A.
    h : float
        Interval length.
    substeps : int
        Even number of sub-steps (load interpolation, Simpson's rule).
    damping : (float, float)
        ``(alpha_w, alpha_psi)``.
    omega_star : float
        Damping frequency.
    weight_psi : float
        Weight ``rho`` of the curvature error.
    max_gain : float
        Largest gain (fixes the number of squarings of the matrix exponential).

    Returns
    -------
    casadi.Function
        ``(x0 (nx), alpha (2), U (nq, substeps + 1)) -> (xf, r)`` with ``||r||^2`` the
        interval's tracking cost (Simpson's rule, as in
        :func:`mbopt.jobs.schedule.exact.interval_function`).
    """
    nx, nw, nq = model.nx, model.nw, model.nq
    dt = h / substeps
    xsym, usym, psym = ca.SX.sym("x", nx), ca.SX.sym("u", nq), ca.SX.sym("p", 5)
    xd = model.dynamics(xsym, usym, psym)
    jac = ca.Function("ab", [psym], [ca.jacobian(xd, xsym), ca.jacobian(xd, usym)])
    alpha = ca.MX.sym("alpha", 2)
    A, B = jac(ca.vertcat(alpha, damping[0], damping[1], omega_star))
    pw = model.parameters(alpha3=max_gain, alpha4=max_gain, alpha_w=damping[0],
                          alpha_psi=damping[1], omega_star=omega_star)
    Aw, Bw = model.state_space(pw)
    Phi, G0, G1 = foh_step_mx(A, B, dt, norm=step_norm_bound(Aw, Bw, dt))
    x0 = ca.MX.sym("x0", nx)
    U = ca.MX.sym("U", nq, substeps + 1)
    M1, K3 = ca.DM(model.matrices.M1), ca.DM(model.matrices.K3)

    def residual(x: ca.MX, u: ca.MX, w: float) -> ca.MX:
        r = np.sqrt(w * dt / 3.0) * (u[:nw] - ca.mtimes(M1, x[:nw]))
        if weight_psi > 0:
            r = ca.vertcat(r, np.sqrt(w * dt / 3.0 * weight_psi)
                           * (u[nw:nq] - ca.mtimes(K3, x[nw:nq])))
        return r

    xs = foh_rollout(Phi, G0, G1, x0, U)
    rs = [residual(x0, U[:, 0], 1.0)]
    for j in range(substeps):
        rs.append(residual(xs[j + 1], U[:, j + 1], 1.0 if j == substeps - 1 else
                           (4.0 if j % 2 == 0 else 2.0)))
    fun = ca.Function("interval", [x0, alpha, U], [xs[-1], ca.vertcat(*rs)],
                      ["x0", "alpha", "U"], ["xf", "r"])
    # SX: exact derivatives of the unrolled exponential are far cheaper than MX's
    return expand_if_possible(fun, cse=True)


@dataclass(frozen=True)
class NmpcProblem:
    """The receding-horizon problem: model A, profile, horizon, bounds and weights.

    Parameters
    ----------
    model : ShapeTrackingModel
        Controller model A.
    profile : Profile
        Moving substrate profile (default eq 4.14, ``0.1 (x^2 - x) sin(t / 2)``).
    horizon : int
        Number of control intervals ``N``.
    h : float
        Interval length (also the sampling time of the closed loop).
    substeps : int
        Even number of exact sub-steps per interval.
    alpha3_bounds, alpha4_bounds : (float, float)
        Control bounds (default: the chapter-4 grid's range).
    alpha3_rate, alpha4_rate : float
        Largest ``|d alpha / dt|``.
    alpha_w, alpha_psi, omega_star : float
        Damping (thesis: 10, 10, 1/2 for eq 4.14).
    weight_psi : float
        Weight ``rho`` of the curvature error (default 1; with 0 as in the schedule
        OCP, ``alpha4`` acts on the cost only through the coupling ``Kc`` and the
        Gauss-Newton iteration of the RTI contracts slowly).
    weight_u, weight_du : float
        Regularisation of ``(alpha - alpha_nominal) / span`` and of its increments.
    alpha_nominal : (float, float)
        Nominal gains (also the gains applied before the first step).
    tracking_scale : float, optional
        ``s``; default: the tracking cost of the beam at rest over one horizon,
        averaged over the profile's first ``8 pi`` time units.
    """

    model: ShapeTrackingModel
    profile: Profile = field(default_factory=lambda: Profile.valley_sin(amplitude=0.1,
                                                                        frequency=0.5))
    horizon: int = 10
    h: float = np.pi / 5
    substeps: int = 4
    alpha3_bounds: tuple[float, float] = (1.0, 100.0)
    alpha4_bounds: tuple[float, float] = (0.0, 50.0)
    alpha3_rate: float = 100.0
    alpha4_rate: float = 50.0
    alpha_w: float = 10.0
    alpha_psi: float = 10.0
    omega_star: float = 0.5
    weight_psi: float = 1.0
    weight_u: float = 1e-3
    weight_du: float = 1e-2
    alpha_nominal: tuple[float, float] = (10.0, 20.0)
    tracking_scale: float | None = None

    def __post_init__(self) -> None:
        count("horizon", self.horizon, minimum=1, maximum=500)
        positive("h", self.h)
        count("substeps", self.substeps, minimum=2, maximum=200)
        if self.substeps % 2:
            raise ConfigError(f"substeps must be even (Simpson's rule), got {self.substeps}")
        for name in ("alpha3_bounds", "alpha4_bounds"):
            lo, hi = getattr(self, name)
            nonnegative(f"{name}[0]", lo)
            if not hi > lo:
                raise ConfigError(f"{name} must satisfy lo < hi, got [{lo}, {hi}]")
        for name in ("alpha3_rate", "alpha4_rate", "alpha_w", "alpha_psi", "weight_psi",
                     "weight_u", "weight_du"):
            nonnegative(name, getattr(self, name))
        positive("omega_star", self.omega_star)
        lo, hi = self.lower, self.upper
        nom = np.asarray(self.alpha_nominal, dtype=float)
        if nom.shape != (2,) or np.any(nom < lo) or np.any(nom > hi):
            raise ConfigError(f"alpha_nominal must be 2 values inside the bounds {lo} .. "
                              f"{hi}, got {self.alpha_nominal}")
        if self.tracking_scale is not None:
            positive("tracking_scale", self.tracking_scale)

    @property
    def lower(self) -> NDArray[np.float64]:
        """Lower control bounds ``(alpha3, alpha4)``."""
        return np.array([self.alpha3_bounds[0], self.alpha4_bounds[0]], dtype=float)

    @property
    def upper(self) -> NDArray[np.float64]:
        """Upper control bounds ``(alpha3, alpha4)``."""
        return np.array([self.alpha3_bounds[1], self.alpha4_bounds[1]], dtype=float)

    @property
    def max_step(self) -> NDArray[np.float64]:
        """Largest change of each gain over one interval, ``rate h``."""
        return np.array([self.alpha3_rate, self.alpha4_rate]) * self.h

    def interval(self, model: ShapeTrackingModel | None = None, *,
                 substeps: int | None = None) -> ca.Function:
        """The exact interval of :func:`shooting_interval` for this problem.

        Parameters
        ----------
        model : ShapeTrackingModel, optional
            Another model (a plant with more modes); default the controller's.
        substeps : int, optional
            Default :attr:`substeps`.

        Returns
        -------
        casadi.Function
            ``(x0, alpha, U) -> (xf, r)``.
        """
        mod = model or self.model
        key = (id(self), id(mod), substeps or self.substeps)
        hit = _INTERVALS.get(key)
        if hit is not None and hit[0] is self and hit[1] is mod:
            return hit[2]
        fun = shooting_interval(mod, h=self.h, substeps=substeps or self.substeps,
                                damping=(self.alpha_w, self.alpha_psi),
                                omega_star=self.omega_star, weight_psi=self.weight_psi,
                                max_gain=float(max(self.upper.max(), 1.0)))
        _INTERVALS[key] = (self, mod, fun)  # built once per problem and plant
        return fun


@dataclass(frozen=True)
class ControlStep:
    """One receding-horizon step.

    Parameters
    ----------
    alpha : ndarray, shape (2,)
        Applied gains ``(alpha3, alpha4)``.
    status : str
        ``"ok"`` or ``"failed"`` (then ``alpha`` is the previous plan, shifted).
    solver_status : str
        The solver's own status.
    iterations : int
        Solver iterations (SQP iterations times QP iterations for the RTI).
    wall_s : float
        Solve time of the step.
    objective : float
        Predicted objective of the plan.
    plan : ndarray, shape (N, 2)
        Planned gains.
    """

    alpha: NDArray[np.float64]
    status: str
    solver_status: str
    iterations: int
    wall_s: float
    objective: float
    plan: NDArray[np.float64]
