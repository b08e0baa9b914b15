"""Path-following scenarios (model B, ``problems/locomotion/*.toml``).

Groups are in mbopt's (chapter 4) convention and converted to chapter 5's.
``[path] kind = "thesis"`` is eq 5.80; ``[initial] offset`` is added to the target's
rigid state at ``t = 0`` (``[dx, dy, dtheta]``). The target moves at ``[motion]
speed``, or at the forward speed ``v = omega r`` of a ``[gait]`` (``omega, radius,
legs_per_wave, wavelength``; eqs 2.1-2.4), not both. ``[legs] alpha3`` is one number
(uniform legs) or a list of ``K`` stiffnesses per segment from the tail (``X1 = 0``) to
the head (:func:`leg_field`, :class:`mbopt.models.legs.LegField`). ``[optimal]`` configures
``mbopt follow --controller optimal`` (:class:`mbopt.control.optimal.HeadForceOCP`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt.beam.groups import Groups
from mbopt.beam.ranges import ALPHA1_RANGE, ALPHA2_RANGE
from mbopt.control.passivity import PathFollowing
from mbopt.errors import ConfigError
from mbopt.geometry.curves import PlanarCurve
from mbopt.io.schema import Key, Schema, validate
from mbopt.io.toml import read_toml
from mbopt.models.floating import FloatingFrameModel
from mbopt.models.legs import LegField
from mbopt.mpc.head_force import MPC_SCHEMA

__all__ = ["MAX_SAMPLES", "SCHEMA", "FollowScenario", "leg_field", "load_follow"]

#: Most output samples a run may ask for.
MAX_SAMPLES = 100_000

#: The ``mbopt follow`` scenario file.
SCHEMA: Schema = {
    "beam": {"alpha1": Key("float", 0.1, minimum=ALPHA1_RANGE[0], maximum=ALPHA1_RANGE[1]),
             "alpha2": Key("float", 1000.0, minimum=ALPHA2_RANGE[0], maximum=ALPHA2_RANGE[1]),
             "modes": Key("int", 1, minimum=1, maximum=7)},
    "legs": {"alpha3": Key("floats", 20.0, minimum=0.0, maximum=1e4, scalar=True,
                           doc="a number (uniform legs) or one per segment, tail to head"),
             "segments": Key("int", None, minimum=1, maximum=4096),
             "parametrisation": Key("str", "constant", choices=("constant", "bspline")),
             "degree": Key("int", 3, minimum=1, maximum=5),
             "allow_unresolved": Key("bool", False)},
    "path": {"kind": Key("str", "thesis", choices=("thesis",), doc="eq 5.80"),
             "s_end": Key("float", 15.0, minimum=0.0, strict=True, maximum=1e3)},
    "motion": {"speed": Key("float", None, minimum=1e-4, maximum=10.0),
               "s0": Key("float", 0.0, minimum=0.0, maximum=1e3)},
    "gains": {"Lambda": Key("floats", (1.0, 1.0, 1.0), minimum=1e-6, maximum=1e6,
                            length=(3,)),
              "L": Key("floats", (4.0, 10.0, 20.0), minimum=1e-6, maximum=1e6,
                       length=(3,))},
    "simulation": {"t_end": Key("float", None, minimum=0.0, strict=True, maximum=1e5),
                   "samples": Key("int", 301, minimum=2, maximum=MAX_SAMPLES)},
    "initial": {"offset": Key("floats", (0.0, 0.0, 0.0), minimum=-10.0, maximum=10.0,
                              length=(3,))},
    "gait": {"omega": Key("float", None, minimum=1e-6, maximum=1e3),
             "radius": Key("float", None, minimum=1e-6, maximum=10.0),
             "legs_per_wave": Key("int", 4, minimum=2, maximum=1000),
             "wavelength": Key("float", 0.25, minimum=1e-6, maximum=1e3)},
    "controller": {"variant": Key("str", "consistent", choices=("consistent", "thesis"))},
    "optimal": {
        "transcription": Key("str", "collocation",
                             choices=("collocation", "multiple-shooting")),
        "substeps": Key("int", 4, minimum=1, maximum=100),
        "degree": Key("int", 3, minimum=1, maximum=9),
        "dt_max": Key("float", 2.5, minimum=1e-3, maximum=1e4),
        "dt_min": Key("float", 0.02, minimum=1e-4, maximum=1e4),
        "growth": Key("float", 1.2, minimum=1.01, maximum=10.0),
        "force_bound": Key("floats", None, minimum=0.0, strict=True, maximum=1e6,
                           length=(3,), scalar=True),
        "force_rate": Key("floats", None, minimum=0.0, strict=True, maximum=1e6,
                          length=(3,), scalar=True),
        "weight_orientation": Key("float", 0.1, minimum=0.0, maximum=1e6),
        "weight_effort": Key("float", 1e-3, minimum=0.0, maximum=1e6),
        "effort_budget": Key("float", None, minimum=0.0, strict=True, maximum=1e12),
        "newton_steps": Key("int", 6, minimum=1, maximum=50),
        "max_iter": Key("int", 500, minimum=1, maximum=100_000),
        "execution": Key("str", "tracking", choices=("tracking", "open-loop")),
        "effort_margin": Key("float", 1e-3, minimum=0.0, maximum=0.5),
        "window": Key("float", 60.0, minimum=0.0, maximum=1e5,
                      doc="transient solved by the OCP; the head is held on the path "
                          "after it (0: the whole horizon)"),
    },
    "mpc": MPC_SCHEMA,
}


@dataclass(frozen=True)
class FollowScenario:
    """A validated path-following scenario.

    Parameters
    ----------
    controller : PathFollowing
        The closed loop (plant, path, target motion and gains).
    t_end : float
        Horizon.
    samples : int
        Number of output samples.
    xi0 : ndarray
        Initial rigid state ``(d1, d2, theta)``.
    optimal : dict
        The validated ``[optimal]`` table.
    mpc : dict
        The validated ``[mpc]`` table (``mbopt follow --controller mpc``).
    name : str
        Label, usually the file name.
    """

    controller: PathFollowing
    t_end: float
    samples: int
    xi0: NDArray[np.float64]
    optimal: dict[str, Any] = field(default_factory=dict)
    mpc: dict[str, Any] = field(default_factory=dict)
    name: str = "scenario"

    def __post_init__(self) -> None:
        xi0 = np.array(self.xi0, dtype=float)
        if xi0.shape != (3,) or not np.all(np.isfinite(xi0)):
            raise ConfigError(f"xi0 must be 3 finite numbers, got {xi0.tolist()}")
        xi0.setflags(write=False)
        object.__setattr__(self, "xi0", xi0)
        object.__setattr__(self, "optimal", dict(self.optimal))
        object.__setattr__(self, "mpc", dict(self.mpc))


def leg_field(legs: dict[str, Any]) -> LegField | None:
    """The ``[legs]`` table as a per-segment field, or ``None`` for uniform legs.

    ``alpha3`` is one number (uniform legs, or ``segments`` equal coefficients) or a
    list of ``K`` coefficients from the tail to the head; ``segments``, if given, must
    match the list's length. A single value on one segment is today's uniform model.

    Parameters
    ----------
    legs : dict
        The validated ``[legs]`` table.

    Returns
    -------
    LegField or None
        The field (``None``: uniform ``alpha3``).

    Raises
    ------
    ConfigError
        On a length mismatch, no positive stiffness, or more coefficients than the
        modes resolve (raised by the model).
    """
    vals = tuple(float(x) for x in np.atleast_1d(legs["alpha3"]))
    k = legs["segments"]
    if k is not None and len(vals) not in (1, k):
        raise ConfigError(f"legs.alpha3 must have legs.segments = {k} values (or one, "
                          f"shared), got {len(vals)}")
    if k is not None and len(vals) == 1:
        vals = vals * k
    if len(vals) == 1 and legs["parametrisation"] == "constant":
        if not vals[0] > 0:
            raise ConfigError(f"legs.alpha3 must be > 0 (uniform legs), got {vals[0]:g}")
        return None
    return LegField(values=vals, parametrisation=legs["parametrisation"],
                    degree=legs["degree"], allow_unresolved=legs["allow_unresolved"])


def scenario_from_dict(data: dict[str, Any], *, name: str = "scenario") -> FollowScenario:
    """Validate a parsed TOML document into a :class:`FollowScenario`.

    Parameters
    ----------
    data : dict
        The tables of the module docstring.
    name : str
        Label.

    Returns
    -------
    FollowScenario
        The scenario.
    """
    v = validate(data, SCHEMA)
    beam, mot, sim = v["beam"], v["motion"], v["simulation"]
    g = Groups(alpha1=beam["alpha1"], alpha2=beam["alpha2"])
    a1, a2 = g.to_chapter5()
    legs = leg_field(v["legs"])
    a3 = float(np.atleast_1d(v["legs"]["alpha3"])[0]) if legs is None else legs.mean
    s_end = v["path"]["s_end"]
    variant = v["controller"]["variant"]
    model = FloatingFrameModel(alpha1=a1, alpha2=a2, alpha3=a3, n=beam["modes"],
                               frame="body" if variant == "thesis" else "fixed", legs=legs)
    if "gait" in data:
        from mbopt.geometry.gait import Gait

        if mot["speed"] is not None:
            raise ConfigError("give either motion.speed or a [gait], not both")
        gait = v["gait"]
        missing = [k for k in ("omega", "radius") if gait[k] is None]
        if missing:
            raise ConfigError(f"[gait] needs {' and '.join(missing)}")
        speed = Gait(**gait).speed
    else:
        speed = 0.03 if mot["speed"] is None else mot["speed"]
    s0 = mot["s0"]
    if not s0 < s_end:
        raise ConfigError(f"motion.s0 must be below path.s_end = {s_end:g}, got {s0:g}")
    t_end = sim["t_end"] if sim["t_end"] is not None else (s_end - s0) / speed
    if t_end > 1e5:
        raise ConfigError(f"the horizon (s_end - s0) / speed = {t_end:.3g} exceeds 1e5; "
                          "raise motion.speed or set simulation.t_end")
    ctl = PathFollowing(model=model, curve=PlanarCurve.thesis_path(s_max=s_end + 2.0),
                        speed=speed, alpha3=a3, Lambda=np.diag(v["gains"]["Lambda"]),
                        L=np.diag(v["gains"]["L"]), s0=s0, variant=variant)
    xi0 = ctl.target(0.0)[0] + np.asarray(v["initial"]["offset"])
    return FollowScenario(controller=ctl, t_end=t_end, samples=sim["samples"], xi0=xi0,
                          optimal=v["optimal"], mpc=v["mpc"], name=name)


def load_follow(path: str | Path) -> FollowScenario:
    """Read and validate a path-following scenario file.

    Parameters
    ----------
    path : str or Path
        The TOML file.

    Returns
    -------
    FollowScenario
        The scenario.
    """
    return scenario_from_dict(read_toml(path, "scenario"), name=Path(path).stem)
