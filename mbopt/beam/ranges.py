"""The accepted ranges of the beam's nondimensional groups ``alpha1``, ``alpha2``,
``alpha3`` and of their product, and the check that names them.
"""

from __future__ import annotations

import math

from mbopt._validate import real
from mbopt.errors import ConfigError

__all__ = ["ALPHA1_RANGE", "ALPHA2_RANGE", "ALPHA3_RANGE", "ALPHA123_MAX", "format_bound",
           "in_range"]

#: Accepted ``alpha1 = kG/E``: from strongly orthotropic fibre composites
#: (E/G ~ 100-1000) to auxetic foams (Poisson ratio near -1, G/E up to ~5, k <= 1).
ALPHA1_RANGE: tuple[float, float] = (1e-3, 1e1)
#: Accepted ``alpha2 = A l^2/I = (l/r)^2``: from a stubby body (slenderness l/r ~ 3,
#: a rectangle with l/h ~ 1) to a filament with l/r ~ 3e4 (Euler-Bernoulli limit).
ALPHA2_RANGE: tuple[float, float] = (1e1, 1e9)
#: Accepted ``alpha3 = kappa l^2/(kGA)``: 0 (free beam) up to 1e4 times the stiffest
#: legs of the thesis (alpha3 = 100 in chapter 4).
ALPHA3_RANGE: tuple[float, float] = (0.0, 1e6)
#: Accepted ``alpha1 alpha2 alpha3 = kappa l^4/(EI)``, the springs' stiffness over the
#: body's bending stiffness (1e4 in chapter 4).  Beyond ~1e7 the springs' length scale
#: ``l (EI/(kappa l^4))^(1/4)`` drops below l/56: the ends decouple, modes localised at
#: the free ends appear, and the thesis's ``W(1/2) = 1`` normalisation breaks down.
ALPHA123_MAX: float = 1e7

def format_bound(v: float) -> str:
    """A range's end as written in messages (``1e-3``, ``10``, ``1e9``).

    Parameters
    ----------
    v : float
        The end (>= 0).

    Returns
    -------
    str
        A power of ten as ``1eN`` when ``|N| > 2``, else ``%g``.
    """
    if v == 0.0:
        return "0"
    e = round(math.log10(v))
    return f"1e{e}" if abs(v - 10.0**e) <= 1e-12 * v and abs(e) > 2 else f"{v:g}"


def in_range(name: str, value: object, bounds: tuple[float, float], *,
              zero_ok: bool) -> float:
    """``value`` as a float in ``bounds``, else :class:`ConfigError` naming both.

    Parameters
    ----------
    name : str
        Parameter name used in the message.
    value : object
        The candidate value.
    bounds : tuple of float
        The accepted range, inclusive.
    zero_ok : bool
        Whether 0 is accepted (else the value must be > 0).

    Returns
    -------
    float
        The validated value.
    """
    v = real(name, value)
    lo, hi = bounds
    rng = f"[{format_bound(lo)}, {format_bound(hi)}]"
    if not zero_ok and not v > 0.0:
        raise ConfigError(f"{name} must be > 0 (accepted range {rng}), got {v:g}")
    if zero_ok and v < 0.0:
        raise ConfigError(f"{name} must be >= 0 (accepted range {rng}), got {v:g}")
    if not lo <= v <= hi:
        raise ConfigError(f"{name} must be in {rng}, got {v:g}")
    return v
