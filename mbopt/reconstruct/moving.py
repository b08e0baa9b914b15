"""Moving reconstruction: a substrate ``eta(x, t)`` that changes while the body tracks it.

The profile's coefficients ``c_k`` at the sample times are interpolated linearly in
time (first-order hold), so the state maps exactly,
``x_{k+1} = Phi x_k + G0 B U c_k + G1 B U c_{k+1}`` (:func:`mbopt.numerics.lti.foh_step`),
and every reading is linear in ``(c_0 .. c_{K-1})``. The body starts at rest on the
equilibrium of ``c_0`` (``initial = "equilibrium"``) or at rest flat
(``initial = "rest"``). The prior is the static one at every sample plus a penalty on
the rate of change, ``time_scale^2 |c_{k+1} - c_k|_{R0}^2 / (dt^2 scale^2)``.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import choice, nonnegative, positive
from mbopt.errors import ConfigError
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.numerics.lti import foh_step
from mbopt.reconstruct.basis import ProfileBasis
from mbopt.reconstruct.problem import Reconstruction, band_halfwidth, inflation, solve_gaussian
from mbopt.reconstruct.static import Prior, check_level, count_grid, load_matrix, sensor_matrix

__all__ = ["MAX_UNKNOWNS", "moving_forward_map", "reconstruct_moving"]

#: Largest number of unknown coefficients (samples x terms) of one moving problem.
MAX_UNKNOWNS = 4000


def moving_forward_map(model: ShapeTrackingModel, gains: ArrayLike, basis: ProfileBasis,
                       sensors: ArrayLike, *, samples: int, dt: float, psi: bool = True,
                       initial: str = "equilibrium") -> NDArray[np.float64]:
    """Readings at ``samples`` equally spaced times as a linear map of the coefficients.

    Parameters
    ----------
    model : ShapeTrackingModel
        Model A.
    gains : array_like, shape (5,)
        Gains (stable).
    basis : ProfileBasis
        Profile basis.
    sensors : array_like
        Sensor positions.
    samples : int
        Number of sample times ``t_0 .. t_{K-1}``.
    dt : float
        Sample spacing.
    psi : bool
        Rotations measured too.
    initial : {"equilibrium", "rest"}
        Initial state.

    Returns
    -------
    ndarray, shape (samples * ny, samples * terms)
        Row block ``k`` holds the readings at ``t_k``; column block ``j`` the
        coefficients at ``t_j``.
    """
    choice("initial", initial, ("equilibrium", "rest"))
    A, B = model.state_space(gains)
    U = load_matrix(model, basis)
    H = sensor_matrix(model, sensors, psi=psi)
    nq, nx, m = model.nq, A.shape[0], basis.terms
    Phi, G0, G1 = foh_step(A, B, dt)
    G0u, G1u = G0 @ U, G1 @ U
    ny = H.shape[0]
    n_unk = samples * m
    X = np.zeros((nx, n_unk))
    if initial == "equilibrium":
        X[:, :m] = np.linalg.solve(A, -B @ U)
    out = np.zeros((samples * ny, n_unk))
    for k in range(samples):
        out[k * ny:(k + 1) * ny] = H @ X[:nq]
        if k + 1 < samples:
            X = Phi @ X
            X[:, k * m:(k + 1) * m] += G0u
            X[:, (k + 1) * m:(k + 2) * m] += G1u
    return out


def reconstruct_moving(model: ShapeTrackingModel, gains: ArrayLike, *, sensors: ArrayLike,
                       t: ArrayLike, w: ArrayLike, psi: ArrayLike | None = None,
                       noise_w: float, noise_psi: float | None = None,
                       basis: ProfileBasis | None = None, prior: Prior | None = None,
                       time_scale: float = 1.0, initial: str = "equilibrium",
                       bounds: tuple[float | None, float | None] = (None, None),
                       level: float = 0.95, grid: int = 51,
                       verify: bool = False, inflate: bool = True) -> Reconstruction:
    """Estimate a moving profile from time series of readings at sensors.

    Parameters
    ----------
    model : ShapeTrackingModel
        Model A.
    gains : array_like, shape (5,)
        Gains (stable).
    sensors : array_like, shape (ns,)
        Sensor positions.
    t : array_like, shape (K,)
        Equally spaced sample times starting where the body is at ``initial``.
    w : array_like, shape (K, ns)
        Deflections.
    psi : array_like, shape (K, ns), optional
        Rotations.
    noise_w, noise_psi : float
        Reading standard deviations.
    basis : ProfileBasis, optional
        Spatial basis (default 8 terms).
    prior : Prior, optional
        Spatial prior at each sample.
    time_scale : float
        Time over which the profile is expected to change (>= 0; 0 drops the
        temporal penalty).
    initial : {"equilibrium", "rest"}
        Initial state.
    bounds : (float or None, float or None)
        Bounds on ``eta`` on the report grid at every sample.
    level : float
        Credible level of the band.
    grid : int
        Points of the report grid.
    verify : bool
        Without bounds, also solve with cvxpy (slow for long records: the dense
        problem is canonicalised) and report the gap to the closed form.
    inflate : bool
        Widen the band by the residual RMS when it exceeds 1.

    Returns
    -------
    Reconstruction
        ``eta`` and ``band`` of shape ``(K, grid)``.
    """
    t0 = time.perf_counter()
    basis = basis or ProfileBasis()
    prior = prior or Prior()
    level = check_level(level)
    ts = np.asarray(t, dtype=float).ravel()
    if ts.size < 2 or not np.all(np.isfinite(ts)):
        raise ConfigError(f"need at least 2 finite sample times, got {ts.size}")
    d = np.diff(ts)
    dt = float(d.mean())
    if dt <= 0 or np.max(np.abs(d - dt)) > 1e-6 * max(dt, 1.0):
        raise ConfigError(f"sample times must be equally spaced and increasing (spacing "
                          f"from {d.min():g} to {d.max():g})")
    xs = np.atleast_1d(np.asarray(sensors, dtype=float))
    K, m = ts.size, basis.terms
    if K * m > MAX_UNKNOWNS:
        raise ConfigError(f"samples x terms must be <= {MAX_UNKNOWNS}, got {K} x {m}; "
                          f"subsample the data or use fewer terms")
    W = np.asarray(w, dtype=float)
    if W.shape != (K, xs.size):
        raise ConfigError(f"w must have shape (samples, sensors) = {(K, xs.size)}, got "
                          f"{W.shape}")
    Ys, Ss = [W], [np.full(W.shape, positive("noise_w", noise_w))]
    if psi is not None:
        Pm = np.asarray(psi, dtype=float)
        if Pm.shape != W.shape:
            raise ConfigError(f"psi must have the shape of w {W.shape}, got {Pm.shape}")
        if noise_psi is None:
            raise ConfigError("noise_psi is required when rotations are given")
        Ys.append(Pm)
        Ss.append(np.full(Pm.shape, positive("noise_psi", noise_psi)))
    Y, S = np.hstack(Ys).ravel(), np.hstack(Ss).ravel()
    if not np.all(np.isfinite(Y)):
        raise ConfigError("readings must be finite")
    G = moving_forward_map(model, gains, basis, xs, samples=K, dt=dt,
                           psi=psi is not None, initial=initial)
    P1 = prior.precision(basis)
    P = np.asarray(np.kron(np.eye(K), P1), dtype=np.float64)
    ts_ = nonnegative("time_scale", time_scale)
    if ts_ > 0:
        D = np.kron(np.diff(np.eye(K), axis=0), np.eye(m))  # c_{k+1} - c_k
        R0 = basis.gram() / prior.scale**2  # rate of change measured in the L2 norm
        P = P + (ts_ / dt) ** 2 * D.T @ np.kron(np.eye(K - 1), R0) @ D
    xg = np.linspace(0.0, 1.0, count_grid(grid))
    V = basis.values(xg)
    lo, hi = bounds
    Vb = (np.asarray(np.kron(np.eye(K), V), dtype=np.float64)
          if (lo is not None or hi is not None) else None)
    c, cov, status, gap, rank = solve_gaussian(G, Y, S, P, bounds_matrix=Vb, lower=lo,
                                               upper=hi, verify=verify)
    res = (Y - G @ c) / S
    rms = float(np.sqrt(np.mean(res**2)))
    C = c.reshape(K, m)
    band = inflation(rms, inflate) * np.stack(
        [band_halfwidth(V, cov[k * m:(k + 1) * m, k * m:(k + 1) * m], level)
         for k in range(K)])
    return Reconstruction(
        x=xg, t=ts, eta=C @ V.T, band=band, coefficients=C, level=level,
        residual_rms=rms, observable_rank=rank, status=status,
        closed_form_gap=gap,
        stats={"mode": "moving", "sensors": xs.tolist(), "readings": int(Y.size),
               "terms": m, "samples": K, "wall_s": time.perf_counter() - t0})
