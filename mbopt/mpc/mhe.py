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

import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import cho_solve_banded, cholesky_banded

from mbopt._validate import count
from mbopt.errors import ConfigError
from mbopt.ocp.ipopt import IPOPT_SUCCESS_WARM

__all__ = ["LinearMhe", "MheEstimate", "MovingHorizonEstimator", "TimeVaryingMhe",
           "discrete_model"]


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


def _inv_sqrt(name: str, P: ArrayLike, n: int) -> NDArray[np.float64]:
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
        self.Wq = _inv_sqrt("Q", Q, self.nx)
        self.Wr = _inv_sqrt("R", R, self.ny)
        self.W0 = _inv_sqrt("P0", P0, self.nx)
        if self.np:
            if Pp is None:
                raise ConfigError("the model has parameters: give their prior covariance Pp")
            self.Wp = _inv_sqrt("Pp", Pp, self.np)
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
        t0 = time.perf_counter()
        sol = solver(x0=guess, p=d, lbx=lbx, ubx=ubx)
        wall = time.perf_counter() - t0
        st = solver.stats()
        z = np.asarray(sol["x"]).ravel()
        return (z[:nzx].reshape(n + 1, self.nx), z[nzx:], str(st.get("return_status")),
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


class LinearMhe:
    """Unconstrained MHE of a linear model, in closed form.

    The window of :class:`MovingHorizonEstimator` for ``x+ = A x + B u + w``,
    ``y = C x + v``::

        minimise ||x_0 - xbar||^2_{P^-1} + sum_{k<n} ||x_{k+1} - A x_k - B u_k||^2_{Q^-1}
                 + sum_{k<=n} ||y_k - C x_k||^2_{R^-1}

    is a linear least-squares problem whose normal matrix ``H`` depends only on the
    window length ``n``: it is block-tridiagonal, so its banded Cholesky factor
    (:func:`scipy.linalg.cholesky_banded`, bandwidth ``2 nx - 1``) is computed once per
    window length and a step is one right-hand side and one banded solve, ``O(n nx^2)``
    (an iterative NLP solver would find the same point at a hundred times the cost).
    While the window grows (``n < N``) the prior is the initial one, ``(x0, P0)``: the
    window is then the full-information problem, whose last state is the Kalman
    filter's filtered estimate for the same ``P0, Q, R``. Once it slides, the prior of
    its first state is the previous window's estimate of that state (the smoothed
    estimate, as :class:`MovingHorizonEstimator`) with the covariance ``P_arrival``.

    Parameters
    ----------
    A, B, C : array_like
        Model matrices, ``(nx, nx)``, ``(nx, nu)``, ``(ny, nx)``.
    window : int
        ``N``: the window holds ``N + 1`` measurements and ``N`` inputs.
    Q, R, P0 : array_like
        Process-noise, measurement-noise and initial prior covariances (positive
        definite matrices or diagonals).
    P_arrival : array_like, optional
        Covariance of the sliding window's arrival prior (default ``P0``).

    Examples
    --------
    >>> mhe = LinearMhe(A=[[0.9]], B=[[1.0]], C=[[1.0]], window=3, Q=1.0, R=1.0, P0=1.0)
    >>> mhe.reset(x=[0.0])
    >>> round(float(mhe.step(y=[1.0], u=None).x[0]), 6)
    0.5
    """

    def __init__(self, *, A: ArrayLike, B: ArrayLike, C: ArrayLike, window: int,
                 Q: ArrayLike, R: ArrayLike, P0: ArrayLike,
                 P_arrival: ArrayLike | None = None) -> None:
        self.A = np.array(A, dtype=float, ndmin=2)
        nx = self.A.shape[0]
        self.B = np.array(B, dtype=float, ndmin=2)
        self.C = np.array(C, dtype=float, ndmin=2)
        if (self.A.shape != (nx, nx) or self.B.shape[0] != nx or self.C.shape[1] != nx
                or not all(np.all(np.isfinite(m)) for m in (self.A, self.B, self.C))):
            raise ConfigError(f"A, B, C must be finite ({nx}, {nx}), ({nx}, nu), (ny, {nx}) "
                              f"matrices, got {self.A.shape}, {self.B.shape}, "
                              f"{self.C.shape}")
        self.nx, self.nu, self.ny = nx, self.B.shape[1], self.C.shape[0]
        self.N = count("window", window, minimum=1, maximum=1000)
        Wq, Wr = _inv_sqrt("Q", Q, nx), _inv_sqrt("R", R, self.ny)
        W0 = _inv_sqrt("P0", P0, nx)
        Wa = W0 if P_arrival is None else _inv_sqrt("P_arrival", P_arrival, nx)
        self._Qi, Ri = Wq.T @ Wq, Wr.T @ Wr
        self._I0, self._Ia = W0.T @ W0, Wa.T @ Wa  # prior information matrices
        self._QiB = self._Qi @ self.B
        self._CtRi = self.C.T @ Ri
        self._CtRiC = self._CtRi @ self.C
        # banded Cholesky factors: growing windows (prior P0), the sliding window
        self._grow = [self._factor(n, self._I0) for n in range(self.N + 1)]
        self._slide = self._factor(self.N, self._Ia)
        self.reset(x=np.zeros(nx))

    def _factor(self, n: int, I0: NDArray[np.float64]) -> NDArray[np.float64]:
        """Upper banded Cholesky factor of the window's normal matrix ``H``."""
        nx = self.nx
        A, Qi = self.A, self._Qi
        diag = [self._CtRiC.copy() for _ in range(n + 1)]
        diag[0] += I0
        AtQiA = A.T @ Qi @ A
        for k in range(n):
            diag[k] += AtQiA
            diag[k + 1] += Qi
        off = -(A.T @ Qi)  # block (k, k + 1) of H
        u = 2 * nx - 1
        m = nx * (n + 1)
        ab = np.zeros((u + 1, m))
        iu, ju = np.triu_indices(nx)
        io, jo = np.indices((nx, nx)).reshape(2, -1)
        for k in range(n + 1):  # ab[u + i - j, j] = H[i, j] for i <= j
            ab[u + iu - ju, nx * k + ju] = diag[k][iu, ju]
            if k < n:
                ab[u + io - nx - jo, nx * (k + 1) + jo] = off[io, jo]
        return np.asarray(cholesky_banded(ab, lower=False))

    def reset(self, *, x: ArrayLike) -> None:
        """Start again with the prior mean ``x`` of the first state.

        Parameters
        ----------
        x : array_like
            Prior mean of the first state (covariance ``P0``).
        """
        self._xbar = np.asarray(x, dtype=float).ravel().copy()
        if self._xbar.shape != (self.nx,):
            raise ConfigError(f"x must have {self.nx} entries, got {self._xbar.shape}")
        self._Y: list[NDArray[np.float64]] = []   # C' R^-1 y_k
        self._U: list[NDArray[np.float64]] = []   # Q^-1 B u_k
        self._X: NDArray[np.float64] | None = None
        self._sliding = False

    def step(self, y: ArrayLike, u: ArrayLike | None) -> MheEstimate:
        """Add a measurement (and the input that led to it) and estimate.

        Parameters
        ----------
        y : array_like, shape (ny,)
            The new measurement.
        u : array_like, shape (nu,), optional
            The input applied from the previous measurement to this one (ignored at
            the first call; ``None``: zero).

        Returns
        -------
        MheEstimate
            The current state's estimate and the window (``p`` empty, status ``"ok"``,
            ``solver_status`` ``"closed_form"``).
        """
        t0 = time.perf_counter()
        ya = np.asarray(y, dtype=float).ravel()
        if ya.shape != (self.ny,):
            raise ConfigError(f"y must have {self.ny} entries, got {ya.shape}")
        if self._Y:
            ua = np.zeros(self.nu) if u is None else np.asarray(u, dtype=float).ravel()
            if ua.shape != (self.nu,):
                raise ConfigError(f"u must have {self.nu} entries, got {ua.shape}")
            self._U.append(self._QiB @ ua)
        self._Y.append(self._CtRi @ ya)
        if len(self._Y) > self.N + 1:  # slide: the arrival prior moves to the new x_0
            self._Y.pop(0)
            self._U.pop(0)
            if self._X is not None:
                self._xbar = self._X[1].copy()
            self._sliding = True
        n = len(self._Y) - 1
        L, I0 = (self._slide, self._Ia) if self._sliding else (self._grow[n], self._I0)
        b = np.array(self._Y)  # H X = b, block k of b: the data touching x_k
        b[0] += I0 @ self._xbar
        if n:
            Uq = np.array(self._U)
            b[1:] += Uq
            b[:-1] -= Uq @ self.A  # rows: (A' Q^-1 B u_k)' = (Q^-1 B u_k)' A
        X = cho_solve_banded((L, False), b.ravel()).reshape(n + 1, self.nx)
        self._X = X
        return MheEstimate(x=X[-1].copy(), p=np.zeros(0), status="ok",
                           solver_status="closed_form", iterations=0,
                           wall_s=time.perf_counter() - t0, window=X)


_BAND_INDEX: dict[tuple[int, int], tuple[Any, ...]] = {}


def _banded_normal(diag: NDArray[np.float64], off: NDArray[np.float64]
                   ) -> NDArray[np.float64]:
    """Upper banded storage of a symmetric block-tridiagonal matrix.

    ``diag[k]`` is block ``(k, k)``, ``off[k]`` block ``(k, k + 1)`` (arrays of blocks,
    shapes ``(n + 1, nx, nx)`` and ``(n, nx, nx)``); the result ``ab`` holds
    ``H[i, j]`` (``i <= j``) at ``ab[u + i - j, j]`` with ``u = 2 nx - 1``, the layout
    of :func:`scipy.linalg.cholesky_banded` (``lower=False``). The index arrays are
    computed once per shape.
    """
    n1, nx = diag.shape[0], diag.shape[1]
    u = 2 * nx - 1
    idx = _BAND_INDEX.get((n1, nx))
    if idx is None:
        iu, ju = np.triu_indices(nx)
        io, jo = np.indices((nx, nx)).reshape(2, -1)
        k = np.arange(n1)[:, None]
        idx = (iu, ju, np.broadcast_to(u + iu - ju, (n1, iu.size)), nx * k + ju,
               io, jo, np.broadcast_to(u + io - nx - jo, (n1 - 1, io.size)),
               nx * (k[:-1] + 1) + jo)
        _BAND_INDEX[(n1, nx)] = idx
    iu, ju, rd, cd, io, jo, ro, co = idx
    ab = np.zeros((u + 1, nx * n1))
    ab[rd, cd] = diag[:, iu, ju]
    if n1 > 1:
        ab[ro, co] = off[:, io, jo]
    return ab


class TimeVaryingMhe:
    """Unconstrained MHE of a linear time-varying model with known offsets, closed form.

    The window of :class:`LinearMhe` for ``x_{k+1} = A_k x_k + b_k + w_k``,
    ``y_k = C x_k + v_k``, where ``A_k`` and ``b_k`` are given at each step: model A
    with the leg stiffnesses as controls is bilinear, but for the applied gains
    ``alpha_k`` and the reference's loads (both known to the controller) its exact
    interval is affine in the state, ``x+ = Phi(alpha_k) x + b_k``
    (:meth:`mbopt.mpc.nmpc_problem.NmpcProblem.interval`). The window's problem::

        minimise ||x_0 - xbar||^2_{P_a^-1} + sum_{k<n} ||x_{k+1} - A_k x_k - b_k||^2_{Q^-1}
                 + sum_{k<=n} ||y_k - C x_k||^2_{R^-1}

    is therefore a linear least-squares problem, solved exactly by one banded Cholesky
    factorisation of its block-tridiagonal normal matrix (bandwidth ``2 nx - 1``,
    ``O(n nx^3)``) per step. The matrix changes with ``A_k``, so unlike
    :class:`LinearMhe` it is factored at every step. Why not Ipopt
    (:class:`MovingHorizonEstimator`, with ``vec(A_k), b_k`` as its known input): it
    reaches the same minimiser (a convex quadratic: one Newton step, then its
    convergence test), but needs a solver built per window length (1.2 s for
    ``N = 10``, ``nx = 8``), reports a tolerance and a status where this is exact and
    cannot fail, and took 2 to 3.5 ms per solve against 0.5 to 1 ms per step here on
    the same windows (model-A size, ``nx = 8``, ten outputs, ``N = 10``;
    ``docs/nmpc.md``).
    There are no iterations, hence nothing to warm-start: the answer does not depend
    on a starting point.

    While the window grows (``n < N``) the prior is the initial ``(x0, P0)``: the
    full-information problem, whose last state is the Kalman filter's filtered
    estimate for the same ``P0, Q, R`` and the same ``A_k, b_k``. Once it slides, the
    prior mean of its first state is the previous window's estimate of that state (the
    smoothed estimate, as :class:`MovingHorizonEstimator` and :class:`LinearMhe`) and
    its covariance ``P_a`` the time-varying Kalman filter's predicted covariance at
    that time (the Riccati recursion, run alongside on ``A_k``: the time-varying
    counterpart of :class:`LinearMhe`'s stationary ``P_arrival``).

    Parameters
    ----------
    C : array_like, shape (ny, nx)
        Output matrix.
    window : int
        ``N``: the window holds ``N + 1`` measurements and ``N`` transitions.
    Q, R, P0 : array_like
        Process-noise, measurement-noise and initial prior covariances (positive
        definite matrices or diagonals).

    Examples
    --------
    >>> mhe = TimeVaryingMhe(C=[[1.0]], window=3, Q=1.0, R=1.0, P0=1.0)
    >>> mhe.reset(x=[0.0])
    >>> round(float(mhe.step([1.0]).x[0]), 6)
    0.5
    >>> round(float(mhe.step([1.0], A=[[0.9]]).x[0]), 5)  # KF: 0.45 + 1.405 / 2.405 * 0.55
    0.77131
    """

    def __init__(self, *, C: ArrayLike, window: int, Q: ArrayLike, R: ArrayLike,
                 P0: ArrayLike) -> None:
        self.C = np.array(C, dtype=float, ndmin=2)
        if self.C.ndim != 2 or not np.all(np.isfinite(self.C)):
            raise ConfigError(f"C must be a finite (ny, nx) matrix, got shape {self.C.shape}")
        self.ny, self.nx = self.C.shape
        self.N = count("window", window, minimum=1, maximum=1000)
        Wq, Wr, W0 = (_inv_sqrt("Q", Q, self.nx), _inv_sqrt("R", R, self.ny),
                      _inv_sqrt("P0", P0, self.nx))
        self._Qi, self._Ri = Wq.T @ Wq, Wr.T @ Wr
        self._Q = np.linalg.inv(self._Qi)
        self._R = np.linalg.inv(self._Ri)
        self._P0 = np.linalg.inv(W0.T @ W0)
        self._CtRi = self.C.T @ self._Ri
        self._CtRiC = self._CtRi @ self.C
        self.reset(x=np.zeros(self.nx))

    def reset(self, *, x: ArrayLike) -> None:
        """Start again with the prior mean ``x`` of the first state (covariance ``P0``).

        Parameters
        ----------
        x : array_like
            Prior mean of the first state.
        """
        self._xbar = np.asarray(x, dtype=float).ravel().copy()
        if self._xbar.shape != (self.nx,):
            raise ConfigError(f"x must have {self.nx} entries, got {self._xbar.shape}")
        self._Y: list[NDArray[np.float64]] = []   # C' R^-1 y_k
        self._A: list[NDArray[np.float64]] = []   # A_k of the window's transitions
        self._b: list[NDArray[np.float64]] = []   # b_k
        self._Pp: list[NDArray[np.float64]] = []  # predicted covariances P_{k|k-1}
        self._Pf = self._P0.copy()                # filtered covariance of the last state
        self._X: NDArray[np.float64] | None = None

    def step(self, y: ArrayLike, *, A: ArrayLike | None = None,
             offset: ArrayLike | None = None) -> MheEstimate:
        """Add a measurement (and the transition that led to it) and estimate.

        Parameters
        ----------
        y : array_like, shape (ny,)
            The new measurement.
        A : array_like, shape (nx, nx), optional
            ``A_k`` of the transition from the previous measurement's state to this
            one's (required after the first call, ignored at it).
        offset : array_like, shape (nx,), optional
            Its ``b_k`` (default zero).

        Returns
        -------
        MheEstimate
            The current state's estimate and the window (``p`` empty, status ``"ok"``,
            ``solver_status`` ``"closed_form"``, no iterations).
        """
        t0 = time.perf_counter()
        nx = self.nx
        ya = np.asarray(y, dtype=float).ravel()
        if ya.shape != (self.ny,) or not np.all(np.isfinite(ya)):
            raise ConfigError(f"y must have {self.ny} finite entries, got {ya}")
        if not self._Y:
            self._Pp.append(self._P0.copy())
        else:
            if A is None:
                raise ConfigError("A (the transition to this measurement) is required "
                                  "after the first measurement, got None")
            Ak = np.array(A, dtype=float, ndmin=2)
            bk = np.zeros(nx) if offset is None else np.asarray(offset, dtype=float).ravel()
            if Ak.shape != (nx, nx) or bk.shape != (nx,):
                raise ConfigError(f"A must be {nx}x{nx} and offset have {nx} entries, got "
                                  f"{Ak.shape} and {bk.shape}")
            if not (np.all(np.isfinite(Ak)) and np.all(np.isfinite(bk))):
                raise ConfigError("A and offset must be finite, got a NaN or inf entry")
            self._A.append(Ak.copy())
            self._b.append(bk.copy())
            Pp = Ak @ self._Pf @ Ak.T + self._Q
            self._Pp.append(0.5 * (Pp + Pp.T))
        # the Riccati recursion's measurement update (Joseph form): the arrival covariance
        Pp = self._Pp[-1]
        K = np.linalg.solve(self.C @ Pp @ self.C.T + self._R, self.C @ Pp).T
        IKC = np.eye(nx) - K @ self.C
        Pf = IKC @ Pp @ IKC.T + K @ self._R @ K.T
        self._Pf = 0.5 * (Pf + Pf.T)
        self._Y.append(self._CtRi @ ya)
        if len(self._Y) > self.N + 1:  # slide: the arrival prior moves to the new x_0
            for lst in (self._Y, self._A, self._b, self._Pp):
                lst.pop(0)
            if self._X is not None:
                self._xbar = self._X[1].copy()
        n = len(self._Y) - 1
        I0 = np.linalg.inv(self._Pp[0])
        diag = np.repeat(self._CtRiC[None], n + 1, axis=0)
        rhs = np.array(self._Y)  # H X = rhs, block k: the data touching x_k
        diag[0] += I0
        rhs[0] += I0 @ self._xbar
        off = np.zeros((0, nx, nx))
        if n:
            As, bs = np.array(self._A), np.array(self._b)
            AtQi = np.swapaxes(As, 1, 2) @ self._Qi
            diag[:-1] += AtQi @ As
            diag[1:] += self._Qi
            off = -AtQi
            qb = bs @ self._Qi  # Q^-1 b_k (Q^-1 symmetric), as rows
            rhs[1:] += qb
            rhs[:-1] -= np.einsum("kij,ki->kj", As, qb)  # A_k' Q^-1 b_k
        L = cholesky_banded(_banded_normal(diag, off), lower=False, check_finite=False)
        X = cho_solve_banded((L, False), rhs.ravel(), check_finite=False).reshape(n + 1, nx)
        self._X = X
        return MheEstimate(x=X[-1].copy(), p=np.zeros(0), status="ok",
                           solver_status="closed_form", iterations=0,
                           wall_s=time.perf_counter() - t0, window=X)
