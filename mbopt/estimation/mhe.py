"""Moving-horizon estimation of the state and of unknown constant parameters (Ipopt).

For a discrete model given as ``casadi.Function`` objects ``x+ = f(x, u, p)`` and
``y = h(x, p)`` (generic: model A's exact interval, model C's substrate parameters
``p = (beta1, beta2, beta_mu, ...)``), each step solves over the last ``N + 1``
measurements::

    minimise   ||x_0 - xbar||^2_{P0^-1} + ||p - pbar||^2_{Pp^-1}
               + sum_{k<N} ||x_{k+1} - f(x_k, u_k, p)||^2_{Q^-1}
               + sum_{k<=N} ||y_k - h(x_k, p)||^2_{R^-1}

over the window's states and ``p`` (optionally bounded), a nonlinear least-squares
problem. The arrival cost's prior ``xbar`` of the next window is this window's
estimate of its second state (the smoothed estimate) with the fixed weight ``P0``;
``pbar`` is the current parameter estimate with weight ``Pp``, which sets how fast a
changing parameter is followed. One solver per window length ``1 .. N`` is built once
(the window grows at the start); every solve is warm-started from the previous
window's solution, shifted.

:class:`LinearMhe` is the same window for a linear model ``x+ = A x + B u``,
``y = C x`` without bounds: the window's least-squares problem is then linear, its
normal matrix fixed per window length, so each is factored once (banded Cholesky) and
a step is one banded solve (no iterations, no solver). :class:`TimeVaryingMhe` is the
window for ``x+ = A_k x + b_k`` with per-step matrices (model A with the applied leg
stiffnesses, the nonlinear MPC's output feedback): one banded factorisation per step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import count
from mbopt.errors import ConfigError
from mbopt.ocp.ipopt import IPOPT_SUCCESS_WARM, run_nlpsol

__all__ = [
    "MheEstimate",
    "MovingHorizonEstimator",
    "discrete_model",
    "inverse_sqrt_weight",
]


def discrete_model(dynamics: ca.Function, *, dt: float, p_nominal: ArrayLike,
                   estimate: tuple[int, ...] = (), steps: int = 4) -> ca.Function:
    """``x+ = f(x, u, p)`` from a continuous model ``xdot = F(x, u, q)`` (RK4).

    Parameters
    ----------
    dynamics : casadi.Function
        ``(x, u, q) -> xdot`` (model A's or model C's
        :attr:`~mbopt.models.sensing.SensingModel.dynamics`).
    dt : float
        Sampling time.
    p_nominal : array_like
        Values of all of ``q``; those not estimated stay fixed.
    estimate : tuple of int
        Indices into ``q`` of the parameters to estimate: they form ``p``.
    steps : int
        RK4 steps per sample.

    Returns
    -------
    casadi.Function
        ``(x, u, p) -> x+`` with ``u`` held over the sample.
    """
    from mbopt._validate import positive

    positive("dt", dt)
    count("steps", steps)
    q0 = np.asarray(p_nominal, dtype=float).ravel()
    if q0.shape != (dynamics.size1_in(2),):
        raise ConfigError(f"p_nominal must have {dynamics.size1_in(2)} entries, got "
                          f"{q0.shape}")
    idx = [int(i) for i in estimate]
    if any(not 0 <= i < q0.size for i in idx) or len(set(idx)) != len(idx):
        raise ConfigError(f"estimate must be distinct indices in 0 .. {q0.size - 1}, "
                          f"got {estimate}")
    x, u = ca.SX.sym("x", dynamics.size1_in(0)), ca.SX.sym("u", dynamics.size1_in(1))
    p = ca.SX.sym("p", len(idx))
    q = ca.SX(ca.DM(q0))
    for j, i in enumerate(idx):
        q[i] = p[j]
    hs = dt / steps
    xk = x
    for _ in range(steps):
        k1 = dynamics(xk, u, q)
        k2 = dynamics(xk + hs / 2 * k1, u, q)
        k3 = dynamics(xk + hs / 2 * k2, u, q)
        k4 = dynamics(xk + hs * k3, u, q)
        xk = xk + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("discrete", [x, u, p], [xk], ["x", "u", "p"], ["x_next"])


def inverse_sqrt_weight(name: str, P: ArrayLike, n: int) -> NDArray[np.float64]:
    """``P^(-1/2)`` of a covariance, the weight of a least-squares residual.

    Parameters
    ----------
    name : str
        Name used in error messages.
    P : array_like
        An ``n x n`` covariance, or its diagonal (``n`` numbers, or one for all).
    n : int
        Dimension.

    Returns
    -------
    ndarray, shape (n, n)
        The symmetric inverse square root.

    Raises
    ------
    ConfigError
        Wrong shape, non-finite entries, or not positive definite.
    """
    a = np.array(P, dtype=float, ndmin=2)
    if a.shape == (1, n) or a.shape == (n, 1) or a.shape == (1, 1):
        a = np.diag(np.broadcast_to(a.ravel(), (n,)))
    if a.shape != (n, n) or not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} must be a finite {n}x{n} covariance (or its diagonal), "
                          f"got shape {a.shape}")
    lam, V = np.linalg.eigh(0.5 * (a + a.T))
    if lam.min() <= 0:
        raise ConfigError(f"{name} must be positive definite, got smallest eigenvalue "
                          f"{lam.min():.3g}")
    return np.asarray((V / np.sqrt(lam)) @ V.T)


@dataclass(frozen=True)
class MheEstimate:
    """One MHE step.

    Parameters
    ----------
    x : ndarray
        Estimate of the current (last) state.
    p : ndarray
        Parameter estimate.
    status : str
        ``"ok"`` or ``"failed"`` (then the previous estimate, propagated, is returned).
    solver_status : str
        Ipopt's status.
    iterations : int
        Ipopt iterations.
    wall_s : float
        Solve time.
    window : ndarray, shape (n + 1, nx)
        The window's state estimates.
    """

    x: NDArray[np.float64]
    p: NDArray[np.float64]
    status: str
    solver_status: str
    iterations: int
    wall_s: float
    window: NDArray[np.float64]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary.

        Returns
        -------
        dict
            Estimates, status and timing.
        """
        return {"status": self.status, "x": self.x.tolist(), "p": self.p.tolist(),
                "solver_status": self.solver_status, "iterations": self.iterations,
                "wall_s": self.wall_s}


