"""The experiment file of ``mbopt identify`` and ``mbopt simulate-sensor``.

The tables and keys are those of :mod:`mbopt.identification.experiment`; a key that
is absent takes the :class:`~mbopt.identification.experiment.Experiment` default.
With ``[physical]`` the beam's groups follow from its SI properties, and with
``[data] units = "SI"`` every time, position, deflection and load of the file (and of
the data) is in SI units and converted here
(:class:`~mbopt.identification.units.PhysicalProperties`).  ``[input]`` may be one
table or several ``[[input]]`` tables (:mod:`mbopt.identification.inputs`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mbopt.beam.ranges import ALPHA1_RANGE, ALPHA2_RANGE
from mbopt.errors import ConfigError
from mbopt.identification.csv_layouts import DataLayout
from mbopt.identification.experiment import DEFAULT_BOUNDS, ESTIMABLE, Experiment
from mbopt.identification.inputs import KINDS, SIGNALS, Load
from mbopt.identification.units import PhysicalProperties
from mbopt.io.schema import Key, Schema, validate
from mbopt.io.toml import read_toml

__all__ = ["SCHEMA", "experiment_from_dict", "load_experiment"]


#: The experiment file. ``None`` defaults mean "the Experiment's own default".
SCHEMA: Schema = {
    "beam": {"alpha1": Key("float", None, minimum=ALPHA1_RANGE[0], maximum=ALPHA1_RANGE[1]),
             "alpha2": Key("float", None, minimum=ALPHA2_RANGE[0], maximum=ALPHA2_RANGE[1]),
             "modes": Key("int", None, minimum=1, maximum=20),
             "basis": Key("str", None, choices=("elastic", "with_rigid"))},
    "coupling": {"alpha3": Key("float", None, minimum=0.0, maximum=1e6),
                 "alpha4": Key("float", None, minimum=0.0, maximum=1e6)},
    "damping": {"alpha_w": Key("float", None, minimum=0.0, maximum=1e6),
                "alpha_psi": Key("float", None, minimum=0.0, maximum=1e6),
                "omega_star": Key("float_or_choice", None, minimum=0.0, strict=True,
                                  maximum=1e6, choices=("fundamental",))},
    "substrate": {"depth": Key("float_or_choice", None, minimum=0.0, strict=True,
                               maximum=1e6, doc="a number or an expression in x")},
    "input": {"kind": Key("str", None, choices=KINDS),
              "amplitude": Key("float", None, minimum=-1e12, maximum=1e12),
              "t_on": Key("float", None, minimum=0.0, maximum=1e6),
              "t_off": Key("float", None, minimum=0.0, maximum=1e6),
              "position": Key("float", None, minimum=0.0, maximum=1e6),
              "distribution": Key("str", None),
              "signal": Key("str", None, choices=SIGNALS),
              "column": Key("str", None),
              "file": Key("str", None),
              "interpolation": Key("str", None, choices=("linear", "zoh")),
              "expression": Key("str", None),
              "sample_step": Key("float", None, minimum=0.0, strict=True, maximum=1e6)},
    "physical": {k: Key("float", None, minimum=0.0, strict=True, maximum=1e15)
                 for k in ("E", "G", "shear_factor", "rho", "area", "inertia", "length",
                           "omega_bar", "depth")}
    | {k: Key("float", None, minimum=0.0, maximum=1e15)
       for k in ("leg_stiffness", "leg_rotational_stiffness", "damping_w", "damping_psi")},
    "measurement": {
        "sensors": Key("floats", None, minimum=0.0, maximum=1.0, length=tuple(range(1, 101)),
                       doc="planned sensor positions"),
        "with_psi": Key("bool", None, doc="whether psi is measured too"),
        "rate": Key("float", None, minimum=0.0, strict=True, maximum=1e4),
        "t_end": Key("float", None, minimum=0.0, strict=True, maximum=1e5),
        "noise": Key("float", None, minimum=0.0, maximum=1.0)},
    "data": {"units": Key("str", None, choices=("model", "SI")),
             "layout": Key("str", None, choices=("auto", "long", "wide")),
             "time": Key("str", None),
             "ignore": Key("strs", None),
             "time_origin": Key("float", None, minimum=-1e12, maximum=1e12)},
    "identify": {
        "bounds": Key("bounds_table", None, minimum=-1e6, maximum=1e6, choices=ESTIMABLE),
        "unknowns": Key("strs", None, choices=ESTIMABLE, length=(1, 2, 3, 4, 5)),
        "initial": Key("float_table", None, minimum=-1e6, maximum=1e6, choices=ESTIMABLE),
        "multistart": Key("int", None, minimum=0, maximum=100),
        "screen": Key("int", None, minimum=0, maximum=4096),
        "weighting": Key("str", None, choices=("scaled", "none")),
        "transcription": Key("str", None, choices=("multiple_shooting", "single_shooting")),
        "profile": Key("bool", None),
        "max_iter": Key("int", None, minimum=1, maximum=100_000),
        "level": Key("float", None, minimum=0.0, strict=True, maximum=0.999999),
        "estimate_initial_state": Key("bool", None),
        "interval": Key("str", None, choices=("log", "linear")),
    },
}
_RENAME = {"input.kind": "input_kind"}
#: [input] keys beyond the thesis's step (kind, amplitude, t_on, t_off)
_NEW_INPUT = ("position", "distribution", "signal", "column", "file", "interpolation",
              "expression", "sample_step")
_REQUIRED_PHYSICAL = ("E", "G", "shear_factor", "rho", "area", "inertia", "length")


def _data_columns(data: dict[str, Any]) -> tuple[dict[str, Any], dict[str, str]]:
    """Take ``[data] columns`` (a table name -> label, checked by DataLayout) out."""
    sect = data.get("data")
    if not isinstance(sect, dict) or "columns" not in sect:
        return data, {}
    cols = sect["columns"]
    if not isinstance(cols, dict) or not all(isinstance(v, str) for v in cols.values()):
        raise ConfigError(f"data.columns must be an inline table of column name = 'w@X' or "
                          f"'psi@X', got {cols!r}")
    rest = {k: v for k, v in sect.items() if k != "columns"}
    return {**data, "data": rest}, dict(cols)


def _inputs(data: dict[str, Any]) -> tuple[dict[str, Any], list[dict[str, Any]] | None]:
    """Validate ``[input]`` or ``[[input]]``; ``None`` when it is the thesis's step."""
    sect = data.get("input")
    if sect is None:
        return data, None
    tables = sect if isinstance(sect, list) else [sect]
    out = []
    for i, tab in enumerate(tables):
        if not isinstance(tab, dict):
            raise ConfigError(f"experiment: [input] must be a table, got {tab!r}")
        where = "input" if len(tables) == 1 else f"input[{i}]"
        v = validate({"input": tab}, {"input": SCHEMA["input"]}, what="experiment")["input"]
        out.append({**v, "_where": where})
    classic = (not isinstance(sect, list)
               and not any(out[0].get(k) is not None for k in _NEW_INPUT)
               and (out[0].get("kind") in (None, "boundary_force", "distributed_torque")))
    if classic:
        return data, None
    return {k: v for k, v in data.items() if k != "input"}, out


