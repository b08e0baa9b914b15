"""L2 and H1 norms of eq 4.13 between fields on ``[0, 1]``.

Fields are given as callables ``x -> (value, derivative)``; all integrals use
composite Gauss-Legendre quadrature, fine enough (64 panels x 16 points) for
any basis up to 60 modes.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt.beam.quadrature import gauss_legendre
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.profiles.profile import Profile

__all__ = ["field_of", "h1_distance", "l2_distance", "shape_error"]

Field = Callable[[NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64]]]

_XQ, _WQ = gauss_legendre(panels=64, order=16)


def l2_distance(f: Field, g: Field) -> float:
    """``(int_0^1 (f - g)^2 dx)^(1/2)`` (eq 4.13a).

    Parameters
    ----------
    f, g : callable
        ``x -> (value, derivative)``.

    Returns
    -------
    float
        The L2 distance.
    """
    d = f(_XQ)[0] - g(_XQ)[0]
    return float(np.sqrt(_WQ @ d**2))


def h1_distance(f: Field, g: Field) -> float:
    """``(int_0^1 (f - g)^2 + (f' - g')^2 dx)^(1/2)`` (eq 4.13b).

    Parameters
    ----------
    f, g : callable
        ``x -> (value, derivative)``.

    Returns
    -------
    float
        The H1 distance.
    """
    fv, fd = f(_XQ)
    gv, gd = g(_XQ)
    return float(np.sqrt(_WQ @ ((fv - gv) ** 2 + (fd - gd) ** 2)))


def field_of(model: ShapeTrackingModel, q: ArrayLike, which: str = "w") -> Field:
    """The field ``w`` or ``psi`` of a model state as a callable.

    Parameters
    ----------
    model : ShapeTrackingModel
        The model.
    q : array_like
        Amplitudes ``(a, b, ...)`` at one time.
    which : {"w", "psi"}
        Which field.

    Returns
    -------
    callable
        ``x -> (value, derivative)``.
    """
    qa = np.asarray(q, dtype=float).ravel()
    if which not in ("w", "psi"):
        from mbopt.errors import ConfigError
        raise ConfigError(f"which must be 'w' or 'psi', got {which!r}")

    def fld(x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        w, wx, p, px = model.fields(qa, x)
        return (w, wx) if which == "w" else (p, px)

    return fld


def shape_error(model: ShapeTrackingModel, q: ArrayLike, profile: Profile,
                t: float = 0.0) -> float:
    """``||w - eta||_L2`` at one time: how well the body reproduces the substrate.

    Parameters
    ----------
    model : ShapeTrackingModel
        The model.
    q : array_like
        Amplitudes at time ``t``.
    profile : Profile
        The substrate.
    t : float
        Time at which the profile is evaluated.

    Returns
    -------
    float
        The L2 distance.
    """

    def eta(x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        e, ex, _ = profile.evaluate(x, t)
        return e, ex

    return l2_distance(field_of(model, q, "w"), eta)
