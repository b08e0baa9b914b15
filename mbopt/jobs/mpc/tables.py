"""The tables of an MPC scenario (:mod:`mbopt.jobs.mpc.scenario`): the schema of the
file and one frozen dataclass per table, each validated against it in ``__post_init__``.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, fields
from typing import Any, Literal

import numpy as np

from mbopt.errors import ConfigError
from mbopt.estimation.output_feedback import ESTIMATORS
from mbopt.io.schema import Key, Schema, validate_value
from mbopt.models.schema import BEAM_SCHEMA, GAIN_SCHEMA
from mbopt.mpc.formulation import FORMULATIONS, all_solvers, check_qp

__all__ = ["CONTROLLERS", "SCHEMA", "TABLES", "Actuators", "Beam", "Constraints",
           "Controller", "Estimator", "Gains", "Mpc", "Plant", "Reference"]

#: Controller kinds of the ``[controller]`` table.
CONTROLLERS = ("linear", "nmpc", "rti")

#: The ``mbopt mpc`` scenario file.
SCHEMA: Schema = {
    "beam": {**BEAM_SCHEMA, "rigid": Key("bool", False, doc="add the rigid-body modes")},
    "gains": {**GAIN_SCHEMA, "alpha3": Key("float", 100.0, minimum=0.0, maximum=1e6),
              "alpha4": Key("float", 1.0, minimum=0.0, maximum=1e6)},
    "reference": {
        "shape": Key("str", "x**2 - x", max_length=2000, doc="e(x)"),
        "amplitude": Key("float", 0.1, minimum=-10.0, maximum=10.0),
        "temporal": Key("str", "sin", choices=("sin", "constant")),
        "frequency": Key("float", 0.5, minimum=0.0, maximum=1e3),
    },
    "actuators": {
        "forces": Key("floats", (0.0, 0.5, 1.0), minimum=0.0, maximum=1.0,
                        doc="point force positions"),
        "torques": Key("floats", (), minimum=0.0, maximum=1.0, doc="point torque positions"),
        "force_patterns": Key("strs", (), doc="distributed force patterns g(x)"),
        "torque_patterns": Key("strs", (), doc="distributed torque patterns g(x)"),
    },
    "mpc": {
        "dt": Key("float", 0.1, minimum=0.0, strict=True, maximum=100.0),
        "horizon": Key("int", 20, minimum=1, maximum=2000),
        "steps": Key("int", 200, minimum=1, maximum=1_000_000),
        "u_max": Key("floats", (0.02,), minimum=0.0, strict=True, scalar=True,
                     doc="input bound |u_j| <= u_max: one number for every input, or one "
                         "per actuator (forces, torques, force patterns, torque patterns, "
                         "in that order)"),
        "du_max": Key("float", 0.0, minimum=0.0, doc="input-rate bound per step (0: none)"),
        "input_weight": Key("float", 1e-3, minimum=0.0, strict=True),
        "terminal": Key("str", "stage", choices=("stage", "dare")),
        "formulation": Key("str", "auto", choices=FORMULATIONS,
                           doc="QP formulation (auto: the fastest measured for the problem)"),
        "solver": Key("str", "auto", choices=all_solvers(),
                      doc="QP solver of the formulation (auto: the fastest measured)"),
        "eps": Key("float", 1e-9, minimum=0.0, strict=True, maximum=1e-2),
    },
    "constraints": {
        "positions": Key("floats", (), minimum=0.0, maximum=1.0,
                           doc="points whose deflection is bounded"),
        "y_lower": Key("float", -1.0),
        "y_upper": Key("float", 1.0),
        "penalty": Key("float", 1000.0, minimum=0.0, strict=True, doc="l1 penalty rho"),
    },
    "plant": {
        "modes": Key("int", 0, minimum=0, maximum=60, doc="0: the model's"),
        "gain_scale": Key("float", 1.0, minimum=0.0, strict=True, maximum=100.0),
        "noise_std": Key("float", 0.0, minimum=0.0),
        "input_disturbance": Key("floats", (), minimum=-1e6, maximum=1e6),
        "delay": Key("int", 0, minimum=0, maximum=100),
        "seed": Key("int", 0, minimum=0),
    },
    "controller": {
        "kind": Key("str", "linear", choices=CONTROLLERS, doc="linear MPC, NMPC or RTI"),
        "qp": Key("str", "osqp", choices=("osqp", "qpoases", "qrqp"), doc="RTI QP solver"),
        "iterations": Key("int", 0, minimum=0, maximum=10_000,
                          doc="RTI SQP iterations per step (0: 1); NMPC Ipopt max_iter "
                              "(0: 200)"),
        "horizon": Key("int", 10, minimum=1, maximum=500),
        "h": Key("float", float(np.pi / 5), minimum=0.0, strict=True, maximum=100.0,
                 doc="interval length = sampling time"),
        "substeps": Key("int", 4, minimum=2, maximum=200, doc="even"),
        "alpha3_bounds": Key("floats", (1.0, 100.0), minimum=0.0, length=(2,)),
        "alpha4_bounds": Key("floats", (0.0, 50.0), minimum=0.0, length=(2,)),
        "alpha3_rate": Key("float", 100.0, minimum=0.0),
        "alpha4_rate": Key("float", 50.0, minimum=0.0),
        "weight_psi": Key("float", 1.0, minimum=0.0),
        "weight_u": Key("float", 1e-3, minimum=0.0),
        "weight_du": Key("float", 1e-2, minimum=0.0),
        "alpha_nominal": Key("floats", (10.0, 20.0), minimum=0.0, length=(2,)),
    },
    "estimator": {
        "kind": Key("str", "state", choices=ESTIMATORS,
                    doc="state feedback, Kalman filter or moving-horizon estimator"),
        "sensors": Key("floats", (0.1, 0.3, 0.5, 0.7, 0.9), minimum=0.0, maximum=1.0,
                       doc="positions measuring w and psi"),
        "noise_std": Key("float", 1e-4, minimum=0.0, strict=True),
        "process_std": Key("float", 0.05, minimum=0.0, strict=True),
        "window": Key("int", 10, minimum=1, maximum=200,
                      doc="MHE window length N (setup time grows as N^2)"),
        "seed": Key("int", 0, minimum=0),
    },
}



_TYPES = {"float": "float", "int": "int", "str": "str", "bool": "bool",
          "floats": "tuple of float", "strs": "tuple of str",
          "float_or_choice": "float or str"}


def _documented(cls: type[Any]) -> type[Any]:
    """Append a numpydoc ``Parameters`` section built from the table's schema (one
    source for the keys' meaning, range and default)."""
    lines = ["", "", "Parameters", "----------"]
    for name, key in SCHEMA[cls._table].items():
        lines.append(f"{name} : {_TYPES.get(key.kind, key.kind)}")
        what = [key.doc] if key.doc else []
        if key.choices:
            what.append("one of " + ", ".join(repr(c) for c in key.choices))
        if key.minimum is not None or key.maximum is not None:
            what.append(f"in [{key.minimum if key.minimum is not None else '-inf'}, "
                        f"{key.maximum if key.maximum is not None else 'inf'}]")
        what.append(f"default {key.default!r}")
        text = "; ".join(what)
        lines.append("    " + text[:1].upper() + text[1:] + ".")
    cls.__doc__ = inspect.cleandoc(cls.__doc__ or "") + "\n".join(lines) + "\n"
    return cls


