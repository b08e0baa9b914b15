"""The model-A MPC: a sparse (non-condensed) QP built once, updated per step.

Over ``v = (z_0..z_N, u_0..u_{N-1}, e_1..e_N)`` each step solves::

    minimise   sum_{k<N} z_k' Q z_k + u_k' R u_k + z_N' P z_N + rho sum_k 1' e_k
    subject to z_0 = z(t),  z_{k+1} = A z_k + B u_k,
               u_lo <= u_k <= u_hi,  |u_k - u_{k-1}| <= du_max  (u_{-1}: the last input),
               y_lo - e_k <= C z_k <= y_hi + e_k,  e_k >= 0        (k = 1..N)

with ``z = (x, sigma)`` the model state and the reference's exosystem
(:mod:`mbopt.mpc.plant`), so the tracking of the known future reference (preview) is a
constant quadratic form (:mod:`mbopt.mpc.cost`). The output bounds are soft with an
exact l1 penalty: the QP is always feasible, and for ``rho`` above the multipliers the
constraint holds whenever it can. Only the bounds of the first rows change between
steps, so the backend (:mod:`mbopt.mpc.backends`) is set up once. The terminal weight
``P`` is ``Q`` or the infinite-horizon LQ value of the augmented system
(:func:`terminal_dare`).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import choice, count, positive
from mbopt.errors import ConfigError
from mbopt.mpc.backends import StructuredBackend, make_backend
from mbopt.mpc.condensed import CondensedQp
from mbopt.mpc.formulation import choose_qp_reason
from mbopt.mpc.plant import DiscretePlant
from mbopt.mpc.riccati import RiccatiBoxQp

__all__ = ["ModelAMpc", "MpcSettings", "Plan", "terminal_dare"]

log = logging.getLogger(__name__)

Terminal = Literal["stage", "dare"]


def _vec(name: str, value: Any, n: int, default: float) -> NDArray[np.float64]:
    if value is None:
        return np.full(n, default)
    a = np.array(value, dtype=float).ravel()
    if a.size == 1:
        a = np.full(n, float(a[0]))
    if a.shape != (n,) or np.any(np.isnan(a)):
        raise ConfigError(f"{name} must be one number or {n} numbers, got {np.shape(value)}")
    return a


def _state(z0: ArrayLike, nz: int) -> NDArray[np.float64]:
    z = np.array(z0, dtype=float).ravel()
    if z.shape != (nz,) or not np.all(np.isfinite(z)):
        raise ConfigError(f"z0 must be {nz} finite numbers, got shape {z.shape}")
    return z


@dataclass(frozen=True)
class MpcSettings:
    """Horizon, bounds and weights of :class:`ModelAMpc`.

    Parameters
    ----------
    horizon : int
        ``N``.
    u_lower, u_upper : float or array_like, optional
        Input bounds (one number for all inputs; default unbounded).
    du_max : float or array_like, optional
        Input-rate bound ``|u_k - u_{k-1}|`` per step (default none).
    output_C : array_like, optional
        Output rows ``y = C z`` (for example :func:`mbopt.mpc.cost.point_outputs`).
    y_lower, y_upper : float or array_like, optional
        Soft output bounds.
    soft_penalty : float
        ``rho`` of the exact l1 penalty.
    terminal : {"stage", "dare"}
        Terminal weight ``Q`` or :func:`terminal_dare`.
    """

    horizon: int = 20
    u_lower: Any = None
    u_upper: Any = None
    du_max: Any = None
    output_C: Any = None
    y_lower: Any = None
    y_upper: Any = None
    soft_penalty: float = 1e3
    terminal: Terminal = "stage"

    def __post_init__(self) -> None:
        object.__setattr__(self, "horizon", count("horizon", self.horizon, maximum=10000))
        positive("soft_penalty", self.soft_penalty)
        choice("terminal", self.terminal, ("stage", "dare"))


@dataclass(frozen=True)
class Plan:
    """One MPC solve.

    Parameters
    ----------
    u : ndarray, shape (N, nu)
        Planned inputs (apply ``u[0]``).
    z : ndarray, shape (N + 1, nz)
        Predicted states.
    slack : ndarray, shape (N, nc)
        Output-constraint slacks (empty without output bounds).
    ok : bool
        Whether the backend reports success.
    status : str
        Backend status.
    iterations : int
        Backend iterations.
    solve_time : float
        Wall-clock seconds of the whole step (bounds, solve, unpacking).
    objective : float
        QP objective (the predicted cost over the horizon, slack penalty included).
    """

    u: NDArray[np.float64]
    z: NDArray[np.float64]
    slack: NDArray[np.float64]
    ok: bool
    status: str
    iterations: int
    solve_time: float
    objective: float


def terminal_dare(plant: DiscretePlant, Q: NDArray[np.float64],
                  R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Infinite-horizon LQ terminal weight of the plant augmented with the exosystem.

    The exosystem ``sigma`` is not controllable, so the Riccati equation is solved in
    parts: ``Pxx`` from the DARE of the modal state, the cross term ``Pxs`` from the
    Stein equation ``Pxs - Acl' Pxs S = Qxs + Acl' Pxx E`` (``Acl = A - B K``, ``E`` the
    reference's load column block, ``S`` the exosystem step), and ``Pss`` the smallest
    block keeping ``P`` positive semidefinite (it is a constant of the QP: ``sigma_N``
    is fixed by the dynamics). Without constraints the MPC then equals the
    infinite-horizon LQ tracker.

    Parameters
    ----------
    plant : DiscretePlant
        Step matrices.
    Q, R : ndarray
        Stage weights.

    Returns
    -------
    ndarray, shape (nz, nz)
        ``P``.
    """
    nx = plant.nx
    A, E = plant.A[:nx, :nx], plant.A[:nx, nx:]
    S = plant.A[nx:, nx:]
    B = plant.B[:nx]
    Qxx, Qxs = Q[:nx, :nx], Q[:nx, nx:]
    Pxx = sla.solve_discrete_are(A, B, Qxx, R)
    K = np.linalg.solve(R + B.T @ Pxx @ B, B.T @ Pxx @ A)
    Acl = A - B @ K
    C = Qxs + Acl.T @ Pxx @ E
    ns = S.shape[0]
    lhs = np.eye(nx * ns) - np.kron(S.T, Acl.T)
    Pxs = np.linalg.solve(lhs, C.reshape(-1, order="F")).reshape((nx, ns), order="F")
    Pss = Pxs.T @ np.linalg.pinv(Pxx) @ Pxs
    P = np.block([[Pxx, Pxs], [Pxs.T, Pss]])
    return np.asarray(0.5 * (P + P.T))