def _load(spec: dict[str, Any], *, physical: PhysicalProperties | None, si: bool,
          base_dir: Path | None, layout: DataLayout) -> Load:
    """One load from its validated keys, converted from SI units if ``si``."""
    kind = spec.get("kind") or "boundary_force"
    signal = spec.get("signal") or "step"
    amplitude = 1.0 if spec.get("amplitude") is None else float(spec["amplitude"])
    t_on = 0.0 if spec.get("t_on") is None else float(spec["t_on"])
    t_off = 20.0 if spec.get("t_off") is None else float(spec["t_off"])
    position = spec.get("position")
    sample_step = spec.get("sample_step")
    time_scale = 1.0
    if si:
        assert physical is not None  # checked by the caller
        amplitude /= physical.load_scale(kind)
        tau = physical.tau
        t_on, t_off, time_scale = t_on / tau, t_off / tau, tau
        if position is not None:
            position = position / physical.length
        if sample_step is not None:
            sample_step = sample_step / tau
    series_t: tuple[float, ...] = ()
    series_v: tuple[float, ...] = ()
    column = spec.get("column")
    if spec.get("file") is not None:
        if signal != "series":
            raise ConfigError(f"{spec['_where']}.file needs signal = 'series', got {signal!r}")
        series_t, series_v, column = _read_series(spec["file"], column, base_dir=base_dir,
                                                  layout=layout, physical=physical, si=si)
    elif column is not None and signal != "series":
        raise ConfigError(f"{spec['_where']}.column needs signal = 'series', got {signal!r}")
    kw: dict[str, Any] = {"kind": kind, "amplitude": amplitude, "signal": signal,
                          "t_on": t_on, "t_off": t_off, "position": position,
                          "column": column, "series_t": series_t, "series_v": series_v,
                          "interpolation": spec.get("interpolation") or "linear",
                          "expression": spec.get("expression"), "time_scale": time_scale}
    if spec.get("distribution") is not None:
        kw["distribution"] = spec["distribution"]
    if sample_step is not None:
        kw["sample_step"] = sample_step
    return Load(**kw)