class _Table:
    """Validates every field against ``SCHEMA[_table]`` and stores the checked value."""

    _table = ""

    def __post_init__(self) -> None:
        keys = SCHEMA[self._table]
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            checked = validate_value(f"{self._table}.{f.name}", list(v)
                                     if isinstance(v, tuple) else v, keys[f.name])
            object.__setattr__(self, f.name, checked)
        self._check()

    def _check(self) -> None:
        """Rules across the table's keys."""

    def as_dict(self) -> dict[str, Any]:
        """The table as plain TOML values (tuples as lists).

        Returns
        -------
        dict
            ``key -> value``.
        """
        return {f.name: list(getattr(self, f.name)) if isinstance(getattr(self, f.name), tuple)
                else getattr(self, f.name) for f in fields(self)}  # type: ignore[arg-type]


@_documented
@dataclass(frozen=True)
class Beam(_Table):
    """``[beam]``: the controller's model (:data:`SCHEMA`)."""

    alpha1: float
    alpha2: float
    modes: int
    normalization: Literal["midpoint", "max", "mass"]
    antisymmetric: Literal["end", "psi_mid", "max"]
    variant: Literal["consistent", "compact"]
    rigid: bool
    _table = "beam"


@_documented
@dataclass(frozen=True)
class Gains(_Table):
    """``[gains]``: stiffnesses and damping (:data:`SCHEMA`)."""

    alpha3: float
    alpha4: float
    alpha_w: float
    alpha_psi: float
    omega_star: Any
    _table = "gains"


