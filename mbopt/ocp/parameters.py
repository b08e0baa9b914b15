"""Parameters: fixed values of an optimal control problem, changeable between solves.

A parameter ``w`` enters the problem's functions like a design variable (through
their fourth input, after the design variables) but is not optimised: it is an
input of the NLP (``casadi.nlpsol``'s ``p``), so a sweep or a warm-started re-solve
with other values re-uses the built solver (:class:`mbopt.ocp.ipopt.OcpSolver`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt.errors import ConfigError
from mbopt.ocp.design import names_tuple, values_by_name

__all__ = ["Parameters"]


@dataclass(frozen=True)
class Parameters:
    """Named parameters with default values.

    Parameters
    ----------
    names : sequence of str
        One name per parameter.
    values : array_like or dict
        Default values (in order, or by name).

    Examples
    --------
    >>> w = Parameters(names=["a", "b"], values={"a": 1.0, "b": 2.0})
    >>> w.resolve({"b": 5.0}).tolist()
    [1.0, 5.0]
    """

    names: Sequence[str]
    values: Any

    def __post_init__(self) -> None:
        names = names_tuple("parameter", self.names)
        object.__setattr__(self, "names", names)
        if isinstance(self.values, dict) and set(self.values) != set(names):
            raise ConfigError(f"parameter values must give every parameter {list(names)}, "
                              f"got {sorted(self.values)}")
        object.__setattr__(self, "values",
                           values_by_name("parameter values", names, self.values,
                                          np.zeros(len(names))))

    @property
    def size(self) -> int:
        """Number of parameters."""
        return len(self.names)

    def resolve(self, values: Any = None) -> NDArray[np.float64]:
        """The parameter vector: the defaults overridden by ``values``.

        Parameters
        ----------
        values : dict or array_like, optional
            New values by name (others keep their default) or all in order.

        Returns
        -------
        ndarray
            One number per parameter.
        """
        return values_by_name("parameter values", tuple(self.names), values, self.values)

    def as_dict(self, values: Any) -> dict[str, float]:
        """Values keyed by name.

        Parameters
        ----------
        values : array_like
            One number per parameter, in order.

        Returns
        -------
        dict
            Name -> value.
        """
        v = np.asarray(values, dtype=float).ravel()
        return {k: float(x) for k, x in zip(self.names, v, strict=True)}
