"""Linear model-predictive control: a hand-built sparse QP solved by OSQP, cvxpy as check.

For a discrete-time linear model ``x_{k+1} = A x_k + B u_k`` (an exact zero-order-hold
discretisation of a linearised reduced-order model, :meth:`LinearMPC.from_continuous`)
each step solves::

    minimise   sum_{k<N} (x_k - r_k)' Q (x_k - r_k) + u_k' R u_k + (x_N - r_N)' P (x_N - r_N)
    subject to x_0 = x(t), x_{k+1} = A x_k + B u_k, u_lo <= u_k <= u_hi

in the sparse (non-condensed) form over ``z = (x_0..x_N, u_0..u_{N-1})``. The QP
matrices are built once; a step only updates the initial state and the reference in
OSQP and warm-starts from the previous solution. :meth:`LinearMPC.solve_cvxpy` states the
same QP in cvxpy, as a second method for tests and benchmarks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from mbopt._validate import count, float_array, positive
from mbopt.errors import ConfigError, SolverError

__all__ = ["LinearMPC", "MpcSolution"]


@dataclass(frozen=True)
class MpcSolution:
    """One MPC solve.

    Parameters
    ----------
    u : ndarray, shape (N, nu)
        Planned inputs (apply ``u[0]``).
    x : ndarray, shape (N + 1, nx)
        Predicted states.
    cost : float
        Objective (without the constant reference term).
    status : str
        Solver status.
    iterations : int
        Solver iterations.
    """

    u: NDArray[np.float64]
    x: NDArray[np.float64]
    cost: float
    status: str
    iterations: int


def _matrix(name: str, value: ArrayLike, shape: tuple[int, int]) -> NDArray[np.float64]:
    a = float_array(name, value)
    if a.shape != shape or not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} must be a finite {shape[0]}x{shape[1]} matrix, got shape "
                          f"{a.shape}")
    return a


@dataclass(frozen=True)
class LinearMPC:
    """Receding-horizon linear-quadratic control with input bounds.

    Parameters
    ----------
    A, B : array_like
        Discrete-time model, ``(nx, nx)`` and ``(nx, nu)``.
    Q : array_like
        State weight (symmetric positive semidefinite).
    R : array_like
        Input weight (symmetric positive definite).
    horizon : int
        Prediction steps ``N``.
    u_lower, u_upper : array_like, optional
        Input bounds (default unbounded).
    P : array_like, optional
        Terminal weight (default ``Q``; the DARE solution makes the unconstrained MPC
        equal to infinite-horizon LQR).
    eps : float
        OSQP's absolute and relative tolerance.

    Examples
    --------
    >>> mpc = LinearMPC.from_continuous([[0, 1], [0, 0]], [[0], [1]], dt=0.1,
    ...                                 Q=np.eye(2), R=[[0.1]], horizon=20,
    ...                                 u_lower=[-1], u_upper=[1])
    >>> sol = mpc.solve([1.0, 0.0])
    >>> sol.status, bool(abs(sol.u[0, 0]) <= 1 + 1e-6)
    ('solved', True)
    """

    A: Any
    B: Any
    Q: Any
    R: Any
    horizon: int = 20
    u_lower: Any = None
    u_upper: Any = None
    P: Any = None
    eps: float = 1e-8
    _qp: dict[str, Any] = field(init=False, repr=False, compare=False, default_factory=dict)

    def __post_init__(self) -> None:
        A = float_array("A", self.A)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ConfigError(f"A must be square, got shape {A.shape}")
        nx = A.shape[0]
        B = float_array("B", self.B)
        if B.ndim != 2 or B.shape[0] != nx:
            raise ConfigError(f"B must have {nx} rows, got shape {B.shape}")
        nu = B.shape[1]
        A = _matrix("A", A, (nx, nx))
        B = _matrix("B", B, (nx, nu))
        Q = _matrix("Q", self.Q, (nx, nx))
        R = _matrix("R", self.R, (nu, nu))
        P = Q if self.P is None else _matrix("P", self.P, (nx, nx))
        for name, W, strict in (("Q", Q, False), ("R", R, True), ("P", P, False)):
            ev = np.linalg.eigvalsh(0.5 * (W + W.T))
            if not np.allclose(W, W.T) or (ev.min() <= 0 if strict else ev.min() < -1e-12):
                raise ConfigError(f"{name} must be symmetric positive "
                                  f"{'definite' if strict else 'semidefinite'}, smallest "
                                  f"eigenvalue {ev.min():.3g}")
        N = count("horizon", self.horizon, minimum=1, maximum=10000)
        positive("eps", self.eps)
        lo = np.full(nu, -np.inf) if self.u_lower is None else float_array(
            "u_lower", self.u_lower).ravel()
        hi = np.full(nu, np.inf) if self.u_upper is None else float_array(
            "u_upper", self.u_upper).ravel()
        if lo.shape != (nu,) or hi.shape != (nu,) or np.any(lo > hi):
            raise ConfigError(f"u_lower, u_upper must be {nu} numbers with lower <= upper")
        for name, v in (("A", A), ("B", B), ("Q", Q), ("R", R), ("P", P), ("u_lower", lo),
                        ("u_upper", hi)):
            object.__setattr__(self, name, v)
        self._build(nx, nu, N)

    @classmethod
    def from_continuous(cls, Ac: ArrayLike, Bc: ArrayLike, *, dt: float,
                        **kwargs: Any) -> LinearMPC:
        """MPC on the exact zero-order-hold discretisation of ``x' = Ac x + Bc u``.

        Parameters
        ----------
        Ac, Bc : array_like
            Continuous-time model.
        dt : float
            Sampling time.
        **kwargs
            The other :class:`LinearMPC` parameters.

        Returns
        -------
        LinearMPC
            The controller.
        """
        positive("dt", dt)
        Am: NDArray[np.float64] = float_array("Ac", Ac)
        Bm: NDArray[np.float64] = float_array("Bc", Bc)
        if Am.ndim != 2 or Bm.ndim != 2 or Am.shape[0] != Am.shape[1] or \
                Bm.shape[0] != Am.shape[0]:
            raise ConfigError(f"Ac must be square and Bc have as many rows, got "
                              f"{Am.shape}, {Bm.shape}")
        nx, nu = Bm.shape
        E = expm(np.block([[Am, Bm], [np.zeros((nu, nx + nu))]]) * dt)
        return cls(A=E[:nx, :nx], B=E[:nx, nx:], **kwargs)

    @property
    def nx(self) -> int:
        """State dimension."""
        return int(self.A.shape[0])

    @property
    def nu(self) -> int:
        """Input dimension."""
        return int(self.B.shape[1])

    def _build(self, nx: int, nu: int, N: int) -> None:
        import osqp

        nX = nx * (N + 1)
        H = sp.block_diag([sp.kron(sp.eye(N), self.Q), self.P, sp.kron(sp.eye(N), self.R)],
                          format="csc") * 2.0
        Ax = sp.kron(sp.eye(N + 1), -sp.eye(nx)) + sp.kron(sp.eye(N + 1, k=-1), self.A)
        Bu = sp.kron(sp.vstack([sp.csc_matrix((1, N)), sp.eye(N)]), self.B)
        Aeq = sp.hstack([Ax, Bu])
        Aineq = sp.hstack([sp.csc_matrix((N * nu, nX)), sp.eye(N * nu)])
        Acon = sp.vstack([Aeq, Aineq], format="csc")
        lo = np.r_[np.zeros(nX), np.tile(self.u_lower, N)]
        hi = np.r_[np.zeros(nX), np.tile(self.u_upper, N)]
        solver = osqp.OSQP()
        solver.setup(H, np.zeros(nX + N * nu), Acon, lo, hi, verbose=False,
                     eps_abs=self.eps, eps_rel=self.eps, warm_starting=True,
                     polishing=True, max_iter=20000)
        W = np.vstack([np.tile(self.Q, (N, 1, 1)), self.P[None]])  # stage weights of r_k
        self._qp.update(solver=solver, H=H, lo=lo, hi=hi, nX=nX, N=N, W=W)

    def _reference(self, reference: ArrayLike | None) -> NDArray[np.float64]:
        N = self._qp["N"]
        if reference is None:
            return np.zeros((N + 1, self.nx))
        r = float_array("reference", reference)
        if r.shape == (self.nx,):
            r = np.tile(r, (N + 1, 1))
        if r.shape != (N + 1, self.nx) or not np.all(np.isfinite(r)):
            raise ConfigError(f"reference must be {self.nx} numbers or shape "
                              f"({N + 1}, {self.nx}), got {np.shape(reference)}")
        return r

    def _x0(self, x0: ArrayLike) -> NDArray[np.float64]:
        x = float_array("x0", x0).ravel()
        if x.shape != (self.nx,) or not np.all(np.isfinite(x)):
            raise ConfigError(f"x0 must be {self.nx} finite numbers, got {x.tolist()}")
        return x

    def solve(self, x0: ArrayLike, reference: ArrayLike | None = None) -> MpcSolution:
        """One receding-horizon step with OSQP (warm-started from the previous step).

        Parameters
        ----------
        x0 : array_like
            Current state.
        reference : array_like, optional
            ``r_k``: one state for the whole horizon or ``(N + 1, nx)`` (default 0).

        Returns
        -------
        MpcSolution
            Planned inputs and states.

        Raises
        ------
        SolverError
            If OSQP does not report ``solved``.
        """
        x = self._x0(x0)
        r = self._reference(reference)
        qp = self._qp
        N, nX = qp["N"], qp["nX"]
        q = np.r_[-2.0 * np.einsum("kij,kj->ki", qp["W"], r).ravel(), np.zeros(N * self.nu)]
        lo, hi = qp["lo"].copy(), qp["hi"].copy()
        lo[:self.nx] = -x
        hi[:self.nx] = -x
        qp["solver"].update(q=q, l=lo, u=hi)
        res = qp["solver"].solve(raise_error=False)
        status = str(res.info.status)
        if status != "solved":
            raise SolverError(f"MPC QP: OSQP status {status}", status=status)
        z = np.asarray(res.x)
        return MpcSolution(u=z[nX:].reshape(N, self.nu), x=z[:nX].reshape(N + 1, self.nx),
                           cost=float(res.info.obj_val), status=status,
                           iterations=int(res.info.iter))

    def solve_cvxpy(self, x0: ArrayLike, reference: ArrayLike | None = None, *,
                    solver: str = "CLARABEL") -> MpcSolution:
        """The same QP through cvxpy (a second method for tests and benchmarks).

        The problem is stated once with the initial state and the reference as cvxpy
        parameters (disciplined parametrised programming), so later calls only
        re-solve, as a careful cvxpy prototype would.

        Parameters
        ----------
        x0 : array_like
            Current state.
        reference : array_like, optional
            As for :meth:`solve`.
        solver : str
            A cvxpy QP solver.

        Returns
        -------
        MpcSolution
            Planned inputs and states.

        Raises
        ------
        SolverError
            If cvxpy does not report ``optimal``.
        """
        import cvxpy as cp

        x = self._x0(x0)
        r = self._reference(reference)
        N, nx, nu = self._qp["N"], self.nx, self.nu
        if "cvxpy" not in self._qp:
            def root(W: NDArray[np.float64]) -> NDArray[np.float64]:
                lam, V = np.linalg.eigh(0.5 * (W + W.T))
                return np.asarray(V * np.sqrt(np.clip(lam, 0.0, None)))  # W = S S'

            xv = cp.Variable((N + 1, nx))
            uv = cp.Variable((N, nu))
            xp = cp.Parameter(nx)
            rp = cp.Parameter((N + 1, nx))
            cost = (cp.sum_squares((xv[:N] - rp[:N]) @ root(self.Q))
                    + cp.sum_squares((xv[N] - rp[N]) @ root(self.P))
                    + cp.sum_squares(uv @ root(self.R)))
            cons = [xv[0] == xp, xv[1:] == xv[:N] @ self.A.T + uv @ self.B.T]
            u_lo = np.where(np.isfinite(self.u_lower), self.u_lower, -1e20)
            u_hi = np.where(np.isfinite(self.u_upper), self.u_upper, 1e20)
            if np.any(np.isfinite(self.u_lower)):
                cons.append(uv >= u_lo)
            if np.any(np.isfinite(self.u_upper)):
                cons.append(uv <= u_hi)
            self._qp["cvxpy"] = (cp.Problem(cp.Minimize(cost), cons), xv, uv, xp, rp)
        prob, xv, uv, xp, rp = self._qp["cvxpy"]
        xp.value = x
        rp.value = r
        prob.solve(solver=solver, canon_backend=cp.SCIPY_CANON_BACKEND)
        if prob.status != "optimal":
            raise SolverError(f"MPC QP: cvxpy status {prob.status}", status=str(prob.status))
        const = float(sum(r[k] @ self.Q @ r[k] for k in range(N)) + r[N] @ self.P @ r[N])
        return MpcSolution(u=np.asarray(uv.value), x=np.asarray(xv.value),
                           cost=float(prob.value) - const, status=str(prob.status),
                           iterations=int(prob.solver_stats.num_iters or 0))
