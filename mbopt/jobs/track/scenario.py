"""Shape-tracking scenarios (model A) read from TOML.

A scenario file has four tables; every key is optional and defaults to the
thesis's chapter-4 valley case::

    [beam]
    alpha1 = 0.1
    alpha2 = 1000.0
    modes = 2
    normalization = "midpoint"      # "max", "mass"
    antisymmetric = "end"           # "psi_mid", "max"
    variant = "consistent"          # "compact" = eq 4.10 as printed

    [gains]
    alpha3 = 10.0
    alpha4 = 0.0
    alpha_w = 10.0
    alpha_psi = 10.0
    omega_star = "fundamental"      # omega_1 of the free beam, or a number

    [profile]
    kind = "valley"                 # "valley_sin", "expression"
    amplitude = 0.1
    frequency = 0.5                 # valley_sin only
    expression = "0.1*(x**2 - x)"   # expression only

    [simulation]
    t_end = 50.0
    dt = 0.05
    method = "expm"                 # "cvodes"

Unknown tables or keys are errors, not silently ignored.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mbopt._validate import choice, count, nonnegative, positive, real
from mbopt.beam.groups import Groups
from mbopt.errors import ConfigError
from mbopt.io.schema import Key, Schema, validate
from mbopt.io.toml import read_toml
from mbopt.models.schema import BEAM_SCHEMA, GAIN_SCHEMA
from mbopt.profiles.profile import Profile

if TYPE_CHECKING:  # pragma: no cover
    from mbopt.models.shape_tracking import ShapeTrackingModel

__all__ = ["SCHEMA", "TrackScenario", "load_scenario", "scenario_from_dict"]

PROFILE_KINDS = ("valley", "valley_sin", "expression")

#: Accepted nondimensional ranges shared by the model-A jobs (track, schedule).
PROFILE_SCHEMA: dict[str, Key] = {
    "kind": Key("str", "valley", choices=PROFILE_KINDS),
    "amplitude": Key("float", 0.1, minimum=-10.0, maximum=10.0,
                     doc="depth relative to the body length"),
    "frequency": Key("float", 0.5, minimum=0.0, maximum=1e3),
    "expression": Key("str", None, max_length=2000, doc="eta(x, t)"),
}
#: The ``mbopt track`` scenario file.
SCHEMA: Schema = {
    "beam": BEAM_SCHEMA,
    "gains": GAIN_SCHEMA,
    "profile": PROFILE_SCHEMA,
    "simulation": {
        "t_end": Key("float", 50.0, minimum=0.0, strict=True, maximum=1e6),
        "dt": Key("float", 0.05, minimum=0.0, strict=True),
        "method": Key("str", "expm", choices=("expm", "cvodes", "idas", "rk")),
    },
}


@dataclass(frozen=True)
class TrackScenario:
    """A validated model-A scenario.

    Parameters
    ----------
    groups : Groups
        Beam groups and gains (``omega_star=None`` means the fundamental frequency).
    modes : int
        Number of modes.
    normalization, antisymmetric, variant : str
        Basis and model options (see :class:`mbopt.ShapeTrackingModel`).
    profile_kind : str
        ``"valley"``, ``"valley_sin"`` or ``"expression"``.
    amplitude, frequency : float
        Profile parameters of the built-in kinds.
    expression : str or None
        Profile text for ``kind = "expression"``.
    t_end, dt : float
        Horizon and output step.
    method : str
        ``"expm"`` or a CasADi integrator name.
    name : str
        Label, usually the file name.
    """

    groups: Groups = field(default_factory=lambda: Groups(
        alpha1=0.1, alpha2=1000.0, alpha3=10.0, alpha4=0.0, alpha_w=10.0, alpha_psi=10.0))
    modes: int = 2
    normalization: str = "midpoint"
    antisymmetric: str = "end"
    variant: str = "consistent"
    profile_kind: str = "valley"
    amplitude: float = 0.1
    frequency: float = 0.5
    expression: str | None = None
    t_end: float = 50.0
    dt: float = 0.05
    method: str = "expm"
    name: str = "scenario"

    def __post_init__(self) -> None:
        count("modes", self.modes, minimum=1, maximum=60)
        choice("normalization", self.normalization, ("midpoint", "max", "mass"))
        choice("antisymmetric", self.antisymmetric, ("end", "psi_mid", "max"))
        choice("variant", self.variant, ("consistent", "compact"))
        choice("profile.kind", self.profile_kind, PROFILE_KINDS)
        choice("simulation.method", self.method, ("expm", "cvodes", "idas", "rk"))
        object.__setattr__(self, "amplitude", real("profile.amplitude", self.amplitude))
        object.__setattr__(self, "frequency", nonnegative("profile.frequency",
                                                          self.frequency))
        object.__setattr__(self, "t_end", positive("simulation.t_end", self.t_end))
        object.__setattr__(self, "dt", positive("simulation.dt", self.dt))
        if self.dt > self.t_end:
            raise ConfigError(f"simulation.dt must be <= t_end = {self.t_end}, got {self.dt}")
        if self.t_end / self.dt > 1e6:
            raise ConfigError(f"simulation.t_end/dt must be <= 1e6 steps, got "
                              f"{self.t_end / self.dt:.3g}")
        if self.profile_kind == "expression" and not self.expression:
            raise ConfigError("profile.kind = 'expression' needs profile.expression")
        self.profile()  # fail now if the profile cannot be evaluated

    def profile(self) -> Profile:
        """Build the substrate profile.

        Returns
        -------
        Profile
            The profile of this scenario.
        """
        if self.profile_kind == "valley":
            return Profile.valley(amplitude=self.amplitude)
        if self.profile_kind == "valley_sin":
            return Profile.valley_sin(amplitude=self.amplitude, frequency=self.frequency)
        return Profile(self.expression, name="expression")

    def model(self) -> ShapeTrackingModel:
        """Build model A for this scenario's beam, modes and variant.

        Returns
        -------
        ShapeTrackingModel
            The model (the gains stay parameters).
        """
        from mbopt.models.shape_tracking import ShapeTrackingModel

        g = self.groups
        return ShapeTrackingModel(alpha1=g.alpha1, alpha2=g.alpha2, n=self.modes,
                                  normalization=self.normalization,  # type: ignore[arg-type]
                                  antisymmetric=self.antisymmetric,  # type: ignore[arg-type]
                                  variant=self.variant)  # type: ignore[arg-type]

    def with_overrides(self, **changes: Any) -> TrackScenario:
        """Return a copy with scenario fields or gains replaced.

        Parameters
        ----------
        **changes
            Scenario fields (``modes``, ``profile_kind``, ...) or gain names
            (``alpha3``, ``alpha4``, ``alpha_w``, ``alpha_psi``, ``omega_star``);
            ``None`` values are ignored.

        Returns
        -------
        TrackScenario
            A new scenario.
        """
        changes = {k: v for k, v in changes.items() if v is not None}
        gains = {k: changes.pop(k) for k in list(changes) if k in GAIN_SCHEMA}
        unknown = set(changes) - set(self.__dataclass_fields__)
        if unknown:
            raise ConfigError(f"unknown scenario field(s) {sorted(unknown)}")
        groups = self.groups.with_gains(**gains) if gains else self.groups
        return replace(self, groups=groups, **changes)


def scenario_from_dict(data: dict[str, Any], *, name: str = "scenario") -> TrackScenario:
    """Validate a parsed TOML document into a :class:`TrackScenario`.

    Parameters
    ----------
    data : dict
        Tables ``beam``, ``gains``, ``profile``, ``simulation``.
    name : str
        Label of the scenario.

    Returns
    -------
    TrackScenario
        The scenario.
    """
    v = validate(data, SCHEMA)
    beam, gains, prof, sim = v["beam"], v["gains"], v["profile"], v["simulation"]
    omega_star = gains.pop("omega_star")
    groups = Groups(alpha1=beam["alpha1"], alpha2=beam["alpha2"],
                    omega_star=None if omega_star == "fundamental" else omega_star, **gains)
    return TrackScenario(
        groups=groups, modes=beam["modes"], normalization=beam["normalization"],
        antisymmetric=beam["antisymmetric"], variant=beam["variant"],
        profile_kind=prof["kind"], amplitude=prof["amplitude"],
        frequency=prof["frequency"], expression=prof["expression"],
        t_end=sim["t_end"], dt=sim["dt"], method=sim["method"], name=name)


def load_scenario(path: str | Path) -> TrackScenario:
    """Read and validate a scenario TOML file.

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    TrackScenario
        The scenario.

    Raises
    ------
    ConfigError
        If the file is missing, not TOML, or holds an invalid value.
    """
    return scenario_from_dict(read_toml(path, "scenario"), name=Path(path).stem)
