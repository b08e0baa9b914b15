"""Synthetic substrates and readings, for studies and tests of the reconstruction.

:func:`random_profile` draws smooth profiles from a family the reconstruction's basis
does not contain (a random sine-cosine series with a decaying spectrum), so a study on
them is not an inverse crime; :func:`static_readings` and :func:`moving_readings`
simulate the body on them with a model of its own (typically with more modes than the
one that reconstructs).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import count, nonnegative, positive
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.profiles.profile import Profile
from mbopt.sim.simulate import simulate

__all__ = ["moving_readings", "random_profile", "static_readings"]


def random_profile(seed: int, *, amplitude: float = 0.05, terms: int = 6,
                   decay: float = 2.0) -> Profile:
    """A seeded random smooth substrate ``eta(x)``.

    ``eta = amplitude * sum_k (a_k cos(k pi x) + b_k sin(k pi x)) / (1 + k)^decay``
    with standard normal ``a_k, b_k``, scaled so its RMS over ``[0, 1]`` is
    ``amplitude``.

    Parameters
    ----------
    seed : int
        Seed of the generator.
    amplitude : float
        RMS depth.
    terms : int
        Highest wavenumber.
    decay : float
        Spectral decay exponent.

    Returns
    -------
    Profile
        The profile.
    """
    rng = np.random.default_rng(count("seed", seed, minimum=0))
    amp = positive("amplitude", amplitude)
    kmax = count("terms", terms, minimum=1, maximum=30)
    dec = nonnegative("decay", decay)
    a, b = rng.standard_normal(kmax + 1), rng.standard_normal(kmax + 1)
    xq = np.linspace(0.0, 1.0, 2001)
    k = np.arange(kmax + 1)
    w = 1.0 / (1.0 + k) ** dec
    vals = (a * w) @ np.cos(np.pi * np.outer(k, xq)) + (b * w) @ np.sin(np.pi * np.outer(k, xq))
    scale = amp / float(np.sqrt(np.mean(vals**2)))
    x = Profile.x
    expr = ca.SX(0.0)
    for i in range(kmax + 1):
        expr += scale * w[i] * (a[i] * ca.cos(i * np.pi * x) + b[i] * ca.sin(i * np.pi * x))
    return Profile(expr, name=f"random{seed}")


def static_readings(model: ShapeTrackingModel, gains: ArrayLike, profile: Profile,
                    sensors: ArrayLike, *, noise: float, repeats: int = 1,
                    seed: int = 0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Equilibrium readings of ``w`` and ``psi`` with Gaussian noise.

    Parameters
    ----------
    model : ShapeTrackingModel
        The simulated body.
    gains : array_like, shape (5,)
        Its gains.
    profile : Profile
        The substrate (static).
    sensors : array_like
        Sensor positions.
    noise : float
        Standard deviation of one reading (both channels).
    repeats : int
        Repeated readings.
    seed : int
        Noise seed.

    Returns
    -------
    w, psi : ndarray, shape (repeats, ns)
        Readings.
    """
    xs = np.atleast_1d(np.asarray(sensors, dtype=float))
    q = model.steady_state(gains, model.loads(profile, [0.0])[0])
    w, _, p, _ = model.fields(q, xs)
    rng = np.random.default_rng(seed)
    r = count("repeats", repeats)
    sd = nonnegative("noise", noise)
    return (w + sd * rng.standard_normal((r, xs.size)),
            p + sd * rng.standard_normal((r, xs.size)))


def moving_readings(model: ShapeTrackingModel, gains: ArrayLike, profile: Profile,
                    sensors: ArrayLike, t: ArrayLike, *, noise: float,
                    seed: int = 0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Readings of a body that starts at rest on ``eta(x, t0)`` and tracks a moving profile.

    Parameters
    ----------
    model : ShapeTrackingModel
        The simulated body.
    gains : array_like, shape (5,)
        Its gains.
    profile : Profile
        The substrate ``eta(x, t)``.
    sensors : array_like
        Sensor positions.
    t : array_like
        Sample times.
    noise : float
        Standard deviation of one reading.
    seed : int
        Noise seed.

    Returns
    -------
    w, psi : ndarray, shape (len(t), ns)
        Readings.
    """
    ts = np.asarray(t, dtype=float).ravel()
    xs = np.atleast_1d(np.asarray(sensors, dtype=float))
    q0 = model.steady_state(gains, model.loads(profile, [ts[0]])[0])
    x0 = np.concatenate([q0, np.zeros_like(q0)])
    sim = simulate(model, profile, ts, p=gains, x0=x0, method="cvodes")
    w, _, p, _ = model.fields(sim.x[:, :model.nq], xs)
    rng = np.random.default_rng(seed)
    sd = nonnegative("noise", noise)
    return w + sd * rng.standard_normal(w.shape), p + sd * rng.standard_normal(p.shape)
