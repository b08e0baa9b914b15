"""The sparse MPC QP with input bounds, solved in time linear in the horizon.

The QP (:mod:`mbopt.mpc.qp`, without rate or output bounds) is::

    minimise   sum_{k<N} z_k' Q z_k + u_k' R u_k + z_N' P z_N
    subject to z_0 = z(t),  z_{k+1} = A z_k + B u_k,  u_lo <= u_k <= u_hi .

It is solved by the primal-dual active-set method of :mod:`mbopt.mpc.box_qp`
(Hintermueller, Ito and Kunisch 2002) with the states kept: for a guessed active set
the equality-constrained problem (the active inputs fixed at their bounds) is an LQ
problem with a time-varying input dimension, solved exactly by one backward Riccati
recursion and one forward pass. The multipliers of the bounds, the gradient of the
cost in ``u_k`` with the states eliminated, follow from the value function,
``mu_k = 2 (R u_k + B' (S_{k+1} z_{k+1} + s_{k+1}))`` (envelope theorem), and update
the guess exactly as in the condensed method (the same parameter ``c``, the diagonal of
the condensed Hessian, computed by a Lyapunov recursion). Each iteration costs
``O(N nz^3)``; the condensed QP's dense factorisation costs ``O(N^3 nu^3)``.

The guess is the previous step's active set shifted by one stage, so most steps need
one recursion. When the set has settled the point is the exact optimum; it is then
checked against the KKT conditions with the adjoint recursion
``p_N = 2 P z_N``, ``p_k = 2 Q z_k + A' p_{k+1}``, ``mu_k = 2 R u_k + B' p_{k+1}``
(independent of the Riccati factors). A step whose set does not settle within
``max_iter`` recursions, or whose point fails the check, goes to OSQP on the sparse QP
(polished, at ``1e-9``), itself KKT-checked; the solver counts these fallbacks.
"""

from __future__ import annotations

import logging
import time
from typing import Any, cast

import casadi as ca
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from mbopt.errors import ConfigError
from mbopt.mpc.backends import OsqpBackend, QpOutcome

__all__ = ["RiccatiBoxQp", "box_kkt_residual", "riccati_function"]

log = logging.getLogger(__name__)


def _view(a: NDArray[Any]) -> memoryview:
    return memoryview(cast(Any, a))


