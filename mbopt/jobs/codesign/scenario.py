"""The co-design scenario: the model-A tables plus ``[codesign]``.

``[beam]``, ``[gains]`` (``alpha_w``, ``alpha_psi``, ``omega_star`` fix the damping;
``alpha3``, ``alpha4`` are the design variables and are rejected there) and ``[profile]``
are as for ``mbopt track`` (:mod:`mbopt.jobs.track.scenario`); ``[codesign]`` holds
``t_end, intervals, degree, alpha3_bounds, alpha4_bounds, weight_stiffness,
stiffness_cost, margin, weight_psi`` and the extensions

* ``design_damping, alpha_w_bounds, alpha_psi_bounds, weight_damping``: the damping
  ``alpha_w, alpha_psi`` as design variables too, priced by
  ``rho_d (alpha_w^2 + alpha_psi^2)`` (``stiffness_cost = "linear"``: the sum);
* ``aggregate = "sum" | "worst"`` with ``[[scenario]]`` tables (``kind, amplitude,
  frequency, expression`` as in ``[profile]``, plus ``weight``, ``name``, ``t_end``):
  one design shared by several profiles, weighted sum or weighted worst case;
* ``transcription = "collocation" | "exact"`` and ``substeps``: Radau collocation or
  multiple shooting on the exact (matrix-exponential) interval map;

and an optional ``[schedule]`` table (``alpha3_deviation, alpha4_deviation,
weight``): gains ``alpha(t) = alpha_base + delta(t)`` with the designed base and
piecewise-constant deviations ``|delta| <= deviation`` priced by
``weight * int |delta|^2 dt``.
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
from mbopt.jobs.codesign.formulation import FORMULATIONS
from mbopt.jobs.track.scenario import PROFILE_SCHEMA, scenario_from_dict
from mbopt.models.schema import BEAM_SCHEMA, GAIN_SCHEMA
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.profiles.profile import Profile

__all__ = ["DAMPING_BOUNDS", "MAX_GAIN", "SCENARIO_SCHEMA", "SCHEMA", "CodesignProblem",
           "CodesignScenario", "StiffnessSchedule", "codesign_from_dict", "load_codesign"]

#: Largest leg stiffness a design may take (nondimensional).
MAX_GAIN = 1e4

#: Default design range of each damping factor ``alpha_w, alpha_psi``: from 1 (a loss
#: factor of hard rubber, the top of the range 1e-5..1 the thesis quotes for common
#: materials; below it the stiff-leg designs alpha4 = 50 lose stability, Fig. 4.11) to
#: 30 (three times the thesis's heavily damped case 10; beyond ~100 the overdamped slow
#: pole moves above -0.3 and no design keeps the margin 0.5).
DAMPING_BOUNDS = (1.0, 30.0)

#: One ``[[scenario]]`` table of a multi-scenario co-design.
SCENARIO_SCHEMA: Schema = {"scenario": {
    **PROFILE_SCHEMA,
    "weight": Key("float", 1.0, minimum=0.0, strict=True, maximum=1e6),
    "name": Key("str", "", max_length=80),
    "t_end": Key("float", None, minimum=0.0, strict=True, maximum=1e4,
                 doc="horizon (default: [codesign] t_end)"),
}}

#: The ``mbopt codesign`` scenario file.
SCHEMA: Schema = {
    "beam": BEAM_SCHEMA,
    "gains": {k: GAIN_SCHEMA[k] for k in ("alpha_w", "alpha_psi", "omega_star")},
    "profile": PROFILE_SCHEMA,
    "codesign": {
        "t_end": Key("float", 50.0, minimum=0.0, strict=True, maximum=1e4),
        "intervals": Key("int", 100, minimum=1, maximum=2000),
        "degree": Key("int", 3, minimum=1, maximum=9, doc="Radau points per interval"),
        "alpha3_bounds": Key("floats", (1.0, 100.0), minimum=0.0, maximum=MAX_GAIN,
                             length=(2,)),
        "alpha4_bounds": Key("floats", (0.0, 50.0), minimum=0.0, maximum=MAX_GAIN,
                             length=(2,)),
        "weight_stiffness": Key("float", 0.0, minimum=0.0, maximum=1e6),
        "stiffness_cost": Key("str", "quadratic", choices=("quadratic", "linear")),
        "margin": Key("float", 0.0, minimum=0.0, maximum=1e3,
                      doc="spectral abscissa <= -margin"),
        "certificate": Key("bool", True, doc="impose the Lyapunov certificate"),
        "weight_psi": Key("float", 0.0, minimum=0.0, maximum=1e6),
        "design_damping": Key("bool", False, doc="alpha_w, alpha_psi designed too"),
        "alpha_w_bounds": Key("floats", DAMPING_BOUNDS, minimum=0.0, maximum=MAX_GAIN,
                              length=(2,)),
        "alpha_psi_bounds": Key("floats", DAMPING_BOUNDS, minimum=0.0, maximum=MAX_GAIN,
                                length=(2,)),
        "weight_damping": Key("float", 0.0, minimum=0.0, maximum=1e6),
        "aggregate": Key("str", "sum", choices=("sum", "worst")),
        "transcription": Key("str", "collocation", choices=("collocation", "exact")),
        "substeps": Key("int", 8, minimum=2, maximum=200,
                        doc="exact sub-steps per interval (even)"),
        "formulation": Key("str", "auto", choices=FORMULATIONS,
                           doc="trajectory: the NLP carries the trajectory (here)"),
    },
    "schedule": {
        "alpha3_deviation": Key("float", 0.0, minimum=0.0, maximum=MAX_GAIN),
        "alpha4_deviation": Key("float", 0.0, minimum=0.0, maximum=MAX_GAIN),
        "weight": Key("float", 0.0, minimum=0.0, maximum=1e6,
                      doc="weight of int |delta|^2 dt"),
        "alpha3_bounds": Key("floats", None, minimum=0.0, maximum=MAX_GAIN, length=(2,),
                             doc="bounds of alpha3(t) (default: [codesign])"),
        "alpha4_bounds": Key("floats", None, minimum=0.0, maximum=MAX_GAIN, length=(2,),
                             doc="bounds of alpha4(t) (default: [codesign])"),
    },
}


@dataclass(frozen=True)
class CodesignScenario:
    """One profile of a multi-scenario co-design.

    Parameters
    ----------
    profile : Profile
        Substrate profile.
    weight : float
        Positive weight of its cost in the aggregate.
    name : str
        Label.
    t_end : float, optional
        Horizon (default: the problem's).
    """

    profile: Profile
    weight: float = 1.0
    name: str = ""
    t_end: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.profile, Profile):
            raise ConfigError(f"scenario profile must be a Profile, got "
                              f"{type(self.profile).__name__}")
        positive("weight", self.weight)
        if self.t_end is not None:
            positive("t_end", self.t_end)


@dataclass(frozen=True)
class StiffnessSchedule:
    """Piecewise-constant deviations of the gains around the designed base.

    The gains are ``alpha(t) = alpha_base + delta(t)``, ``delta`` constant on each
    interval of the transcription's mesh, ``|delta_3| <= alpha3_deviation``,
    ``|delta_4| <= alpha4_deviation``, ``alpha(t)`` inside the design bounds, and
    ``weight * int |delta|^2 dt`` is added to each scenario's cost.

    Parameters
    ----------
    alpha3_deviation, alpha4_deviation : float
        Largest deviations (0 holds the gain at its base).
    weight : float
        Schedule weight.
    alpha3_bounds, alpha4_bounds : (float, float), optional
        Bounds of the scheduled gains ``alpha_base + delta`` (default: the design
        bounds). With the design bounds collapsed to one value (a fixed base) this is
        the schedule OCP of :mod:`mbopt.jobs.schedule` without rate limits.
    """

    alpha3_deviation: float = 0.0
    alpha4_deviation: float = 0.0
    weight: float = 0.0
    alpha3_bounds: tuple[float, float] | None = None
    alpha4_bounds: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        for name in ("alpha3_deviation", "alpha4_deviation", "weight"):
            nonnegative(name, getattr(self, name))
        for name in ("alpha3_bounds", "alpha4_bounds"):
            b = getattr(self, name)
            if b is None:
                continue
            lo, hi = (float(v) for v in b)
            nonnegative(f"schedule.{name}[0]", lo)
            if not hi >= lo or hi > MAX_GAIN:
                raise ConfigError(f"schedule.{name} must satisfy 0 <= lo <= hi <= "
                                  f"{MAX_GAIN:g}, got [{lo}, {hi}]")
            object.__setattr__(self, name, (lo, hi))


@dataclass(frozen=True)
class CodesignProblem:
    """Constant leg stiffnesses of model A chosen by optimisation.

    Parameters
    ----------
    model : ShapeTrackingModel
        Model A.
    profile : Profile
        Substrate profile (the valley step by default).
    t_end : float
        Horizon.
    intervals : int
        Collocation intervals.
    degree : int
        Radau points per interval.
    alpha3_bounds, alpha4_bounds : (float, float)
        Design bounds (default: the box of the chapter-4 grid).
    weight_stiffness : float
        Weight ``rho_s`` of the stiffness cost.
    stiffness_cost : {"quadratic", "linear"}
        ``rho_s (alpha3^2 + alpha4^2)`` or ``rho_s (alpha3 + alpha4)``.
    margin : float or None
        Required margin ``sigma``: the spectral abscissa must be at most ``-sigma``,
        imposed by the Lyapunov certificate; ``None`` drops the constraint.
    alpha_w, alpha_psi, omega_star : float
        Damping (fixed).
    weight_psi : float
        Weight ``rho`` of the curvature error.
    design_damping : bool
        Optimise ``alpha_w, alpha_psi`` too (``alpha_w, alpha_psi`` above are then the
        start values).
    alpha_w_bounds, alpha_psi_bounds : (float, float)
        Their design bounds (default :data:`DAMPING_BOUNDS`).
    weight_damping : float
        Weight ``rho_d`` of the damping cost ``rho_d (alpha_w^2 + alpha_psi^2)``
        (``stiffness_cost = "linear"``: ``rho_d (alpha_w + alpha_psi)``).
    scenarios : tuple of CodesignScenario
        Several profiles sharing the design (empty: ``profile`` alone, weight 1).
    aggregate : {"sum", "worst"}
        Weighted sum of the scenario costs or their weighted maximum.
    transcription : {"collocation", "exact"}
        Radau collocation on :func:`codesign_mesh`, or multiple shooting on the exact
        interval map (``intervals`` uniform intervals of ``substeps`` sub-steps).
    substeps : int
        Even number of exact sub-steps per interval.
    schedule : StiffnessSchedule, optional
        Time-varying deviations around the designed base gains.
    """

    model: ShapeTrackingModel
    profile: Profile = field(default_factory=lambda: Profile.valley(amplitude=0.1))
    t_end: float = 50.0
    intervals: int = 100
    degree: int = 3
    alpha3_bounds: tuple[float, float] = (1.0, 100.0)
    alpha4_bounds: tuple[float, float] = (0.0, 50.0)
    weight_stiffness: float = 0.0
    stiffness_cost: str = "quadratic"
    margin: float | None = 0.0
    alpha_w: float = 10.0
    alpha_psi: float = 10.0
    omega_star: float = 0.5
    weight_psi: float = 0.0
    design_damping: bool = False
    alpha_w_bounds: tuple[float, float] = DAMPING_BOUNDS
    alpha_psi_bounds: tuple[float, float] = DAMPING_BOUNDS
    weight_damping: float = 0.0
    scenarios: tuple[CodesignScenario, ...] = ()
    aggregate: str = "sum"
    transcription: str = "collocation"
    substeps: int = 8
    schedule: StiffnessSchedule | None = None

    def __post_init__(self) -> None:
        positive("t_end", self.t_end)
        count("intervals", self.intervals, minimum=1, maximum=2000)
        count("degree", self.degree, minimum=1, maximum=9)
        for name in ("alpha3_bounds", "alpha4_bounds", "alpha_w_bounds", "alpha_psi_bounds"):
            lo, hi = getattr(self, name)
            nonnegative(f"{name}[0]", lo)
            if not hi >= lo:
                raise ConfigError(f"{name} is inverted: [{lo}, {hi}]")
            if hi > MAX_GAIN:
                raise ConfigError(f"{name}[1] must be <= {MAX_GAIN:g}, got {hi:g}")
        for name in ("weight_stiffness", "alpha_w", "alpha_psi", "weight_psi",
                     "weight_damping"):
            nonnegative(name, getattr(self, name))
        object.__setattr__(self, "scenarios", tuple(self.scenarios))
        for sc in self.scenarios:
            if not isinstance(sc, CodesignScenario):
                raise ConfigError(f"scenarios must be CodesignScenario, got "
                                  f"{type(sc).__name__}")
        if self.aggregate not in ("sum", "worst"):
            raise ConfigError(f"aggregate must be 'sum' or 'worst', got {self.aggregate!r}")
        if self.transcription not in ("collocation", "exact"):
            raise ConfigError(f"transcription must be 'collocation' or 'exact', got "
                              f"{self.transcription!r}")
        count("substeps", self.substeps, minimum=2, maximum=200)
        if self.substeps % 2:
            raise ConfigError(f"substeps must be even (Simpson's rule), got {self.substeps}")
        if self.schedule is not None and not isinstance(self.schedule, StiffnessSchedule):
            raise ConfigError(f"schedule must be a StiffnessSchedule, got "
                              f"{type(self.schedule).__name__}")
        if self.margin is not None:
            nonnegative("margin", self.margin)
        if self.stiffness_cost not in ("quadratic", "linear"):
            raise ConfigError(f"stiffness_cost must be 'quadratic' or 'linear', got "
                              f"{self.stiffness_cost!r}")
        positive("omega_star", self.omega_star)

    def stiffness(self, alpha3: float, alpha4: float) -> float:
        """The stiffness cost of a design.

        Parameters
        ----------
        alpha3, alpha4 : float
            Leg stiffnesses.

        Returns
        -------
        float
            ``rho_s (alpha3^2 + alpha4^2)`` or ``rho_s (alpha3 + alpha4)``.
        """
        if self.stiffness_cost == "linear":
            return self.weight_stiffness * (alpha3 + alpha4)
        return self.weight_stiffness * (alpha3**2 + alpha4**2)

    def damping_cost(self, alpha_w: float, alpha_psi: float) -> float:
        """The damping cost of a design (0 unless ``design_damping``).

        Parameters
        ----------
        alpha_w, alpha_psi : float
            Damping factors.

        Returns
        -------
        float
            ``rho_d (alpha_w^2 + alpha_psi^2)`` or ``rho_d (alpha_w + alpha_psi)``.
        """
        if not self.design_damping:
            return 0.0
        if self.stiffness_cost == "linear":
            return self.weight_damping * (alpha_w + alpha_psi)
        return self.weight_damping * (alpha_w**2 + alpha_psi**2)

    def gains(self, alpha3: float, alpha4: float, alpha_w: float | None = None,
              alpha_psi: float | None = None) -> np.ndarray:
        """Model A's parameter vector for a design.

        Parameters
        ----------
        alpha3, alpha4 : float
            Leg stiffnesses.
        alpha_w, alpha_psi : float, optional
            Damping (default: the problem's).

        Returns
        -------
        ndarray, shape (5,)
            ``(alpha3, alpha4, alpha_w, alpha_psi, omega_star)``.
        """
        return np.array([alpha3, alpha4, self.alpha_w if alpha_w is None else alpha_w,
                         self.alpha_psi if alpha_psi is None else alpha_psi,
                         self.omega_star])

    def all_scenarios(self) -> tuple[CodesignScenario, ...]:
        """The scenarios, each with its horizon resolved.

        Returns
        -------
        tuple of CodesignScenario
            ``scenarios``, or ``profile`` alone with weight 1.
        """
        base = self.scenarios or (CodesignScenario(profile=self.profile, name="main"),)
        return tuple(CodesignScenario(profile=s.profile, weight=s.weight,
                                      name=s.name or f"scenario{i}",
                                      t_end=self.t_end if s.t_end is None else s.t_end)
                     for i, s in enumerate(base))


def codesign_from_dict(data: dict[str, Any], *, name: str = "scenario") -> CodesignProblem:
    """Validate a parsed co-design document into a :class:`CodesignProblem`.

    Parameters
    ----------
    data : dict
        Tables ``beam``, ``gains``, ``profile``, ``codesign``, ``schedule`` and the
        ``[[scenario]]`` list (the keys of a scenario file).
    name : str
        Label of the problem.

    Returns
    -------
    CodesignProblem
        The problem.

    Raises
    ------
    ConfigError
        For an unknown table or key, or a bad value (the message names it).
    """
    data = dict(data)
    raw_scenarios = data.pop("scenario", [])
    if not isinstance(raw_scenarios, list) or not all(isinstance(t, dict)
                                                      for t in raw_scenarios):
        raise ConfigError("[[scenario]] must be an array of tables")
    if raw_scenarios and "profile" in data:
        # each [[scenario]] carries its own profile keys: a [profile] table beside them
        # would be ignored
        raise ConfigError("[profile] and [[scenario]] tables: each [[scenario]] gives its own "
                          "profile (kind, amplitude, ...); drop [profile] or the "
                          "[[scenario]] tables")
    has_schedule = "schedule" in data
    v = validate(data, SCHEMA)
    track_tables = {k: data.get(k, {}) for k in ("beam", "gains", "profile")}
    sc = scenario_from_dict(track_tables, name=name)
    g = sc.groups
    model = sc.model()
    cd = dict(v["codesign"])
    certified = cd.pop("certificate")
    if cd.pop("formulation") == "design":
        raise ConfigError("codesign.formulation = 'design' is solved by mbopt.design "
                          "(mbopt.codesign.load), not by the trajectory formulation")
    cd["alpha3_bounds"] = tuple(cd["alpha3_bounds"])
    cd["alpha4_bounds"] = tuple(cd["alpha4_bounds"])
    cd["alpha_w_bounds"] = tuple(cd["alpha_w_bounds"])
    cd["alpha_psi_bounds"] = tuple(cd["alpha_psi_bounds"])
    if not certified:
        cd["margin"] = None
    scenarios = []
    for i, t in enumerate(raw_scenarios):
        sv = validate({"scenario": t}, SCENARIO_SCHEMA, what=f"[[scenario]] {i}")
        s = sv["scenario"]
        prof = {k: t[k] for k in PROFILE_SCHEMA if k in t}
        ssc = scenario_from_dict({**track_tables, "profile": prof}, name=name)
        scenarios.append(CodesignScenario(profile=ssc.profile(), weight=s["weight"],
                                          name=s["name"] or f"scenario{i}",
                                          t_end=s["t_end"]))
    sv_ = dict(v["schedule"])
    for k in ("alpha3_bounds", "alpha4_bounds"):
        if sv_[k] is not None:
            sv_[k] = tuple(sv_[k])
    sched = StiffnessSchedule(**sv_) if has_schedule else None
    return CodesignProblem(model=model, profile=(scenarios[0].profile if scenarios
                                                 else sc.profile()),
                           scenarios=tuple(scenarios), schedule=sched, alpha_w=g.alpha_w,
                           alpha_psi=g.alpha_psi,
                           omega_star=model.omega1 if g.omega_star is None else g.omega_star,
                           **cd)


def load_codesign(path: str | Path) -> CodesignProblem:
    """Read a co-design scenario.

    Parameters
    ----------
    path : str or Path
        The TOML file.

    Returns
    -------
    CodesignProblem
        The problem.
    """
    p = Path(path)
    return codesign_from_dict(read_toml(p, "scenario"), name=p.stem)
