"""Run an identification (the ``mbopt identify`` job): read the data, build the NLP
once, estimate, and keep the problem for the figure."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt.errors import ConfigError
from mbopt.identification.data import Measurements, read_measurements
from mbopt.identification.experiment import Experiment
from mbopt.identification.identify import identify
from mbopt.identification.problem import SensorProblem
from mbopt.identification.result import IdentificationResult
from mbopt.jobs.report import ShortRepr

__all__ = ["METHODS", "IdentifyOutcome", "run_identify"]

METHODS = ("ipopt", "nelder-mead", "least-squares")


@dataclass(frozen=True, repr=False)
class IdentifyOutcome(ShortRepr):
    """Outcome of :func:`run_identify`.

    Parameters
    ----------
    experiment : Experiment
        What was identified.
    problem : SensorProblem
        The NLP (for residuals and figures).
    result : IdentificationResult
        Estimates, intervals and diagnostics.
    """

    experiment: Experiment
    problem: SensorProblem
    result: IdentificationResult

    def to_dict(self) -> dict[str, Any]:
        """The ``mbopt identify --json`` fields.

        Returns
        -------
        dict
            The result's fields, the solver's status as ``solver_status``.
        """
        d = self.result.to_dict()
        d["solver_status"] = d.pop("status", None)
        d["experiment"] = self.experiment.name
        return d

    def tables(self) -> dict[str, dict[str, NDArray[Any]]]:
        """The measurements against the fit (``--out``).

        Returns
        -------
        dict
            ``fit``: one row per sample (sensor position ``x`` and time ``t``):
            ``w_measured, w_fitted, w_residual`` (measured minus fitted) and the same
            for ``psi`` when rotations were measured, NaN where a quantity was not
            measured; ``estimates``: ``parameter, estimate, stderr, ci_low, ci_high`` (the
            interval at the result's level).
        """
        prob, res, data = self.problem, self.result, self.problem.data
        r = prob.r(res.theta) * np.repeat(prob.scale, [prob.n_w, prob.yvec.size - prob.n_w])
        fitted = prob.yvec - r
        fit: dict[str, NDArray[Any]] = {"t": data.t, "x": data.x}
        parts = [("w", data.w, data.w_measured, slice(0, prob.n_w))]
        if data.psi is not None:
            parts.append(("psi", data.psi, data.psi_measured, slice(prob.n_w, None)))
        for q, values, mask, rows in parts:
            meas, fv = np.full(data.t.shape, np.nan), np.full(data.t.shape, np.nan)
            meas[mask], fv[mask] = values[mask], fitted[rows]
            fit.update({f"{q}_measured": meas, f"{q}_fitted": fv, f"{q}_residual": meas - fv})
        ci = np.asarray(res.interval, dtype=float).reshape(-1, 2)
        est = {"parameter": np.array(res.names, dtype=str), "estimate": res.theta,
               "stderr": res.stderr, "ci_low": ci[:, 0], "ci_high": ci[:, 1]}
        return {"fit": fit, "estimates": est}


def run_identify(experiment: Experiment, data: Measurements | str | Path, *,
                 method: str = "ipopt", profile: bool | None = None,
                 multistart: int | None = None, level: float | None = None,
                 estimate_initial_state: bool | None = None) -> IdentifyOutcome:
    """Identify the experiment's unknowns from measurements.

    Parameters
    ----------
    experiment : Experiment
        Beam, legs, load, unknowns, bounds and options.
    data : Measurements or path
        The measurements, or a CSV file of them.
    method : {"ipopt", "nelder-mead", "least-squares"}
        Solver.
    profile : bool, optional
        Profile-likelihood intervals (default: the experiment's setting).
    multistart : int, optional
        Overrides the experiment's number of extra starts.
    level : float, optional
        Confidence level of the intervals (default: the experiment's, 0.95).
    estimate_initial_state : bool, optional
        Estimate the initial modal state too (default: the experiment's setting).

    Returns
    -------
    IdentifyOutcome
        The problem and the result.
    """
    if method not in METHODS:
        raise ConfigError(f"method must be one of {METHODS}, got {method!r}")
    changes: dict[str, Any] = {}
    if multistart is not None:
        changes["multistart"] = multistart
    if level is not None:
        changes["level"] = level
    if estimate_initial_state is not None:
        changes["estimate_initial_state"] = estimate_initial_state
    if changes:
        experiment = replace(experiment, **changes)
    meas = data if isinstance(data, Measurements) else read_measurements(
        data, experiment=experiment)
    prob = SensorProblem(experiment, meas)
    res = identify(experiment, meas, method=method, problem=prob, profile=profile)
    return IdentifyOutcome(experiment, prob, res)
