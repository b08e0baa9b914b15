"""MPC scenarios of model A read from TOML (``problems/mpc/*.toml``).

Every key is optional; the defaults are the benchmark (``problems/mpc/benchmark_n2.toml``)::

    [beam]           # as in the track scenarios, plus
    modes = 2        # elastic modes of the controller's model
    rigid = false    # add the two rigid-body modes (not counted in modes)

    [gains]
    alpha3 = 100.0
    alpha4 = 1.0
    alpha_w = 10.0
    alpha_psi = 10.0
    omega_star = "fundamental"

    [reference]      # eta(x, t) = amplitude * shape(x) * sin(frequency t)
    shape = "x**2 - x"
    amplitude = 0.1
    temporal = "sin"            # or "constant"
    frequency = 0.5

    [actuators]
    forces = [0.0, 0.5, 1.0]    # point forces on the transverse equation
    torques = []                # point torques on the rotation equation
    force_patterns = []         # distributed force patterns g(x)
    torque_patterns = []        # distributed torque patterns g(x)

    [mpc]
    dt = 0.1
    horizon = 20
    steps = 200
    u_max = 0.02                # |u_j| <= u_max (or one number per actuator)
    du_max = 0.0                # rate bound per step (0: none)
    input_weight = 1e-3
    terminal = "stage"          # or "dare"
    backend = "osqp"
    eps = 1e-9

    [constraints]               # soft bounds on the deflection at points
    positions = []
    y_lower = -1.0
    y_upper = 1.0
    penalty = 1000.0

    [plant]                     # the simulated plant (default: the model itself)
    modes = 0                   # 0: as the model
    gain_scale = 1.0            # multiplies alpha3 and alpha4
    noise_std = 0.0
    input_disturbance = []
    delay = 0
    seed = 0

    [controller]                # what closes the loop
    kind = "linear"             # "linear" (the tables above), "nmpc" or "rti"
    # nmpc / rti only: model A with the leg stiffnesses (alpha3, alpha4) as controls
    # (mbopt.mpc.nmpc.NmpcProblem); [beam], [gains] (damping), [reference], mpc.steps
    # and plant.modes are shared with the linear MPC, the other [mpc], [actuators],
    # [constraints] and [plant] keys are linear-only
    qp = "osqp"                 # rti: "osqp", "qpoases" or "qrqp"
    iterations = 1              # rti: SQP iterations per step; nmpc: Ipopt max_iter = 200
    horizon = 10
    h = 0.6283185307179586      # interval length = sampling time (pi / 5)
    substeps = 4                # even
    alpha3_bounds = [1.0, 100.0]
    alpha4_bounds = [0.0, 50.0]
    alpha3_rate = 100.0
    alpha4_rate = 50.0
    weight_psi = 1.0
    weight_u = 1e-3
    weight_du = 1e-2
    alpha_nominal = [10.0, 20.0]

    [estimator]                 # what the controller is given
    kind = "state"              # the plant's state; "kalman": output feedback through a
                                # Kalman filter; "mhe": through the moving-horizon
                                # estimator (mbopt.estimation.mhe_linear.LinearMhe for
                                # the linear MPC, TimeVaryingMhe for nmpc / rti)
    sensors = [0.1, 0.3, 0.5, 0.7, 0.9]   # w and psi measured at each
    noise_std = 1e-4            # measurement noise (also the estimator's R)
    process_std = 0.05          # estimator's process noise, relative to the states' scale
    window = 10                 # mhe: window length N
    seed = 0

With a linear controller and output feedback, ``plant.noise_std`` (noise on the modal
state, state feedback) must be 0.

Unknown tables or keys are errors naming the key.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt.errors import ConfigError
from mbopt.estimation.output_feedback import ESTIMATORS
from mbopt.io.schema import Key, Schema, validate
from mbopt.io.toml import read_toml
from mbopt.models.schema import BEAM_SCHEMA, GAIN_SCHEMA
from mbopt.mpc.backends import BACKENDS

__all__ = ["CONTROLLERS", "SCHEMA", "MpcScenario", "load_mpc_scenario", "mpc_scenario_from_dict"]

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
        "backend": Key("str", "osqp", choices=BACKENDS),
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

#: ``[plant]`` keys the NMPC / RTI closed loop cannot simulate, with their neutral value.
_LINEAR_ONLY_PLANT = {"gain_scale": 1.0, "noise_std": 0.0, "input_disturbance": [],
                      "delay": 0}


@dataclass(frozen=True)
class MpcScenario:
    """A validated MPC scenario: ``table -> key -> value`` and a name.

    Parameters
    ----------
    values : dict
        The validated tables (:data:`SCHEMA`, defaults filled in).
    name : str
        Label, usually the file name.
    """

    values: dict[str, dict[str, Any]]
    name: str = "scenario"

    def __post_init__(self) -> None:
        v = self.values
        if set(v) != set(SCHEMA):
            raise ConfigError(f"MpcScenario needs the tables {sorted(SCHEMA)}, got {sorted(v)}")
        c = v["constraints"]
        if c["positions"] and not c["y_lower"] < c["y_upper"]:
            raise ConfigError(f"constraints.y_lower must be < constraints.y_upper, got "
                              f"{c['y_lower']} and {c['y_upper']}")
        a = v["actuators"]
        nu = sum(len(a[k]) for k in ("forces", "torques", "force_patterns", "torque_patterns"))
        if nu == 0:
            raise ConfigError("actuators: give at least one of forces, torques, "
                              "force_patterns, torque_patterns")
        if len(v["mpc"]["u_max"]) not in (1, nu):
            raise ConfigError(f"mpc.u_max must be one number or {nu} numbers (one per "
                              f"actuator), got {len(v['mpc']['u_max'])}")
        dist = v["plant"]["input_disturbance"]
        if dist and len(dist) != nu:
            raise ConfigError(f"plant.input_disturbance must have {nu} entries (one per "
                              f"actuator), got {len(dist)}")
        pm = v["plant"]["modes"]
        if pm and pm < v["beam"]["modes"]:
            raise ConfigError(f"plant.modes must be 0 or >= beam.modes = "
                              f"{v['beam']['modes']}, got {pm}")
        ctl, est = v["controller"], v["estimator"]
        if est["kind"] != "state" and not est["sensors"]:
            raise ConfigError(f"estimator.sensors must not be empty for estimator.kind = "
                              f"{est['kind']!r} (expected at least one position in [0, 1], "
                              f"got [])")
        if ctl["kind"] != "linear":
            self._check_nonlinear(ctl)
        elif est["kind"] != "state" and v["plant"]["noise_std"] > 0:
            raise ConfigError(f"plant.noise_std is the state-feedback noise; with "
                              f"estimator.kind = {est['kind']!r} the measurement noise is "
                              f"estimator.noise_std (expected plant.noise_std = 0.0, got "
                              f"{v['plant']['noise_std']})")

    def _check_nonlinear(self, ctl: dict[str, Any]) -> None:
        v = self.values
        if ctl["substeps"] % 2:
            raise ConfigError(f"controller.substeps must be even (Simpson's rule), got "
                              f"{ctl['substeps']}")
        for name in ("alpha3_bounds", "alpha4_bounds"):
            lo, hi = ctl[name]
            if not hi > lo:
                raise ConfigError(f"controller.{name} must satisfy lo < hi, got [{lo}, {hi}]")
        for j, name in enumerate(("alpha3_bounds", "alpha4_bounds")):
            lo, hi = ctl[name]
            a = ctl["alpha_nominal"][j]
            if not lo <= a <= hi:
                raise ConfigError(f"controller.alpha_nominal[{j}] must lie in "
                                  f"controller.{name} = [{lo}, {hi}], got {a}")
        for key, neutral in _LINEAR_ONLY_PLANT.items():
            if _plain(v["plant"][key]) != neutral:
                raise ConfigError(f"plant.{key} is not supported by controller.kind = "
                                  f"{ctl['kind']!r} (expected {neutral!r}, got "
                                  f"{v['plant'][key]!r})")
        if v["constraints"]["positions"]:
            raise ConfigError(f"constraints.positions is not supported by controller.kind "
                              f"= {ctl['kind']!r} (expected [], got "
                              f"{list(v['constraints']['positions'])})")

    def input_bound(self) -> NDArray[np.float64]:
        """The input bound ``u_max`` per input.

        Returns
        -------
        ndarray, shape (nu,)
            ``mpc.u_max`` repeated for every input when it is one number.
        """
        a = self.values["actuators"]
        nu = sum(len(a[k]) for k in ("forces", "torques", "force_patterns",
                                     "torque_patterns"))
        u = np.asarray(self.values["mpc"]["u_max"], dtype=float)
        return np.full(nu, u[0]) if u.size == 1 else u.copy()

    def __getitem__(self, table: str) -> dict[str, Any]:
        """One table.

        Parameters
        ----------
        table : str
            Table name.

        Returns
        -------
        dict
            Its keys.
        """
        return self.values[table]

    def with_steps(self, steps: int | None = None, backend: str | None = None) -> MpcScenario:
        """A copy with ``mpc.steps`` and/or ``mpc.backend`` replaced.

        Parameters
        ----------
        steps : int, optional
            Closed-loop steps.
        backend : str, optional
            Backend name.

        Returns
        -------
        MpcScenario
            The new scenario (validated).
        """
        mpc = dict(self.values["mpc"])
        if steps is not None:
            mpc["steps"] = steps
        if backend is not None:
            mpc["backend"] = backend
        raw = {k: dict(t) for k, t in self.values.items()}
        raw["mpc"] = mpc
        return mpc_scenario_from_dict(raw, name=self.name)


def _plain(x: Any) -> Any:
    return list(x) if isinstance(x, tuple) else x


def mpc_scenario_from_dict(data: dict[str, Any], *, name: str = "scenario") -> MpcScenario:
    """Validate a parsed document.

    Parameters
    ----------
    data : dict
        Tables of :data:`SCHEMA` (all optional).
    name : str
        Label.

    Returns
    -------
    MpcScenario
        The scenario.

    Raises
    ------
    ConfigError
        Naming the offending ``table.key``.
    """
    plain = {t: {k: _plain(x) for k, x in tab.items()}
             if isinstance(tab, dict) else tab for t, tab in data.items()}
    return MpcScenario(values=validate(plain, SCHEMA, what="MPC scenario"), name=name)


def load_mpc_scenario(path: str | Path) -> MpcScenario:
    """Read and validate a scenario file.

    Parameters
    ----------
    path : str or Path
        TOML file.

    Returns
    -------
    MpcScenario
        The scenario, named after the file.
    """
    p = Path(path)
    return mpc_scenario_from_dict(read_toml(p, "MPC scenario"), name=p.stem)