def _read_series(file: str, column: str | None, *, base_dir: Path | None, layout: DataLayout,
                 physical: PhysicalProperties | None, si: bool
                 ) -> tuple[tuple[float, ...], tuple[float, ...], str]:
    """A load series from its own CSV file: a time column and one value column."""
    import numpy as np

    from mbopt.identification.csv_layouts import parse_table
    from mbopt.io.text import read_text

    p = Path(file)
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    table = parse_table(read_text(p, "load series"), p.name)
    tcol = layout.time if layout.time in table.header else "t"
    if tcol not in table.header:
        raise ConfigError(f"load series {p.name!r} lacks the time column {layout.time!r}; got "
                          f"{','.join(table.header)}")
    others = [h for h in table.header if h != tcol]
    if column is None:
        if len(others) != 1:
            raise ConfigError(f"load series {p.name!r} has columns {others}; name the load's "
                              "with input.column")
        column = others[0]
    if column not in table.header:
        raise ConfigError(f"load series {p.name!r} lacks column {column!r}; got "
                          f"{','.join(table.header)}")
    t = table.columns[tcol] - layout.time_origin
    if si and physical is not None:
        t = t / physical.tau
    v = table.columns[column]
    order = np.argsort(t, kind="stable")
    return tuple(t[order].tolist()), tuple(v[order].tolist()), column


def experiment_from_dict(data: dict[str, Any], *, name: str = "experiment",
                         base_dir: str | Path | None = None) -> Experiment:
    """Validate a parsed TOML document into an :class:`Experiment`.

    Parameters
    ----------
    data : dict
        The tables of :mod:`mbopt.identification.experiment`.
    name : str
        Label.
    base_dir : str or Path, optional
        Folder that relative ``input.file`` paths are relative to (the experiment
        file's).

    Returns
    -------
    Experiment
        The experiment.
    """
    if "substrate" in data and isinstance(data["substrate"], dict) and isinstance(
            data["substrate"].get("depth"), str):
        # an expression in x: checked by the Experiment's parser, not by the schema
        data = {**data, "substrate": {**data["substrate"]}}
        depth = data["substrate"].pop("depth")
    else:
        depth = None
    data, columns = _data_columns(data)
    data, inputs = _inputs(data)
    v = validate(data, SCHEMA, what="experiment")
    kw: dict[str, Any] = {"name": name}
    for table, keys in v.items():
        if table in ("physical", "data"):
            continue
        if table == "measurement":
            kw["measurement"] = {k: val for k, val in keys.items() if val is not None}
            continue
        for k, val in keys.items():
            if val is None:
                continue
            kw[_RENAME.get(f"{table}.{k}", k)] = val
    if depth is not None:
        kw["depth"] = depth
    if kw.get("omega_star") == "fundamental":
        kw["omega_star"] = None
    if "bounds" in kw:
        kw["bounds"] = {**{k: DEFAULT_BOUNDS[k] for k in ("beta1", "beta2", "beta_mu")},
                        **kw["bounds"]}
    phys_keys = {k: val for k, val in v["physical"].items() if val is not None}
    physical = None
    if phys_keys:
        missing = [k for k in _REQUIRED_PHYSICAL if k not in phys_keys]
        if missing:
            raise ConfigError(f"experiment: [physical] needs {missing} too (all of "
                              f"{list(_REQUIRED_PHYSICAL)})")
        physical = PhysicalProperties(**phys_keys)
        for field, val in physical.overrides().items():
            if field in kw:
                raise ConfigError(f"experiment: {field} is given both directly and by the "
                                  "[physical] properties; give one of them")
            kw[field] = val
        kw["physical"] = physical
    dkw = {k: val for k, val in v["data"].items() if val is not None}
    if columns:
        dkw["columns"] = columns
    layout = DataLayout(**dkw)
    kw["data_layout"] = layout
    si = layout.units == "SI"
    if si and physical is None:
        raise ConfigError("experiment: [data] units = 'SI' needs the beam's [physical] "
                          "properties")
    if inputs is None and si:
        # the thesis's step, in SI units
        inputs = [{**v.get("input", {}), "_where": "input"}] if "input" in data else \
            [{"_where": "input"}]
        for k in ("input_kind", "amplitude", "t_on", "t_off"):
            kw.pop(k, None)
    if inputs is not None:
        bdir = None if base_dir is None else Path(base_dir)
        kw["loads"] = tuple(_load(spec, physical=physical, si=si, base_dir=bdir,
                                  layout=layout) for spec in inputs)
        first = kw["loads"][0]
        if first.signal == "step" and first.kind in ("boundary_force", "distributed_torque"):
            kw.update(input_kind=first.kind, amplitude=first.amplitude, t_on=first.t_on,
                      t_off=first.t_off)
    return Experiment(**kw)


def load_experiment(path: str | Path | None) -> Experiment:
    """Read an experiment TOML (``None``: all thesis defaults).

    Parameters
    ----------
    path : str or Path or None
        The file.

    Returns
    -------
    Experiment
        The experiment.
    """
    if path is None:
        return Experiment(name="defaults")
    return experiment_from_dict(read_toml(path, "experiment"), name=Path(path).stem,
                                base_dir=Path(path).resolve().parent)
