"""The tracking cost of a distributed design by an independent time simulation.

The state and the running cost ``|e|^2`` are integrated together by SciPy's implicit
Radau method (the system is stiff: rotation modes decay at rates up to ~1e3) with the
profile evaluated exactly at every time the integrator asks for (no sampling, no
matrix exponential), from the leg fields ``alpha3(x), alpha4(x)`` on the quadrature
nodes (not from the segment matrices): it shares with :mod:`mbopt.design.exact_cost`
only the model's whole-body matrices and the mode shapes.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from mbopt.design.matrices import DesignSystem
from mbopt.errors import SolverError
from mbopt.profiles.profile import Profile

__all__ = ["simulated_cost"]


def simulated_cost(system: DesignSystem, profile: Profile, c: NDArray[np.float64], *,
                   t_end: float, weight_psi: float = 0.0, weight_terminal: float = 0.0,
                   rtol: float = 1e-11, atol: float = 1e-14) -> float:
    """``int_0^T |e|^2 dt + w_T |e(T)|^2`` of a design, by time integration.

    Parameters
    ----------
    system : DesignSystem
        The model and design basis.
    profile : Profile
        Substrate profile (evaluated at every integrator time).
    c : ndarray, shape (2 K,)
        Design vector.
    t_end : float
        Horizon.
    weight_psi, weight_terminal : float
        Weights of the rotation error and of the terminal error.
    rtol, atol : float
        Integrator tolerances (the cost is a state, so they bound its error too).

    Returns
    -------
    float
        The cost.

    Raises
    ------
    SolverError
        If the integrator fails.
    """
    sm = system.matrices
    m = sm.model
    nw, nq, nx = m.nw, m.nq, m.nx
    cv = np.asarray(c, dtype=float).ravel()
    k = sm.design.segments
    # leg fields on the quadrature nodes, then the weighted mode shapes
    wq = sm._wphi.sum(axis=0)  # quadrature weights (the basis sums to 1)
    a3 = cv[:k] @ (sm._wphi / np.where(wq > 0, wq, 1.0))
    a4 = cv[k:2 * k] @ (sm._wphi / np.where(wq > 0, wq, 1.0))
    W = sm._st[:, :, 0]
    P = sm._st[m._ip, :, 2]
    Mi = np.linalg.inv(m.matrices.M1)
    # the legs' stiffness in the mode coordinates, from the fields themselves
    A = system.A0.copy()
    A[nq:nq + nw, :nw] -= Mi @ ((W * (wq * a3)) @ W.T)
    dP = sm._st[m._ip, :, 3]
    Bp = system.B1[nq + nw:, nw:]
    A[nq + nw:, nw:nq] -= Bp @ ((P * (wq * a4)) @ dP.T)
    if sm.design.damped:
        # the dashpots from the damping fields themselves (A0 has no damping then)
        ws = system.damping[2]
        aw = cv[2 * k:3 * k] @ (sm._wphi / np.where(wq > 0, wq, 1.0))
        ap = cv[3 * k:] @ (sm._wphi / np.where(wq > 0, wq, 1.0))
        A[nq:nq + nw, nq:nq + nw] -= Mi @ ((W * (wq * aw)) @ W.T) / ws
        A[nq + nw:, nq + nw:] += Bp @ ((P * (wq * ap)) @ P.T) / ws
    Fw3 = system.B1[:, :nw] @ (W * (wq * a3))
    Fp4 = system.B1[:, nw:] @ (P * (wq * a4))
    Rw, Rp = W * wq, P * wq
    C = system.tracking_output(weight_psi)
    sw = math.sqrt(weight_psi)
    x = sm._x

    # forcing and reference as one compiled function of t (the profile's exact values)
    ts = ca.SX.sym("t")
    eta_s, _, exx_s = profile.function(ca.DM(x).T, ts)
    fr = ca.Function("fr", [ts], [ca.mtimes(ca.DM(Fw3), eta_s.T) + ca.mtimes(ca.DM(Fp4),
                                                                             exx_s.T),
                                  ca.vertcat(ca.mtimes(ca.DM(Rw), eta_s.T),
                                             sw * ca.mtimes(ca.DM(Rp), exx_s.T))])

    def error(t: float, xs: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(fr(t)[1]).ravel() - C @ xs

    def rhs(t: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
        f, r = fr(t)
        xs = y[:nx]
        e = np.asarray(r).ravel() - C @ xs
        return np.concatenate([A @ xs + np.asarray(f).ravel(), [e @ e]])

    def jac(t: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
        J = np.zeros((nx + 1, nx + 1))
        J[:nx, :nx] = A
        J[nx, :nx] = -2.0 * error(t, y[:nx]) @ C
        return J

    sol = solve_ivp(rhs, (0.0, float(t_end)), np.zeros(nx + 1), method="Radau", jac=jac,
                    rtol=rtol, atol=atol)
    if not sol.success:
        raise SolverError(f"simulation of the design failed: {sol.message}",
                          status="integrator_failed")
    val = float(sol.y[nx, -1])
    if weight_terminal:
        e = error(float(t_end), sol.y[:nx, -1])
        val += weight_terminal * float(e @ e)
    return val
