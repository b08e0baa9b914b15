"""The reference shape ``eta(x, t) = e(x) s(t)`` and its exosystem.

The MPC of model A tracks a substrate profile that separates into a shape ``e(x)``
(an expression in ``x``) and a temporal factor ``s(t)``: ``sin(omega t)`` or a
constant. The temporal factor is the first output of a linear exosystem
``sigma' = S sigma`` (an oscillator, or a constant), so the reference's load on the
beam is a linear function of ``sigma`` and an exact discretisation of the augmented
system integrates it exactly over each step; the controller's prediction model
contains the exosystem, which is its preview of the reference over the horizon.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import choice, nonnegative, real
from mbopt.profiles.profile import check_finite_on_unit_interval, parse_expression

__all__ = ["Reference"]

Temporal = Literal["sin", "constant"]


@dataclass(frozen=True)
class Reference:
    """Separable reference ``eta(x, t) = amplitude * e(x) * s(t)``.

    Parameters
    ----------
    shape : str
        ``e(x)``, an expression in ``x`` (default the valley ``x**2 - x``).
    amplitude : float
        Scale of the shape (0.1 in chapter 4).
    temporal : {"sin", "constant"}
        ``s(t) = sin(frequency t)`` or ``s = 1``.
    frequency : float
        ``omega`` of the sinusoid (0.5 in eq 4.14).

    Examples
    --------
    >>> r = Reference(amplitude=0.1, temporal="sin", frequency=0.5)
    >>> r.ns, float(r.factor(r.sigma0()))
    (2, 0.0)
    """

    shape: str = "x**2 - x"
    amplitude: float = 0.1
    temporal: Temporal = "sin"
    frequency: float = 0.5
    _fun: ca.Function = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", real("amplitude", self.amplitude))
        object.__setattr__(self, "frequency", nonnegative("frequency", self.frequency))
        choice("temporal", self.temporal, ("sin", "constant"))
        x = ca.SX.sym("x")
        e = parse_expression(self.shape, symbols={"x": x})
        ex = ca.jacobian(e, x)
        exx = ca.jacobian(ex, x)
        f = ca.Function("shape", [x], [e, ex, exx])
        object.__setattr__(self, "_fun", f)
        check_finite_on_unit_interval(f, f"reference.shape {self.shape!r}")

    @property
    def ns(self) -> int:
        """Size of the exosystem state ``sigma`` (2 for a sinusoid, 1 for a constant)."""
        return 2 if self.temporal == "sin" else 1

    def exosystem(self) -> NDArray[np.float64]:
        """``S`` of ``sigma' = S sigma``.

        Returns
        -------
        ndarray, shape (ns, ns)
            ``[[0, omega], [-omega, 0]]`` for ``sigma = (sin, cos)``, else ``[[0]]``.
        """
        if self.temporal == "sin":
            w = self.frequency
            return np.array([[0.0, w], [-w, 0.0]])
        return np.zeros((1, 1))

    def sigma0(self, t0: float = 0.0) -> NDArray[np.float64]:
        """Exosystem state at time ``t0``.

        Parameters
        ----------
        t0 : float
            Time.

        Returns
        -------
        ndarray, shape (ns,)
            ``(sin(omega t0), cos(omega t0))`` or ``(1,)``.
        """
        if self.temporal == "sin":
            w = self.frequency
            return np.array([np.sin(w * t0), np.cos(w * t0)])
        return np.ones(1)

    def factor(self, sigma: ArrayLike) -> float:
        """Temporal factor ``s`` from the exosystem state.

        Parameters
        ----------
        sigma : array_like, shape (ns,)
            Exosystem state.

        Returns
        -------
        float
            ``s(t)``.
        """
        return float(np.asarray(sigma, dtype=float).ravel()[0])

    def fields(self, x: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                              NDArray[np.float64]]:
        """``amplitude * (e, e_x, e_xx)`` at positions ``x``.

        Parameters
        ----------
        x : array_like
            Positions in ``[0, 1]``.

        Returns
        -------
        e, e_x, e_xx : ndarray
            The scaled shape and its first two derivatives.
        """
        xa = np.atleast_1d(np.asarray(x, dtype=float)).ravel()
        fm = self._fun.map(xa.size)
        e, ex, exx = (self.amplitude * np.asarray(v).ravel() for v in fm(xa[None, :]))
        return e, ex, exx
