"""The horizon NLP of the head-force MPC of model B (Radau collocation), built once.

:class:`HeadForceHorizon` transcribes the head-force OCP of
:mod:`mbopt.control.optimal` over ``N`` slots of the control mesh: the interval function
of :class:`mbopt.ocp.collocation.Collocation` on :meth:`HeadForceOCP.problem`'s dynamics
and cost, mapped over the slots. The current state, the interval lengths ``h_i``
(absolute times ``t_k + sum h``), the previous force and the horizon's effort budget are
its parameters, so one NLP serves every step of :class:`mbopt.mpc.head_force.
HeadForceMpc`. Windows shorter than ``N`` intervals pad it with intervals of zero
length, whose states are held and whose forces are pinned to the last live force (by
the rate limit, and a ``1e-6 |F|^2`` term). :meth:`HeadForceHorizon.shift` moves a
solution and its multipliers by one slot, the warm start of the next step.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt._validate import count
from mbopt.control.optimal import HeadForceOCP
from mbopt.errors import ConfigError
from mbopt.ocp.collocation import Collocation

__all__ = ["HeadForceHorizon"]

# interval length standing for "no previous force" (the first rate constraint is void)
_NO_PREVIOUS = 1e9
# weight of |F|^2 on padding intervals (their forces are otherwise free in a box)
_PAD_WEIGHT = 1e-6


class HeadForceHorizon:
    """The horizon NLP of the head-force MPC (Radau collocation), built once.

    Variables ``z = (vec(X_1..X_N), vec(Xc), vec(U))``: node states after the first,
    collocation states and forces, interval-major. Parameters ``p = (x0 (6), t0,
    h (N), h_prev, F_prev (3), budget, pad (N))``.

    Parameters
    ----------
    ocp : HeadForceOCP
        Scenario, weights, rate limit and Newton steps.
    intervals : int
        Slots ``N``.
    force_bound : ndarray, shape (3,)
        ``F_max``.
    degree : int
        Radau collocation degree.
    """

    def __init__(self, ocp: HeadForceOCP, *, intervals: int,
                 force_bound: NDArray[np.float64], degree: int = 3) -> None:
        N = self.N = count("intervals", intervals, minimum=1, maximum=5000)
        bound = np.asarray(force_bound, dtype=float).ravel()
        if bound.shape != (3,) or np.any(~(bound > 0)):
            raise ConfigError(f"force_bound must be 3 positive numbers, got {bound.tolist()}")
        self.force_bound = bound
        prob = ocp.problem(np.zeros(3), force_bound=bound, budget=1.0)
        coll = Collocation(degree=degree)
        self.d = d = coll.degree
        fun = coll.interval(prob).map(N)
        nx = self.nx = 6
        x0, t0 = ca.MX.sym("x0", nx), ca.MX.sym("t0")
        h, h_prev = ca.MX.sym("h", N), ca.MX.sym("h_prev")
        u_prev, budget, pad = ca.MX.sym("u_prev", 3), ca.MX.sym("budget"), ca.MX.sym("pad", N)
        X = ca.MX.sym("X", nx, N)
        Xc = ca.MX.sym("Xc", nx, d * N)
        U = ca.MX.sym("U", 3, N)
        starts = ca.horzcat(x0, X[:, :-1])
        tk = t0 + ca.vertcat(0, ca.cumsum(h)[:-1])
        eqs, x_end, Q = fun(starts, Xc, U, tk.T, h.T)
        gs = [ca.vec(eqs), ca.vec(X - x_end)]
        lbg = [np.zeros(nx * d * N), np.zeros(nx * N)]
        ubg = [np.zeros(nx * d * N), np.zeros(nx * N)]
        rate = ocp.force_rate
        self.has_rate = rate is not None
        if rate is not None:
            hh = ca.vertcat(h_prev, h)
            lim = ca.mtimes(ca.DM(rate), 0.5 * (hh[:-1] + hh[1:]).T)  # (3, N)
            dU = U - ca.horzcat(u_prev, U[:, :-1])
            gs += [ca.vec(dU - lim), ca.vec(dU + lim)]
            lbg += [np.full(3 * N, -np.inf), np.zeros(3 * N)]
            ubg += [np.zeros(3 * N), np.full(3 * N, np.inf)]
        gs.append(ca.sum2(Q[1, :]) - budget)
        lbg.append(np.array([-np.inf]))
        ubg.append(np.array([0.0]))
        cost = ca.sum2(Q[0, :])
        f = cost + _PAD_WEIGHT * ca.dot(pad, ca.sum1(U**2).T)
        self.z = ca.vertcat(ca.vec(X), ca.vec(Xc), ca.vec(U))
        self.p = ca.vertcat(x0, t0, h, h_prev, u_prev, budget, pad)
        self.nlp = {"x": self.z, "p": self.p, "f": f, "g": ca.vertcat(*gs)}
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self.lbx = np.r_[np.full(nx * (d + 1) * N, -np.inf), np.tile(-bound, N)]
        self.ubx = np.r_[np.full(nx * (d + 1) * N, np.inf), np.tile(bound, N)]
        self.quadratures = ca.Function("horizon_quadratures", [self.z, self.p],
                                       [cost, ca.sum2(Q[1, :])], ["z", "p"],
                                       ["cost", "effort"])
        self.tau = np.asarray(coll.points)
        # blocks of z and g, each (rows per slot, slots), for the shift
        self._z_blocks = [nx, nx * d, 3]
        self._g_blocks = [nx * d, nx] + ([3, 3] if self.has_rate else [])

    def parameters(self, x0: NDArray[np.float64], t0: float, h: NDArray[np.float64], *,
                   h_prev: float, u_prev: NDArray[np.float64], budget: float
                   ) -> NDArray[np.float64]:
        """The parameter vector of a step.

        Parameters
        ----------
        x0 : ndarray, shape (6,)
            ``(xi, xi')`` now.
        t0 : float
            Time now.
        h : ndarray, shape (n,)
            Lengths of the window's ``n <= N`` live intervals (padded with zeros).
        h_prev : float
            Length of the previous interval (``inf``: no previous force).
        u_prev : ndarray, shape (3,)
            Force applied on the previous interval.
        budget : float
            Effort bound of the window.

        Returns
        -------
        ndarray
            ``p``.
        """
        hv = np.zeros(self.N)
        hv[:len(h)] = h
        pad = (hv == 0.0).astype(float)
        hp = _NO_PREVIOUS if not np.isfinite(h_prev) else float(h_prev)
        return np.r_[np.asarray(x0, dtype=float).ravel(), t0, hv, hp,
                     np.asarray(u_prev, dtype=float).ravel(), budget, pad]

    def pack(self, X: NDArray[np.float64], U: NDArray[np.float64]) -> NDArray[np.float64]:
        """Variables from node states ``(N + 1, 6)`` and forces ``(N, 3)``.

        Parameters
        ----------
        X : ndarray, shape (N + 1, 6)
            Node states (the first is the parameter ``x0``).
        U : ndarray, shape (N, 3)
            Forces.

        Returns
        -------
        ndarray
            ``z`` (collocation states linearly interpolated).
        """
        a, b = X[:-1], X[1:]
        cols = a[:, None, :] + self.tau[None, :, None] * (b - a)[:, None, :]
        Uc = np.clip(U, -self.force_bound, self.force_bound)
        return np.r_[X[1:].ravel(), cols.reshape(-1), Uc.ravel()]

    def unpack(self, z: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                      NDArray[np.float64]]:
        """Node states after the first ``(N, 6)`` and forces ``(N, 3)`` of ``z``.

        Parameters
        ----------
        z : ndarray
            Variables.

        Returns
        -------
        X, U : ndarray
            States at the slot ends and forces.
        """
        N, nx = self.N, self.nx
        return (z[:nx * N].reshape(N, nx), z[nx * (self.d + 1) * N:].reshape(N, 3))

    def _shift(self, v: NDArray[np.float64], blocks: list[int]) -> NDArray[np.float64]:
        out, i = [], 0
        for rows in blocks:
            b = v[i:i + rows * self.N].reshape(self.N, rows)
            out.append(np.r_[b[1:], b[-1:]].ravel())
            i += rows * self.N
        return np.r_[np.concatenate(out), v[i:]]

    def shift(self, z: NDArray[np.float64], lam_g: NDArray[np.float64],
              lam_x: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        """A solution shifted by one slot (the last slot repeated).

        Parameters
        ----------
        z, lam_g, lam_x : ndarray
            Variables and multipliers.

        Returns
        -------
        z, lam_g, lam_x : ndarray
            Shifted copies.
        """
        return (self._shift(z, self._z_blocks), self._shift(lam_g, self._g_blocks),
                self._shift(lam_x, self._z_blocks))