def riccati_function(A: NDArray[np.float64], B: NDArray[np.float64],
                     Q: NDArray[np.float64], R: NDArray[np.float64],
                     P: NDArray[np.float64], *, horizon: int) -> ca.Function:
    """One active-set iteration as a CasADi function ``(z0, free, fixed) -> (Z, U, MU)``.

    ``free`` (``nu x N``) is 1 for a free input and 0 for one fixed at ``fixed``.
    Three recursions, each a ``mapaccum`` over the stages (linear in ``N``):

    - backward Riccati, stage ``k`` from ``S = S_{k+1}``, ``s = s_{k+1}``: with
      ``M = blkdiag(Q, R) + [A B]' S [A B]`` and ``m = [A B]' s``, the free inputs
      solve ``M_ff u_f = -(M_fz z + m_f + M_fa b_a)``, so ``u_k = L_k z + l_k``, and
      ``S_k = M_zz + M_uz' L_k``, ``s_k = m_z + M_uz' l_k`` (the gradient of the stage
      in the free inputs vanishes, the fixed rows of ``L_k`` are zero);
    - forward ``z_{k+1} = A z_k + B u_k``;
    - adjoint ``p_N = 2 P z_N``, ``p_k = 2 Q z_k + A' p_{k+1}``,
      ``mu_k = 2 R u_k + B' p_{k+1}``: the gradient of the cost in ``u_k`` with the
      states eliminated, independent of the factors (it checks them).

    Parameters
    ----------
    A, B, Q, R, P : ndarray
        Dynamics and weights.
    horizon : int
        ``N``.

    Returns
    -------
    casadi.Function
        Inputs ``z0 (nz), free (nu x N), fixed (nu x N)``; outputs
        ``Z (nz x N+1), U (nu x N), MU (nu x N)``.
    """
    N = int(horizon)
    nz, nu = B.shape
    AB = ca.DM(np.hstack((A, B)))
    Hc = ca.DM(np.block([[Q, np.zeros((nz, nu))], [np.zeros((nu, nz)), R]]))
    Sn, sn = ca.MX.sym("S", nz, nz), ca.MX.sym("s", nz)
    f, b = ca.MX.sym("f", nu), ca.MX.sym("b", nu)
    M = Hc + ca.mtimes(AB.T, ca.mtimes(Sn, AB))
    m = ca.mtimes(AB.T, sn)
    Muu, Muz = M[nz:, nz:], M[nz:, :nz]
    Ff = ca.diag(f)
    Gm = ca.mtimes(ca.mtimes(Ff, Muu), Ff) + ca.DM.eye(nu) - Ff
    rhs = ca.mtimes(Ff, ca.horzcat(Muz, m[nz:] + ca.mtimes(Muu, b)))
    sol = ca.solve(Gm, rhs)
    Lk, lk = -sol[:, :nz], b - sol[:, nz]
    Sk = M[:nz, :nz] + ca.mtimes(Muz.T, Lk)
    bw = ca.Function("ricc_bw", [Sn, sn, f, b],
                     [0.5 * (Sk + Sk.T), m[:nz] + ca.mtimes(Muz.T, lk), Lk, lk]
                     ).mapaccum("ricc_bwN", N, 2)
    z, Ls, ls = ca.MX.sym("z", nz), ca.MX.sym("L", nu, nz), ca.MX.sym("l", nu)
    u = ca.mtimes(Ls, z) + ls
    fw = ca.Function("ricc_fw", [z, Ls, ls], [ca.mtimes(ca.DM(A), z)
                                               + ca.mtimes(ca.DM(B), u), u]
                     ).mapaccum("ricc_fwN", N, 1)
    p, zk, uk = ca.MX.sym("p", nz), ca.MX.sym("zk", nz), ca.MX.sym("uk", nu)
    adj = ca.Function("ricc_adj", [p, zk, uk],
                      [2.0 * ca.mtimes(ca.DM(Q), zk) + ca.mtimes(ca.DM(A.T), p),
                       2.0 * ca.mtimes(ca.DM(R), uk) + ca.mtimes(ca.DM(B.T), p)]
                      ).mapaccum("ricc_adjN", N, 1)
    z0 = ca.MX.sym("z0", nz)
    free, fixed = ca.MX.sym("free", nu, N), ca.MX.sym("fixed", nu, N)
    rev = list(range(N - 1, -1, -1))
    _, _, Lall, lall = bw(ca.DM(P), ca.DM.zeros(nz), free[:, rev], fixed[:, rev])
    cols = [j * nz + i for j in rev for i in range(nz)]
    Zs, U = fw(z0, Lall[:, cols], lall[:, rev])
    Z = ca.horzcat(z0, Zs)
    _, MU = adj(2.0 * ca.mtimes(ca.DM(P), Zs[:, N - 1]), Z[:, rev], U[:, rev])
    return ca.Function("riccati_box_qp", [z0, free, fixed], [Z, U, MU[:, rev]])


def _adjoint_mu(A: NDArray[np.float64], B: NDArray[np.float64], Q: NDArray[np.float64],
                R: NDArray[np.float64], P: NDArray[np.float64], z: NDArray[np.float64],
                u: NDArray[np.float64]) -> NDArray[np.float64]:
    """The adjoint recursion of :func:`riccati_function` in NumPy (rows are stages)."""
    mu = np.empty_like(u)
    p = 2.0 * (P @ z[-1])
    for k in range(u.shape[0] - 1, -1, -1):
        mu[k] = 2.0 * (R @ u[k]) + B.T @ p
        p = 2.0 * (Q @ z[k]) + A.T @ p
    return mu


def box_kkt_residual(mu: NDArray[np.float64], u: NDArray[np.float64],
                     lo: NDArray[np.float64], hi: NDArray[np.float64]) -> float:
    """Largest violation of the KKT conditions of a box-constrained minimum.

    Parameters
    ----------
    mu : ndarray
        Gradient of the cost in ``u`` (states eliminated).
    u, lo, hi : ndarray
        Point and bounds (same shape as ``mu``).

    Returns
    -------
    float
        ``max`` over the entries of the bound violation and of the part of ``mu`` not
        explained by an active bound: ``|mu|`` inside, ``max(-mu, 0)`` at the lower
        bound, ``max(mu, 0)`` at the upper one (a bound counts as active within
        ``1e-9`` of the bound's size).
    """
    tol = 1e-9 * (1.0 + np.maximum(np.abs(np.where(np.isfinite(lo), lo, 0.0)),
                                   np.abs(np.where(np.isfinite(hi), hi, 0.0))))
    at_lo = u <= lo + tol
    at_hi = u >= hi - tol
    res = np.where(at_lo, np.maximum(-mu, 0.0),
                   np.where(at_hi, np.maximum(mu, 0.0), np.abs(mu)))
    viol = np.maximum(np.maximum(lo - u, u - hi), 0.0)
    return float(max(np.max(res, initial=0.0), np.max(viol, initial=0.0)))


