"""The co-design scenario: the model-A tables plus ``[codesign]``.

``[beam]``, ``[gains]`` (``alpha_w``, ``alpha_psi``, ``omega_star`` fix the damping;
``alpha3``, ``alpha4`` are the design variables and are rejected there) and ``[profile]``
are as for ``mbopt track`` (:mod:`mbopt.jobs.track.scenario`); ``[codesign]`` holds
``t_end, intervals, degree, alpha3_bounds, alpha4_bounds, weight_stiffness,
stiffness_cost, margin, weight_psi``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mbopt._validate import count, nonnegative, positive
from mbopt.errors import ConfigError
from mbopt.io.schema import Key, Schema, validate
from mbopt.io.toml import read_toml
from mbopt.jobs.track.scenario import BEAM_SCHEMA, GAIN_SCHEMA, PROFILE_SCHEMA, scenario_from_dict
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.profiles.profile import Profile

__all__ = ["MAX_GAIN", "SCHEMA", "CodesignProblem", "load_codesign"]

#: Largest leg stiffness a design may take (nondimensional).
MAX_GAIN = 1e4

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
    },
}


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

    def __post_init__(self) -> None:
        positive("t_end", self.t_end)
        count("intervals", self.intervals, minimum=1, maximum=2000)
        count("degree", self.degree, minimum=1, maximum=9)
        for name in ("alpha3_bounds", "alpha4_bounds"):
            lo, hi = getattr(self, name)
            nonnegative(f"{name}[0]", lo)
            if not hi >= lo:
                raise ConfigError(f"{name} is inverted: [{lo}, {hi}]")
            if hi > MAX_GAIN:
                raise ConfigError(f"{name}[1] must be <= {MAX_GAIN:g}, got {hi:g}")
        for name in ("weight_stiffness", "alpha_w", "alpha_psi", "weight_psi"):
            nonnegative(name, getattr(self, name))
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

    def gains(self, alpha3: float, alpha4: float) -> np.ndarray:
        """Model A's parameter vector for a design.

        Parameters
        ----------
        alpha3, alpha4 : float
            Leg stiffnesses.

        Returns
        -------
        ndarray, shape (5,)
            ``(alpha3, alpha4, alpha_w, alpha_psi, omega_star)``.
        """
        return np.array([alpha3, alpha4, self.alpha_w, self.alpha_psi, self.omega_star])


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
    data = read_toml(p, "scenario")
    v = validate(data, SCHEMA)
    track_tables = {k: data.get(k, {}) for k in ("beam", "gains", "profile")}
    sc = scenario_from_dict(track_tables, name=p.stem)
    g = sc.groups
    model = sc.model()
    cd = dict(v["codesign"])
    certified = cd.pop("certificate")
    cd["alpha3_bounds"] = tuple(cd["alpha3_bounds"])
    cd["alpha4_bounds"] = tuple(cd["alpha4_bounds"])
    if not certified:
        cd["margin"] = None
    return CodesignProblem(model=model, profile=sc.profile(), alpha_w=g.alpha_w,
                           alpha_psi=g.alpha_psi,
                           omega_star=model.omega1 if g.omega_star is None else g.omega_star,
                           **cd)
