"""Direct multiple shooting for model A with piecewise-constant gains as controls.

Each control interval of length ``h`` is split into ``m`` sub-steps. On a sub-step the
profile's projected load is interpolated linearly (first-order hold) and the state maps
exactly, ``x+ = Phi(alpha) x + G0(alpha) u_j + G1(alpha) u_{j+1}``, with the matrices read
off one matrix exponential written symbolically in CasADi
(:func:`mbopt.numerics.lti.foh_step_mx`), so the gains enter with exact
derivatives and the stiff rotation modes need no small steps. The running cost is
integrated by composite Simpson's rule on the sub-steps. One interval is one
``casadi.Function``; ``Function.map`` evaluates all intervals at once, so the NLP
graph is built once whatever the number of intervals.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.numerics.lti import foh_rollout, foh_step_mx, step_norm_bound

__all__ = ["gain_interval_function", "interval_function", "rollout"]


def gain_interval_function(model: ShapeTrackingModel, *, h: float, substeps: int,
                           weight_psi: float, max_gains: ArrayLike) -> ca.Function:
    """One exact interval with every gain an input: ``(x0, p, U) -> (xf, cost)``.

    The one interval map of model A shared by the schedule OCP
    (:func:`interval_function`, damping fixed) and the co-design's exact transcription
    (:mod:`mbopt.jobs.codesign.exact`, damping and ``omega_star`` possibly design
    variables or parameters).

    Parameters
    ----------
    model : ShapeTrackingModel
        Model A.
    h : float
        Interval length.
    substeps : int
        Even number of sub-steps (Simpson's rule).
    weight_psi : float
        Weight of ``||F_psi - K3 b||^2``.
    max_gains : array_like, shape (5,)
        Largest ``(alpha3, alpha4, alpha_w, alpha_psi, omega_star)`` the input can take
        (fixes the number of squarings of the matrix exponential); the norm of ``A dt``
        is bounded at these gains and at ``omega_star`` = its value there.

    Returns
    -------
    casadi.Function
        Inputs ``x0 (nx)``, ``p (5)`` (model A's gains), ``U (nq, substeps + 1)``
        (load samples); outputs ``xf (nx)``, ``cost``.
    """
    nx, nw, nq = model.nx, model.nw, model.nq
    dt = h / substeps
    p = ca.MX.sym("p", 5)
    A, B = model.jacobian_function(p)  # (p) -> (A, B)
    # worst-case norm of A dt over the gain box bounds the squarings
    Aw, Bw = model.state_space(np.asarray(max_gains, dtype=float).ravel())[:2]
    Phi, G0, G1 = foh_step_mx(A, B, dt, norm=step_norm_bound(Aw, Bw, dt))
    x0 = ca.MX.sym("x0", nx)
    U = ca.MX.sym("U", nq, substeps + 1)
    M1 = ca.DM(model.matrices.M1)
    K3 = ca.DM(model.matrices.K3)

    def running(x: ca.MX, u: ca.MX) -> ca.MX:
        return (ca.sumsqr(u[:nw] - ca.mtimes(M1, x[:nw]))
                + weight_psi * ca.sumsqr(u[nw:nq] - ca.mtimes(K3, x[nw:nq])))

    xs = foh_rollout(Phi, G0, G1, x0, U)
    cost = running(x0, U[:, 0])
    for j in range(substeps):
        w = 1.0 if j == substeps - 1 else (4.0 if j % 2 == 0 else 2.0)
        cost += w * running(xs[j + 1], U[:, j + 1])
    cost = cost * dt / 3.0
    return ca.Function("interval", [x0, p, U], [xs[-1], cost], ["x0", "p", "U"],
                       ["xf", "cost"])


def interval_function(model: ShapeTrackingModel, *, h: float, substeps: int,
                      damping: tuple[float, float], omega_star: float, weight_psi: float,
                      max_gain: float) -> ca.Function:
    """One shooting interval: ``(x0, alpha, U) -> (xf, cost)``.

    :func:`gain_interval_function` with the damping and ``omega_star`` fixed.

    Parameters
    ----------
    model : ShapeTrackingModel
        Model A.
    h : float
        Interval length.
    substeps : int
        Even number of sub-steps (Simpson's rule).
    damping : (float, float)
        ``(alpha_w, alpha_psi)``.
    omega_star : float
        Damping frequency.
    weight_psi : float
        Weight of ``||F_psi - K3 b||^2``.
    max_gain : float
        Largest gain the controls can take (fixes the number of squarings).

    Returns
    -------
    casadi.Function
        Inputs ``x0 (nx)``, ``alpha (2)``, ``U (nq, substeps + 1)`` (load samples);
        outputs ``xf (nx)``, ``cost``.
    """
    step = gain_interval_function(
        model, h=h, substeps=substeps, weight_psi=weight_psi,
        max_gains=[max_gain, max_gain, damping[0], damping[1], omega_star])
    x0 = ca.MX.sym("x0", model.nx)
    alpha = ca.MX.sym("alpha", 2)
    U = ca.MX.sym("U", model.nq, substeps + 1)
    xf, cost = step(x0, ca.vertcat(alpha, damping[0], damping[1], omega_star), U)
    return ca.Function("interval", [x0, alpha, U], [xf, cost], ["x0", "alpha", "U"],
                       ["xf", "cost"])


def rollout(step: ca.Function, x0: NDArray[np.float64], controls: NDArray[np.float64],
            loads: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
    """Simulate piecewise-constant controls interval by interval.

    Parameters
    ----------
    step : casadi.Function
        From :func:`interval_function`.
    x0 : ndarray
        Initial state.
    controls : ndarray, shape (n, 2)
        ``(alpha3, alpha4)`` per interval.
    loads : ndarray, shape (n, nq, substeps + 1)
        Load samples of every interval.

    Returns
    -------
    states, cost : (ndarray of shape (n + 1, nx), float)
        Node states and the integrated running cost.
    """
    X = [np.asarray(x0, dtype=float)]
    cost = 0.0
    for k in range(controls.shape[0]):
        xf, qf = step(X[-1], controls[k], loads[k])
        X.append(np.asarray(xf).ravel())
        cost += float(qf)
    return np.array(X), cost
