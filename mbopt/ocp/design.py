"""Design variables: constant-in-time decision variables of an optimal control problem.

A design variable ``p`` is one number for the whole horizon (a stiffness, a mass, a
gain) that the solver chooses together with the controls, as rockit's ``variable()``
or acados's global parameters. It has bounds, an initial guess and a cost of its
own, ``J_p(p)``, added once to the objective::

    minimise   J_p(p) + int l(x, u, t, p) dt,   p_lo <= p <= p_hi.

The problem's functions see ``p`` through a fourth input (see
:class:`mbopt.ocp.problem.OptimalControlProblem`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import bound_vector, float_array
from mbopt.errors import ConfigError

__all__ = ["DesignVariables", "names_tuple", "values_by_name"]


def names_tuple(kind: str, names: Sequence[str]) -> tuple[str, ...]:
    """Validated, distinct, non-empty names.

    Parameters
    ----------
    kind : str
        What is named (for the message).
    names : sequence of str
        The names.

    Returns
    -------
    tuple of str
        The names.
    """
    if isinstance(names, str):
        names = [names]
    out = tuple(names)
    if not out or not all(isinstance(n, str) and n for n in out) or \
            len(set(out)) != len(out):
        raise ConfigError(f"{kind} names must be one or more distinct non-empty strings, got "
                          f"{list(out)}")
    return out


def values_by_name(kind: str, names: tuple[str, ...], value: Any,
                   default: NDArray[np.float64]) -> NDArray[np.float64]:
    """Values in declaration order, from a mapping name -> value or a sequence.

    Parameters
    ----------
    kind : str
        What the values are (for the message).
    names : tuple of str
        Declared names.
    value : mapping, array_like or None
        Values by name (missing ones keep ``default``) or in order; ``None`` gives
        ``default``.
    default : ndarray
        Values of the names not given.

    Returns
    -------
    ndarray
        One finite number per name.
    """
    out = np.array(default, dtype=float)
    if value is None:
        return out
    if isinstance(value, dict):
        unknown = sorted(set(value) - set(names))
        if unknown:
            raise ConfigError(f"unknown {kind} {unknown}; declared: {list(names)}")
        for k, v in value.items():
            out[names.index(k)] = float(v)
    else:
        a = float_array(kind, value).ravel()
        if a.shape != (len(names),):
            raise ConfigError(f"{kind} must be {len(names)} numbers, got {a.tolist()}")
        out = a.copy()
    if not np.all(np.isfinite(out)):
        raise ConfigError(f"{kind} must be finite, got {out.tolist()}")
    return out


@dataclass(frozen=True)
class DesignVariables:
    """Constant-in-time decision variables with bounds, a guess and a cost.

    Parameters
    ----------
    names : sequence of str
        One name per variable; :attr:`mbopt.ocp.result.OcpResult.design` is keyed by
        them.
    lower, upper : array_like, optional
        Bounds (default unbounded; one number applies to all).
    guess : array_like, optional
        Initial guess (default: the midpoint of finite bounds, else the finite bound,
        else 0), clipped to the bounds.
    cost : casadi.Function, optional
        ``p -> J_p`` (scalar), or ``(p, w) -> J_p`` with the problem's parameters
        ``w``: added once to the objective (default none).

    Examples
    --------
    >>> d = DesignVariables(names=["k"], lower=[0.5], upper=[4.0])
    >>> d.size, d.guess.tolist()
    (1, [2.25])
    """

    names: Sequence[str]
    lower: Any = None
    upper: Any = None
    guess: Any = None
    cost: ca.Function | None = None

    def __post_init__(self) -> None:
        names = names_tuple("design variable", self.names)
        object.__setattr__(self, "names", names)
        n = len(names)
        lo = bound_vector("design lower", self.lower, n, -np.inf)
        hi = bound_vector("design upper", self.upper, n, np.inf)
        if np.any(lo > hi):
            raise ConfigError(f"design lower must not exceed upper: {lo.tolist()} > "
                              f"{hi.tolist()}")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        flo, fhi = np.isfinite(lo), np.isfinite(hi)
        mid = np.where(flo & fhi, 0.5 * (np.where(flo, lo, 0.0) + np.where(fhi, hi, 0.0)),
                       np.where(flo, lo, np.where(fhi, hi, 0.0)))
        g = values_by_name("design guess", names, self.guess, mid)
        object.__setattr__(self, "guess", np.clip(g, lo, hi))
        c = self.cost
        if c is not None:
            if not isinstance(c, ca.Function) or c.n_in() not in (1, 2) or c.n_out() != 1:
                raise ConfigError("design cost must be a casadi.Function p -> J or "
                                  "(p, w) -> J")
            if c.size_in(0) != (n, 1) or c.size_out(0) != (1, 1):
                raise ConfigError(f"design cost must map a {n}x1 design to a scalar, got "
                                  f"{c.size_in(0)} -> {c.size_out(0)}")

    @property
    def size(self) -> int:
        """Number of design variables."""
        return len(self.names)

    def cost_expr(self, p: ca.MX, w: ca.MX) -> ca.MX:
        """The design cost at symbolic ``p`` and parameters ``w`` (0 without a cost).

        Parameters
        ----------
        p : casadi.MX
            Design vector.
        w : casadi.MX
            Parameter vector (used if the cost takes two inputs).

        Returns
        -------
        casadi.MX
            Scalar cost.
        """
        if self.cost is None:
            return ca.MX(0)
        if self.cost.n_in() == 2:
            return self.cost(p, w)
        return self.cost(p)

    def as_dict(self, values: ArrayLike) -> dict[str, float]:
        """Values keyed by name.

        Parameters
        ----------
        values : array_like
            One number per variable, in order.

        Returns
        -------
        dict
            Name -> value.
        """
        v = np.asarray(values, dtype=float).ravel()
        return {k: float(x) for k, x in zip(self.names, v, strict=True)}
