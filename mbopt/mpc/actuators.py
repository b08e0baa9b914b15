"""Actuators of model A: point and distributed forces and torques on the beam.

An actuator adds a generalised force to the modal equations (eq 4.8): a point force
``u`` at ``x_j`` on the transverse equation adds ``u W_i(x_j)`` to deflection mode
``i``'s equation, a point torque adds ``u Psi_i(x_j)`` to rotation mode ``i``'s
equation, and a distributed pattern ``g(x)`` scaled by ``u`` adds ``u int W_i g``
(force) or ``u int Psi_i g`` (torque). :func:`generalized_forces` collects these
columns; the plant turns them into state-space input columns.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt._validate import choice, real
from mbopt.beam.quadrature import gauss_legendre
from mbopt.errors import ConfigError
from mbopt.profiles.profile import check_finite_on_unit_interval, parse_expression

if TYPE_CHECKING:  # pragma: no cover
    from mbopt.models.shape_tracking import ShapeTrackingModel

__all__ = ["ACTUATOR_KINDS", "Actuator", "generalized_forces", "rotation_index"]

Kind = Literal["force", "torque", "force_pattern", "torque_pattern"]
ACTUATOR_KINDS: tuple[str, ...] = ("force", "torque", "force_pattern", "torque_pattern")


@dataclass(frozen=True)
class Actuator:
    """One scalar input of model A.

    Parameters
    ----------
    kind : {"force", "torque", "force_pattern", "torque_pattern"}
        Point force on the transverse equation, point torque on the rotation
        equation, or a distributed force or torque with pattern ``g(x)``.
    position : float, optional
        ``x_j`` in ``[0, 1]`` of a point actuator.
    pattern : str, optional
        ``g(x)`` of a distributed actuator (an expression in ``x``).

    Examples
    --------
    >>> Actuator("force", position=0.5).kind
    'force'
    """

    kind: Kind
    position: float | None = None
    pattern: str | None = None

    def __post_init__(self) -> None:
        choice("kind", self.kind, ACTUATOR_KINDS)
        if self.kind in ("force", "torque"):
            if self.position is None:
                raise ConfigError(f"a point {self.kind} needs a position in [0, 1], got None")
            pos = real("position", self.position, minimum=0.0)
            if pos > 1.0:
                raise ConfigError(f"position must be in [0, 1], got {pos:g}")
            object.__setattr__(self, "position", pos)
        elif self.pattern is None:
            raise ConfigError(f"a {self.kind} needs a pattern g(x), got None")
        else:
            parse_expression(self.pattern, symbols={"x": ca.SX.sym("x")})

    @property
    def label(self) -> str:
        """Short name, for example ``force@0.5``."""
        if self.position is not None:
            return f"{self.kind}@{self.position:g}"
        return f"{self.kind}[{self.pattern}]"


def rotation_index(model: ShapeTrackingModel) -> NDArray[np.int_]:
    """Indices of the modes whose rotation fields form the rotation basis.

    Parameters
    ----------
    model : ShapeTrackingModel
        The model.

    Returns
    -------
    ndarray of int
        Every mode except the rigid translation (``Psi = 0``).
    """
    b = model.basis
    return np.array([i for i in range(b.size) if not (b.is_rigid[i] and b.symmetric[i])],
                    dtype=int)


def generalized_forces(model: ShapeTrackingModel, actuators: tuple[Actuator, ...], *,
                       panels: int = 64, order: int = 16) -> tuple[NDArray[np.float64],
                                                                   NDArray[np.float64]]:
    """Modal generalised forces of unit inputs.

    Parameters
    ----------
    model : ShapeTrackingModel
        The model.
    actuators : tuple of Actuator
        The inputs, in order.
    panels, order : int
        Gauss-Legendre quadrature of the distributed patterns.

    Returns
    -------
    Fw : ndarray, shape (nw, nu)
        Columns added to the deflection equations (right-hand side of eq 4.8a).
    Fpsi : ndarray, shape (npsi, nu)
        Columns added to the rotation equations (right-hand side of eq 4.8b).
    """
    if not actuators:
        raise ConfigError("at least one actuator is needed, got none")
    ip = rotation_index(model)
    xq, wq = gauss_legendre(panels=panels, order=order)
    stq = model.basis.state(xq)
    Fw = np.zeros((model.nw, len(actuators)))
    Fp = np.zeros((ip.size, len(actuators)))
    xs = ca.SX.sym("x")
    for j, act in enumerate(actuators):
        if act.position is not None:
            st = model.basis.state(np.array([act.position]))
            if act.kind == "force":
                Fw[:, j] = st[:, 0, 0]
            else:
                Fp[:, j] = st[ip, 0, 2]
            continue
        g = ca.Function("g", [xs], [parse_expression(str(act.pattern), symbols={"x": xs})])
        check_finite_on_unit_interval(g, f"actuator pattern {act.pattern!r}")
        gv = np.asarray(g.map(xq.size)(xq[None, :])).ravel()
        if act.kind == "force_pattern":
            Fw[:, j] = stq[:, :, 0] @ (wq * gv)
        else:
            Fp[:, j] = stq[ip, :, 2] @ (wq * gv)
    return Fw, Fp
