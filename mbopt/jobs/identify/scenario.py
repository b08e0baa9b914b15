"""The experiment file of ``mbopt identify`` and ``mbopt simulate-sensor``.

The tables and keys are those of :mod:`mbopt.identification.experiment`; a key that
is absent takes the :class:`~mbopt.identification.experiment.Experiment` default.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mbopt.beam.modes import ALPHA1_RANGE, ALPHA2_RANGE
from mbopt.identification.experiment import DEFAULT_BOUNDS, ESTIMABLE, Experiment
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
    "input": {"kind": Key("str", None, choices=("boundary_force", "distributed_torque")),
              "amplitude": Key("float", None, minimum=-1e6, maximum=1e6),
              "t_on": Key("float", None, minimum=0.0, maximum=1e6),
              "t_off": Key("float", None, minimum=0.0, maximum=1e6)},
    "identify": {
        "bounds": Key("bounds_table", None, minimum=-1e6, maximum=1e6, choices=ESTIMABLE),
        "unknowns": Key("strs", None, choices=ESTIMABLE, length=(1, 2, 3, 4, 5)),
        "initial": Key("float_table", None, minimum=-1e6, maximum=1e6, choices=ESTIMABLE),
        "multistart": Key("int", None, minimum=0, maximum=100),
        "weighting": Key("str", None, choices=("scaled", "none")),
        "transcription": Key("str", None, choices=("multiple_shooting", "single_shooting")),
        "profile": Key("bool", None),
        "max_iter": Key("int", None, minimum=1, maximum=100_000),
    },
}
_RENAME = {"input.kind": "input_kind"}


def experiment_from_dict(data: dict[str, Any], *, name: str = "experiment") -> Experiment:
    """Validate a parsed TOML document into an :class:`Experiment`.

    Parameters
    ----------
    data : dict
        The tables of :mod:`mbopt.identification.experiment`.
    name : str
        Label.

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
    v = validate(data, SCHEMA, what="experiment")
    kw: dict[str, Any] = {"name": name}
    for table, keys in v.items():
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
    return experiment_from_dict(read_toml(path, "experiment"), name=Path(path).stem)
