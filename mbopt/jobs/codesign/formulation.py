"""Which co-design formulation a model-A file gets.

Two formulations solve model A's co-design:

``"design"`` (:mod:`mbopt.design`)
    The NLP's variables are the design only: leg stiffness on ``K`` segments
    (``[design] segments``, 1 for uniform legs), the tracking cost exact by one Van
    Loan exponential, the margin the spectral abscissa itself. Fast and exact; the
    default.
``"trajectory"`` (:mod:`mbopt.jobs.codesign`)
    The whole trajectory is carried by the NLP (Radau collocation or the exact
    interval map, ``transcription``) with the Lyapunov certificate. It alone has
    uniform damping as design variables without a ``[design]`` table
    (``design_damping``; with a ``[design]`` table, ``[design] damping = true`` designs
    the damping per segment in the design formulation), stiffness schedules
    (``[schedule]``) and a choice of transcription. ``[[scenario]]`` tables (several
    profiles sharing one design) are the trajectory formulation's in a file without
    ``[design]``; beside a ``[design]`` table they make a robust design
    (:mod:`mbopt.design.scenarios`: profiles, horizons, beams and damping sharing one
    leg design).

``formulation = "auto"`` (the default) picks ``"design"`` unless the file asks for
one of the trajectory formulation's features; the result names the formulation.
"""

from __future__ import annotations

from typing import Any

from mbopt.errors import ConfigError

__all__ = ["FORMULATIONS", "choose_formulation", "trajectory_features"]

#: The values of ``[codesign] formulation``.
FORMULATIONS = ("auto", "design", "trajectory")

#: ``[codesign]`` keys only the trajectory formulation reads.
_TRAJECTORY_KEYS = ("design_damping", "alpha_w_bounds", "alpha_psi_bounds",
                    "weight_damping", "aggregate", "transcription", "substeps")

#: ``[codesign]`` keys the design formulation reads too when ``[design] damping = true``.
_DAMPING_KEYS = ("design_damping", "alpha_w_bounds", "alpha_psi_bounds", "weight_damping")


def trajectory_features(data: dict[str, Any]) -> list[str]:
    """The parts of a co-design document only the trajectory formulation has.

    Parameters
    ----------
    data : dict
        The parsed TOML tables.

    Returns
    -------
    list of str
        ``"[[scenario]]"`` (without a ``[design]`` table), ``"[schedule]"``,
        ``"codesign.design_damping"``, ... (empty: the design formulation can solve it).
        With ``[design] damping = true`` the damping keys are the design's.
    """
    out = ["[[scenario]]"] if "scenario" in data and "design" not in data else []
    out += ["[schedule]"] if "schedule" in data else []
    cd = data.get("codesign")
    dz = data.get("design")
    damped = isinstance(dz, dict) and dz.get("damping") is True
    if isinstance(cd, dict):
        out += [f"codesign.{k}" for k in _TRAJECTORY_KEYS if k in cd and
                not (k == "design_damping" and cd[k] is False) and
                not (damped and k in _DAMPING_KEYS)]
    return out


def choose_formulation(data: dict[str, Any]) -> str:
    """``"design"`` or ``"trajectory"`` for a model-A co-design document.

    Parameters
    ----------
    data : dict
        The parsed TOML tables (overrides applied).

    Returns
    -------
    str
        The formulation.

    Raises
    ------
    ConfigError
        If ``formulation`` is not one of :data:`FORMULATIONS`, or a file asks for
        ``"design"`` and a trajectory-only feature, or for ``"trajectory"`` with a
        ``[design]`` table.
    """
    cd = data.get("codesign")
    asked = cd.get("formulation", "auto") if isinstance(cd, dict) else "auto"
    if asked not in FORMULATIONS:
        raise ConfigError(f"codesign.formulation must be one of {list(FORMULATIONS)}, got "
                          f"{asked!r}")
    extra = trajectory_features(data)
    if asked == "design" and extra:
        raise ConfigError(f"codesign.formulation = 'design' cannot solve {', '.join(extra)} "
                          f"(only the trajectory formulation has them); use "
                          f"formulation = 'trajectory' or remove them")
    if asked == "trajectory" and "design" in data:
        raise ConfigError("a [design] table (legs on segments) needs codesign.formulation = "
                          "'design' or 'auto', got 'trajectory'")
    if asked == "auto":
        if "design" in data and extra:
            raise ConfigError(f"a [design] table (legs on segments) cannot be combined with "
                              f"{', '.join(extra)} (trajectory formulation only)")
        return "trajectory" if extra else "design"
    return str(asked)
