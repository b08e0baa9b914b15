"""Online estimation of a substrate that changes as the robot walks (model C).

The substrate parameters ``theta = (beta1, beta2, beta_mu)`` are estimated together
with the state over a sliding window of the latest samples (moving-horizon
estimation). Model C is discretised exactly for a load held over each sample
interval: ``x+ = Phi(theta) x + Gamma(theta) u`` with
``[Phi Gamma; 0 I] = expm([A(theta) h, B(theta) h; 0 0])``, the exponential written in
CasADi operations (:func:`mbopt.numerics.lti.zoh_step_mx`) so the estimator has exact
derivatives. The parameters are estimated in logarithms (they are positive and span
decades); the prior on them is the previous estimate with a random-walk covariance,
which sets how fast a change is followed.

Each window is a small nonlinear least-squares problem (12 unknowns: the window's
first state and ``log theta``), solved by damped Gauss-Newton (Levenberg-Marquardt)
iterations on the exact residual Jacobian, warm-started from the previous window.
Unlike :class:`mbopt.estimation.mhe.MovingHorizonEstimator` (multiple shooting, a general
NLP solver), the residual is one CasADi function built once per window length in
milliseconds. :func:`track_substrate` simulates a substrate change and runs the
estimator on it; its record, :class:`~mbopt.estimation.online_result.OnlineResult`,
is in :mod:`mbopt.estimation.online_result`.
"""

from __future__ import annotations

import logging
import time

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import count, positive, real
from mbopt.errors import ConfigError
from mbopt.estimation.online_result import ESTIMATED, OnlineResult
from mbopt.identification.experiment import Experiment
from mbopt.models.sensing import SensingModel
from mbopt.numerics.lti import zoh_step_mx

__all__ = ["ESTIMATED", "OnlineResult", "WindowEstimator", "discrete_sensing", "track_substrate"]

log = logging.getLogger(__name__)

#: Smallest relative noise the estimator's weights assume by default.
NOISE_FLOOR = 1e-2


def discrete_sensing(model: SensingModel, *, dt: float, sensors: ArrayLike,
                     fixed: dict[str, float | None] | None = None,
                     theta_range: tuple[float, float] = (1e-2, 1e2),
                     ) -> tuple[ca.Function, NDArray[np.float64]]:
    """Exact sample-and-hold discretisation of model C with ``log theta`` as parameters.

    Parameters
    ----------
    model : SensingModel
        Model C.
    dt : float
        Sample interval.
    sensors : array_like
        Sensor positions; the output is ``(w(x_s), psi(x_s))``.
    fixed : dict, optional
        The other parameters (``alpha3 .. omega_star``; default those of
        :meth:`SensingModel.parameters`).
    theta_range : (float, float)
        The range of each ``beta`` the number of squarings is chosen for.

    Returns
    -------
    matrices : casadi.Function
        ``log_theta -> (Phi, Gamma)`` with ``x+ = Phi x + Gamma u``.
    C : ndarray, shape (2 ns, nx)
        Output matrix, ``y = C x``.
    """
    h_ = positive("dt", dt)
    fx = dict(fixed or {})
    unknown = set(fx) & set(ESTIMATED)
    if unknown:
        raise ConfigError(f"{sorted(unknown)} are estimated, not fixed")
    nx, nu = model.nx, model.nu
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    lt = ca.SX.sym("log_theta", 3)
    base = model.parameters(beta1=1.0, beta2=1.0, beta_mu=1.0, **fx)
    p = ca.vertcat(ca.exp(lt), ca.DM(base[3:]))
    xd = model.dynamics(x, u, p)
    A = ca.jacobian(xd, x)
    B = ca.jacobian(xd, u)
    lo, hi = (positive("theta_range[0]", theta_range[0]),
              positive("theta_range[1]", theta_range[1]))
    if not lo < hi:
        raise ConfigError(f"theta_range must be increasing, got {theta_range}")
    # the number of squarings must hold for every theta in the range: the largest norm
    # over the box's corners
    Af = ca.Function("A", [lt], [A])
    norms = [np.linalg.norm(np.asarray(Af(np.log(c))) * h_, 1)
             for c in np.array(np.meshgrid(*[[lo, hi]] * 3)).reshape(3, -1).T]
    ltm = ca.MX.sym("log_theta", 3)
    Am, Bm = ca.Function("AB", [lt], [A, B])(ltm)
    Phi, Gamma = zoh_step_mx(Am, Bm, h_, norm=max(norms) + 1.0)
    mats = ca.Function("step_matrices", [ltm], [Phi, Gamma], ["log_theta"],
                       ["Phi", "Gamma"])
    Cw, Cp, _ = model.output_matrices(sensors)
    return mats, np.vstack([Cw, Cp])


