"""The answer of model A's co-design (:func:`mbopt.jobs.codesign.run.solve_codesign`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt.io.tables import records_table
from mbopt.jobs.report import ShortRepr

__all__ = ["CodesignResult"]


@dataclass(frozen=True, repr=False)
class CodesignResult(ShortRepr):
    """A co-designed pair of leg stiffnesses and the grid's best.

    Parameters
    ----------
    alpha3, alpha4 : float
        The design.
    tracking_cost : float
        Integrated tracking cost of the design, simulated (with several scenarios or a
        schedule: the aggregate of the scenarios' simulated tracking costs).
    stiffness_cost : float
        Its stiffness cost.
    nlp_tracking_cost : float
        The tracking cost the NLP reports (its transcription; with several scenarios
        or a schedule, the NLP's aggregate of tracking plus schedule costs).
    spectral_abscissa : float
        Largest real part of the closed-loop eigenvalues (numpy).
    eigenvalues : ndarray
        Those eigenvalues.
    margin : float or None
        The imposed margin (``None``: no certificate).
    grid_best : dict or None
        ``{"design": {...}, "tracking_cost", "cost", "spectral_abscissa"}`` of the best
        grid point that meets the margin (``None`` if none does).
    status : str
        Ipopt's status.
    iterations : int
        Ipopt iterations.
    wall_s : float
        Total time of the run.
    sensitivity : dict
        Derivatives of the optimal NLP cost: ``bounds`` (each active design bound) and
        ``weight_stiffness``; see :func:`solve_codesign`.
    pareto : list of dict or None
        The epsilon-constraint front (:func:`pareto_front`), if asked for.
    alpha_w, alpha_psi : float or None
        The damping of the design (designed with ``design_damping``, else the fixed
        values).
    damping_cost : float
        Its cost (0 unless designed).
    design_damping : bool
        Whether the damping was designed.
    aggregate : str
        ``"sum"`` or ``"worst"``.
    aggregate_cost : float or None
        The aggregate over the scenarios of tracking plus schedule costs, simulated
        (``None``: ``tracking_cost``).
    scenarios : list of dict or None
        Per scenario: ``name, weight, tracking_cost`` (simulated),
        ``nlp_tracking_cost``, ``schedule_cost``, ``cost``.
    transcription : str
        ``"collocation"`` or ``"exact"``.
    schedule : dict or None
        With deviations: their bounds and weight, and per scenario the interval
        boundaries ``t`` and the deviations ``delta3``, ``delta4``.
    """

    alpha3: float
    alpha4: float
    tracking_cost: float
    stiffness_cost: float
    nlp_tracking_cost: float
    spectral_abscissa: float
    eigenvalues: NDArray[np.complex128]
    margin: float | None
    grid_best: dict[str, Any] | None
    status: str
    iterations: int
    wall_s: float
    sensitivity: dict[str, Any] = field(default_factory=dict)
    pareto: list[dict[str, Any]] | None = None
    alpha_w: float | None = None
    alpha_psi: float | None = None
    damping_cost: float = 0.0
    design_damping: bool = False
    aggregate: str = "sum"
    aggregate_cost: float | None = None
    scenarios: list[dict[str, Any]] | None = None
    transcription: str = "collocation"
    schedule: dict[str, Any] | None = None

    @property
    def cost(self) -> float:
        """Aggregate scenario cost plus stiffness (and damping) cost."""
        agg = self.tracking_cost if self.aggregate_cost is None else self.aggregate_cost
        return agg + self.stiffness_cost + self.damping_cost

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the ``mbopt codesign --json`` contract).

        Returns
        -------
        dict
            ``design``, ``tracking_cost``, ``stiffness_cost``, ``spectral_abscissa``,
            ``eigenvalues_checked``, ``grid_best``, ``solver_status`` and more.
        """
        design: dict[str, float] = {"alpha3": self.alpha3, "alpha4": self.alpha4}
        if self.alpha_w is not None and self.alpha_psi is not None:
            design.update(alpha_w=self.alpha_w, alpha_psi=self.alpha_psi)
        return {"formulation": "trajectory", "design": design,
                "tracking_cost": self.tracking_cost,
                "stiffness_cost": self.stiffness_cost,
                "cost": self.cost,
                "nlp_tracking_cost": self.nlp_tracking_cost,
                "spectral_abscissa": self.spectral_abscissa,
                "eigenvalues_checked": True,
                "stable": bool(self.spectral_abscissa < 0.0),
                "margin": self.margin,
                "eigenvalues": [[float(z.real), float(z.imag)] for z in self.eigenvalues],
                "grid_best": self.grid_best,
                "sensitivity": self.sensitivity, "pareto": self.pareto,
                "solver_status": self.status, "iterations": self.iterations,
                "wall_s": self.wall_s, "damping_cost": self.damping_cost,
                "design_damping": self.design_damping, "aggregate": self.aggregate,
                "aggregate_cost": (self.tracking_cost if self.aggregate_cost is None
                                   else self.aggregate_cost),
                "scenarios": self.scenarios, "transcription": self.transcription,
                "schedule": self.schedule}

    def tables(self) -> dict[str, dict[str, NDArray[Any]]]:
        """The design's eigenvalues, scenarios, schedule and Pareto front (``--out``).

        Returns
        -------
        dict
            ``eigenvalues`` (``real, imag``); ``scenarios`` (one row per scenario:
            ``name, weight, tracking_cost, nlp_tracking_cost, schedule_cost, cost``);
            with a schedule, ``schedule`` (one row per scenario and interval:
            ``scenario, t_start, t_end, delta3, delta4``); with a front, ``pareto``
            (one row per point: ``bound, stiffness, stiffness_cost, tracking_cost,
            nlp_tracking_cost``, the design, ``spectral_abscissa``).
        """
        ev = np.asarray(self.eigenvalues, dtype=complex)
        out: dict[str, dict[str, NDArray[Any]]] = {
            "eigenvalues": {"real": ev.real.copy(), "imag": ev.imag.copy()}}
        if self.scenarios:
            out["scenarios"] = records_table(self.scenarios)
        if self.schedule is not None:
            cols: dict[str, list[Any]] = {k: [] for k in ("scenario", "t_start", "t_end",
                                                          "delta3", "delta4")}
            for row in self.schedule["scenarios"]:
                t, d3 = np.asarray(row["t"], dtype=float), np.asarray(row["delta3"])
                lo, hi = (t[:-1], t[1:]) if t.size == d3.size + 1 else (t, np.full(t.size,
                                                                                 np.nan))
                cols["scenario"] += [row["name"]] * d3.size
                cols["t_start"] += lo.tolist()
                cols["t_end"] += hi.tolist()
                cols["delta3"] += d3.tolist()
                cols["delta4"] += list(row["delta4"])
            out["schedule"] = {k: np.asarray(v) for k, v in cols.items()}
        if self.pareto:
            out["pareto"] = records_table(self.pareto)
        return out