@_documented
@dataclass(frozen=True)
class Reference(_Table):
    """``[reference]``: ``eta(x, t)`` (:data:`SCHEMA`)."""

    shape: str
    amplitude: float
    temporal: Literal["sin", "constant"]
    frequency: float
    _table = "reference"


@_documented
@dataclass(frozen=True)
class Actuators(_Table):
    """``[actuators]`` (:data:`SCHEMA`)."""

    forces: tuple[float, ...]
    torques: tuple[float, ...]
    force_patterns: tuple[str, ...]
    torque_patterns: tuple[str, ...]
    _table = "actuators"

    def _check(self) -> None:
        if self.count == 0:
            raise ConfigError("actuators: give at least one of forces, torques, "
                              "force_patterns, torque_patterns (got none)")

    @property
    def count(self) -> int:
        """Number of inputs."""
        return (len(self.forces) + len(self.torques) + len(self.force_patterns)
                + len(self.torque_patterns))


@_documented
@dataclass(frozen=True)
class Mpc(_Table):
    """``[mpc]``: the linear MPC (:data:`SCHEMA`); ``formulation`` and ``solver`` are
    checked together (:func:`mbopt.mpc.formulation.check_qp`)."""

    dt: float
    horizon: int
    steps: int
    u_max: tuple[float, ...]
    du_max: float
    input_weight: float
    terminal: Literal["stage", "dare"]
    formulation: str
    solver: str
    eps: float
    _table = "mpc"

    def _check(self) -> None:
        check_qp(self.formulation, self.solver)


@_documented
@dataclass(frozen=True)
class Constraints(_Table):
    """``[constraints]``: soft deflection bounds (:data:`SCHEMA`)."""

    positions: tuple[float, ...]
    y_lower: float
    y_upper: float
    penalty: float
    _table = "constraints"

    def _check(self) -> None:
        if self.positions and not self.y_lower < self.y_upper:
            raise ConfigError(f"constraints.y_lower must be < constraints.y_upper, got "
                              f"{self.y_lower} and {self.y_upper}")


@_documented
@dataclass(frozen=True)
class Plant(_Table):
    """``[plant]``: the simulated plant (:data:`SCHEMA`)."""

    modes: int
    gain_scale: float
    noise_std: float
    input_disturbance: tuple[float, ...]
    delay: int
    seed: int
    _table = "plant"


@_documented
@dataclass(frozen=True)
class Controller(_Table):
    """``[controller]``: linear MPC, NMPC or RTI (:data:`SCHEMA`)."""

    kind: str
    qp: str
    iterations: int
    horizon: int
    h: float
    substeps: int
    alpha3_bounds: tuple[float, float]
    alpha4_bounds: tuple[float, float]
    alpha3_rate: float
    alpha4_rate: float
    weight_psi: float
    weight_u: float
    weight_du: float
    alpha_nominal: tuple[float, float]
    _table = "controller"

    def _check(self) -> None:
        if self.kind == "linear":
            return
        if self.substeps % 2:
            raise ConfigError(f"controller.substeps must be even (Simpson's rule), got "
                              f"{self.substeps}")
        for j, name in enumerate(("alpha3_bounds", "alpha4_bounds")):
            lo, hi = getattr(self, name)
            if not hi > lo:
                raise ConfigError(f"controller.{name} must satisfy lo < hi, got [{lo}, {hi}]")
            a = self.alpha_nominal[j]
            if not lo <= a <= hi:
                raise ConfigError(f"controller.alpha_nominal[{j}] must lie in "
                                  f"controller.{name} = [{lo}, {hi}], got {a}")


@_documented
@dataclass(frozen=True)
class Estimator(_Table):
    """``[estimator]``: state or output feedback (:data:`SCHEMA`)."""

    kind: str
    sensors: tuple[float, ...]
    noise_std: float
    process_std: float
    window: int
    seed: int
    _table = "estimator"

    def _check(self) -> None:
        if self.kind != "state" and not self.sensors:
            raise ConfigError(f"estimator.sensors must not be empty for estimator.kind = "
                              f"{self.kind!r} (expected at least one position in [0, 1], "
                              f"got [])")


#: The dataclass of each table.
TABLES: dict[str, type[Any]] = {"beam": Beam, "gains": Gains, "reference": Reference,
                                "actuators": Actuators, "mpc": Mpc,
                                "constraints": Constraints, "plant": Plant,
                                "controller": Controller, "estimator": Estimator}