class RiccatiBoxQp:
    """The box-constrained MPC QP on a Riccati recursion, set up once.

    Parameters
    ----------
    A, B : ndarray
        Discrete dynamics ``(nz, nz)``, ``(nz, nu)``.
    Q, R, P : ndarray
        Stage and terminal weights (``R`` positive definite).
    horizon : int
        ``N``.
    ulo, uhi : ndarray, shape (nu,)
        Input bounds (``-inf`` / ``inf`` allowed).
    sparse_qp : tuple, optional
        ``(H, g, A, lb, ub)`` of the sparse QP (:meth:`mbopt.mpc.qp.ModelAMpc.qp_data`),
        for the OSQP fallback; without it a step that does not settle fails.
    max_iter : int
        Riccati recursions per step before the fallback.
    kkt_tol : float
        Relative tolerance of the KKT check (relative to ``1 + max |2 R u|``, the
        gradient's scale).
    """

    name = "riccati"

    def __init__(self, *, A: NDArray[np.float64], B: NDArray[np.float64],
                 Q: NDArray[np.float64], R: NDArray[np.float64], P: NDArray[np.float64],
                 horizon: int, ulo: NDArray[np.float64], uhi: NDArray[np.float64],
                 sparse_qp: tuple[Any, ...] | None = None, max_iter: int = 10,
                 kkt_tol: float = 1e-7) -> None:
        N = int(horizon)
        nz, nu = B.shape
        if N < 1 or A.shape != (nz, nz):
            raise ConfigError(f"RiccatiBoxQp needs N >= 1 and A of shape {(nz, nz)}, got "
                              f"N = {N}, A {A.shape}")
        self._A, self._B = np.array(A, dtype=float), np.array(B, dtype=float)
        self._Q, self._R, self._P = (np.array(M, dtype=float) for M in (Q, R, P))
        self._At, self._Bt = self._A.T.copy(), self._B.T.copy()
        self._sizes = (N, nz, nu)
        self._lo = np.tile(np.asarray(ulo, dtype=float), (N, 1))
        self._hi = np.tile(np.asarray(uhi, dtype=float), (N, 1))
        self._fin_lo, self._fin_hi = np.isfinite(self._lo), np.isfinite(self._hi)
        # c = diagonal of the condensed Hessian 2 (R + B' W_{k+1} B), with
        # W_N = P and W_k = Q + A' W_{k+1} A (the weight of z_k's effect on the cost)
        c = np.empty((N, nu))
        W = self._P
        for k in range(N - 1, -1, -1):
            c[k] = 2.0 * np.diag(self._R + self._Bt @ W @ self._B)
            W = self._Q + self._At @ W @ self._A
        self._c = c
        # the recursions as one CasADi function, called through a preallocated buffer
        self._fn = riccati_function(self._A, self._B, self._Q, self._R, self._P, horizon=N)
        self._buf, self._eval = self._fn.buffer()
        self._z0 = np.zeros(nz)
        self._free = np.ones((N, nu))
        self._fix = np.zeros((N, nu))
        self._Z = np.zeros((N + 1, nz))
        self._U = np.zeros((N, nu))
        self._MU = np.zeros((N, nu))
        buf: Any = self._buf  # runtime signature set_arg(i, memoryview)
        for i, arr in enumerate((self._z0, self._free, self._fix)):
            buf.set_arg(i, _view(arr))
        for i, arr in enumerate((self._Z, self._U, self._MU)):
            buf.set_res(i, _view(arr))
        self._guess = (np.zeros((N, nu), dtype=bool), np.zeros((N, nu), dtype=bool))
        self._sparse_qp = sparse_qp
        self._fallback: OsqpBackend | None = None
        self._max_iter = int(max_iter)
        self._kkt_tol = float(kkt_tol)
        self._bounds = (np.zeros(0), np.zeros(0))
        #: steps the active-set method solved / handed to the OSQP fallback
        self.warm_solved = 0
        self.fallbacks = 0

    # ------------------------------------------------------------------ solve
    def solve(self, z0: NDArray[np.float64], u_prev: NDArray[np.float64] | None = None
              ) -> tuple[QpOutcome, NDArray[np.float64]]:
        """Solve the step's QP.

        Parameters
        ----------
        z0 : ndarray, shape (nz,)
            Current augmented state.
        u_prev : ndarray, optional
            Unused (no rate bound); accepted for the interface of
            :class:`~mbopt.mpc.condensed.CondensedQp`.

        Returns
        -------
        outcome : QpOutcome
            ``v = U`` (``u_0..u_{N-1}``), status, iterations (Riccati recursions) and
            the objective.
        z : ndarray, shape (N + 1, nz)
            Predicted states.
        """
        t0 = time.perf_counter()
        self._z0[:] = z0
        L0, U0 = self._guess
        # the previous step's active set shifted by one stage (the last stage repeats)
        L = np.concatenate((L0[1:], L0[-1:])) & self._fin_lo
        U = np.concatenate((U0[1:], U0[-1:])) & self._fin_hi & ~L
        lo, hi, c = self._lo, self._hi, self._c
        status, it, settled = "max_iterations", 0, False
        while it < self._max_iter:
            it += 1
            np.logical_not(L | U, out=self._free, casting="unsafe")
            self._fix[:] = np.where(L, lo, np.where(U, hi, 0.0))
            try:
                self._eval()
            except RuntimeError as exc:  # a singular stage system
                status = f"error: {str(exc).splitlines()[0][:120]}"
                break
            u, mu = self._U, self._MU.copy()
            mu[~(L | U)] = 0.0
            with np.errstate(invalid="ignore"):
                L2 = (mu + c * (lo - u) > 0) & self._fin_lo
                U2 = (mu + c * (hi - u) < 0) & self._fin_hi & ~L2
            if np.array_equal(L2, L) and np.array_equal(U2, U):
                settled = True
                break
            L, U = L2, U2
        if settled:
            z, u = self._Z.copy(), self._U.copy()
            res = box_kkt_residual(self._MU, u, lo, hi)
            scale = 1.0 + float(np.max(np.abs(2.0 * u @ self._R.T), initial=0.0))
            if res <= self._kkt_tol * scale and bool(np.all(np.isfinite(u))):
                self.warm_solved += 1
                self._guess = (L, U)
                return self._outcome(z, u, True, "riccati: solved", it, t0), z
            status = f"KKT check failed ({res:.2e})"
        self.fallbacks += 1
        return self._solve_fallback(np.array(z0, dtype=float), status, it, t0)

    def _outcome(self, z: NDArray[np.float64], u: NDArray[np.float64], ok: bool,
                 status: str, it: int, t0: float) -> QpOutcome:
        obj = float(np.einsum("ki,ij,kj->", z[:-1], self._Q, z[:-1])
                    + np.einsum("ki,ij,kj->", u, self._R, u)
                    + z[-1] @ self._P @ z[-1]) if ok else float("nan")
        return QpOutcome(v=u.ravel().copy(), ok=ok, status=status, iterations=it,
                         solve_time=time.perf_counter() - t0, objective=obj)

    def _solve_fallback(self, z0: NDArray[np.float64], why: str, it: int, t0: float
                        ) -> tuple[QpOutcome, NDArray[np.float64]]:
        N, nz, nu = self._sizes
        if self._sparse_qp is None:
            z = np.full((N + 1, nz), np.nan)
            return self._outcome(z, np.full((N, nu), np.nan), False, f"riccati {why}",
                                 it, t0), z
        if self._fallback is None:
            H, g, Asp, lb, ub = self._sparse_qp
            self._fallback = OsqpBackend(eps=1e-9, max_iter=20000, polish=True)
            self._fallback.setup(sp.csc_matrix(H), g, sp.csc_matrix(Asp), lb, ub)
            self._bounds = (np.array(lb, dtype=float), np.array(ub, dtype=float))
        lb, ub = (b.copy() for b in self._bounds)
        lb[:nz] = z0
        ub[:nz] = z0
        r = self._fallback.solve(lb, ub)
        nZ = (N + 1) * nz
        z = r.v[:nZ].reshape(N + 1, nz) if r.v.size >= nZ else np.full((N + 1, nz), np.nan)
        u = r.v[nZ:nZ + N * nu].reshape(N, nu) if r.ok else np.full((N, nu), np.nan)
        ok = r.ok
        status = f"riccati {why}, osqp_fallback: {r.status}"
        if ok:
            z, u = self._forward_open(z0, u)
            res = box_kkt_residual(_adjoint_mu(self._A, self._B, self._Q, self._R, self._P,
                                               z, u), u, self._lo, self._hi)
            scale = 1.0 + float(np.max(np.abs(2.0 * u @ self._R.T), initial=0.0))
            if res > 1e3 * self._kkt_tol * scale:
                ok, status = False, f"{status} (KKT check failed, {res:.2e})"
            else:
                tol = 1e-9 * (1.0 + np.abs(np.where(self._fin_lo, self._lo, 0.0)))
                self._guess = (u <= self._lo + tol, u >= self._hi - tol)
        return self._outcome(z, u, ok, status, it + max(r.iterations, 0), t0), z

    def _forward_open(self, z0: NDArray[np.float64], u: NDArray[np.float64]
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The states of the inputs ``u`` (clipped to the bounds) from ``z0``."""
        N, nz, _ = self._sizes
        u = np.clip(u, self._lo, self._hi)
        z = np.empty((N + 1, nz))
        z[0] = z0
        for k in range(N):
            z[k + 1] = self._A @ z[k] + self._B @ u[k]
        return z, u
