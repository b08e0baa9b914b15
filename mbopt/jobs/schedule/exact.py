"""Direct multiple shooting for model A with piecewise-constant gains as controls.

Each control interval of length ``h`` is split into ``m`` sub-steps. On a sub-step the
profile's projected load is interpolated linearly (first-order hold) and the state maps
exactly, ``x+ = Phi(alpha) x + G0(alpha) u_j + G1(alpha) u_{j+1}``, with the matrices read
off one matrix exponential written symbolically in CasADi
(:func:`mbopt.numerics.expm.expm_taylor`), so the gains enter with exact
derivatives and the stiff rotation modes need no small steps. The running cost is
integrated by composite Simpson's rule on the sub-steps. One interval is one
``casadi.Function``; ``Function.map`` evaluates all intervals at once, so the NLP
graph is built once whatever the number of intervals.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.numerics.expm import expm_taylor, squarings_for

__all__ = ["interval_function", "rollout"]


def interval_function(model: ShapeTrackingModel, *, h: float, substeps: int,
                      damping: tuple[float, float], omega_star: float, weight_psi: float,
                      max_gain: float) -> ca.Function:
    """One shooting interval: ``(x0, alpha, U) -> (xf, cost)``.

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
    nx, nw, nq = model.nx, model.nw, model.nq
    dt = h / substeps
    alpha = ca.MX.sym("alpha", 2)
    p = ca.vertcat(alpha, damping[0], damping[1], omega_star)
    A_fun = model._jac  # (p) -> (A, B)
    A, B = A_fun(p)
    n_aug = nx + 2 * nq
    Z = ca.MX.zeros(n_aug, n_aug)
    Z[:nx, :nx] = A * dt
    Z[:nx, nx:nx + nq] = B * dt
    Z[nx:nx + nq, nx + nq:] = ca.MX.eye(nq)
    # worst-case norm of A dt over the gain box bounds the squarings
    pw = model.parameters(alpha3=max_gain, alpha4=max_gain, alpha_w=damping[0],
                          alpha_psi=damping[1], omega_star=omega_star)
    a_norm = float(np.abs(model.state_space(pw)[0]).sum(axis=0).max()) * 2.0
    E = expm_taylor(Z, squarings_for((a_norm + float(np.abs(model.state_space(pw)[1])
                                                       .sum(axis=0).max())) * dt + 1.0))
    Phi = E[:nx, :nx]
    G1 = E[:nx, nx:nx + nq]
    G2 = E[:nx, nx + nq:]
    G0 = G1 - G2
    x0 = ca.MX.sym("x0", nx)
    U = ca.MX.sym("U", nq, substeps + 1)
    M1 = ca.DM(model.matrices.M1)
    K3 = ca.DM(model.matrices.K3)

    def running(x: ca.MX, u: ca.MX) -> ca.MX:
        return (ca.sumsqr(u[:nw] - ca.mtimes(M1, x[:nw]))
                + weight_psi * ca.sumsqr(u[nw:nq] - ca.mtimes(K3, x[nw:nq])))

    x = x0
    cost = running(x, U[:, 0])
    for j in range(substeps):
        x = ca.mtimes(Phi, x) + ca.mtimes(G0, U[:, j]) + ca.mtimes(G2, U[:, j + 1])
        w = 1.0 if j == substeps - 1 else (4.0 if j % 2 == 0 else 2.0)
        cost += w * running(x, U[:, j + 1])
    cost = cost * dt / 3.0
    return ca.Function("interval", [x0, alpha, U], [x, cost], ["x0", "alpha", "U"],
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