class WindowEstimator:
    """Moving-horizon estimation of constant parameters of ``x+ = Phi(p) x + Gamma(p) u``.

    Over the last ``N`` samples, single shooting from the window's first state::

        minimise  |r|^2 = |x_0 - xbar|^2_{P0^-1} + |p - pbar|^2_{Pp^-1}
                          + sum_k |y_k - C x_k|^2_{R^-1},
                  x_{k+1} = Phi(p) x_k + Gamma(p) u_k

    solved by damped Gauss-Newton (Levenberg-Marquardt) iterations on the residual
    ``r`` and its exact Jacobian (one CasADi function, built once; the step matrices
    are evaluated once per window, not once per sample). The unknown state is scaled by
    its typical magnitude ``x_scale``; the bounds of ``p`` are kept by clipping. The
    arrival prior ``xbar`` of the next window is this window's second state and
    ``pbar`` the current estimate, so each solve is warm-started at the previous
    solution shifted by one sample. Samples not yet received at the start are masked
    out.

    Parameters
    ----------
    matrices : casadi.Function
        ``p -> (Phi, Gamma)``.
    C : array_like, shape (ny, nx)
        Output matrix.
    window : int
        Samples per window (``>= 2``).
    R, P0, Pp : array_like
        Diagonals of the measurement, arrival and parameter-prior covariances.
    p_bounds : (array_like, array_like)
        Bounds of ``p``.
    x_scale : array_like, optional
        Typical magnitude of each state (default 1).
    max_iter : int
        Levenberg-Marquardt iterations per sample (default 200: the sample after an
        abrupt change of the substrate took 51 to 100 in a noise-free run, depending
        on the last digits of the model; a settled window takes a few).
    tol : float
        Convergence: the step (in scaled unknowns) below ``tol (1 + |z|)``, or the
        relative cost decrease below ``tol**2``.
    """

    def __init__(self, matrices: ca.Function, C: ArrayLike, *, window: int, R: ArrayLike,
                 P0: ArrayLike, Pp: ArrayLike, p_bounds: tuple[ArrayLike, ArrayLike],
                 x_scale: ArrayLike = 1.0, max_iter: int = 200, tol: float = 1e-10) -> None:
        self.N = count("window", window, minimum=2, maximum=2000)
        self.max_iter = count("max_iter", max_iter, minimum=1, maximum=10_000)
        self.tol = positive("tol", tol)
        Cm = np.asarray(C, dtype=float)
        self.np_ = int(matrices.size1_in(0))
        Phi0, Gam0 = matrices(np.zeros(self.np_))
        self.nx = int(Phi0.shape[0])
        self.nu = int(Gam0.shape[1])
        if Cm.ndim != 2 or Cm.shape[1] != self.nx:
            raise ConfigError(f"C must have {self.nx} columns, got shape {Cm.shape}")
        self.ny = int(Cm.shape[0])
        r = 1.0 / np.sqrt(_diag("R", R, self.ny))
        self._r = r
        w0 = 1.0 / np.sqrt(_diag("P0", P0, self.nx))
        wp = 1.0 / np.sqrt(_diag("Pp", Pp, self.np_))
        self.x_scale = _diag("x_scale", np.asarray(x_scale, dtype=float) ** 2, self.nx) ** 0.5
        N, nx, nu, ny = self.N, self.nx, self.nu, self.ny
        z = ca.MX.sym("z", nx + self.np_)  # (x0 / x_scale, p)
        x0, p = ca.DM(self.x_scale) * z[:nx], z[nx:]
        Y, U = ca.MX.sym("Y", ny, N), ca.MX.sym("U", nu, N - 1)
        mask = ca.MX.sym("mask", N)
        xbar, pbar = ca.MX.sym("xbar", nx), ca.MX.sym("pbar", self.np_)
        Phi, Gam = matrices(p)
        res = [ca.DM(w0) * (x0 - xbar), ca.DM(wp) * (p - pbar)]
        xk = x0
        for k in range(N):
            res.append(mask[k] * (ca.DM(r) * (Y[:, k] - ca.DM(Cm) @ xk)))
            if k < N - 1:
                xk = Phi @ xk + Gam @ U[:, k]
        rv = ca.vertcat(*res)
        d = ca.vertcat(ca.vec(Y), ca.vec(U), mask, xbar, pbar)
        #: ``(z, d) -> r``; ``z = (x0 / x_scale, p)``, ``d = (vec Y, vec U, mask, xbar, pbar)``
        self.residual = ca.Function("window_residual", [z, d], [rv], ["z", "d"], ["r"])
        self._rj = ca.Function("window_rj", [z, d], [rv, ca.jacobian(rv, z)])
        self._second = ca.Function("second", [z, d], [Phi @ x0 + Gam @ U[:, 0]])
        lo, hi = p_bounds
        self._lo = np.r_[np.full(nx, -np.inf), np.broadcast_to(np.asarray(lo, float),
                                                                (self.np_,))]
        self._hi = np.r_[np.full(nx, np.inf), np.broadcast_to(np.asarray(hi, float),
                                                               (self.np_,))]
        if not np.all(self._lo < self._hi):
            raise ConfigError(f"p_bounds must be increasing, got {p_bounds}")
        self.reset(x=np.zeros(nx), p=np.zeros(self.np_))

    def reset(self, *, x: ArrayLike, p: ArrayLike) -> None:
        """Start again from a state and parameter prior.

        Parameters
        ----------
        x : array_like, shape (nx,)
            Prior of the first state.
        p : array_like, shape (np,)
            Prior of the parameters.
        """
        self._Y: list[NDArray[np.float64]] = []
        self._U: list[NDArray[np.float64]] = []
        self._xbar = np.asarray(x, dtype=float).ravel().copy()
        self._pbar = np.asarray(p, dtype=float).ravel().copy()
        self._z: NDArray[np.float64] | None = None
        self._d: NDArray[np.float64] | None = None
        self.last_iterations = 0

    def data(self) -> NDArray[np.float64]:
        """The data vector ``d`` of the current window (see :attr:`residual`).

        Returns
        -------
        ndarray
            ``(vec Y, vec U, mask, xbar, pbar)``.
        """
        n = len(self._Y)
        Y = np.zeros((self.N, self.ny))
        if n:
            Y[:n] = self._Y
        U = np.zeros((self.N - 1, self.nu))
        if self._U:
            U[:n - 1] = self._U
        mask = (np.arange(self.N) < n).astype(float)
        # column-major vec of the (ny, N) and (nu, N - 1) symbols: sample after sample
        return np.r_[Y.ravel(), U.ravel(), mask, self._xbar, self._pbar]

    def solve(self, d: ArrayLike, z0: ArrayLike) -> tuple[NDArray[np.float64], bool, int]:
        """Minimise ``|r(z, d)|^2`` by Levenberg-Marquardt from ``z0``.

        Parameters
        ----------
        d : array_like
            Window data (:meth:`data`).
        z0 : array_like
            Start ``(x0 / x_scale, p)``.

        Returns
        -------
        z : ndarray
            The solution.
        converged : bool
            Whether the convergence test was met within :attr:`max_iter`.
        iterations : int
            Iterations used.
        """
        dv = np.asarray(d, dtype=float)
        z = np.clip(np.asarray(z0, dtype=float).ravel(), self._lo, self._hi)
        r, J = (np.asarray(v) for v in self._rj(z, dv))
        r = r.ravel()
        cost = float(r @ r)
        # a zero-residual fit (noise-free data) ends at roundoff of the weighted data
        Y = dv[:self.N * self.ny].reshape(self.N, self.ny)
        floor = (1e-11 * float(np.linalg.norm(Y * self._r))) ** 2
        mu = 1e-3
        for it in range(1, self.max_iter + 1):
            if cost <= floor:
                return z, True, it - 1
            H, g = J.T @ J, J.T @ r
            D = np.maximum(np.diag(H), 1e-12 * max(1.0, float(np.max(np.diag(H)))))
            try:
                dz = -np.linalg.solve(H + mu * np.diag(D), g)
            except np.linalg.LinAlgError:
                mu *= 10.0
                continue
            zn = np.clip(z + dz, self._lo, self._hi)
            rn, Jn = (np.asarray(v) for v in self._rj(zn, dv))
            rn = rn.ravel()
            cn = float(rn @ rn)
            step = float(np.linalg.norm(zn - z))
            if np.isfinite(cn) and cn <= cost:
                small = (step <= self.tol * (1.0 + float(np.linalg.norm(z)))
                         or cost - cn <= self.tol**2 * max(cost, 1e-300))
                z, r, J, cost = zn, rn, Jn, cn
                mu = max(mu / 3.0, 1e-12)
                if small:
                    return z, True, it
            else:
                mu *= 4.0
                if mu > 1e10:  # no decrease even along the gradient: stationary to
                    # roundoff. Converged if first-order optimal to roundoff of J'r
                    # (|J'r| <= sqrt(eps) |J| |r|: the gradient a perturbation of the
                    # data at machine precision produces), else stuck
                    gn = float(np.abs(J.T @ r).max())
                    scale = float(np.linalg.norm(J)) * float(np.linalg.norm(r))
                    return z, gn <= np.sqrt(np.finfo(float).eps) * scale, it
        return z, False, self.max_iter

    def step(self, y: ArrayLike, u_prev: ArrayLike | None) -> tuple[NDArray[np.float64],
                                                                     str, float]:
        """Add a sample (and the input held since the previous one) and estimate.

        Parameters
        ----------
        y : array_like, shape (ny,)
            Measurement.
        u_prev : array_like, shape (nu,), optional
            Input held over the interval that ended at this sample (ignored first).

        Returns
        -------
        p : ndarray
            Parameter estimate.
        status : str
            ``"ok"``, or ``"failed"`` (not converged within :attr:`max_iter`; the
            iterate reached, whose cost is not above the start's, is kept).
        wall_s : float
            Solve time.
        """
        t0 = time.perf_counter()
        if self._Y:
            self._U.append(np.zeros(self.nu) if u_prev is None
                           else np.asarray(u_prev, dtype=float).ravel())
        self._Y.append(np.asarray(y, dtype=float).ravel())
        if len(self._Y) > self.N:
            if self._z is not None and self._d is not None:
                # arrival prior: the last window's second state
                self._xbar = np.asarray(self._second(self._z, self._d)).ravel()
            self._Y.pop(0)
            self._U.pop(0)
        d = self.data()
        z, ok, self.last_iterations = self.solve(d, np.r_[self._xbar / self.x_scale,
                                                          self._pbar])
        ok = ok and bool(np.all(np.isfinite(z)))
        if np.all(np.isfinite(z)):
            self._z, self._d, self._pbar = z, d, z[self.nx:].copy()
        return self._pbar.copy(), "ok" if ok else "failed", time.perf_counter() - t0


