"""Reading a robust design file: the nominal design file plus ``[[scenario]]`` tables.

Each ``[[scenario]]`` table overrides parts of the nominal file (the tables around
it, :mod:`mbopt.design.scenario`): ``name``, ``weight``, the profile keys ``kind``,
``amplitude``, ``frequency``, ``expression`` (``[profile]``), ``t_end``
(``[codesign]``), ``alpha1``, ``alpha2`` (``[beam]``), ``alpha_w``, ``alpha_psi``
(``[gains]``). A key a scenario leaves out keeps the nominal value. ``[design]
aggregate = "expected" | "worst"`` chooses the aggregate
(:class:`~mbopt.design.robust.RobustDesignProblem`); the start rule (``[design]
start``) is applied to the robust objective.
"""

from __future__ import annotations

import copy
from dataclasses import replace
from typing import Any

from mbopt.design.robust import RobustDesignProblem
from mbopt.errors import ConfigError
from mbopt.io.schema import Key, Schema, validate
from mbopt.jobs.track.scenario import PROFILE_SCHEMA
from mbopt.models.schema import BEAM_SCHEMA, GAIN_SCHEMA

__all__ = ["MAX_SCENARIOS", "SCENARIO_SCHEMA", "robust_from_dict", "split_scenarios"]

#: Most ``[[scenario]]`` tables in one file.
MAX_SCENARIOS = 256

#: Where each overriding key goes in the nominal document.
_TARGET = {**dict.fromkeys(("kind", "amplitude", "frequency", "expression"), "profile"),
           "t_end": "codesign", "alpha1": "beam", "alpha2": "beam", "alpha_w": "gains",
           "alpha_psi": "gains"}


def _override(key: Key) -> Key:
    return replace(key, default=None)


#: One ``[[scenario]]`` table of a robust design file (absent keys: the nominal value).
SCENARIO_SCHEMA: Schema = {"scenario": {
    "name": Key("str", "", max_length=80),
    "weight": Key("float", 1.0, minimum=0.0, strict=True, maximum=1e6),
    **{k: _override(PROFILE_SCHEMA[k]) for k in ("kind", "amplitude", "frequency",
                                                 "expression")},
    "t_end": Key("float", None, minimum=0.0, strict=True, maximum=1e4,
                 doc="horizon (default: [codesign] t_end)"),
    "alpha1": _override(BEAM_SCHEMA["alpha1"]),
    "alpha2": _override(BEAM_SCHEMA["alpha2"]),
    "alpha_w": _override(GAIN_SCHEMA["alpha_w"]),
    "alpha_psi": _override(GAIN_SCHEMA["alpha_psi"]),
}}


def split_scenarios(data: dict[str, Any]) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The nominal document and the validated ``[[scenario]]`` tables.

    Parameters
    ----------
    data : dict
        The parsed TOML tables.

    Returns
    -------
    nominal : dict
        ``data`` without ``scenario`` (a shallow copy).
    scenarios : list of dict
        Each table validated (:data:`SCENARIO_SCHEMA`), absent keys ``None``.

    Raises
    ------
    ConfigError
        If ``scenario`` is not a non-empty array of at most :data:`MAX_SCENARIOS`
        tables, or a table has an unknown key or a bad value.
    """
    nominal = {k: v for k, v in data.items() if k != "scenario"}
    raw = data.get("scenario", [])
    if not isinstance(raw, list) or not raw or not all(isinstance(t, dict) for t in raw):
        raise ConfigError(f"[[scenario]] must be a non-empty array of tables, got "
                          f"{type(raw).__name__}")
    if len(raw) > MAX_SCENARIOS:
        raise ConfigError(f"at most {MAX_SCENARIOS} [[scenario]] tables, got {len(raw)}")
    out = []
    for i, t in enumerate(raw):
        s = validate({"scenario": t}, SCENARIO_SCHEMA, what=f"[[scenario]] {i}")["scenario"]
        out.append(dict(s, name=s["name"] or f"scenario{i}"))
    names = [s["name"] for s in out]
    if len(set(names)) != len(names):
        raise ConfigError(f"[[scenario]] names must be distinct, got {names}")
    return nominal, out


def robust_from_dict(data: dict[str, Any], *, name: str = "design") -> RobustDesignProblem:
    """Validate a robust design document and build its :class:`RobustDesignProblem`.

    Parameters
    ----------
    data : dict
        The parsed TOML tables, with ``[[scenario]]`` tables.
    name : str
        The file's name (for messages).

    Returns
    -------
    RobustDesignProblem
        The problem, its start chosen by ``design.start`` on the robust objective.
    """
    from mbopt.design.scenario import SCHEMA, _grid_start, design_from_dict

    nominal, scenarios = split_scenarios(data)
    dz = validate(nominal, SCHEMA, what=f"design file {name!r}")["design"]
    problems = []
    for s in scenarios:
        doc = copy.deepcopy(nominal)
        for key, table in _TARGET.items():
            if s[key] is not None:
                doc.setdefault(table, {})[key] = s[key]
        doc.setdefault("design", {})["start"] = "given"
        problems.append(design_from_dict(doc, name=f"{name}: scenario {s['name']!r}"))
    robust = RobustDesignProblem(problems=tuple(problems),  # type: ignore[arg-type]
                                 weights=tuple(s["weight"] for s in scenarios),
                                 aggregate=dz["aggregate"],
                                 scenario_names=tuple(s["name"] for s in scenarios),
                                 hessian=dz["hessian"])
    if dz["start"] == "grid":
        return _grid_start(robust)
    if dz["start"] == "middle":
        return robust.with_start((robust.design.lower + robust.design.upper) / 2)
    return robust