@dataclass(frozen=True)
class ModelAMpc:
    """Receding-horizon controller on a discretised model-A plant.

    Parameters
    ----------
    plant : DiscretePlant
        Prediction model.
    Q, R : array_like
        Stage weights (:class:`~mbopt.mpc.cost.FieldCost`).
    settings : MpcSettings
        Horizon, bounds, terminal weight.
    formulation : {"auto", "sparse", "condensed"}
        The QP's formulation (:mod:`mbopt.mpc.formulation`; ``"auto"``: the fastest
        measured for the problem, :func:`~mbopt.mpc.formulation.choose_qp`).
    solver : str or QpBackend
        Its solver (:data:`~mbopt.mpc.formulation.SOLVERS`, ``"auto"``), or a set-up-free
        sparse-QP backend object (:class:`~mbopt.mpc.backends.QpBackend`).
    eps : float
        Tolerance passed to a solver made by name.

    Notes
    -----
    After construction ``formulation`` and ``solver`` hold the resolved names
    (``solver`` the object when one was given).
    """

    plant: DiscretePlant
    Q: Any
    R: Any
    settings: MpcSettings = field(default_factory=MpcSettings)
    formulation: str = "auto"
    solver: Any = "auto"
    eps: float = 1e-6
    _qp: dict[str, Any] = field(init=False, repr=False, compare=False, default_factory=dict)

    def __post_init__(self) -> None:
        nz, nu = self.plant.nz, self.plant.nu
        Q = np.array(self.Q, dtype=float)
        R = np.array(self.R, dtype=float)
        if Q.shape != (nz, nz) or R.shape != (nu, nu):
            raise ConfigError(f"Q must be {nz}x{nz} and R {nu}x{nu}, got {Q.shape}, {R.shape}")
        if np.linalg.eigvalsh(0.5 * (R + R.T)).min() <= 0:
            raise ConfigError("R must be positive definite")
        object.__setattr__(self, "Q", Q)
        object.__setattr__(self, "R", R)
        s = self.settings
        if isinstance(self.solver, str):
            box_only = s.du_max is None and s.output_C is None
            form, solver, reason = choose_qp_reason(
                self.formulation, self.solver, horizon=s.horizon, states=nz,
                box_only=box_only, inputs=nu)
            be = make_backend(form, solver, eps=self.eps)
        else:
            be = self.solver
            form = getattr(be, "formulation", "sparse")
            if self.formulation not in ("auto", form):
                raise ConfigError(f"a solver object of the {form} QP was given with "
                                  f"formulation = {self.formulation!r} (expected "
                                  f"{form!r} or 'auto')")
            solver = be
            reason = "solver object given"
        object.__setattr__(self, "formulation", form)
        self._qp["reason"] = reason
        object.__setattr__(self, "solver", solver)
        self._qp["backend"] = be
        self._build()

    @property
    def backend(self) -> Any:
        """The solver object in use."""
        return self._qp["backend"]

    @property
    def name(self) -> str:
        """The combination's label (:func:`~mbopt.mpc.formulation.backend_name`)."""
        return str(self.backend.name)

    @property
    def backend_reason(self) -> str:
        """Why this formulation and solver (``"auto"``: the measured rule of
        :func:`~mbopt.mpc.formulation.choose_qp_reason`)."""
        return str(self._qp["reason"])

    @property
    def P(self) -> NDArray[np.float64]:
        """Terminal weight in use."""
        return np.asarray(self._qp["P"])

    def _build(self) -> None:
        s, pl = self.settings, self.plant
        N, nz, nu = s.horizon, pl.nz, pl.nu
        ulo = _vec("u_lower", s.u_lower, nu, -np.inf)
        uhi = _vec("u_upper", s.u_upper, nu, np.inf)
        if np.any(ulo > uhi):
            raise ConfigError(f"u_lower must be <= u_upper, got {ulo} and {uhi}")
        C = np.zeros((0, nz)) if s.output_C is None else np.array(s.output_C, dtype=float)
        if C.ndim != 2 or C.shape[1] != nz:
            raise ConfigError(f"output_C must have {nz} columns, got shape {C.shape}")
        nc = C.shape[0]
        ylo = _vec("y_lower", s.y_lower, nc, -np.inf)
        yhi = _vec("y_upper", s.y_upper, nc, np.inf)
        if nc and np.any(ylo > yhi):
            raise ConfigError(f"y_lower must be <= y_upper, got {ylo} and {yhi}")
        P = self.Q if s.terminal == "stage" else terminal_dare(pl, self.Q, self.R)
        nZ, nU, nE = (N + 1) * nz, N * nu, N * nc
        nv = nZ + nU + nE
        H = sp.block_diag([sp.kron(sp.eye(N), sp.csc_matrix(self.Q)), sp.csc_matrix(P),
                           sp.kron(sp.eye(N), sp.csc_matrix(self.R)),
                           sp.csc_matrix((nE, nE))], format="csc") * 2.0
        g = np.r_[np.zeros(nZ + nU), np.full(nE, s.soft_penalty)]
        Ad, Bd = sp.csc_matrix(pl.A), sp.csc_matrix(pl.B)
        # z_0 = z(t) and z_{k+1} - A z_k - B u_k = 0
        dynZ = sp.eye(nZ) - sp.kron(sp.eye(N + 1, k=-1), Ad)
        dynU = -sp.kron(sp.vstack([sp.csc_matrix((1, N)), sp.eye(N)]), Bd)
        rows = [sp.hstack([dynZ, dynU, sp.csc_matrix((nZ, nE))])]
        lo, hi = [np.zeros(nZ)], [np.zeros(nZ)]
        # input bounds
        rows.append(sp.hstack([sp.csc_matrix((nU, nZ)), sp.eye(nU), sp.csc_matrix((nU, nE))]))
        lo.append(np.tile(ulo, N))
        hi.append(np.tile(uhi, N))
        rate_row = None
        if s.du_max is not None:
            du = _vec("du_max", s.du_max, nu, np.inf)
            if np.any(du <= 0):
                raise ConfigError(f"du_max must be > 0, got {du}")
            D = sp.eye(N) - sp.eye(N, k=-1)
            rate_row = sum(r.shape[0] for r in rows)
            rows.append(sp.hstack([sp.csc_matrix((nU, nZ)), sp.kron(D, sp.eye(nu)),
                                   sp.csc_matrix((nU, nE))]))
            lo.append(np.tile(-du, N))
            hi.append(np.tile(du, N))
        if nc:
            sel = sp.hstack([sp.csc_matrix((N, 1)), sp.eye(N)])  # z_1..z_N
            CZ = sp.kron(sel, sp.csc_matrix(C))
            Ie = sp.eye(nE)
            Zu = sp.csc_matrix((nE, nU))
            rows += [sp.hstack([CZ, Zu, -Ie]), sp.hstack([CZ, Zu, Ie]),
                     sp.hstack([sp.csc_matrix((nE, nZ + nU)), Ie])]
            lo += [np.full(nE, -np.inf), np.tile(ylo, N), np.zeros(nE)]
            hi += [np.tile(yhi, N), np.full(nE, np.inf), np.full(nE, np.inf)]
        A = sp.vstack(rows, format="csc")
        lb, ub = np.concatenate(lo), np.concatenate(hi)
        du_vec = None if s.du_max is None else _vec("du_max", s.du_max, nu, np.inf)
        if self.formulation == "condensed":
            self._qp["condensed"] = CondensedQp(
                self.backend, A=np.asarray(pl.A, dtype=float),
                B=np.asarray(pl.B, dtype=float), Q=self.Q, R=self.R, P=P, horizon=N,
                ulo=ulo, uhi=uhi, du=du_vec, C=C, ylo=ylo, yhi=yhi, rho=s.soft_penalty)
        elif isinstance(self.backend, StructuredBackend):
            if s.du_max is not None or nc:
                raise ConfigError(f"solver 'riccati' solves QPs with input bounds only "
                                  f"(expected no du_max and no output bounds, got du_max = "
                                  f"{s.du_max}, {nc} output rows)")
            self._qp["condensed"] = RiccatiBoxQp(
                A=np.asarray(pl.A, dtype=float), B=np.asarray(pl.B, dtype=float), Q=self.Q,
                R=self.R, P=P, horizon=N, ulo=ulo, uhi=uhi, sparse_qp=(H, g, A, lb, ub),
                max_iter=self.backend.max_iter)
        else:
            self.backend.setup(H, g, A, lb, ub)
        self._qp.update(N=N, nz=nz, nu=nu, nc=nc, nZ=nZ, nU=nU, nv=nv, lb=lb, ub=ub,
                        rate_row=rate_row, du=du_vec, P=P, H=H, g=g, A=A,
                        ulo=ulo, uhi=uhi, C=C, ylo=ylo, yhi=yhi)

    def qp_data(self) -> dict[str, Any]:
        """The QP's matrices and default bounds (for tests and other solvers).

        Returns
        -------
        dict
            ``H, g, A, lb, ub`` and the sizes ``N, nz, nu, nc``.
        """
        q = self._qp
        return {k: q[k] for k in ("H", "g", "A", "lb", "ub", "N", "nz", "nu", "nc", "P",
                                  "ulo", "uhi", "C", "ylo", "yhi", "du")}

    def bounds(self, z0: ArrayLike, u_prev: ArrayLike | None = None) -> tuple[
            NDArray[np.float64], NDArray[np.float64]]:
        """Constraint bounds for one step.

        Parameters
        ----------
        z0 : array_like, shape (nz,)
            Current augmented state.
        u_prev : array_like, shape (nu,), optional
            Last applied input (for the rate bound; default zero).

        Returns
        -------
        lb, ub : ndarray
            Bounds of the QP's rows.
        """
        q = self._qp
        z = _state(z0, q["nz"])
        lb, ub = q["lb"].copy(), q["ub"].copy()
        lb[:q["nz"]] = z
        ub[:q["nz"]] = z
        if q["rate_row"] is not None:
            up = np.zeros(q["nu"]) if u_prev is None else np.array(u_prev, float).ravel()
            r = q["rate_row"]
            lb[r:r + q["nu"]] = -q["du"] + up
            ub[r:r + q["nu"]] = q["du"] + up
        return lb, ub

    def plan(self, z0: ArrayLike, u_prev: ArrayLike | None = None) -> Plan:
        """Solve one receding-horizon QP.

        Parameters
        ----------
        z0 : array_like, shape (nz,)
            Current augmented state ``(x, sigma)``.
        u_prev : array_like, shape (nu,), optional
            Last applied input (used only with a rate bound).

        Returns
        -------
        Plan
            Inputs, predicted states, slacks and the backend's report (check
            ``ok``: a failed solve is returned, not raised).
        """
        t0 = time.perf_counter()
        q = self._qp
        N, nz, nu, nc, nZ, nU = q["N"], q["nz"], q["nu"], q["nc"], q["nZ"], q["nU"]
        cond: CondensedQp | RiccatiBoxQp | None = q.get("condensed")
        if cond is not None:
            z = _state(z0, nz)
            up = np.zeros(nu) if u_prev is None else np.array(u_prev, float).ravel()
            out, Z = cond.solve(z, up)
            v = out.v
            u, e = v[:nU], v[nU:]
        else:
            lb, ub = self.bounds(z0, u_prev)
            out = self.backend.solve(lb, ub)
            v = out.v
            Z, u, e = v[:nZ].reshape(N + 1, nz), v[nZ:nZ + nU], v[nZ + nU:]
        return Plan(u=u.reshape(N, nu), z=Z, slack=e.reshape(N, nc), ok=out.ok,
                    status=out.status, iterations=out.iterations,
                    solve_time=time.perf_counter() - t0, objective=out.objective)
