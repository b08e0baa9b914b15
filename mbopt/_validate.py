"""Small validation helpers shared by the frozen dataclasses (internal)."""

from __future__ import annotations

import math
from numbers import Real
from typing import Any

from mbopt.errors import ConfigError


def real(name: str, value: object, *, minimum: float | None = None,
         strict: bool = False) -> float:
    """Return ``value`` as a finite float, or raise :class:`ConfigError`.

    Parameters
    ----------
    name : str
        Parameter name used in the message.
    value : object
        The candidate value.
    minimum : float, optional
        Lower bound; inclusive unless ``strict``.
    strict : bool
        Whether the bound is strict.

    Returns
    -------
    float
        The validated value.
    """
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ConfigError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(f"{name} must be finite, got {v}")
    if minimum is not None:
        if strict and not v > minimum:
            raise ConfigError(f"{name} must be > {minimum}, got {v}")
        if not strict and v < minimum:
            raise ConfigError(f"{name} must be >= {minimum}, got {v}")
    return v


def positive(name: str, value: object) -> float:
    """Return ``value`` as a finite float > 0, or raise :class:`ConfigError`.

    Parameters
    ----------
    name : str
        Parameter name used in the message.
    value : object
        The candidate value.

    Returns
    -------
    float
        The validated value.
    """
    return real(name, value, minimum=0.0, strict=True)


def nonnegative(name: str, value: object) -> float:
    """Return ``value`` as a finite float >= 0, or raise :class:`ConfigError`.

    Parameters
    ----------
    name : str
        Parameter name used in the message.
    value : object
        The candidate value.

    Returns
    -------
    float
        The validated value.
    """
    return real(name, value, minimum=0.0)


def count(name: str, value: object, *, minimum: int = 1, maximum: int | None = None) -> int:
    """Return ``value`` as an int in ``[minimum, maximum]``, or raise :class:`ConfigError`.

    Parameters
    ----------
    name : str
        Parameter name used in the message.
    value : object
        The candidate value.
    minimum, maximum : int
        Inclusive bounds.

    Returns
    -------
    int
        The validated value.
    """
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{name} must be an integer, got {value!r}")
    if value < minimum or (maximum is not None and value > maximum):
        rng = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
        raise ConfigError(f"{name} must be {rng}, got {value}")
    return int(value)


def choice(name: str, value: object, options: tuple[str, ...]) -> str:
    """Return ``value`` if it is one of ``options``, or raise :class:`ConfigError`.

    Parameters
    ----------
    name : str
        Parameter name used in the message.
    value : object
        The candidate value.
    options : tuple of str
        Allowed values.

    Returns
    -------
    str
        The validated value.
    """
    if value not in options:
        raise ConfigError(f"{name} must be one of {', '.join(map(repr, options))}, got {value!r}")
    return str(value)


def float_array(name: str, value: object) -> Any:
    """Return ``value`` as a float ndarray, or raise :class:`ConfigError` if it is not numeric.

    Parameters
    ----------
    name : str
        Parameter name used in the message.
    value : object
        Number, sequence or array.

    Returns
    -------
    numpy.ndarray
        A new float array (the caller's data is not aliased).
    """
    import numpy as np

    try:
        return np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be numeric, got {value!r}") from None


def bound_vector(name: str, value: object, size: int, fill: float) -> Any:
    """Return a bound as ``size`` floats: ``fill`` when absent, a scalar broadcast.

    Parameters
    ----------
    name : str
        Parameter name used in the message.
    value : object
        None, one number (the same bound for every entry) or ``size`` numbers;
        infinities are allowed, NaN is not.
    size : int
        The number of entries.
    fill : float
        The bound when ``value`` is None.

    Returns
    -------
    numpy.ndarray
        A new float array of shape ``(size,)``.
    """
    import numpy as np

    if value is None:
        return np.full(size, fill)
    a = float_array(name, value).ravel()
    if a.size == 1:
        a = np.full(size, float(a[0]))
    if a.shape != (size,) or np.any(np.isnan(a)):
        raise ConfigError(f"{name} must be {size} numbers, got {np.asarray(value).tolist()}")
    return a
