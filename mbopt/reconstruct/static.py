"""Static reconstruction: the substrate ``eta(x)`` from the body's equilibrium shape.

At equilibrium model A satisfies ``0 = A x + B u(eta)`` with ``u`` the profile's
projection on the modes, linear in ``eta``; with ``eta = sum_j c_j P_j`` the mode
amplitudes are ``q = S U c`` (``S`` the static gain of the closed loop, ``U`` the
projections of the basis functions, computed by :meth:`ShapeTrackingModel.loads`) and
the sensors read ``y = H q`` (``w`` and ``psi`` at the sensor positions,
:meth:`ShapeTrackingModel.fields`). The data therefore carry at most ``rank(H S U)``
numbers about the profile, fewer than the model's mode amplitudes; the smoothness
prior decides the rest and the band says how much it decides.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import nonnegative, positive, real
from mbopt.errors import ConfigError
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.reconstruct.basis import ProfileBasis
from mbopt.reconstruct.problem import Reconstruction, band_halfwidth, inflation, solve_gaussian

__all__ = ["Prior", "forward_map", "reconstruct_static", "sensor_matrix"]


@dataclass(frozen=True)
class Prior:
    """Gaussian smoothness prior on the profile.

    Its precision is ``(R0 + length^4 R2) / scale^2``: ``scale`` is the expected RMS
    depth of the profile, ``length`` the length over which it is expected to bend.

    Parameters
    ----------
    scale : float
        Prior RMS amplitude (body lengths, > 0).
    length : float
        Smoothness length (body lengths, >= 0).
    """

    scale: float = 0.1
    length: float = 0.2

    def __post_init__(self) -> None:
        object.__setattr__(self, "scale", positive("prior.scale", self.scale))
        object.__setattr__(self, "length", nonnegative("prior.length", self.length))

    def precision(self, basis: ProfileBasis) -> NDArray[np.float64]:
        """Prior precision of the coefficients.

        Parameters
        ----------
        basis : ProfileBasis
            The basis.

        Returns
        -------
        ndarray, shape (terms, terms)
            ``(R0 + length^4 R2) / scale^2``.
        """
        R = basis.gram() + self.length**4 * basis.gram(derivative=2)
        return np.asarray(R / self.scale**2)


def sensor_matrix(model: ShapeTrackingModel, sensors: ArrayLike, *,
                  psi: bool = True) -> NDArray[np.float64]:
    """``H`` with ``y = H q``: ``w`` (then ``psi``) at each sensor.

    Parameters
    ----------
    model : ShapeTrackingModel
        Model A.
    sensors : array_like
        Sensor positions in ``[0, 1]``.
    psi : bool
        Also the rotations.

    Returns
    -------
    ndarray, shape (ns or 2 ns, nq)
        Rows for ``w(x_1..x_ns)`` then ``psi(x_1..x_ns)``.
    """
    xs = np.atleast_1d(np.asarray(sensors, dtype=float))
    if xs.size == 0 or np.any((xs < 0) | (xs > 1)) or not np.all(np.isfinite(xs)):
        raise ConfigError(f"sensor positions must be in [0, 1], got {xs.tolist()}")
    w, _, p, _ = model.fields(np.eye(model.nq), xs)  # rows: unit amplitudes; columns: sensors
    return np.asarray(np.vstack([w.T, p.T]) if psi else w.T)


def forward_map(model: ShapeTrackingModel, gains: ArrayLike, basis: ProfileBasis,
                sensors: ArrayLike, *, psi: bool = True) -> NDArray[np.float64]:
    """The static forward map ``G = H S U`` from profile coefficients to sensor readings.

    Parameters
    ----------
    model : ShapeTrackingModel
        Model A.
    gains : array_like, shape (5,)
        ``(alpha3, alpha4, alpha_w, alpha_psi, omega_star)``; must be stable.
    basis : ProfileBasis
        Profile basis.
    sensors : array_like
        Sensor positions.
    psi : bool
        Rotations measured too.

    Returns
    -------
    ndarray, shape (ny, terms)
        ``G``.
    """
    U = load_matrix(model, basis)
    S = np.column_stack([model.steady_state(gains, U[:, j]) for j in range(basis.terms)])
    return np.asarray(sensor_matrix(model, sensors, psi=psi) @ S)


def load_matrix(model: ShapeTrackingModel, basis: ProfileBasis) -> NDArray[np.float64]:
    """Projections ``U[:, j] = u(P_j)`` of the basis functions on the modes.

    Parameters
    ----------
    model : ShapeTrackingModel
        Model A.
    basis : ProfileBasis
        Profile basis.

    Returns
    -------
    ndarray, shape (nq, terms)
        Model A's load vector of each basis function.
    """
    return np.column_stack([model.loads(pr, [0.0])[0] for pr in basis.profiles()])


def reconstruct_static(model: ShapeTrackingModel, gains: ArrayLike, *, sensors: ArrayLike,
                       w: ArrayLike, psi: ArrayLike | None = None, noise_w: float,
                       noise_psi: float | None = None, basis: ProfileBasis | None = None,
                       prior: Prior | None = None, bounds: tuple[float | None, float | None]
                       = (None, None), level: float = 0.95,
                       grid: int = 101, verify: bool = True,
                       inflate: bool = True) -> Reconstruction:
    """Estimate a static profile from equilibrium readings at sensors.

    Parameters
    ----------
    model : ShapeTrackingModel
        Model A (with ``rigid=True`` the body can also translate and tilt, so the
        profile's mean and slope become observable).
    gains : array_like, shape (5,)
        Leg stiffness and damping (stable).
    sensors : array_like, shape (ns,)
        Sensor positions.
    w : array_like, shape (r, ns) or (ns,)
        Deflection readings (``r`` repeated readings of the same equilibrium).
    psi : array_like, optional
        Rotation readings, same shape as ``w``.
    noise_w, noise_psi : float
        Standard deviations of one reading.
    basis : ProfileBasis, optional
        Default: 8 shifted Legendre polynomials.
    prior : Prior, optional
        Smoothness prior (default ``Prior()``).
    bounds : (float or None, float or None)
        Bounds on ``eta`` at the report grid (for example a substrate known to lie
        below the body's rest line).
    level : float
        Credible level of the band.
    grid : int
        Points of the report grid on ``[0, 1]``.
    verify : bool
        Also solve the unbounded problem with cvxpy and report the gap to the closed
        form (cheap for a static profile).
    inflate : bool
        Widen the band by the residual RMS when it exceeds 1 (the data disagree with
        the model or the stated noise more than the noise explains: model error).

    Returns
    -------
    Reconstruction
        Estimate, band and diagnostics.
    """
    t0 = time.perf_counter()
    basis = basis or ProfileBasis()
    prior = prior or Prior()
    level = check_level(level)
    xs = np.atleast_1d(np.asarray(sensors, dtype=float))
    W = np.atleast_2d(np.asarray(w, dtype=float))
    if W.shape[1] != xs.size:
        raise ConfigError(f"w must have one column per sensor ({xs.size}), got shape "
                          f"{W.shape}")
    sw = positive("noise_w", noise_w)
    blocks, sd = [W], [np.full(W.shape, sw)]
    if psi is not None:
        Ps = np.atleast_2d(np.asarray(psi, dtype=float))
        if Ps.shape != W.shape:
            raise ConfigError(f"psi must have the shape of w {W.shape}, got {Ps.shape}")
        if noise_psi is None:
            raise ConfigError("noise_psi is required when rotations are given")
        blocks.append(Ps)
        sd.append(np.full(Ps.shape, positive("noise_psi", noise_psi)))
    Y = np.hstack(blocks)  # (r, ny)
    S = np.hstack(sd)
    if not np.all(np.isfinite(Y)):
        raise ConfigError("readings must be finite")
    G1 = forward_map(model, gains, basis, xs, psi=psi is not None)
    r = Y.shape[0]
    G = np.vstack([G1] * r)
    xg = np.linspace(0.0, 1.0, count_grid(grid))
    V = basis.values(xg)
    lo, hi = bounds
    c, cov, status, gap, rank = solve_gaussian(
        G, Y.ravel(), S.ravel(), prior.precision(basis),
        bounds_matrix=V if (lo is not None or hi is not None) else None, lower=lo, upper=hi,
        verify=verify)
    res = (Y.ravel() - G @ c) / S.ravel()
    rms = float(np.sqrt(np.mean(res**2)))
    return Reconstruction(
        x=xg, t=np.array([np.nan]), eta=(V @ c)[None, :],
        band=inflation(rms, inflate) * band_halfwidth(V, cov, level)[None, :],
        coefficients=c[None, :], level=level,
        residual_rms=rms, observable_rank=rank, status=status,
        closed_form_gap=gap,
        stats={"mode": "static", "sensors": xs.tolist(), "readings": int(Y.size),
               "terms": basis.terms, "wall_s": time.perf_counter() - t0})


def check_level(level: float) -> float:
    """Validate a credible level.

    Parameters
    ----------
    level : float
        Two-sided level.

    Returns
    -------
    float
        ``level`` if ``0.5 <= level < 1``.
    """
    v = real("level", level, minimum=0.5)
    if not v < 1.0:
        raise ConfigError(f"level must be in [0.5, 1), got {v:g}")
    return v


def count_grid(grid: int) -> int:
    """Validate the report grid size.

    Parameters
    ----------
    grid : int
        Number of points.

    Returns
    -------
    int
        ``grid`` if ``3 <= grid <= 10001``.
    """
    from mbopt._validate import count

    return count("grid", grid, minimum=3, maximum=10001)
