"""A second method for the MPC's QP: the same problem stated in cvxpy.

:class:`CvxpyMpc` states the QP of a :class:`~mbopt.mpc.qp.ModelAMpc` from its model
(states, inputs, slacks; not from the assembled matrices), once, with the initial state
and the last input as cvxpy parameters (disciplined parametrised programming), so a
step only re-solves, as a careful cvxpy prototype would. Tests and benchmarks compare
it with the controller's own solver (``studies/benchmarks/bench_mpc.py``).

Examples
--------
>>> import numpy as np
>>> from mbopt.mpc.qp import ModelAMpc, MpcSettings
>>> from mbopt.mpc.tracking import zoh_plant
>>> pl = zoh_plant([[0, 1], [0, 0]], [[0], [1]], dt=0.1)
>>> mpc = ModelAMpc(pl, np.eye(2), [[0.1]], MpcSettings(horizon=20, u_lower=-1, u_upper=1),
...                 formulation="sparse", solver="osqp", eps=1e-9)
>>> a, b = mpc.plan([1.0, 0.0]), CvxpyMpc(mpc).plan([1.0, 0.0])
>>> bool(np.abs(a.u[0] - b.u[0]).max() < 1e-6)
True
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt.errors import ConfigError
from mbopt.mpc.qp import ModelAMpc, Plan

__all__ = ["CvxpyMpc"]


def _root(W: NDArray[np.float64]) -> NDArray[np.float64]:
    """``S`` with ``W = S S'`` (``W`` symmetric positive semidefinite)."""
    lam, V = np.linalg.eigh(0.5 * (W + W.T))
    return np.asarray(V * np.sqrt(np.clip(lam, 0.0, None)))


class CvxpyMpc:
    """The QP of a controller, stated once in cvxpy.

    Parameters
    ----------
    mpc : ModelAMpc
        The controller whose QP is stated (model, weights, bounds).
    solver : str
        A cvxpy QP solver (default Clarabel, an interior-point method).
    """

    def __init__(self, mpc: ModelAMpc, *, solver: str = "CLARABEL") -> None:
        import cvxpy as cp

        self.mpc, self.solver = mpc, solver
        q = mpc.qp_data()
        N, nz, nu, nc = q["N"], q["nz"], q["nu"], q["nc"]
        A, B = np.asarray(mpc.plant.A), np.asarray(mpc.plant.B)
        z = cp.Variable((N + 1, nz))
        u = cp.Variable((N, nu))
        self._z0, self._up = cp.Parameter(nz), cp.Parameter(nu)
        cost = (cp.sum_squares(z[:N] @ _root(mpc.Q)) + cp.sum_squares(z[N] @ _root(q["P"]))
                + cp.sum_squares(u @ _root(mpc.R)))
        cons = [z[0] == self._z0, z[1:] == z[:N] @ A.T + u @ B.T]
        lo, hi = q["ulo"], q["uhi"]
        if np.any(np.isfinite(lo)):
            cons.append(u >= np.where(np.isfinite(lo), lo, -1e20))
        if np.any(np.isfinite(hi)):
            cons.append(u <= np.where(np.isfinite(hi), hi, 1e20))
        if q["du"] is not None:
            cons.append(cp.abs(u[0] - self._up) <= q["du"])
            if N > 1:
                cons.append(cp.abs(u[1:] - u[:-1]) <= q["du"])
        self._e: Any = None
        if nc:
            e = cp.Variable((N, nc))
            y = z[1:] @ np.asarray(q["C"]).T
            cons += [y <= q["yhi"] + e, y >= q["ylo"] - e, e >= 0]
            cost = cost + mpc.settings.soft_penalty * cp.sum(e)
            self._e = e
        self._prob = cp.Problem(cp.Minimize(cost), cons)
        self._vars = (z, u)
        self._sizes = (N, nz, nu, nc)

    def plan(self, z0: ArrayLike, u_prev: ArrayLike | None = None) -> Plan:
        """Solve the step's QP.

        Parameters
        ----------
        z0 : array_like, shape (nz,)
            Current state.
        u_prev : array_like, shape (nu,), optional
            Last applied input (used only with a rate bound; default zero).

        Returns
        -------
        Plan
            As :meth:`ModelAMpc.plan` (``ok`` when cvxpy reports ``optimal``; the
            objective is the QP's, slack penalty included).
        """
        import cvxpy as cp

        N, nz, nu, nc = self._sizes
        z = np.array(z0, dtype=float).ravel()
        if z.shape != (nz,) or not np.all(np.isfinite(z)):
            raise ConfigError(f"z0 must be {nz} finite numbers, got shape {z.shape}")
        up = np.zeros(nu) if u_prev is None else np.array(u_prev, dtype=float).ravel()
        if up.shape != (nu,):
            raise ConfigError(f"u_prev must be {nu} numbers, got shape {up.shape}")
        self._z0.value, self._up.value = z, up
        t0 = time.perf_counter()
        self._prob.solve(solver=self.solver, canon_backend=cp.SCIPY_CANON_BACKEND)
        dt = time.perf_counter() - t0
        zv, uv = self._vars
        ok = self._prob.status == "optimal"
        nan = np.full((N, nu), np.nan)
        return Plan(u=np.asarray(uv.value) if ok else nan,
                    z=np.asarray(zv.value) if ok else np.full((N + 1, nz), np.nan),
                    slack=(np.asarray(self._e.value) if nc and ok else np.zeros((N, nc))),
                    ok=ok, status=str(self._prob.status),
                    iterations=int(self._prob.solver_stats.num_iters or 0) if ok else -1,
                    solve_time=dt, objective=float(self._prob.value) if ok else float("nan"))
