"""The model-B co-design problem file (``problems/design/locomotion*.toml``).

``[codesign] model = "B"`` marks the file (``mbopt codesign`` dispatches on it) and
``scenario`` names a path-following scenario (``problems/locomotion/*.toml``, relative
to the co-design file), which gives the model, path, target motion, initial placement,
the reference gains and leg stiffness (the basis of the Ritz approximation, see
:mod:`mbopt.jobs.codesign_locomotion.problems`) and its ``[optimal]`` force-rate bound. The
tables:

* ``[codesign]``: ``model, scenario, t_end`` (horizon, default the scenario's),
  ``dt_max, dt_min, growth`` (the mesh refined at ``t = 0``), ``degree`` (Radau),
  ``max_iter``;
* ``[design]``: ``alpha3_bounds, Lambda_bounds, L_bounds`` (one box per kind, applied to
  each diagonal entry), ``stiffness_price, stiffness_cost`` (``J_s``),
  ``thesis_alpha3`` (the stiffnesses to compare with);
* ``[head_force]``: ``enabled, weight_effort, weight_orientation, budget``
  (``"passivity"``: the passivity law's effort at the reference design, or
  ``"none"``);
* ``[gains]``: ``enabled, weight_effort``;
* ``[evidence]``: ``scan_points`` (the 1-D scan of ``alpha3``, log-spaced over the
  box), ``front_weights`` (effort weights of the gains front, may be empty).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mbopt.errors import ConfigError
from mbopt.io.schema import Key, Schema, validate
from mbopt.io.toml import read_toml
from mbopt.jobs.follow.scenario import FollowScenario, load_follow

__all__ = ["SCHEMA", "LocomotionCodesign", "load_codesign_locomotion",
           "locomotion_from_dict"]

_BOX = {"minimum": 1e-4, "strict": True, "maximum": 1e4, "length": (2,)}

#: The co-design file.
SCHEMA: Schema = {
    "codesign": {
        "model": Key("str", "B", choices=("B",), doc="marks a model-B co-design"),
        "scenario": Key("str", doc="path-following scenario, relative to this file"),
        "t_end": Key("float", None, minimum=0.0, strict=True, maximum=1e4),
        "dt_max": Key("float", 2.5, minimum=1e-3, maximum=1e3),
        "dt_min": Key("float", 0.02, minimum=1e-4, maximum=1e3),
        "growth": Key("float", 1.2, minimum=1.01, maximum=10.0),
        "degree": Key("int", 3, minimum=1, maximum=9),
        "max_iter": Key("int", 1000, minimum=1, maximum=100_000),
    },
    "design": {
        "alpha3_bounds": Key("floats", (0.1, 50.0), **_BOX),  # type: ignore[arg-type]
        "Lambda_bounds": Key("floats", (0.05, 20.0), **_BOX),  # type: ignore[arg-type]
        "L_bounds": Key("floats", (0.1, 200.0), **_BOX),  # type: ignore[arg-type]
        "stiffness_price": Key("float", 0.0, minimum=0.0, maximum=1e6),
        "stiffness_cost": Key("str", "inverse", choices=("linear", "inverse")),
        "thesis_alpha3": Key("floats", (20.0, 0.5), minimum=1e-4, strict=True,
                             maximum=1e4),
    },
    "head_force": {
        "enabled": Key("bool", True),
        "weight_effort": Key("float", 1e-3, minimum=0.0, maximum=1e6),
        "weight_orientation": Key("float", 0.1, minimum=0.0, maximum=1e6),
        "budget": Key("str", "passivity", choices=("passivity", "none")),
    },
    "gains": {
        "enabled": Key("bool", True),
        "weight_effort": Key("float", 1e-2, minimum=0.0, maximum=1e6),
    },
    "evidence": {
        "scan_points": Key("int", 21, minimum=0, maximum=1000),
        "front_weights": Key("floats", (), minimum=0.0, maximum=1e6),
    },
}


@dataclass(frozen=True)
class LocomotionCodesign:
    """A validated model-B co-design problem.

    Parameters
    ----------
    scenario : FollowScenario
        The path-following scenario (plant, reference design, initial placement).
    settings : dict
        The validated tables of :data:`SCHEMA` (``table -> key -> value``).
    name : str
        Label, usually the file name.
    """

    scenario: FollowScenario
    settings: dict[str, dict[str, Any]] = field(default_factory=dict)
    name: str = "locomotion"

    def __post_init__(self) -> None:
        if not isinstance(self.scenario, FollowScenario):
            raise ConfigError(f"scenario must be a FollowScenario, got "
                              f"{type(self.scenario).__name__}")
        if self.scenario.controller.variant != "consistent":
            raise ConfigError("codesign.scenario: the co-design needs the consistent "
                              "variant, got controller.variant = "
                              f"{self.scenario.controller.variant!r}")
        s = {k: dict(v) for k, v in self.settings.items()}
        for key in ("alpha3_bounds", "Lambda_bounds", "L_bounds"):
            lo, hi = s["design"][key]
            if not lo < hi:
                raise ConfigError(f"design.{key} must be [lo, hi] with lo < hi, got "
                                  f"[{lo:g}, {hi:g}]")
        cd = s["codesign"]
        if cd["dt_min"] > cd["dt_max"]:
            raise ConfigError(f"codesign.dt_min must not exceed codesign.dt_max = "
                              f"{cd['dt_max']:g}, got {cd['dt_min']:g}")
        if not (s["head_force"]["enabled"] or s["gains"]["enabled"]):
            raise ConfigError("head_force.enabled and gains.enabled are both false: "
                              "nothing to design")
        object.__setattr__(self, "settings", s)

    @property
    def t_end(self) -> float:
        """Horizon of the co-design."""
        t = self.settings["codesign"]["t_end"]
        return float(self.scenario.t_end if t is None else t)


def locomotion_from_dict(data: dict[str, Any], *, base: str | Path = ".",
                         name: str = "locomotion",
                         scenario: FollowScenario | None = None) -> LocomotionCodesign:
    """Validate a parsed co-design document.

    Parameters
    ----------
    data : dict
        The tables of the module docstring.
    base : str or Path
        Folder that ``codesign.scenario`` is relative to.
    name : str
        Label.
    scenario : FollowScenario, optional
        Use this scenario instead of reading ``codesign.scenario``.

    Returns
    -------
    LocomotionCodesign
        The problem.

    Raises
    ------
    ConfigError
        On an unknown table or key, a bad value (the message names ``table.key``) or
        an unreadable scenario.
    """
    v = validate(data, SCHEMA, what="co-design file")
    if scenario is None:
        path = Path(base) / v["codesign"]["scenario"]
        if not path.is_file():
            raise ConfigError(f"codesign.scenario: no file {str(path)!r}")
        try:
            scenario = load_follow(path)
        except ConfigError as exc:
            raise ConfigError(f"codesign.scenario ({path.name}): {exc}") from exc
    if scenario.controller.model.legs is not None:
        raise ConfigError(f"codesign.scenario: the model-B co-design designs one uniform "
                          f"alpha3, but {scenario.name!r} has "
                          f"{scenario.controller.model.legs.segments} leg segments")
    return LocomotionCodesign(scenario=scenario, settings=v, name=name)


def load_codesign_locomotion(path: str | Path) -> LocomotionCodesign:
    """Read and validate a model-B co-design file.

    Parameters
    ----------
    path : str or Path
        The TOML file.

    Returns
    -------
    LocomotionCodesign
        The problem.

    Raises
    ------
    ConfigError
        On an unknown table or key or a bad value (the message names the key).
    """
    p = Path(path)
    return locomotion_from_dict(read_toml(p, "co-design file"), base=p.parent, name=p.stem)
