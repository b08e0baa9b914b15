"""Reading a distributed design problem: the co-design tables plus ``[design]``.

``[beam]``, ``[gains]`` (damping only), ``[profile]`` and ``[codesign]`` are as in the
co-design files (``problems/design/valley.toml``); of ``[codesign]`` the design reads
``t_end``, ``alpha3_bounds``, ``alpha4_bounds`` (shared bounds, unless ``[design]``
gives per-segment ones), ``weight_stiffness`` and ``stiffness_cost`` (the price and
its form), ``margin``, ``certificate`` and ``weight_psi``; the trajectory keys
(``intervals``, ``degree``, ``transcription``, ``substeps``) are accepted and unused,
since the design NLP carries no trajectory. ``[design]`` holds ``segments``,
``parametrisation``, ``degree``, per-field bounds and start (one number or one per
segment), ``smoothness``, ``smoothness_order``, ``weight_terminal``, ``samples``,
``eigenvalues``, ``hessian``, the ``start`` rule and, with ``[[scenario]]`` tables
(a robust design, :mod:`mbopt.design.scenarios`), the ``aggregate``.

``[design] damping = true`` designs the leg damping too: fields ``alpha_w``,
``alpha_psi`` on the same segments, with ``alpha_w_lower/upper/start`` and
``alpha_psi_lower/upper/start`` (default bounds ``[codesign] alpha_w_bounds``,
``alpha_psi_bounds``, themselves defaulting to
:data:`~mbopt.jobs.codesign.scenario.DAMPING_BOUNDS`; default start the ``[gains]``
damping moved into the bounds, as the trajectory co-design starts) and the price
``[codesign] weight_damping int alpha_w^2 + alpha_psi^2 dx``. The ``[gains]`` damping
is then only the start (``omega_star`` still scales the dashpots).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from mbopt.design.problem import DesignProblem
from mbopt.design.segments import MAX_SEGMENTS, FieldDesign, SegmentDesign
from mbopt.errors import ConfigError
from mbopt.io.schema import Key, Schema, validate
from mbopt.io.toml import read_toml
from mbopt.jobs.codesign.formulation import FORMULATIONS
from mbopt.jobs.codesign.scenario import DAMPING_BOUNDS
from mbopt.jobs.track.scenario import PROFILE_SCHEMA
from mbopt.models.schema import BEAM_SCHEMA, GAIN_SCHEMA
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.profiles.profile import Profile

if TYPE_CHECKING:
    from mbopt.design.robust import RobustDesignProblem

__all__ = ["GRID", "SCHEMA", "design_from_dict", "load"]

#: The thesis's uniform grid (Tables 4.2, 4.3), for the ``start = "grid"`` rule.
GRID = ((1.0, 10.0, 100.0), (0.0, 20.0, 50.0))

_GAIN = 1e4
_bounds = {"minimum": 0.0, "maximum": _GAIN, "scalar": True}

#: The design file.
SCHEMA: Schema = {
    "beam": BEAM_SCHEMA,
    "gains": {k: GAIN_SCHEMA[k] for k in ("alpha_w", "alpha_psi", "omega_star")},
    "profile": PROFILE_SCHEMA,
    "codesign": {
        "t_end": Key("float", 50.0, minimum=0.0, strict=True, maximum=1e4),
        "intervals": Key("int", 100, minimum=1, maximum=2000, doc="unused here"),
        "degree": Key("int", 3, minimum=1, maximum=9, doc="unused here"),
        "alpha3_bounds": Key("floats", (1.0, 100.0), minimum=0.0, maximum=_GAIN,
                             length=(2,)),
        "alpha4_bounds": Key("floats", (0.0, 50.0), minimum=0.0, maximum=_GAIN,
                             length=(2,)),
        "weight_stiffness": Key("float", 0.0, minimum=0.0, maximum=1e6),
        "stiffness_cost": Key("str", "quadratic", choices=("quadratic", "linear")),
        "margin": Key("float", 0.0, minimum=0.0, maximum=1e3),
        "certificate": Key("bool", True),
        "weight_psi": Key("float", 0.0, minimum=0.0, maximum=1e6),
        "transcription": Key("str", "collocation", choices=("collocation", "exact"),
                             doc="unused here"),
        "substeps": Key("int", 8, minimum=2, maximum=200, doc="unused here"),
        "formulation": Key("str", "auto", choices=FORMULATIONS,
                           doc="design: the NLP over the design only (here)"),
        "design_damping": Key("bool", False, doc="read with [design] damping = true"),
        "alpha_w_bounds": Key("floats", DAMPING_BOUNDS, minimum=0.0, maximum=_GAIN,
                              length=(2,)),
        "alpha_psi_bounds": Key("floats", DAMPING_BOUNDS, minimum=0.0, maximum=_GAIN,
                                length=(2,)),
        "weight_damping": Key("float", 0.0, minimum=0.0, maximum=1e6,
                              doc="price of int alpha_w^2 + alpha_psi^2 dx"),
    },
    "design": {
        "segments": Key("int", 1, minimum=1, maximum=MAX_SEGMENTS),
        "parametrisation": Key("str", "constant", choices=("constant", "bspline")),
        "degree": Key("int", 3, minimum=1, maximum=5, doc="B-spline degree"),
        "alpha3_lower": Key("floats", None, **_bounds),  # type: ignore[arg-type]
        "alpha3_upper": Key("floats", None, **_bounds),  # type: ignore[arg-type]
        "alpha4_lower": Key("floats", None, **_bounds),  # type: ignore[arg-type]
        "alpha4_upper": Key("floats", None, **_bounds),  # type: ignore[arg-type]
        "alpha3_start": Key("floats", None, **_bounds),  # type: ignore[arg-type]
        "alpha4_start": Key("floats", None, **_bounds),  # type: ignore[arg-type]
        "damping": Key("bool", False, doc="design the leg damping alpha_w, alpha_psi too"),
        "alpha_w_lower": Key("floats", None, **_bounds),  # type: ignore[arg-type]
        "alpha_w_upper": Key("floats", None, **_bounds),  # type: ignore[arg-type]
        "alpha_w_start": Key("floats", None, **_bounds),  # type: ignore[arg-type]
        "alpha_psi_lower": Key("floats", None, **_bounds),  # type: ignore[arg-type]
        "alpha_psi_upper": Key("floats", None, **_bounds),  # type: ignore[arg-type]
        "alpha_psi_start": Key("floats", None, **_bounds),  # type: ignore[arg-type]
        "start": Key("str", "grid", choices=("grid", "middle", "given"),
                     doc="grid: the best uniform design of the thesis grid"),
        "smoothness": Key("float", 0.0, minimum=0.0, maximum=1e6),
        "smoothness_order": Key("int", 2, minimum=1, maximum=2),
        "weight_terminal": Key("float", 0.0, minimum=0.0, maximum=1e6),
        "samples": Key("int", 200, minimum=1, maximum=100_000,
                       doc="profile samples (time-varying profiles)"),
        "eigenvalues": Key("int", 0, minimum=0, maximum=20,
                           doc="0: the margin on tracked eigenvalue pairs; m: on the m "
                               "rightmost real parts"),
        "hessian": Key("str", "exact", choices=("exact", "limited-memory")),
        "aggregate": Key("str", "expected", choices=("expected", "worst"),
                         doc="with [[scenario]]: weighted mean or worst case"),
    },
}


def _profile(prof: dict[str, Any]) -> Profile:
    if prof["kind"] == "valley":
        return Profile.valley(amplitude=prof["amplitude"])
    if prof["kind"] == "valley_sin":
        return Profile.valley_sin(amplitude=prof["amplitude"], frequency=prof["frequency"])
    if prof.get("expression") is None:
        raise ConfigError("profile.kind = 'expression' needs profile.expression")
    return Profile(prof["expression"], name="expression")


def _set(data: dict[str, Any], dotted: str, value: Any) -> None:
    table, _, key = dotted.partition(".")
    if not key:
        raise ConfigError(f"override keys are 'table.key', got {dotted!r}")
    data.setdefault(table, {})[key] = value


def load(path: str | Path, overrides: dict[str, Any] | None = None
         ) -> DesignProblem | RobustDesignProblem:
    """Read a design file into a :class:`DesignProblem`.

    Parameters
    ----------
    path : str or Path
        The TOML file.
    overrides : dict, optional
        ``"table.key" -> value`` applied before validation (``{"design.segments": 32}``).

    Returns
    -------
    DesignProblem or RobustDesignProblem
        The problem (robust with ``[[scenario]]`` tables), its start chosen by
        ``design.start``.
    """
    data = read_toml(path, "design file")
    for k, v in (overrides or {}).items():
        _set(data, k, v)
    return design_from_dict(data, name=Path(path).stem)


def design_from_dict(data: dict[str, Any], *, name: str = "design"
                     ) -> DesignProblem | RobustDesignProblem:
    """Validate a design document and build its :class:`DesignProblem`.

    Parameters
    ----------
    data : dict
        The parsed TOML tables.
    name : str
        The scenario's name (for messages).

    Returns
    -------
    DesignProblem or RobustDesignProblem
        The problem, its start chosen by ``design.start``; robust
        (:func:`mbopt.design.scenarios.robust_from_dict`) with ``[[scenario]]`` tables.
    """
    if "scenario" in data:
        from mbopt.design.scenarios import robust_from_dict

        return robust_from_dict(data, name=name)
    v = validate(data, SCHEMA, what=f"design file {name!r}")
    beam, gains, cd, dz = v["beam"], v["gains"], v["codesign"], v["design"]
    model = ShapeTrackingModel(alpha1=beam["alpha1"], alpha2=beam["alpha2"], n=beam["modes"],
                               normalization=beam["normalization"],
                               antisymmetric=beam["antisymmetric"],
                               variant=beam["variant"])
    ws = model.omega1 if gains["omega_star"] == "fundamental" else gains["omega_star"]
    k = dz["segments"]

    def value(val: Any) -> Any:
        return val[0] if len(val) == 1 else np.asarray(val)

    def bound(name: str, i: int) -> Any:
        val = dz[name]
        return cd[f"{name.rsplit('_', 1)[0]}_bounds"][i] if val is None else value(val)

    def field(name: str, default_start: float | None = None) -> FieldDesign:
        lo, hi, st = bound(f"{name}_lower", 0), bound(f"{name}_upper", 1), dz[f"{name}_start"]
        if st is None and default_start is not None:  # the fixed damping, into the bounds
            st = np.clip(default_start, lo, hi)
        elif st is not None:
            st = value(st)
        return FieldDesign(name, k, lo, hi, st)

    damped: dict[str, Any] = {}
    if dz["damping"]:
        damped = {"alpha_w": field("alpha_w", gains["alpha_w"]),
                  "alpha_psi": field("alpha_psi", gains["alpha_psi"]),
                  "damping_price": cd["weight_damping"]}
    design = SegmentDesign(segments=k, alpha3=field("alpha3"), alpha4=field("alpha4"),
                           parametrisation=dz["parametrisation"], degree=dz["degree"],
                           price=cd["weight_stiffness"], price_form=cd["stiffness_cost"],
                           smoothness=dz["smoothness"],
                           smoothness_order=dz["smoothness_order"], **damped)
    problem = DesignProblem(
        model=model, design=design, profile=_profile(v["profile"]), t_end=cd["t_end"],
        damping=(gains["alpha_w"], gains["alpha_psi"], ws), weight_psi=cd["weight_psi"],
        weight_terminal=dz["weight_terminal"],
        margin=cd["margin"] if cd["certificate"] else None, samples=dz["samples"],
        eigenvalues=dz["eigenvalues"], hessian=dz["hessian"])
    if dz["start"] == "grid":
        return _grid_start(problem)
    if dz["start"] == "middle":
        return problem.with_start((design.lower + design.upper) / 2)
    return problem


_P = TypeVar("_P", "DesignProblem", "RobustDesignProblem")


def _grid_start(problem: _P) -> _P:
    """Start from the best uniform design of the thesis grid (clipped to the bounds)."""
    d = problem.design
    best, xbest, pair = float("inf"), (d.lower + d.upper) / 2, None
    for a3 in GRID[0]:
        for a4 in GRID[1]:
            x = np.clip(d.uniform(a3, a4), d.lower, d.upper)
            val = problem.evaluate(x)
            if val < best:
                best, xbest, pair = val, x, (a3, a4)
    if pair is None:
        return problem.with_start(xbest)
    fields = d.split(xbest)
    baseline = {"design": {"alpha3": float(np.clip(pair[0], d.lower[0], d.upper[0])),
                           **{n: float(v[0]) for n, v in fields.items() if n != "alpha3"}},
                "tracking_cost": best - problem.regularisation(xbest), "cost": best,
                "spectral_abscissa": problem.margin_met(xbest)[1]}
    return problem.with_start(xbest, baseline=baseline)
