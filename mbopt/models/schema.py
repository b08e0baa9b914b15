"""Scenario-file tables shared by every model-A job and by the MPC: ``[beam]`` and ``[gains]``.

They describe the model itself (the beam's nondimensional groups and basis, the leg
gains), so they live with the models; the jobs' scenario modules (``mbopt.jobs.*``) and
:mod:`mbopt.jobs.mpc.scenario` build their schemas from them.
"""

from __future__ import annotations

from mbopt.beam.ranges import ALPHA1_RANGE, ALPHA2_RANGE
from mbopt.io.schema import Key

__all__ = ["BEAM_SCHEMA", "GAIN_SCHEMA"]

#: ``[beam]``: the Timoshenko beam and its modal basis.
BEAM_SCHEMA: dict[str, Key] = {
    "alpha1": Key("float", 0.1, minimum=ALPHA1_RANGE[0], maximum=ALPHA1_RANGE[1], doc="kG/E"),
    "alpha2": Key("float", 1000.0, minimum=ALPHA2_RANGE[0], maximum=ALPHA2_RANGE[1],
                  doc="A l^2 / I"),
    "modes": Key("int", 2, minimum=1, maximum=60, doc="number of modes"),
    "normalization": Key("str", "midpoint", choices=("midpoint", "max", "mass")),
    "antisymmetric": Key("str", "end", choices=("end", "psi_mid", "max")),
    "variant": Key("str", "consistent", choices=("consistent", "compact")),
}

#: ``[gains]``: leg stiffnesses and damping (the chapter-4 feedback gains).
GAIN_SCHEMA: dict[str, Key] = {
    "alpha3": Key("float", 10.0, minimum=0.0, maximum=1e6, doc="linear leg stiffness"),
    "alpha4": Key("float", 0.0, minimum=0.0, maximum=1e6, doc="rotational leg stiffness"),
    "alpha_w": Key("float", 10.0, minimum=0.0, maximum=1e6, doc="damping of w"),
    "alpha_psi": Key("float", 10.0, minimum=0.0, maximum=1e6, doc="damping of psi"),
    "omega_star": Key("float_or_choice", "fundamental", minimum=0.0, strict=True,
                      maximum=1e6, choices=("fundamental",), doc="damping frequency"),
}
