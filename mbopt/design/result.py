"""The solved distributed design: what :meth:`DesignProblem.solve` returns.

Its :meth:`DesignResult.to_dict` is the ``mbopt codesign --json`` of a design file
(``formulation = "design"``): the keys of the co-design contract (``design``,
``tracking_cost``, ``stiffness_cost``, ``cost``, ``spectral_abscissa``, ``stable``,
``margin``, ``eigenvalues``, ``grid_best``, ``sensitivity``, ``pareto``,
``solver_status``, ``iterations``, ``wall_s``) plus the design vector (``names``,
``x``), the ``objective`` the optimiser minimised, the evaluation counts, the
certificate, and which segments sit on a bound.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt.design.segments import ALL_FIELDS
from mbopt.io.tables import records_table
from mbopt.jobs.report import ShortRepr

__all__ = ["DesignResult"]

#: A bound counts as active when the design is within this of it, relative to the
#: bound's size (Ipopt's bound relaxation is 1e-8 relative; the result is clipped).
ACTIVE_RTOL = 1e-6


@dataclass(frozen=True, repr=False)
class DesignResult(ShortRepr):
    """A solved distributed design.

    Parameters
    ----------
    names : tuple of str
        Design variable names (``alpha3``, ``alpha4`` for one segment, else
        ``alpha3[k]``, ``alpha4[k]``; then ``alpha_w``, ``alpha_psi`` with designed
        damping).
    x : ndarray
        The design vector.
    objective : float
        Its objective by :meth:`DesignProblem.evaluate`: tracking cost, stiffness
        price and smoothness penalty (``inf``: it misses the margin).
    evaluations : int
        Objective evaluations by the solver.
    gradient_evaluations : int
        Gradient evaluations by the solver.
    iterations : int
        Solver iterations.
    wall_s : float
        Wall time of the solve (the NLP built on the first solve included).
    certified : bool
        Whether numpy's eigenvalues of ``A(x)`` meet the margin.
    spectral_abscissa : float
        ``max Re lambda(A(x))`` (numpy).
    status : str
        The solver's return status.
    segments : int
        Coefficients per field ``K``.
    parametrisation : str
        ``"constant"`` or ``"bspline"``.
    tracking_cost : float
        The exact tracking cost of the design.
    stiffness_cost : float
        Its price.
    smoothness_cost : float
        Its smoothness penalty.
    damping_cost : float
        Its damping price (designed damping; 0 otherwise).
    margin : float or None
        The required margin.
    eigenvalues : ndarray
        Eigenvalues of ``A(x)`` (numpy), rightmost first.
    lower, upper : ndarray
        The design bounds.
    multipliers : ndarray
        Derivative of the optimal objective with respect to each variable's active
        bound (Ipopt's bound multipliers, unscaled; 0 where no bound is active).
    margin_sensitivity : float
        Derivative of the optimal objective with respect to the margin (0 when the
        margin is not active).
    start : ndarray
        The design the solve started from.
    start_objective : float
        Its objective.
    stiffness_measure : float
        The price's measure without its weight (``int alpha3^2 + alpha4^2 dx``, or
        the linear one): ``d objective* / d rho_s``.
    grid_best : dict or None
        The best uniform design of the thesis grid (``design``, ``cost``,
        ``spectral_abscissa``), when the start rule chose it.
    simulated_tracking_cost : float or None
        The tracking cost by the independent time simulation (``check=True``).
    pareto : list of dict or None
        The front of tracking cost against stiffness price, if asked for.
    scenarios : list of dict or None
        A robust design's scenarios (:class:`~mbopt.design.robust.RobustDesignProblem`):
        ``name``, ``weight``, ``tracking_cost``, ``spectral_abscissa``, ... each.
    aggregate : str or None
        How a robust design combines them (``"expected"`` or ``"worst"``).
    """

    names: tuple[str, ...]
    x: NDArray[np.float64]
    objective: float
    evaluations: int
    gradient_evaluations: int
    iterations: int
    wall_s: float
    certified: bool
    spectral_abscissa: float
    status: str
    segments: int = 1
    parametrisation: str = "constant"
    tracking_cost: float = float("nan")
    stiffness_cost: float = 0.0
    smoothness_cost: float = 0.0
    damping_cost: float = 0.0
    margin: float | None = None
    eigenvalues: NDArray[np.complex128] = field(
        default_factory=lambda: np.zeros(0, dtype=complex))
    lower: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    upper: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    multipliers: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    margin_sensitivity: float = 0.0
    start: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    start_objective: float = float("nan")
    stiffness_measure: float = 0.0
    grid_best: dict[str, Any] | None = None
    simulated_tracking_cost: float | None = None
    pareto: list[dict[str, Any]] | None = None
    scenarios: list[dict[str, Any]] | None = None
    aggregate: str | None = None

    # ------------------------------------------------------------------ views
    @property
    def cost(self) -> float:
        """Tracking cost plus stiffness and damping prices (the objective without
        smoothness)."""
        return float(self.tracking_cost + self.stiffness_cost + self.damping_cost)

    @property
    def field_names(self) -> tuple[str, ...]:
        """The designed fields (``alpha3, alpha4``, then ``alpha_w, alpha_psi``)."""
        return ALL_FIELDS[:self.x.size // max(self.segments, 1)]

    def fields(self) -> dict[str, NDArray[np.float64]]:
        """The coefficients of each field.

        Returns
        -------
        dict
            ``{"alpha3": ndarray (K,), "alpha4": ndarray (K,)}`` (and ``"alpha_w"``,
            ``"alpha_psi"`` with designed damping; copies).
        """
        k = self.segments
        return {n: self.x[j * k:(j + 1) * k].copy() for j, n in enumerate(self.field_names)}

    def on_bound(self) -> dict[str, dict[str, list[int]]]:
        """Which coefficients sit on a bound.

        Returns
        -------
        dict
            ``{field: {"lower": [k, ...], "upper": [k, ...]}}``, within
            :data:`ACTIVE_RTOL` of the bound's size.
        """
        k = self.segments
        out: dict[str, dict[str, list[int]]] = {}
        if self.lower.size != self.x.size:
            return out
        tol = ACTIVE_RTOL * np.maximum(1.0, np.maximum(np.abs(self.lower),
                                                       np.abs(self.upper)))
        lo = np.flatnonzero(self.x - self.lower <= tol)
        hi = np.flatnonzero(self.upper - self.x <= tol)
        for j, name in enumerate(self.field_names):
            out[name] = {"lower": [int(i - j * k) for i in lo if j * k <= i < (j + 1) * k],
                         "upper": [int(i - j * k) for i in hi if j * k <= i < (j + 1) * k]}
        return out

    def sensitivity(self) -> dict[str, Any]:
        """Derivatives of the optimal objective with respect to the active bounds and
        the margin.

        Returns
        -------
        dict
            ``bounds``: one ``{"name", "side", "value", "derivative"}`` per active
            bound (``derivative`` is ``d objective* / d bound``); ``margin``:
            ``d objective* / d margin``.
        """
        rows = []
        ob = self.on_bound()
        k = self.segments
        for j, name in enumerate(self.field_names):
            for side, bound in (("lower", self.lower), ("upper", self.upper)):
                for i in ob.get(name, {}).get(side, []):
                    idx = j * k + i
                    rows.append({"name": self.names[idx], "side": side,
                                 "value": float(bound[idx]),
                                 "derivative": float(-self.multipliers[idx])
                                 if self.multipliers.size else 0.0})
        return {"bounds": rows, "margin": float(self.margin_sensitivity)}

    def _sensitivity_dict(self) -> dict[str, Any]:
        """:meth:`sensitivity` in the co-design contract's form."""
        sens = self.sensitivity()
        return {"bounds": {f"{r['name']}_{r['side']}": r["derivative"]
                           for r in sens["bounds"]},
                "margin": sens["margin"], "weight_stiffness": float(self.stiffness_measure)}

    def with_pareto(self, front: list[dict[str, Any]]) -> DesignResult:
        """The same result with a Pareto front attached.

        Parameters
        ----------
        front : list of dict
            The front's points.

        Returns
        -------
        DesignResult
        """
        return replace(self, pareto=list(front))

    # ------------------------------------------------------------------ output
    def _design(self) -> dict[str, Any]:
        f = self.fields()
        if self.segments == 1:
            return {n: float(v[0]) for n, v in f.items()}
        return {k: [float(v) for v in arr] for k, arr in f.items()}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the ``mbopt codesign --json`` of a design file).

        Returns
        -------
        dict
            ``formulation``, ``design``, ``names``, ``x``, ``objective``, the costs,
            ``spectral_abscissa``, ``certified``, ``eigenvalues``, ``on_bound``,
            ``sensitivity``, ``grid_best``, ``pareto``, the counts, ``wall_s``,
            and, for a robust design, ``scenarios`` and ``aggregate``.
        """
        ev = np.asarray(self.eigenvalues, dtype=complex)
        return {"formulation": "design", "segments": self.segments,
                "parametrisation": self.parametrisation, "design": self._design(),
                "names": list(self.names), "x": [float(v) for v in self.x],
                "objective": float(self.objective), "cost": self.cost,
                "tracking_cost": float(self.tracking_cost),
                "simulated_tracking_cost": self.simulated_tracking_cost,
                "stiffness_cost": float(self.stiffness_cost),
                "smoothness_cost": float(self.smoothness_cost),
                "damping_cost": float(self.damping_cost),
                "spectral_abscissa": float(self.spectral_abscissa),
                "eigenvalues_checked": True, "certified": self.certified,
                "stable": bool(self.spectral_abscissa < 0.0), "margin": self.margin,
                "eigenvalues": [[float(z.real), float(z.imag)] for z in ev],
                "on_bound": self.on_bound(), "sensitivity": self._sensitivity_dict(),
                "start": [float(v) for v in self.start],
                "start_objective": float(self.start_objective),
                "grid_best": self.grid_best, "pareto": self.pareto,
                "solver_status": self.status, "iterations": self.iterations,
                "evaluations": self.evaluations,
                "gradient_evaluations": self.gradient_evaluations, "wall_s": self.wall_s,
                **({} if self.scenarios is None else {"scenarios": self.scenarios,
                                                      "aggregate": self.aggregate})}

    def tables(self) -> dict[str, dict[str, NDArray[Any]]]:
        """The designed fields, the eigenvalues and the front (``--out``).

        Returns
        -------
        dict
            ``design`` (one row per segment: ``segment, x_start, x_end, alpha3,
            alpha4`` and, with designed damping, ``alpha_w, alpha_psi``; the piece's
            ends for piecewise-constant fields, the coefficients' index otherwise),
            ``eigenvalues`` (``real, imag``), with a front ``pareto``, for a robust
            design ``scenarios``.
        """
        k = self.segments
        f = self.fields()
        edges = np.linspace(0.0, 1.0, k + 1)
        out: dict[str, dict[str, NDArray[Any]]] = {
            "design": {"segment": np.arange(k), "x_start": edges[:-1], "x_end": edges[1:],
                       **f},
            "eigenvalues": {"real": np.real(self.eigenvalues).copy(),
                            "imag": np.imag(self.eigenvalues).copy()}}
        if self.parametrisation != "constant":
            del out["design"]["x_start"], out["design"]["x_end"]
        if self.pareto:
            out["pareto"] = records_table(self.pareto)
        if self.scenarios:
            out["scenarios"] = records_table(self.scenarios)
        return out