class MovingHorizonEstimator:
    """MHE for ``x+ = f(x, u, p) + w``, ``y = h(x, p) + v``.

    Parameters
    ----------
    f : casadi.Function
        ``(x, u, p) -> x+``.
    h : casadi.Function
        ``(x, p) -> y``.
    window : int
        ``N``: the window holds ``N + 1`` measurements and ``N`` inputs.
    Q, R, P0 : array_like
        Process-noise, measurement-noise and arrival covariances (matrices or
        diagonals).
    Pp : array_like, optional
        Prior covariance of the parameters (required when ``f`` or ``h`` has
        parameters: ``np > 0``).
    p_bounds : (array_like, array_like), optional
        Bounds on the parameters.
    tol : float
        Ipopt's tolerance.
    max_iter : int
        Ipopt's iteration limit.

    Examples
    --------
    >>> x, u, p = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("p", 0)
    >>> f = ca.Function("f", [x, u, p], [0.9 * x + u])
    >>> h = ca.Function("h", [x, p], [x])
    >>> mhe = MovingHorizonEstimator(f, h, window=3, Q=1.0, R=1.0, P0=1.0)
    >>> mhe.reset(x=[0.0])
    >>> est = mhe.step(y=[1.0], u=None)
    >>> est.status, round(float(est.x[0]), 6)
    ('ok', 0.5)
    """

    def __init__(self, f: ca.Function, h: ca.Function, *, window: int, Q: ArrayLike,
                 R: ArrayLike, P0: ArrayLike, Pp: ArrayLike | None = None,
                 p_bounds: tuple[ArrayLike, ArrayLike] | None = None, tol: float = 1e-10,
                 max_iter: int = 200) -> None:
        self.nx, self.nu, self.np = f.size1_in(0), f.size1_in(1), f.size1_in(2)
        self.ny = h.size1_out(0)
        if h.size1_in(0) != self.nx or h.size1_in(1) != self.np:
            raise ConfigError(f"h must take (x ({self.nx}), p ({self.np})), got "
                              f"({h.size1_in(0)}, {h.size1_in(1)})")
        self.N = count("window", window, minimum=1, maximum=1000)
        self.f, self.h = f, h
        self.Wq = inverse_sqrt_weight("Q", Q, self.nx)
        self.Wr = inverse_sqrt_weight("R", R, self.ny)
        self.W0 = inverse_sqrt_weight("P0", P0, self.nx)
        if self.np:
            if Pp is None:
                raise ConfigError("the model has parameters: give their prior covariance Pp")
            self.Wp = inverse_sqrt_weight("Pp", Pp, self.np)
        else:
            self.Wp = np.zeros((0, 0))
        lo = np.full(self.np, -np.inf) if p_bounds is None else np.broadcast_to(
            np.asarray(p_bounds[0], dtype=float), (self.np,))
        hi = np.full(self.np, np.inf) if p_bounds is None else np.broadcast_to(
            np.asarray(p_bounds[1], dtype=float), (self.np,))
        self._p_lo, self._p_hi = np.array(lo), np.array(hi)
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.tol": tol, "ipopt.max_iter": max_iter}
        self._solvers = {n: self._build(n, opts) for n in range(0, self.N + 1)}
        self.reset(x=np.zeros(self.nx))

    # ------------------------------------------------------------------ build
    def residual_function(self, n: int) -> ca.Function:
        """The window's weighted residuals ``r(z, data)`` for ``n`` inputs.

        Parameters
        ----------
        n : int
            Window length (``n + 1`` states).

        Returns
        -------
        casadi.Function
            ``(z, d) -> r`` with ``z = (x_0 .. x_n, p)`` and
            ``d = (vec(Y), vec(U), xbar, pbar)``; the cost is ``||r||^2``.
        """
        nx, nu, npar, ny = self.nx, self.nu, self.np, self.ny
        X = ca.SX.sym("X", nx, n + 1)
        p = ca.SX.sym("p", npar)
        Y = ca.SX.sym("Y", ny, n + 1)
        U = ca.SX.sym("U", nu, n)
        xbar, pbar = ca.SX.sym("xbar", nx), ca.SX.sym("pbar", npar)
        r = [ca.mtimes(ca.DM(self.W0), X[:, 0] - xbar)]
        if npar:
            r.append(ca.mtimes(ca.DM(self.Wp), p - pbar))
        for k in range(n):
            r.append(ca.mtimes(ca.DM(self.Wq), X[:, k + 1] - self.f(X[:, k], U[:, k], p)))
        for k in range(n + 1):
            r.append(ca.mtimes(ca.DM(self.Wr), Y[:, k] - self.h(X[:, k], p)))
        z = ca.vertcat(ca.vec(X), p)
        d = ca.vertcat(ca.vec(Y), ca.vec(U), xbar, pbar)
        return ca.Function(f"mhe_r{n}", [z, d], [ca.vertcat(*r)], ["z", "d"], ["r"])

    def _build(self, n: int, opts: dict[str, Any]) -> ca.Function:
        rf = self.residual_function(n)
        z = ca.SX.sym("z", rf.size1_in(0))
        d = ca.SX.sym("d", rf.size1_in(1))
        return ca.nlpsol(f"mhe{n}", "ipopt", {"x": z, "p": d, "f": ca.sumsqr(rf(z, d))}, opts)

    # ------------------------------------------------------------------ run
    def reset(self, *, x: ArrayLike, p: ArrayLike | None = None) -> None:
        """Start again with the prior ``x`` (first state) and ``p``.

        Parameters
        ----------
        x : array_like
            Prior mean of the first state.
        p : array_like, optional
            Prior mean of the parameters (default zeros).
        """
        self._xbar = np.asarray(x, dtype=float).ravel().copy()
        if self._xbar.shape != (self.nx,):
            raise ConfigError(f"x must have {self.nx} entries, got {self._xbar.shape}")
        self._pbar = (np.zeros(self.np) if p is None
                      else np.asarray(p, dtype=float).ravel().copy())
        self._Y: list[NDArray[np.float64]] = []
        self._U: list[NDArray[np.float64]] = []
        self._X: NDArray[np.float64] | None = None

    def solve_window(self, Y: ArrayLike, U: ArrayLike | None, *, xbar: ArrayLike,
                     pbar: ArrayLike | None = None,
                     guess: NDArray[np.float64] | None = None
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64], str, int, float]:
        """Solve one window (any length up to ``N``), no state kept.

        Parameters
        ----------
        Y : array_like, shape (n + 1, ny)
            Measurements.
        U : array_like, shape (n, nu), optional
            Inputs.
        xbar, pbar : array_like
            Priors.
        guess : ndarray, optional
            Starting point ``z``.

        Returns
        -------
        X, p, status, iterations, wall_s
            Window states ``(n + 1, nx)``, parameters, Ipopt's status and effort.
        """
        Ya = np.array(Y, dtype=float, ndmin=2).reshape(-1, self.ny)
        n = Ya.shape[0] - 1
        if not 0 <= n <= self.N:
            raise ConfigError(f"a window holds 1 .. {self.N + 1} measurements, got {n + 1}")
        Ua = (np.zeros((n, self.nu)) if U is None
              else np.array(U, dtype=float).reshape(n, self.nu))
        pb = np.zeros(self.np) if pbar is None else np.asarray(pbar, dtype=float).ravel()
        d = np.r_[Ya.ravel(), Ua.ravel(), np.asarray(xbar, dtype=float).ravel(), pb]
        nzx = self.nx * (n + 1)
        if guess is None:
            guess = np.r_[np.tile(np.asarray(xbar, dtype=float).ravel(), n + 1), pb]
        lbx = np.r_[np.full(nzx, -np.inf), self._p_lo]
        ubx = np.r_[np.full(nzx, np.inf), self._p_hi]
        solver = self._solvers[n]
        sol, st, status, wall = run_nlpsol(solver, x0=guess, p=d, lbx=lbx, ubx=ubx)
        z = np.asarray(sol["x"]).ravel()
        return (z[:nzx].reshape(n + 1, self.nx), z[nzx:], status,
                int(st.get("iter_count", -1)), wall)

    def step(self, y: ArrayLike, u: ArrayLike | None) -> MheEstimate:
        """Add a measurement (and the input that led to it) and estimate.

        Parameters
        ----------
        y : array_like, shape (ny,)
            The new measurement.
        u : array_like, shape (nu,), optional
            The input applied from the previous measurement to this one (ignored at
            the first call).

        Returns
        -------
        MheEstimate
            Current state and parameter estimates.
        """
        ya = np.asarray(y, dtype=float).ravel()
        if ya.shape != (self.ny,):
            raise ConfigError(f"y must have {self.ny} entries, got {ya.shape}")
        if self._Y:
            self._U.append(np.zeros(self.nu) if u is None
                           else np.asarray(u, dtype=float).ravel())
        self._Y.append(ya)
        shifted = False
        if len(self._Y) > self.N + 1:  # slide: the arrival prior moves to the new x_0
            self._Y.pop(0)
            self._U.pop(0)
            shifted = True
            if self._X is not None:
                self._xbar = self._X[1].copy()
        n = len(self._Y) - 1
        guess = None
        if self._X is not None:  # the previous window, shifted, padded by the model
            rows = list(self._X[1:] if shifted else self._X)[-(n + 1):]
            while len(rows) < n + 1:
                rows.append(np.asarray(self.f(rows[-1], self._U[len(rows) - 1 - n],
                                              self._pbar)).ravel())
            guess = np.r_[np.array(rows).ravel(), self._pbar]
        X, p, status, iters, wall = self.solve_window(
            np.array(self._Y), np.array(self._U).reshape(n, self.nu), xbar=self._xbar,
            pbar=self._pbar, guess=guess)
        ok = status in IPOPT_SUCCESS_WARM and bool(np.all(np.isfinite(X)))
        if ok:
            self._X, self._pbar = X, p.copy()
        elif guess is not None:  # keep the previous estimate, propagated
            X, p = guess[:self.nx * (n + 1)].reshape(n + 1, self.nx), self._pbar.copy()
        return MheEstimate(x=X[-1].copy(), p=np.asarray(p, dtype=float).copy(),
                           status="ok" if ok else "failed", solver_status=status,
                           iterations=iters, wall_s=wall, window=X)
