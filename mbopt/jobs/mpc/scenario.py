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
    formulation = "auto"        # the QP: "sparse", "condensed" or "auto"
    solver = "auto"             # its solver: sparse: osqp, casadi-osqp, qpoases, daqp,
                                # proxqp, riccati (input bounds only); condensed: daqp,
                                # qpoases, pdas (input bounds only); "auto": the fastest
                                # measured for the problem
                                # (mbopt.mpc.formulation.choose_qp)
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

Unknown tables or keys are errors naming the key. The former ``mpc.backend`` (one name
for the formulation and the solver) is refused with the two keys to write instead.

The scenario is typed: one frozen dataclass per table (:mod:`mbopt.jobs.mpc.tables`),
read as ``sc.mpc.steps``. Overrides (``--set``, the CLI's options, a study's points)
are applied to the document by :func:`mbopt.jobs.overrides.apply_overrides` before it
is validated; :meth:`MpcScenario.document` gives a scenario's document back.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt.errors import ConfigError
from mbopt.io.schema import validate
from mbopt.io.toml import read_toml
from mbopt.jobs.mpc.tables import (
    CONTROLLERS,
    SCHEMA,
    TABLES,
    Actuators,
    Beam,
    Constraints,
    Controller,
    Estimator,
    Gains,
    Mpc,
    Plant,
    Reference,
)
from mbopt.mpc.formulation import parse_backend_name

__all__ = ["CONTROLLERS", "SCHEMA", "MpcScenario", "load_mpc_scenario", "mpc_scenario_from_dict"]

#: ``[plant]`` keys the NMPC / RTI closed loop cannot simulate, with their neutral value.
_LINEAR_ONLY_PLANT = {"gain_scale": 1.0, "noise_std": 0.0, "input_disturbance": (),
                      "delay": 0}

#: ``[mpc]`` keys the NMPC / RTI controller does not use, with their default.
_LINEAR_ONLY_MPC = {"formulation": "auto", "solver": "auto"}


@dataclass(frozen=True)
class MpcScenario:
    """A validated MPC scenario: one typed table per field, and a name.

    Parameters
    ----------
    beam, gains, reference, actuators, mpc, constraints, plant, controller, estimator
        The tables (:mod:`mbopt.jobs.mpc.tables`), each validated on construction.
    name : str
        Label, usually the file name.
    """

    beam: Beam
    gains: Gains
    reference: Reference
    actuators: Actuators
    mpc: Mpc
    constraints: Constraints
    plant: Plant
    controller: Controller
    estimator: Estimator
    name: str = "scenario"

    def __post_init__(self) -> None:
        for table, cls in TABLES.items():
            if not isinstance(getattr(self, table), cls):
                raise ConfigError(f"MpcScenario.{table} must be a {cls.__name__}, got "
                                  f"{type(getattr(self, table)).__name__}")
        nu = self.actuators.count
        if len(self.mpc.u_max) not in (1, nu):
            raise ConfigError(f"mpc.u_max must be one number or {nu} numbers (one per "
                              f"actuator), got {len(self.mpc.u_max)}")
        dist = self.plant.input_disturbance
        if dist and len(dist) != nu:
            raise ConfigError(f"plant.input_disturbance must have {nu} entries (one per "
                              f"actuator), got {len(dist)}")
        pm = self.plant.modes
        if pm and pm < self.beam.modes:
            raise ConfigError(f"plant.modes must be 0 or >= beam.modes = "
                              f"{self.beam.modes}, got {pm}")
        kind, est = self.controller.kind, self.estimator.kind
        if kind != "linear":
            self._check_nonlinear(kind)
        elif est != "state" and self.plant.noise_std > 0:
            raise ConfigError(f"plant.noise_std is the state-feedback noise; with "
                              f"estimator.kind = {est!r} the measurement noise is "
                              f"estimator.noise_std (expected plant.noise_std = 0.0, got "
                              f"{self.plant.noise_std})")
        elif self.mpc.solver in ("pdas", "riccati") and (self.mpc.du_max
                                                         or self.constraints.positions):
            raise ConfigError(f"solver {self.mpc.solver!r} solves QPs with input bounds "
                              f"only (expected mpc.du_max = 0 and no "
                              f"constraints.positions, got du_max = {self.mpc.du_max}, "
                              f"positions = "
                              f"{list(self.constraints.positions)}); use solver = \"daqp\" "
                              f"(or \"auto\")")

    def _check_nonlinear(self, kind: str) -> None:
        for key, neutral in _LINEAR_ONLY_PLANT.items():
            if getattr(self.plant, key) != neutral:
                raise ConfigError(f"plant.{key} is not supported by controller.kind = "
                                  f"{kind!r} (expected {neutral!r}, got "
                                  f"{getattr(self.plant, key)!r})")
        for key, default in _LINEAR_ONLY_MPC.items():
            if getattr(self.mpc, key) != default:
                raise ConfigError(f"mpc.{key} is the linear MPC's QP and is not used by "
                                  f"controller.kind = {kind!r} (expected {default!r}, got "
                                  f"{getattr(self.mpc, key)!r}; its QP solver is "
                                  f"controller.qp)")
        if self.constraints.positions:
            raise ConfigError(f"constraints.positions is not supported by controller.kind "
                              f"= {kind!r} (expected [], got "
                              f"{list(self.constraints.positions)})")

    def input_bound(self) -> NDArray[np.float64]:
        """The input bound ``u_max`` per input.

        Returns
        -------
        ndarray, shape (nu,)
            ``mpc.u_max`` repeated for every input when it is one number.
        """
        u = np.asarray(self.mpc.u_max, dtype=float)
        return np.full(self.actuators.count, u[0]) if u.size == 1 else u.copy()

    def document(self) -> dict[str, dict[str, Any]]:
        """The scenario as a parsed TOML document (every key; lists, not tuples).

        Returns
        -------
        dict
            ``table -> key -> value``: :func:`mpc_scenario_from_dict` of it (after
            :func:`mbopt.jobs.overrides.apply_overrides`, say) is an equal scenario.
        """
        return {t: getattr(self, t).as_dict() for t in TABLES}


def _old_backend(data: dict[str, Any]) -> None:
    mpc = data.get("mpc")
    if not isinstance(mpc, dict) or "backend" not in mpc:
        return
    old = mpc["backend"]
    try:
        form, solver = parse_backend_name(str(old))
        hint = f'formulation = "{form}" and solver = "{solver}"'
    except ConfigError:
        hint = 'formulation = "auto" and solver = "auto"'
    raise ConfigError(f"mpc.backend was replaced by two keys, mpc.formulation and "
                      f"mpc.solver: for backend = {old!r} write {hint} in [mpc]")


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
        Naming the offending ``table.key`` (``mpc.backend``: the keys that replace it).
    """
    _old_backend(data)
    plain = {t: {k: list(x) if isinstance(x, tuple) else x for k, x in tab.items()}
             if isinstance(tab, dict) else tab for t, tab in data.items()}
    v = validate(plain, SCHEMA, what="MPC scenario")
    return MpcScenario(**{t: cls(**v[t]) for t, cls in TABLES.items()}, name=name)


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
