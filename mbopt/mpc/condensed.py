"""The model-A MPC QP in condensed form, solved densely by an active-set solver.

The sparse QP of :mod:`mbopt.mpc.qp` keeps the predicted states as variables. Here they
are eliminated: with ``z_k = Phi_k z_0 + Gamma_k U`` (``U = (u_0..u_{N-1})``,
``Phi_k = A^k``, ``Gamma_k`` the block row ``A^{k-1-j} B``) the QP over
``v = (U, E)`` (``E`` the output slacks) is::

    minimise   1/2 v' H v + (F z_0)' v + rho 1' E            (+ a constant in z_0)
    subject to u_lo <= u_k <= u_hi,  E >= 0                   (simple bounds)
               |u_k - u_{k-1}| <= du_max                      (rows, u_{-1} the last input)
               y_lo - e_k <= C Gamma_k U + C Phi_k z_0 <= y_hi + e_k    (rows, k = 1..N)

with ``H = 2 (Gamma' Qbar Gamma + Rbar)`` dense and constant and the initial state
entering only the linear term and the output rows' bounds. It is the same problem as
the sparse QP, with the same solution (the tests compare them), on ``N nu + N nc``
variables instead of ``(N + 1) nz + N nu + N nc``: for the chapter-4 models with few
inputs that is a small dense QP, which an active-set method (DAQP, qpOASES, both shipped
with CasADi) solves exactly in a few iterations. The cost of condensing is a dense
Hessian whose size grows with ``N``: the sparse formulation scales better for long
horizons (``studies/benchmarks/bench_mpc_scaling.py`` measures where they cross).

The solver is one ``casadi.conic`` function called through a preallocated buffer
(``Function.buffer``): the per-step work is one matrix-vector product for the linear
term, the solver call, and no conversion of arrays, which otherwise costs more than the
solve itself on these problem sizes.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any, cast

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt.errors import ConfigError
from mbopt.mpc.backends import (
    CondensedBackend,
    QpOutcome,
    casadi_output_to_log,
    conic_status,
    make_conic,
)
from mbopt.mpc.box_qp import solve_box_qp

__all__ = ["Condensation", "CondensedQp", "condense"]

log = logging.getLogger(__name__)

def _view(a: NDArray[np.float64]) -> memoryview:
    return memoryview(cast(Any, a))


@dataclass(frozen=True)
class Condensation:
    """Prediction matrices of the condensed QP.

    Parameters
    ----------
    Phi : ndarray, shape (N nz, nz)
        ``z_1..z_N`` from ``z_0``.
    Gamma : ndarray, shape (N nz, N nu)
        ``z_1..z_N`` from ``U``.
    H : ndarray, shape (N nu, N nu)
        ``2 (Gamma' Qbar Gamma + Rbar)``.
    F : ndarray, shape (N nu, nz)
        Linear term ``F z_0``.
    c : ndarray, shape (nz, nz)
        Constant term ``z_0' c z_0`` of the objective.
    """

    Phi: NDArray[np.float64]
    Gamma: NDArray[np.float64]
    H: NDArray[np.float64]
    F: NDArray[np.float64]
    c: NDArray[np.float64]


def condense(A: NDArray[np.float64], B: NDArray[np.float64], Q: NDArray[np.float64],
             R: NDArray[np.float64], P: NDArray[np.float64], *, horizon: int) -> Condensation:
    """Eliminate the states of ``sum_{k<N} z'Qz + u'Ru + z_N'P z_N``, ``z+ = A z + B u``.

    Parameters
    ----------
    A, B : ndarray
        Discrete dynamics.
    Q, R, P : ndarray
        Stage and terminal weights.
    horizon : int
        ``N``.

    Returns
    -------
    Condensation
        ``Phi, Gamma, H, F, c`` (see :class:`Condensation`).
    """
    N = int(horizon)
    nz, nu = B.shape
    Phi = np.empty((N * nz, nz))
    AkB = np.empty((N, nz, nu))  # A^i B
    Ak = np.eye(nz)
    M = B.copy()
    for i in range(N):
        AkB[i] = M
        M = A @ M
        Ak = A @ Ak
        Phi[i * nz:(i + 1) * nz] = Ak
    Gamma = np.zeros((N * nz, N * nu))
    for k in range(N):  # row block of z_{k+1}
        for j in range(k + 1):
            Gamma[k * nz:(k + 1) * nz, j * nu:(j + 1) * nu] = AkB[k - j]
    QG = np.empty_like(Gamma)
    QP = np.empty_like(Phi)
    for k in range(N):
        Wk = P if k == N - 1 else Q
        sl = slice(k * nz, (k + 1) * nz)
        QG[sl] = Wk @ Gamma[sl]
        QP[sl] = Wk @ Phi[sl]
    H = 2.0 * (Gamma.T @ QG + np.kron(np.eye(N), R))
    H = 0.5 * (H + H.T)
    F = 2.0 * Gamma.T @ QP
    c = Q + Phi.T @ QP
    return Condensation(Phi=Phi, Gamma=Gamma, H=H, F=F, c=0.5 * (c + c.T))


class CondensedQp:
    """The condensed MPC QP on one dense conic solver, set up once.

    Parameters
    ----------
    backend : CondensedBackend
        Solver choice.
    A, B, Q, R, P : ndarray
        Discrete plant, stage and terminal weights.
    horizon : int
        ``N``.
    ulo, uhi : ndarray, shape (nu,)
        Input bounds.
    du : ndarray or None
        Input-rate bound per step.
    C : ndarray, shape (nc, nz)
        Output rows (``nc`` may be 0).
    ylo, yhi : ndarray, shape (nc,)
        Soft output bounds.
    rho : float
        Exact-penalty weight of the output slacks.
    """

    def __init__(self, backend: CondensedBackend, *, A: NDArray[np.float64],
                 B: NDArray[np.float64], Q: NDArray[np.float64], R: NDArray[np.float64],
                 P: NDArray[np.float64], horizon: int, ulo: NDArray[np.float64],
                 uhi: NDArray[np.float64], du: NDArray[np.float64] | None,
                 C: NDArray[np.float64], ylo: NDArray[np.float64],
                 yhi: NDArray[np.float64], rho: float) -> None:
        N = int(horizon)
        nz, nu = B.shape
        nc = C.shape[0]
        cd = condense(A, B, Q, R, P, horizon=N)
        nU, nE = N * nu, N * nc
        nv = nU + nE
        H = np.zeros((nv, nv))
        H[:nU, :nU] = cd.H
        F = np.zeros((nv, nz))
        F[:nU] = cd.F
        g0 = np.r_[np.zeros(nU), np.full(nE, float(rho))]
        rows: list[NDArray[np.float64]] = []
        lo: list[NDArray[np.float64]] = []
        hi: list[NDArray[np.float64]] = []
        self._rate = du is not None
        if du is not None:
            D = np.zeros((nU, nv))
            D[:, :nU] = np.kron(np.eye(N) - np.eye(N, k=-1), np.eye(nu))
            rows.append(D)
            lo.append(np.tile(-du, N))
            hi.append(np.tile(du, N))
        CG = np.zeros((nE, nU))
        CP = np.zeros((nE, nz))
        if nc:
            for k in range(N):
                CG[k * nc:(k + 1) * nc] = C @ cd.Gamma[k * nz:(k + 1) * nz]
                CP[k * nc:(k + 1) * nc] = C @ cd.Phi[k * nz:(k + 1) * nz]
            Ie = np.eye(nE)
            rows += [np.hstack([CG, -Ie]), np.hstack([CG, Ie])]
            lo += [np.full(nE, -np.inf), np.tile(ylo, N)]
            hi += [np.tile(yhi, N), np.full(nE, np.inf)]
        Arow = np.vstack(rows) if rows else np.zeros((0, nv))
        self._lba0 = np.concatenate(lo) if lo else np.zeros(0)
        self._uba0 = np.concatenate(hi) if hi else np.zeros(0)
        self._out_row = nU if du is not None else 0
        self._pdas = backend.plugin == "pdas"
        self._conic = backend.conic
        self._pdas_failure = ""
        if self._pdas and Arow.shape[0]:
            raise ConfigError(f"solver 'pdas' solves QPs with input bounds only (expected no "
                              f"du_max and no output bounds, got {Arow.shape[0]} constraint "
                              f"rows); use solver = \"daqp\" (or \"auto\")")
        opts = dict(backend.options)
        if backend.conic == "daqp" and nE:
            # the slacks' Hessian is zero: DAQP regularises with proximal iterations.
            # Measured on the soft-bound test QP: eps_prox 1e-2 converges to the exact
            # optimum (1e-12), 1e-4 stops 4e-6 short and 1e-8 returns a wrong point
            # marked successful -- hence this value and the KKT check below.
            opts["daqp"] = {**opts.get("daqp", {}), "eps_prox": 1e-2}
        Hs = ca.Sparsity.dense(nv, nv)
        As = ca.DM(Arow).sparsity() if Arow.size else ca.Sparsity(0, nv)
        self._solver = make_conic("mpc_condensed", backend.conic, {"h": Hs, "a": As}, opts)
        with casadi_output_to_log(backend.conic):  # a new memory: qpOASES's banner
            self._buf, self._eval = self._solver.buffer()
        # buffers (kept alive as attributes: the solver reads them through memoryviews)
        self._h: NDArray[np.float64] = np.ascontiguousarray(H.ravel(order="F"), dtype=float)
        self._a: NDArray[np.float64] = (np.array(ca.DM(Arow).nonzeros(), dtype=float)
                                        if Arow.size else np.zeros(0))
        self._g = g0.copy()
        self._lba, self._uba = self._lba0.copy(), self._uba0.copy()
        self._lbx = np.r_[np.tile(ulo, N), np.zeros(nE)]
        self._ubx = np.r_[np.tile(uhi, N), np.full(nE, np.inf)]
        self._x = np.zeros(nv)
        self._cost = np.zeros(1)
        self._lam_x = np.zeros(nv)
        self._lam_a = np.zeros(Arow.shape[0])
        self._A = Arow
        # CasADi's runtime signature is set_arg(i, memoryview) (its stub adds a size)
        buf: Any = self._buf
        names = self._solver.name_in()
        for name, arr in (("h", self._h), ("g", self._g), ("a", self._a),
                          ("lba", self._lba), ("uba", self._uba), ("lbx", self._lbx),
                          ("ubx", self._ubx)):
            buf.set_arg(names.index(name), _view(arr))
        outs = self._solver.name_out()
        buf.set_res(outs.index("x"), _view(self._x))
        buf.set_res(outs.index("cost"), _view(self._cost))
        buf.set_res(outs.index("lam_x"), _view(self._lam_x))
        buf.set_res(outs.index("lam_a"), _view(self._lam_a))
        self._g0, self._F, self._CP, self._c = g0, F, CP, cd.c
        self._Phi, self._Gamma = cd.Phi, cd.Gamma
        self._sizes = (N, nz, nu, nc, nU)
        self._H = H
        self._guess = (np.zeros(nv, dtype=bool), np.zeros(nv, dtype=bool))
        #: steps the warm-started active-set method solved / handed to the fallback
        self.warm_solved = 0
        self.fallbacks = 0

    def solve(self, z0: NDArray[np.float64], u_prev: NDArray[np.float64]
              ) -> tuple[QpOutcome, NDArray[np.float64]]:
        """Solve the step's QP.

        Parameters
        ----------
        z0 : ndarray, shape (nz,)
            Current augmented state.
        u_prev : ndarray, shape (nu,)
            Last applied input (for the rate bound).

        Returns
        -------
        outcome : QpOutcome
            ``v = (U, E)``, status, and the objective including the constant in ``z0``
            (so it equals the sparse QP's objective).
        z : ndarray, shape (N + 1, nz)
            Predicted states.
        """
        N, nz, nu, nc, nU = self._sizes
        t0 = time.perf_counter()
        np.dot(self._F, z0, out=self._g)
        self._g += self._g0
        if self._rate:
            self._lba[:nu] = self._lba0[:nu] + u_prev
            self._uba[:nu] = self._uba0[:nu] + u_prev
        if nc:
            off = self._CP @ z0
            r = self._out_row
            nE = N * nc
            self._uba[r:r + nE] = self._uba0[r:r + nE] - off
            self._lba[r + nE:r + 2 * nE] = self._lba0[r + nE:r + 2 * nE] - off
        if self._pdas:
            out = self._solve_pdas()
            if out is not None:
                ok, status, it = out
            else:  # the active set did not settle: DAQP from cold
                ok, status, it = self._solve_conic()
                if not ok:
                    status = f"pdas {self._pdas_failure}, daqp_fallback_failed: {status}"
        else:
            ok, status, it = self._solve_conic()
        v = self._x.copy()
        ok = ok and bool(np.all(np.isfinite(v)))
        dt = time.perf_counter() - t0
        z = np.empty((N + 1, nz))
        z[0] = z0
        z[1:] = (self._Phi @ z0 + self._Gamma @ v[:nU]).reshape(N, nz)
        obj = float(self._cost[0] + z0 @ self._c @ z0) if ok else float("nan")
        return QpOutcome(v=v, ok=ok, status=status, iterations=it, solve_time=dt,
                         objective=obj), z

    def _solve_pdas(self) -> tuple[bool, str, int] | None:
        nu = self._sizes[2]
        L0, U0 = self._guess
        # shift the previous active set by one stage (the last stage repeats)
        L = np.concatenate((L0[nu:], L0[-nu:]))
        U = np.concatenate((U0[nu:], U0[-nu:]))
        r = solve_box_qp(self._H, self._g, self._lbx, self._ubx, lower=L, upper=U)
        if not r.converged:
            self.fallbacks += 1
            self._pdas_failure = r.status
            return None
        self.warm_solved += 1
        self._x[:] = r.x
        self._cost[0] = 0.5 * r.x @ (self._H @ r.x) + self._g @ r.x
        self._guess = (r.lower, r.upper)
        return True, "pdas: solved", r.iterations

    def _kkt_ok(self, tol: float = 1e-7) -> bool:
        """Stationarity, feasibility and complementarity of the conic solution.

        CasADi's sign convention: ``H x + g + A' lam_a + lam_x = 0``, a multiplier
        positive at an upper bound and negative at a lower one. ``tol`` is relative to
        the size of the gradient and bounds; the active-set solutions pass it at
        round-off, an inexact or wrong point does not.
        """
        x, la, lx = self._x, self._lam_a, self._lam_x
        grad = self._H @ x + self._g
        scale = 1.0 + float(np.max(np.abs(grad), initial=0.0))
        r = grad + lx + (self._A.T @ la if la.size else 0.0)
        if float(np.max(np.abs(r), initial=0.0)) > tol * scale:
            return False
        ax = self._A @ x if la.size else np.zeros(0)
        with np.errstate(invalid="ignore"):
            for val, lo, hi, lam in ((x, self._lbx, self._ubx, lx),
                                     (ax, self._lba, self._uba, la)):
                size = 1.0 + float(np.max(np.abs(val), initial=0.0))
                if np.any(val < lo - tol * size) or np.any(val > hi + tol * size):
                    return False
                gap = np.where(lam > 0, hi - val, np.where(lam < 0, val - lo, 0.0))
                if float(np.max(np.abs(lam) * gap, initial=0.0)) > tol * scale * size:
                    return False
        return True

    def _solve_conic(self) -> tuple[bool, str, int]:
        try:
            self._eval()
            stats = self._buf.stats()
            ok = bool(stats.get("success", False))
            status = conic_status(self._conic, stats)
            it = int(stats.get("iter_count", -1) or -1)
        except RuntimeError as exc:  # a plugin may raise instead of reporting
            return False, f"error: {str(exc).splitlines()[0][:120]}", -1
        # the objective from the solution (DAQP's proximal iterations report their own)
        x = self._x
        self._cost[0] = 0.5 * x @ (self._H @ x) + self._g @ x
        if ok and not self._kkt_ok():
            return False, f"{status} (KKT check failed)", it
        if ok and self._pdas:
            tol = 1e-9 * (1.0 + float(np.max(np.abs(self._x), initial=0.0)))
            self._guess = (self._x <= self._lbx + tol, self._x >= self._ubx - tol)
        return ok, status, it
