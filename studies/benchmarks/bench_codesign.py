"""Benchmark: time to reach the co-designed optimum's cost, NLP against sampling and SciPy.

Run ``python -m studies.benchmarks.bench_codesign [--json PATH] [--quick]``.

The problem is ``problems/design/valley.toml`` (valley step, t = 50, 100 intervals,
``rho_s = 1e-9``, margin 0.5). The reference is mbopt's NLP,
:func:`mbopt.jobs.codesign.run.solve_codesign` without a Pareto front (the nine grid
designs simulated, the NLP built, Ipopt, the certificate, the design re-simulated:
all timed). Its simulated cost ``J*`` is the target; a method *reaches* it when it
evaluates a design with cost ``<= J* (1 + 1e-4)``. The peers work on the same
simulated cost (:func:`mbopt.jobs.codesign.run.simulated_cost` plus the stiffness
cost) over the same box:

* **dense grid**: 41 x 41 designs over the box by
  :func:`mbopt.jobs.codesign.grid.grid_costs` (designs below the margin are not
  simulated); its time is the whole sweep, since the grid's minimum is known only at
  the end;
* **Nelder-Mead** and **L-BFGS-B** (:func:`scipy.optimize.minimize`, the latter with
  SciPy's two-point finite differences), both started from the best of the thesis's
  nine grid designs that meets the margin (as the NLP is), the box as bounds and the
  margin as a penalty: a design whose spectral abscissa exceeds ``-margin`` is not
  simulated and costs ``1e3 (1 + violation)`` in the scaled objective ``J / J_0``
  (``J_0`` the start's cost; the scaling makes L-BFGS-B's gradient tolerances
  meaningful). Their time is up to the first evaluation that reaches ``J*`` (or the
  whole run if none does), plus the time to simulate the nine grid designs for the
  start (the NLP does that inside its own time); their evaluations are counted the
  same way (``search_s``, ``search_evaluations``: without the start).

Each row reports wall time, cost evaluations (simulations; the NLP's are the grid
designs that meet the margin and the final check; its Ipopt iterations are reported
too), the cost reached, whether ``J*`` was reached and the ratio
``method_time / nlp_time``, all measured in the same run. ``--quick`` (for the tests):
horizon 10, 20 intervals, a 9 x 9 grid, no warm-up solve and at most 60 evaluations
per SciPy method.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import minimize

from mbopt.io.atomic import atomic_write_text
from mbopt.jobs.codesign.grid import GRID_ALPHA3, GRID_ALPHA4, grid_costs, spectral_abscissa
from mbopt.jobs.codesign.result import CodesignResult
from mbopt.jobs.codesign.run import simulated_cost, solve_codesign
from mbopt.jobs.codesign.scenario import CodesignProblem, load_codesign
from studies.benchmarks._timing import median_time

ROOT = Path(__file__).resolve().parents[2]
PROBLEM = ROOT / "problems" / "design" / "valley.toml"
#: Relative gap to the NLP's cost that counts as reaching it.
REACH_RTOL = 1e-4
#: Scaled penalty of a design below the margin (the scaled costs are O(1)).
PENALTY = 1e3


class _Objective:
    """The simulated total cost, scaled, with the margin as a penalty; it counts its
    evaluations and remembers when the target was first reached."""

    def __init__(self, problem: CodesignProblem, scale: float, target: float,
                 max_evals: int | None) -> None:
        self.problem, self.scale, self.target = problem, scale, target
        self.max_evals = max_evals
        self.evals = 0  # simulations
        self.calls = 0
        self.best = np.inf
        self.best_x: tuple[float, float] | None = None
        self.t0 = time.perf_counter()
        self.reached_s: float | None = None
        self.reached_evals: int | None = None

    def __call__(self, x: Any) -> float:
        a3, a4 = float(x[0]), float(x[1])
        self.calls += 1
        pb = self.problem
        sigma = pb.margin if pb.margin is not None else 0.0
        s = spectral_abscissa(pb, a3, a4)
        if s > -sigma:
            return PENALTY * (1.0 + s + sigma)
        self.evals += 1
        j = simulated_cost(pb, a3, a4) + pb.stiffness(a3, a4)
        if j < self.best:
            self.best, self.best_x = j, (a3, a4)
        if self.reached_s is None and j <= self.target:
            self.reached_s = time.perf_counter() - self.t0
            self.reached_evals = self.evals
        if self.max_evals is not None and self.evals >= self.max_evals:
            raise _BudgetSpentError
        return j / self.scale


class _BudgetSpentError(Exception):
    """The evaluation budget of ``--quick`` is spent."""


def _scipy(problem: CodesignProblem, method: str, x0: tuple[float, float], scale: float,
           target: float, max_evals: int | None) -> dict[str, Any]:
    obj = _Objective(problem, scale, target, max_evals)
    bounds = [problem.alpha3_bounds, problem.alpha4_bounds]
    opts: dict[str, Any] = ({"xatol": 1e-6, "fatol": 1e-10, "maxfev": 2000}
                            if method == "Nelder-Mead" else
                            {"ftol": 1e-15, "gtol": 1e-12, "maxfun": 2000})
    status = ""
    try:
        r = minimize(obj, np.asarray(x0, float), method=method, bounds=bounds,
                     options=opts)
        status = str(r.message)
    except _BudgetSpentError:
        status = f"evaluation budget ({max_evals}) spent"
    wall = time.perf_counter() - obj.t0
    reached = obj.reached_s is not None
    design = obj.best_x if obj.best_x is not None else x0
    return {"wall_s": obj.reached_s if reached else wall, "total_wall_s": wall,
            "evaluations": obj.reached_evals if reached else obj.evals,
            "total_evaluations": obj.evals, "calls": obj.calls,
            "cost": obj.best, "reached": reached,
            "design": {"alpha3": design[0], "alpha4": design[1]}, "status": status}


def problem(*, quick: bool = False) -> CodesignProblem:
    """The benchmark's problem.

    Parameters
    ----------
    quick : bool
        Horizon 10 and 20 intervals instead of the file's 50 and 100.

    Returns
    -------
    CodesignProblem
        ``problems/design/valley.toml``, cut down if ``quick``.
    """
    pb = load_codesign(PROBLEM)
    return dataclasses.replace(pb, t_end=10.0, intervals=20) if quick else pb


def _grid(problem: CodesignProblem) -> list[dict[str, Any]]:
    """The thesis's nine designs projected onto the bounds (no simulation)."""
    lo3, hi3 = problem.alpha3_bounds
    lo4, hi4 = problem.alpha4_bounds
    return [{"design": {"alpha3": float(np.clip(a3, lo3, hi3)),
                        "alpha4": float(np.clip(a4, lo4, hi4))}}
            for a3, a4 in itertools.product(GRID_ALPHA3, GRID_ALPHA4)]


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the comparison and print the table.

    Parameters
    ----------
    argv : list of str, optional
        ``[--json PATH] [--quick] [--repeat N]``.

    Returns
    -------
    dict
        ``problem`` (settings), ``target`` (``J* (1 + 1e-4)``), ``nlp_cost`` and
        ``rows``: method -> ``wall_s`` (to the target, or the whole run), ``evaluations``,
        ``cost`` (the best reached), ``reached``, ``ratio`` (``wall_s / nlp wall_s``),
        ``design`` and more.
    """
    ap = argparse.ArgumentParser(prog="bench_codesign")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    ap.add_argument("--quick", action="store_true", help="small problem, for tests")
    ap.add_argument("--repeat", type=int, default=3, help="NLP runs (median time)")
    args = ap.parse_args(argv)
    pb = problem(quick=args.quick)
    points, max_evals = (9, 60) if args.quick else (41, None)
    if not args.quick:
        solve_codesign(pb)  # warm: CasADi's and Ipopt's first-use costs
    runs: list[float] = []

    def _timed() -> CodesignResult:
        t = time.perf_counter()
        out = solve_codesign(pb)
        runs.append(time.perf_counter() - t)
        return out

    nlp_s, res = median_time(_timed, repeat=1 if args.quick else args.repeat)
    j_star = res.cost
    target = j_star * (1.0 + REACH_RTOL)
    rows: dict[str, dict[str, Any]] = {}
    # the NLP's simulations: the grid designs that meet the margin, and the final check
    sigma = pb.margin if pb.margin is not None else 0.0
    n_nlp = 1 + sum(spectral_abscissa(pb, g["design"]["alpha3"], g["design"]["alpha4"])
                    <= -sigma for g in _grid(pb))
    rows["mbopt NLP (Ipopt, certificate)"] = {
        "wall_s": nlp_s, "total_wall_s": nlp_s, "evaluations": n_nlp,
        "total_evaluations": n_nlp, "iterations": res.iterations, "cost": j_star,
        "reached": True, "design": {"alpha3": res.alpha3, "alpha4": res.alpha4},
        "status": res.status, "runs_s": runs}

    a3 = np.linspace(*pb.alpha3_bounds, points)
    a4 = np.linspace(*pb.alpha4_bounds, points)
    t0 = time.perf_counter()
    J = grid_costs(pb, a3, a4)
    wall = time.perf_counter() - t0
    i, j = np.unravel_index(int(np.argmin(J)), J.shape)
    n_sim = int(np.isfinite(J).sum())
    rows[f"dense grid {points} x {points}"] = {
        "wall_s": wall, "total_wall_s": wall, "evaluations": n_sim,
        "total_evaluations": n_sim, "cost": float(J[i, j]),
        "reached": bool(J[i, j] <= target),
        "design": {"alpha3": float(a3[i]), "alpha4": float(a4[j])}, "status": "sweep"}

    gb = res.grid_best
    if gb is None:
        raise RuntimeError("no grid design meets the margin: no start for the peers")
    x0 = (gb["design"]["alpha3"], gb["design"]["alpha4"])
    # the NLP finds its start itself (the nine designs simulated, inside its time): the
    # peers are charged the same work, timed here
    t0 = time.perf_counter()
    for g in _grid(pb):
        d = g["design"]
        if spectral_abscissa(pb, d["alpha3"], d["alpha4"]) <= -sigma:
            simulated_cost(pb, d["alpha3"], d["alpha4"])
    start_s, start_evals = time.perf_counter() - t0, n_nlp - 1
    for method in ("Nelder-Mead", "L-BFGS-B"):
        label = method + (" (finite differences)" if method == "L-BFGS-B" else "")
        r = _scipy(pb, method, x0, gb["cost"], target, max_evals)
        r.update(search_s=r["wall_s"], search_evaluations=r["evaluations"],
                 wall_s=r["wall_s"] + start_s, total_wall_s=r["total_wall_s"] + start_s,
                 evaluations=r["evaluations"] + start_evals,
                 total_evaluations=r["total_evaluations"] + start_evals)
        rows[f"scipy {label}"] = r
    for r in rows.values():
        r["ratio"] = r["wall_s"] / nlp_s

    out = {"problem": {"file": str(PROBLEM.relative_to(ROOT)), "t_end": pb.t_end,
                       "intervals": pb.intervals, "margin": pb.margin,
                       "weight_stiffness": pb.weight_stiffness, "quick": args.quick},
           "start": {"alpha3": x0[0], "alpha4": x0[1], "cost": gb["cost"],
                     "wall_s": start_s, "evaluations": start_evals},
           "nlp_cost": j_star, "target": target, "reach_rtol": REACH_RTOL,
           "margin_handling": "box as bounds; margin as a penalty "
                              f"{PENALTY:g} (1 + violation) on the scaled cost, not "
                              "simulated",
           "rows": rows}
    print(f"co-design benchmark, {out['problem']['file']} (t = {pb.t_end:g}, "
          f"{pb.intervals} intervals): NLP cost J* = {j_star:.8g}; target J* (1 + "
          f"{REACH_RTOL:g}); peers start at the best grid design ({x0[0]:g}, {x0[1]:g}), "
          f"cost {gb['cost']:.8g}")
    print(f"{'method':36s} {'wall s':>8s} {'x NLP':>8s} {'evals':>6s} {'cost':>14s} "
          f"{'reached':>7s}  design")
    for name, r in rows.items():
        d = r["design"]
        print(f"{name:36s} {r['wall_s']:8.2f} {r['ratio']:8.2f} {r['evaluations']:6d} "
              f"{r['cost']:14.8g} {'yes' if r['reached'] else 'no':>7s}  "
              f"({d['alpha3']:.4g}, {d['alpha4']:.3g})")
    if args.json is not None:
        atomic_write_text(args.json, json.dumps(out, indent=2) + "\n")
    return out


if __name__ == "__main__":  # pragma: no cover
    main()