def _diag(name: str, v: ArrayLike, n: int) -> NDArray[np.float64]:
    a = np.broadcast_to(np.asarray(v, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ConfigError(f"{name} must hold {n} positive finite values, got {a}")
    return a


def track_substrate(experiment: Experiment | None = None, *,
                    beta_before: tuple[float, float, float],
                    beta_after: tuple[float, float, float], change_time: float,
                    t_end: float, dt: float = 1.0, sensors: ArrayLike = (0.5, 0.75),
                    period: float = 20.0, noise: float = 0.01, window: int = 20,
                    walk: float = 0.05, seed: int = 0, noise_floor: float = NOISE_FLOOR,
                    settle_after: float | None = None, max_iter: int = 200) -> OnlineResult:
    """Simulate a substrate that changes at ``change_time`` and estimate it online.

    The body (the experiment's beam, legs, damping and load shape) is loaded by a
    square wave of ``period``: a walking gait keeps the substrate excited, where a
    single step lets the transient, and with it the information on the parameters,
    die out. The data are simulated with the same exact discretisation the estimator
    uses, so noise-free data are fitted exactly by the truth.

    Parameters
    ----------
    experiment : Experiment, optional
        Beam, legs and load (default: the thesis's force experiment).
    beta_before, beta_after : (float, float, float)
        ``(beta1, beta2, beta_mu)`` before and after the change.
    change_time, t_end, dt : float
        When the substrate changes, the duration and the sample interval.
    sensors : array_like
        Sensor positions (``w`` and ``psi`` measured).
    period : float
        Period of the square wave.
    noise : float
        Measurement noise relative to each channel's RMS (in ``[0, 1)``).
    window : int
        Samples per estimation window.
    walk : float
        Standard deviation of the parameter prior (in ``log theta``) around the
        previous estimate, applied at every sample: how fast a change is followed.
    seed : int
        Noise seed.
    noise_floor : float
        Smallest relative noise the estimator's weights assume (the weights of
        noise-free data).
    settle_after : float, optional
        Time after the change from which the settled error is reported (default
        three windows).
    max_iter : int
        Levenberg-Marquardt iterations per sample (default 200: the sample after an
        abrupt change of the substrate took 51 to 100 in a noise-free run, depending
        on the last digits of the model; a settled window takes a few).

    Returns
    -------
    OnlineResult
        Truth and estimates per sample.
    """
    ex = experiment or Experiment()
    model = ex.model()
    fixed = {"alpha3": ex.alpha3, "alpha4": ex.alpha4, "alpha_w": ex.alpha_w,
             "alpha_psi": ex.alpha_psi, "omega_star": ex.omega_star}
    dt = positive("dt", dt)
    noise = real("noise", noise, minimum=0.0)
    if not noise < 1.0:
        raise ConfigError(f"noise must be in [0, 1) (relative to each channel's RMS), got "
                          f"{noise:g}")
    noise_floor = positive("noise_floor", noise_floor)
    walk = positive("walk", walk)
    window = count("window", window, minimum=2, maximum=2000)
    change_time = real("change_time", change_time)
    b0, b1 = _betas("beta_before", beta_before), _betas("beta_after", beta_after)
    K = count("samples", round(positive("t_end", t_end) / dt) + 1, minimum=3,
              maximum=100_000)
    after = 3.0 * window * dt if settle_after is None else real("settle_after",
                                                                 settle_after, minimum=0.0)
    t = np.arange(K, dtype=np.float64) * dt
    shape = ex.load_vector(model)
    on = (np.floor(t / positive("period", period) * 2.0) % 2 == 0).astype(float)
    U = on[:, None] * shape[None, :]
    th = np.where((t >= change_time)[:, None], b1[None, :], b0[None, :])
    mats, C = discrete_sensing(model, dt=dt, sensors=sensors, fixed=fixed)
    X = np.zeros((K, model.nx))
    for k in range(K - 1):  # the same exact map simulates (the load held over a step)
        Phi, Gam = (np.asarray(m) for m in mats(np.log(th[k])))
        X[k + 1] = Phi @ X[k] + Gam @ U[k]
    Y = X @ C.T
    # a channel that the load does not excite (psi at the midpoint of a symmetric
    # load) has an RMS of roundoff: its scale is floored at 1e-3 of the largest
    rms = np.sqrt(np.mean(Y**2, axis=0))
    scale = np.maximum(rms, 1e-3 * float(np.max(rms)))
    rng = np.random.default_rng(seed)
    Ym = Y + noise * scale * rng.standard_normal(Y.shape)
    R = (max(noise, noise_floor) * scale) ** 2
    xs = np.sqrt(np.mean(X**2, axis=0))
    xs = np.maximum(xs, 1e-3 * float(np.max(xs)))  # typical magnitude of each state
    est_ = WindowEstimator(mats, C, window=window, R=R, P0=np.full(model.nx, 1e-2),
                           Pp=np.full(3, walk**2), p_bounds=(np.log(1e-2), np.log(1e2)),
                           x_scale=xs, max_iter=max_iter)
    est_.reset(x=np.zeros(model.nx), p=np.log(b0))
    est = np.zeros((K, 3))
    status, wall = [], np.zeros(K)
    t0 = time.perf_counter()
    for k in range(K):
        pk, st, wall[k] = est_.step(Ym[k], U[k - 1] if k else None)
        est[k] = np.exp(pk)
        status.append(st)
    log.info("online estimation: %d steps in %.1f s, %d not converged", K,
             time.perf_counter() - t0, sum(s != "ok" for s in status))
    return OnlineResult(t=t, truth=th, estimate=est, status=status, step_s=wall,
                        change_time=float(change_time), settle_after=float(after),
                        stats={"window": window, "walk": walk, "noise": noise, "dt": dt,
                               "noise_floor": noise_floor,
                               "sensors": np.atleast_1d(np.asarray(sensors, float)).tolist()})


def _betas(name: str, v: ArrayLike) -> NDArray[np.float64]:
    a = np.asarray(v, dtype=float).ravel()
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ConfigError(f"{name} must be 3 positive numbers {ESTIMATED}, got {v!r}")
    return a
