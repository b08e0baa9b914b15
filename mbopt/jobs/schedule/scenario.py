"""The leg-stiffness scheduling scenario: the model-A tables plus ``[schedule]``.

``[beam]``, ``[gains]`` (only ``alpha_w``, ``alpha_psi``, ``omega_star`` are used: the
leg stiffnesses are the controls) and ``[profile]`` are as for ``mbopt track``
(:mod:`mbopt.jobs.track.scenario`); ``[schedule]`` holds ``t_end, intervals,
substeps, alpha3_bounds, alpha4_bounds, alpha3_rate, alpha4_rate, weight_psi``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mbopt._validate import count, nonnegative, positive
from mbopt.errors import ConfigError
from mbopt.io.schema import Key, Schema, validate
from mbopt.io.toml import read_toml
from mbopt.jobs.track.scenario import PROFILE_SCHEMA, scenario_from_dict
from mbopt.models.schema import BEAM_SCHEMA, GAIN_SCHEMA
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.profiles.profile import Profile

__all__ = ["MAX_GAIN", "SCHEMA", "ScheduleProblem", "load_schedule", "schedule_from_dict"]

#: Largest leg stiffness a schedule may reach (nondimensional; the chapter-4 grid
#: tops out at 100, and the exact discretisation's squarings grow with log2 of it).
MAX_GAIN = 1e4

#: The ``mbopt schedule`` scenario file.
SCHEMA: Schema = {
    "beam": BEAM_SCHEMA,
    "gains": {k: GAIN_SCHEMA[k] for k in ("alpha_w", "alpha_psi", "omega_star")},
    "profile": {**PROFILE_SCHEMA, "kind": Key("str", "valley_sin",
                                              choices=PROFILE_SCHEMA["kind"].choices)},
    "schedule": {
        "t_end": Key("float", 8 * np.pi, minimum=0.0, strict=True, maximum=1e4),
        "intervals": Key("int", 40, minimum=1, maximum=2000),
        "substeps": Key("int", 8, minimum=2, maximum=200),
        "alpha3_bounds": Key("floats", (1.0, 100.0), minimum=0.0, maximum=MAX_GAIN,
                             length=(2,)),
        "alpha4_bounds": Key("floats", (0.0, 50.0), minimum=0.0, maximum=MAX_GAIN,
                             length=(2,)),
        "alpha3_rate": Key("float", 100.0, minimum=0.0, maximum=1e8),
        "alpha4_rate": Key("float", 50.0, minimum=0.0, maximum=1e8),
        "weight_psi": Key("float", 0.0, minimum=0.0, maximum=1e6),
    },
}


@dataclass(frozen=True)
class ScheduleProblem:
    """The leg-stiffness scheduling OCP.

    Parameters
    ----------
    model : ShapeTrackingModel
        Model A.
    profile : Profile
        Substrate profile (eq 4.14 by default).
    t_end : float
        Horizon (default two periods of ``sin(t/2)``).
    intervals : int
        Number of control intervals.
    alpha3_bounds, alpha4_bounds : (float, float)
        Control bounds (default: the range of the chapter-4 grid).
    alpha3_rate, alpha4_rate : float
        Largest ``|d alpha / dt|``.
    alpha_w, alpha_psi, omega_star : float
        Damping (thesis: 10, 10, 1/2 for eq 4.14).
    weight_psi : float
        Weight ``rho`` of the curvature error.
    substeps : int
        Even number of exact sub-steps per interval (load interpolation and Simpson).
    """

    model: ShapeTrackingModel
    profile: Profile = field(default_factory=lambda: Profile.valley_sin(amplitude=0.1,
                                                                        frequency=0.5))
    t_end: float = 8 * np.pi
    intervals: int = 40
    alpha3_bounds: tuple[float, float] = (1.0, 100.0)
    alpha4_bounds: tuple[float, float] = (0.0, 50.0)
    alpha3_rate: float = 100.0
    alpha4_rate: float = 50.0
    alpha_w: float = 10.0
    alpha_psi: float = 10.0
    omega_star: float = 0.5
    weight_psi: float = 0.0
    substeps: int = 8

    def __post_init__(self) -> None:
        positive("t_end", self.t_end)
        count("intervals", self.intervals, minimum=1, maximum=2000)
        for name in ("alpha3_bounds", "alpha4_bounds"):
            lo, hi = getattr(self, name)
            nonnegative(f"{name}[0]", lo)
            if not hi > lo:
                raise ConfigError(f"{name} is inverted or empty: [{lo}, {hi}]")
            if hi > MAX_GAIN:
                raise ConfigError(f"{name}[1] must be <= {MAX_GAIN:g} (a leg stiffness a "
                                  f"leg can realise), got {hi:g}")
        for name in ("alpha3_rate", "alpha4_rate", "alpha_w", "alpha_psi", "weight_psi"):
            nonnegative(name, getattr(self, name))
        positive("omega_star", self.omega_star)
        count("substeps", self.substeps, minimum=2, maximum=200)
        if self.substeps % 2:
            raise ConfigError(f"substeps must be even (Simpson's rule), got {self.substeps}")

    @property
    def h(self) -> float:
        """Interval length."""
        return self.t_end / self.intervals


def schedule_from_dict(data: dict[str, Any], *, name: str = "scenario") -> ScheduleProblem:
    """Validate a parsed scheduling document into a :class:`ScheduleProblem`.

    Parameters
    ----------
    data : dict
        Tables ``beam``, ``gains``, ``profile``, ``schedule`` (the keys of a scenario
        file).
    name : str
        Label of the scenario.

    Returns
    -------
    ScheduleProblem
        The OCP.

    Raises
    ------
    ConfigError
        For an unknown table or key, or a bad value (the message names it).
    """
    v = validate(data, SCHEMA)
    track_tables = {k: data.get(k, {}) for k in ("beam", "gains", "profile")}
    track_tables["profile"] = {"kind": v["profile"]["kind"], **track_tables["profile"]}
    sc = scenario_from_dict(track_tables, name=name)
    g = sc.groups
    model = sc.model()
    sched = dict(v["schedule"])
    return ScheduleProblem(model=model, profile=sc.profile(), alpha_w=g.alpha_w,
                           alpha_psi=g.alpha_psi,
                           omega_star=model.omega1 if g.omega_star is None else g.omega_star,
                           **sched)


def load_schedule(path: str | Path) -> ScheduleProblem:
    """Read a scheduling scenario.

    Parameters
    ----------
    path : str or Path
        The TOML file.

    Returns
    -------
    ScheduleProblem
        The OCP.
    """
    p = Path(path)
    return schedule_from_dict(read_toml(p, "scenario"), name=p.stem)
