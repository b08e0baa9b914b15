"""Design a sensing experiment (the ``mbopt design-experiment`` job).

Steps: the baseline (an experiment file, default the thesis's force experiment
``problems/sensing/force.toml``, with sensors at 0.5 and 0.75, 1 Hz, t to 100, 4 %
noise) fixes the noise as an absolute standard deviation per channel; the convex
relaxation over evenly spaced candidates (:mod:`mbopt.identification.design_relaxation`)
gives a bound and a rounded layout, which Ipopt polishes
(:func:`mbopt.identification.design.optimise_design`); optionally the input is
designed too.  The designed experiment is written as an experiment file that
``mbopt identify --experiment`` and ``mbopt simulate-sensor --experiment`` read,
with its sensors and sampling in the header comment (the experiment file has no
keys for them).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from mbopt.identification.design import (
    DesignOptimum,
    better,
    criterion_value,
    optimise_design,
    relative_information,
)
from mbopt.identification.design_relaxation import (
    RelaxedDesign,
    candidate_informations,
    relaxed_design,
)
from mbopt.identification.experiment import Experiment
from mbopt.identification.experiment_design import THETA, ExperimentDesign
from mbopt.identification.fisher import FisherModel, predicted_stderr, prior_points
from mbopt.jobs.design_experiment.scenario import DesignSettings
from mbopt.jobs.report import ShortRepr

__all__ = ["DesignResult", "designed_experiment", "experiment_toml", "run_design_experiment",
           "write_designed_experiment"]

log = logging.getLogger(__name__)


def _named(v: np.ndarray) -> dict[str, float | None]:
    return {k: (float(x) if math.isfinite(float(x)) else None)
            for k, x in zip(THETA, v, strict=True)}


@dataclass(frozen=True, repr=False)
class DesignResult(ShortRepr):
    """Outcome of :func:`run_design_experiment`.

    Parameters
    ----------
    experiment : Experiment
        The baseline experiment.
    settings : DesignSettings
        What was asked.
    baseline : ExperimentDesign
        The baseline design (absolute noise).
    design : ExperimentDesign
        The designed experiment (same noise, rate and duration).
    optimum : DesignOptimum
        Ipopt's polished optimum.
    relaxation : RelaxedDesign
        The convex relaxation with the baseline's input.
    baseline_stderr, predicted_stderr : ndarray
        Predicted standard errors at the nominal point.
    predicted_stderr_own_noise : ndarray
        Of the design with the noise relative to its own largest signal (the model of
        ``mbopt simulate-sensor``).
    baseline_value : float
        The criterion of the baseline.
    """

    experiment: Experiment
    settings: DesignSettings
    baseline: ExperimentDesign
    design: ExperimentDesign
    optimum: DesignOptimum
    relaxation: RelaxedDesign
    baseline_stderr: np.ndarray
    predicted_stderr: np.ndarray
    predicted_stderr_own_noise: np.ndarray
    baseline_value: float

    @property
    def status(self) -> str:
        """``"ok"`` (a failure raises instead)."""
        return "ok"

    def input_dict(self) -> dict[str, Any]:
        """The designed input: kind, amplitude, ``t_on, t_off`` if one pulse, levels.

        Returns
        -------
        dict
            JSON-ready.
        """
        d = self.design
        out: dict[str, Any] = {"kind": d.input_kind, "amplitude_bound": d.amplitude,
                               "input_step": d.input_step}
        p = d.pulse()
        if p is not None:
            out.update(t_on=p[0], t_off=p[1], amplitude=p[2])
        else:
            out["levels"] = [round(v, 12) for v in d.levels]
        return out

    def to_dict(self) -> dict[str, Any]:
        """The ``mbopt design-experiment --json`` fields.

        Returns
        -------
        dict
            ``sensors, channels, input, predicted_stderr, baseline_stderr, criterion,
            status`` and the details: relative errors, criterion values, the
            relaxation's bound and gap, noise, sampling, nominal point and prior.
        """
        nom = np.asarray(self.settings.nominal)
        r = self.relaxation
        s = self.settings
        return {
            "sensors": list(self.design.sensors),
            "channels": list(self.design.channels),
            "input": self.input_dict(),
            "predicted_stderr": _named(self.predicted_stderr),
            "baseline_stderr": _named(self.baseline_stderr),
            "predicted_rel_stderr": _named(self.predicted_stderr / nom),
            "baseline_rel_stderr": _named(self.baseline_stderr / nom),
            "predicted_stderr_own_noise": _named(self.predicted_stderr_own_noise),
            "criterion": s.criterion,
            "criterion_value": self.optimum.value,
            "baseline_criterion_value": self.baseline_value,
            "baseline": {"sensors": list(self.baseline.sensors),
                         "input": {"t_on": self.experiment.t_on,
                                   "t_off": self.experiment.t_off,
                                   "amplitude": self.experiment.amplitude,
                                   "kind": self.experiment.input_kind},
                         "experiment": self.experiment.name},
            "relaxation": {"bound": r.bound, "rounded": r.rounded, "gap": r.gap,
                           "efficiency": r.efficiency, "positions": list(r.positions),
                           "candidates": int(r.candidates.size), "status": r.status},
            "noise": {"relative": s.noise, "sigma": dict(self.design.sigma or ()),
                      "model": "absolute, the baseline's relative noise times its largest "
                               "signal at the nominal point"},
            "sampling": {"rate": s.rate, "t_end": s.t_end},
            "nominal": dict(zip(THETA, s.nominal, strict=True)),
            "prior": {"spread": s.prior_spread, "points": s.prior_points},
            "min_spacing": s.min_spacing,
            "starts": self.optimum.starts,
            "converged_starts": self.optimum.converged,
            "status": self.status,
            "solver_status": self.optimum.status,
        }

    def summary(self) -> str:
        """One line for the text output.

        Returns
        -------
        str
            Criterion, sensors, input and the relative errors against the baseline.
        """
        nom = np.asarray(self.settings.nominal)

        def pct(v: np.ndarray) -> str:
            return ", ".join(f"{k} {100 * x:.0f}%" for k, x in zip(THETA, v / nom,
                                                                    strict=True))

        xs = ", ".join(f"{v:.3g}" for v in self.design.sensors)
        bs = ", ".join(f"{v:.3g}" for v in self.baseline.sensors)
        p = self.design.pulse()
        inp = (f"input on [{p[0]:g}, {p[1]:g})" if p is not None
               else f"input profile of {len(self.design.levels)} levels")
        return (f"{self.settings.criterion}-optimal: sensors x = {xs} "
                f"({', '.join(self.design.channels)}), {inp}: predicted relative std. "
                f"errors {pct(self.predicted_stderr)} (baseline x = {bs}: "
                f"{pct(self.baseline_stderr)})")


def _baseline_experiment(experiment: Experiment | str | Path | None) -> Experiment:
    if isinstance(experiment, Experiment):
        return experiment
    if experiment is None:
        # the defaults of Experiment are the contents of problems/sensing/force.toml
        # (tests/test_design_experiment.py checks it)
        return Experiment(name="force")
    from mbopt.jobs.identify.scenario import load_experiment

    return load_experiment(experiment)


def run_design_experiment(experiment: Experiment | str | Path | None = None, *,
                          sensors: int = 2, criterion: str = "D",
                          settings: DesignSettings | None = None) -> DesignResult:
    """Design the sensors (and optionally the input) of a sensing experiment.

    Parameters
    ----------
    experiment : Experiment or path, optional
        The baseline experiment (beam, legs, input, bounds); default the thesis's
        force experiment.
    sensors : int
        Number of sensors (ignored when ``settings`` is given).
    criterion : {"D", "A", "E"}
        Optimality criterion (ignored when ``settings`` is given).
    settings : DesignSettings, optional
        All settings.

    Returns
    -------
    DesignResult
        The design with its predicted standard errors and the baseline's.

    Raises
    ------
    ConfigError
        For bad settings or an experiment whose input does not fit the input step.
    SolverError
        If the design NLP or the relaxation fails.
    """
    s = settings if settings is not None else DesignSettings(sensors=sensors,
                                                             criterion=criterion)
    ex = _baseline_experiment(experiment)
    nom = np.asarray(s.nominal)
    step = s.input_step if s.input != "baseline" else _baseline_step(ex, s)
    base = ExperimentDesign.from_experiment(ex, sensors=s.baseline_sensors,
                                            channels=s.channels, rate=s.rate,
                                            t_end=s.t_end, input_step=step, noise=s.noise)
    fm = FisherModel(ex, base)
    sig = fm.sigmas(base, nom)
    base = replace(base, sigma=tuple(sig.items()))
    _check_informative(ex, fm.information(base, nom))
    thetas = (nom[None, :] if s.prior_points == 1 else
              prior_points(nom, spread=s.prior_spread, count=s.prior_points))
    base_rel = np.mean([relative_information(fm.information(base, t), t) for t in thetas],
                       axis=0)
    base_value = criterion_value(base_rel, s.criterion)
    cand = np.linspace(0.0, 1.0, s.candidates)
    Fi = candidate_informations(fm, base, cand, thetas)
    relax = relaxed_design(Fi, cand, s.sensors, criterion=s.criterion,
                           min_spacing=s.min_spacing)
    start = replace(base, sensors=_spread(s.sensors))
    opt = optimise_design(fm, start, criterion=s.criterion, thetas=thetas,
                          min_spacing=s.min_spacing,
                          starts=_starts(relax.positions, s.sensors))
    if s.input in ("pulse", "profile"):
        opt = _best_pulse(fm, opt, s, thetas)
    if s.input == "profile":
        opt_p = optimise_design(fm, opt.design, criterion=s.criterion, thetas=thetas,
                                min_spacing=s.min_spacing, optimise_input=True,
                                starts=[opt.design.sensors])
        if better(opt_p.value, opt.value, s.criterion):
            opt = opt_p
    des = opt.design
    own = replace(des, sigma=None, noise=s.noise)
    log.info("design %s: %s -> %s", s.criterion, base.sensors, des.sensors)
    return DesignResult(
        experiment=ex, settings=s, baseline=base, design=des, optimum=opt, relaxation=relax,
        baseline_stderr=predicted_stderr(fm.information(base, nom)),
        predicted_stderr=predicted_stderr(fm.information(des, nom)),
        predicted_stderr_own_noise=predicted_stderr(fm.information(own, nom)),
        baseline_value=base_value)


def _check_informative(ex: Experiment, info: np.ndarray) -> None:
    """Refuse an experiment whose measurements carry no information on the unknowns
    (the substrate acts through the legs: with alpha3 = alpha4 = 0 it does not act)."""
    from mbopt.errors import ConfigError

    d = np.diag(np.asarray(info, dtype=float))
    names = list(ex.unknowns)
    if not np.all(np.isfinite(d)):
        raise ConfigError(f"experiment {ex.name!r}: the Fisher information of "
                          f"{names} is not finite ({np.array2string(d, precision=3)} on "
                          "the diagonal)")
    # no information, or none to rounding of the largest (1e-14 relative)
    blind = [n for n, v in zip(names, d, strict=True) if not v > 1e-14 * max(d.max(), 0.0)]
    if blind:
        legs = ("; the substrate acts on the beam through the legs, and alpha3 = alpha4 = 0"
                if ex.alpha3 == 0 and ex.alpha4 == 0 else "")
        raise ConfigError(f"experiment {ex.name!r}: the measurements carry no information "
                          f"on {blind} (Fisher information "
                          f"{np.array2string(d, precision=3)} on the diagonal of "
                          f"{names}){legs}; no experiment can identify them")


def _baseline_step(ex: Experiment, s: DesignSettings) -> float:
    """The coarsest input step (a multiple of 1/rate) on which t_on and t_off lie."""
    h = 1.0 / s.rate
    for mult in (20, 10, 5, 4, 2, 1):
        st = mult * h
        if all(abs(t / st - round(t / st)) < 1e-9 for t in (ex.t_on, ex.t_off)):
            return st
    return s.input_step


def _spread(k: int) -> tuple[float, ...]:
    return tuple(np.linspace(0.1, 0.9, k).tolist()) if k > 1 else (0.5,)


def _starts(rounded: tuple[float, ...], k: int) -> list[tuple[float, ...]]:
    out = [rounded, _spread(k), tuple(((np.arange(k) + 0.5) / k).tolist())]
    return out


def _best_pulse(fm: FisherModel, opt: DesignOptimum, s: DesignSettings,
                thetas: np.ndarray) -> DesignOptimum:
    """The best full-amplitude pulse from t = 0 (a later start only wastes samples: the
    system is time-invariant and at rest), with the sensors re-optimised for each."""
    d = opt.design
    nl = len(d.levels)
    best = opt
    lengths = sorted(set(np.unique(np.round(np.linspace(1, nl, min(nl, 20)))).astype(int)))
    for n_on in lengths:
        lv = tuple([1.0] * n_on + [0.0] * (nl - n_on))
        cand = optimise_design(fm, replace(d, levels=lv), criterion=s.criterion,
                               thetas=thetas, min_spacing=s.min_spacing,
                               starts=[best.design.sensors, d.sensors])
        if better(cand.value, best.value, s.criterion):
            best = cand
    return best


def designed_experiment(result: DesignResult) -> Experiment:
    """The designed experiment as an :class:`Experiment` (its input replaced).

    Parameters
    ----------
    result : DesignResult
        A design whose input is one pulse.

    Returns
    -------
    Experiment
        The baseline with ``t_on, t_off, amplitude`` of the designed pulse and the
        designed sampling as its ``measurement`` (sensors, channels, rate, duration,
        noise), which ``mbopt simulate-sensor`` samples by default.

    Raises
    ------
    ConfigError
        If the designed input is a profile of several levels (no experiment file can
        hold it).
    """
    from mbopt.errors import ConfigError

    p = result.design.pulse()
    if p is None:
        raise ConfigError("input: the designed profile has several levels; an experiment "
                          "file holds one pulse (t_on, t_off, amplitude). Design with "
                          "input = 'pulse' or 'baseline' to write one")
    d, st = result.design, result.settings
    plan = {"sensors": tuple(float(x) for x in d.sensors), "with_psi": "psi" in d.channels,
            "rate": float(st.rate), "t_end": float(st.t_end), "noise": float(st.noise)}
    return replace(result.experiment, t_on=p[0], t_off=p[1], amplitude=p[2],
                   name=f"{result.experiment.name}_designed", measurement=plan)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"no TOML form for {v!r}")


def experiment_toml(ex: Experiment, header: str = "") -> str:
    """An experiment file (every key of :mod:`mbopt.identification.experiment`).

    Parameters
    ----------
    ex : Experiment
        The experiment.
    header : str
        Comment lines to put first (each already starting with ``#``).

    Returns
    -------
    str
        TOML text that :func:`mbopt.jobs.identify.scenario.load_experiment` reads back
        into an equal experiment.
    """
    tables: dict[str, dict[str, Any]] = {
        "beam": {"alpha1": ex.alpha1, "alpha2": ex.alpha2, "modes": ex.modes,
                 "basis": ex.basis},
        "coupling": {"alpha3": ex.alpha3, "alpha4": ex.alpha4},
        "damping": {"alpha_w": ex.alpha_w, "alpha_psi": ex.alpha_psi,
                    "omega_star": "fundamental" if ex.omega_star is None else ex.omega_star},
        "substrate": {"depth": ex.depth},
        "input": {"kind": ex.input_kind, "amplitude": float(ex.amplitude),
                  "t_on": float(ex.t_on), "t_off": float(ex.t_off)},
        "identify": {"bounds": {k: [float(a), float(b)] for k, (a, b) in ex.bounds.items()},
                     "unknowns": list(ex.unknowns), "multistart": ex.multistart,
                     "weighting": ex.weighting, "transcription": ex.transcription,
                     "profile": ex.profile, "max_iter": ex.max_iter},
    }
    if ex.initial:
        tables["identify"]["initial"] = dict(ex.initial)
    if ex.measurement:
        tables["measurement"] = dict(ex.measurement)
    lines = [header.rstrip("\n")] if header else []
    for name, keys in tables.items():
        lines.append(f"\n[{name}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in keys.items()]
    return "\n".join(lines).lstrip("\n") + "\n"


def write_designed_experiment(result: DesignResult, path: str | Path) -> Path:
    """Write the designed experiment file atomically.

    The sensors, channels, rate, duration and noise are in the file's ``[measurement]``
    table (``mbopt simulate-sensor --experiment FILE`` samples them unless told
    otherwise) and in the header comment.

    Parameters
    ----------
    result : DesignResult
        A design whose input is one pulse.
    path : str or Path
        Destination (``.toml``).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ConfigError
        If the designed input cannot be written (:func:`designed_experiment`).
    """
    from mbopt.io.atomic import atomic_write_text

    ex = designed_experiment(result)
    d = result.design
    s = result.settings
    xs = ",".join(f"{v:.6g}" for v in d.sensors)
    rel = result.predicted_stderr / np.asarray(s.nominal)
    header = "\n".join([
        f"# {s.criterion}-optimal sensing experiment (mbopt design-experiment), designed "
        f"from {result.experiment.name!r}",
        f"# sensors x = {xs}; channels {', '.join(d.channels)}; rate {s.rate:g}; "
        f"t_end {s.t_end:g}; noise {s.noise:g} of the baseline's largest signal",
        "# predicted relative standard errors at (beta1, beta2, beta_mu) = "
        f"{tuple(s.nominal)}: " + ", ".join(f"{100 * v:.1f}%" for v in rel),
        "# sample it with:",
        f"#   mbopt simulate-sensor --experiment {Path(path).name} --sensors {xs} "
        f"--rate {s.rate:g} --t-end {s.t_end:g}" + ("" if "psi" in d.channels
                                                    else " --no-psi"),
    ])
    return atomic_write_text(path, experiment_toml(ex, header))
