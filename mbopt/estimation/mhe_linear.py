"""Moving-horizon estimators of linear models in closed form (no solver iterations).

:class:`LinearMhe` (a time-invariant ``x+ = A x + B u``) and :class:`TimeVaryingMhe`
(``x+ = A_k x + b_k``, as the NMPC plant is for given gains) solve the unconstrained
window of :class:`mbopt.estimation.mhe.MovingHorizonEstimator` exactly: the window's normal
matrix is block tridiagonal, so one banded Cholesky factorisation per step gives the
estimate. With Gaussian weights and no constraints that is the Kalman filter computed
another way (the tests check both against it and against the Ipopt MHE).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import cho_solve_banded, cholesky_banded

from mbopt._validate import count
from mbopt.errors import ConfigError
from mbopt.estimation.mhe import MheEstimate, inverse_sqrt_weight

__all__ = ["LinearMhe", "TimeVaryingMhe"]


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
        Wq, Wr = inverse_sqrt_weight("Q", Q, nx), inverse_sqrt_weight("R", R, self.ny)
        W0 = inverse_sqrt_weight("P0", P0, nx)
        Wa = W0 if P_arrival is None else inverse_sqrt_weight("P_arrival", P_arrival, nx)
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
        Wq, Wr, W0 = (inverse_sqrt_weight("Q", Q, self.nx), inverse_sqrt_weight("R", R, self.ny),
                      inverse_sqrt_weight("P0", P0, self.nx))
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
