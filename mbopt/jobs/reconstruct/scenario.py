"""The ``mbopt reconstruct`` scenario: model A's beam and legs, and the inverse problem.

::

    [beam]                       # as for mbopt track, plus
    rigid = true                 # rigid-body modes: the profile's mean and tilt observable
    [gains]                      # as for mbopt track (the legs the body walks with)
    [reconstruct]
    mode = "static"              # or "moving"
    terms = 8                    # shifted Legendre polynomials
    prior_scale = 0.1            # expected RMS depth of the substrate (body lengths)
    smoothness_length = 0.2      # length over which it bends
    time_scale = 1.0             # moving: time over which it changes
    initial = "equilibrium"      # moving: the body starts at rest on eta(x, t0)
    noise_w = 1e-4               # standard deviation of one reading
    noise_psi = 1e-4
    lower = -1.0                 # optional bounds on eta
    upper = 1.0
    level = 0.95
    grid = 101

Unknown tables or keys are errors.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mbopt.beam.groups import Groups
from mbopt.errors import ConfigError
from mbopt.io.schema import Key, Schema, validate
from mbopt.io.toml import read_toml
from mbopt.models.schema import BEAM_SCHEMA, GAIN_SCHEMA
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.reconstruct.basis import MAX_TERMS, ProfileBasis
from mbopt.reconstruct.static import Prior

__all__ = ["SCHEMA", "ReconstructScenario", "load_reconstruct", "reconstruct_from_dict"]

#: The ``mbopt reconstruct`` scenario file.
SCHEMA: Schema = {
    "beam": {**BEAM_SCHEMA, "rigid": Key("bool", True, doc="include rigid-body modes")},
    "gains": GAIN_SCHEMA,
    "reconstruct": {
        "mode": Key("str", "static", choices=("static", "moving")),
        "terms": Key("int", 8, minimum=1, maximum=MAX_TERMS),
        "prior_scale": Key("float", 0.1, minimum=0.0, strict=True, maximum=10.0),
        "smoothness_length": Key("float", 0.2, minimum=0.0, maximum=10.0),
        "time_scale": Key("float", 1.0, minimum=0.0, maximum=1e6),
        "initial": Key("str", "equilibrium", choices=("equilibrium", "rest")),
        "noise_w": Key("float", 1e-4, minimum=0.0, strict=True, maximum=10.0),
        "noise_psi": Key("float", 1e-4, minimum=0.0, strict=True, maximum=10.0),
        "lower": Key("float", None, minimum=-10.0, maximum=10.0),
        "upper": Key("float", None, minimum=-10.0, maximum=10.0),
        "level": Key("float", 0.95, minimum=0.5, maximum=0.9999),
        "grid": Key("int", 101, minimum=3, maximum=10001),
    },
}


@dataclass(frozen=True)
class ReconstructScenario:
    """A validated reconstruction scenario.

    Parameters
    ----------
    beam : dict
        The ``[beam]`` table (validated).
    gains : Groups
        Beam groups and leg gains.
    settings : dict
        The ``[reconstruct]`` table (validated).
    name : str
        Label, usually the file name.
    """

    beam: dict[str, Any]
    gains: Groups
    settings: dict[str, Any]
    name: str = "scenario"

    def __post_init__(self) -> None:
        lo, hi = self.settings.get("lower"), self.settings.get("upper")
        if lo is not None and hi is not None and not lo < hi:
            raise ConfigError(f"reconstruct.lower must be < reconstruct.upper, got "
                              f"{lo:g} >= {hi:g}")

    def model(self) -> ShapeTrackingModel:
        """Model A of the scenario.

        Returns
        -------
        ShapeTrackingModel
            With the scenario's basis options.
        """
        b = self.beam
        return ShapeTrackingModel(alpha1=b["alpha1"], alpha2=b["alpha2"], n=b["modes"],
                                  normalization=b["normalization"],
                                  antisymmetric=b["antisymmetric"],
                                  variant=b["variant"], rigid=b["rigid"])

    def basis(self) -> ProfileBasis:
        """The profile basis.

        Returns
        -------
        ProfileBasis
            ``terms`` shifted Legendre polynomials.
        """
        return ProfileBasis(terms=self.settings["terms"])

    def prior(self) -> Prior:
        """The smoothness prior.

        Returns
        -------
        Prior
            From ``prior_scale`` and ``smoothness_length``.
        """
        return Prior(scale=self.settings["prior_scale"],
                     length=self.settings["smoothness_length"])


def reconstruct_from_dict(data: dict[str, Any], *,
                          name: str = "scenario") -> ReconstructScenario:
    """Validate a parsed reconstruction document into a :class:`ReconstructScenario`.

    Parameters
    ----------
    data : dict
        Tables ``beam``, ``gains``, ``reconstruct``.
    name : str
        Label.

    Returns
    -------
    ReconstructScenario
        The scenario.

    Raises
    ------
    ConfigError
        For an unknown key, a bad value or an unstable leg design.
    """
    v = validate(data, SCHEMA)
    g = v["gains"]
    ws = None if g["omega_star"] == "fundamental" else g["omega_star"]
    groups = Groups(alpha1=v["beam"]["alpha1"], alpha2=v["beam"]["alpha2"],
                    alpha3=g["alpha3"], alpha4=g["alpha4"], alpha_w=g["alpha_w"],
                    alpha_psi=g["alpha_psi"], omega_star=ws)
    return ReconstructScenario(beam=v["beam"], gains=groups, settings=v["reconstruct"],
                               name=name)


def load_reconstruct(path: str | Path) -> ReconstructScenario:
    """Read and validate a reconstruction scenario.

    Parameters
    ----------
    path : str or Path
        TOML file.

    Returns
    -------
    ReconstructScenario
        The scenario.

    Raises
    ------
    ConfigError
        For an unknown key, a bad value or an unstable leg design.
    """
    p = Path(path)
    return reconstruct_from_dict(read_toml(p, "scenario"), name=p.stem)
