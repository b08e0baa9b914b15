"""Benchmark: the screened multistart (the default) against the exhaustive one and scipy.

For each data set of a test-bed, in one process and one run, four ways to fit it:

* **screened** (the default, ``identify.screen = 64``): the objective at the initial
  point and 64 Sobol points of the log box (one mapped CasADi function, no
  derivatives), then Ipopt from the best of distinct regions until two solves reach the
  best minimum (at most 9 solves);
* **exhaustive 9** (``identify.screen = 0``, the previous default): Ipopt from all 9
  starts;
* **exhaustive 32** (``screen = 0, multistart = 32``): the reference search;
* **least_squares, 4 starts**: scipy's trust-region reflective least squares on a
  residual simulated by scipy's matrix exponential for every parameter vector
  (finite-difference Jacobian), from the first 4 of the multistart's starts.

The times are **build + solve** for mbopt (a fresh problem and Ipopt solver for each
run, as a user's command pays them) and the solves alone for scipy (it builds nothing),
medians of ``--repeat`` runs. The gap is each objective's distance to the best that any
of the four found, relative to it; the screen must keep it within ``OBJ_RTOL``.

Test-bed: the shipped data sets (``problems/sensing``, with their experiments) and
synthetic ones with several local minima (truths near the bounds, noise with fixed
seeds), among them data sets where a single start from the initial point stops in the
wrong basin and two where the minima's objectives differ by only 2e-6 and 2e-4.

Run ``python -m studies.benchmarks.bench_identify_screen [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from mbopt.identification import (
    Experiment,
    Measurements,
    identify,
    read_measurements,
    simulate_measurements,
)
from mbopt.identification.multistart import start_points
from mbopt.identification.problem import SensorProblem
from mbopt.jobs.identify.scenario import load_experiment

SENSING = Path(__file__).resolve().parents[2] / "problems" / "sensing"
#: see tests/test_identification_global.py: converged Ipopt objectives agree to 1e-9
OBJ_RTOL = 1e-9
FORCE = Experiment()
TORQUE = Experiment(input_kind="distributed_torque", amplitude=5.0)
#: (label, kind, truth, noise, seed); the comments give the single start's gap
SYNTHETIC = [
    ("torque-4pct (single start 1.5e-2 off)", "torque", (0.1948, 1.157, 0.1100), 0.04, 5154),
    ("torque-8pct (single start 3.4e-3 off)", "torque", (0.5419, 0.1913, 0.4355), 0.08, 9439),
    ("force-2pct (several minima)", "force", (0.03180, 0.3379, 0.3419), 0.02, 4270),
    ("force, beta_mu at its bound (2 minima 2e-6 apart)", "force", (0.3431, 5.1082, 0.02),
     0.08, 5381),
    ("torque, beta2 at its bound (3 minima 2e-4 apart)", "torque",
     (0.0664, 0.0105, 45.7309), 0.02, 4822),
    ("force, corner (single start 3e-3 off)", "force", (0.0131, 5.0321, 50.6988), 0.04, 4211),
    ("torque, corner (single start 5e-3 off)", "torque", (0.0366, 6.2043, 0.0846), 0.08, 9409),
    ("force, beta_mu low (single start 7e-4 off)", "force", (0.3298, 2.266, 0.0112), 0.08,
     7335),
]


class ExpmResidual:
    """The weighted residual simulated by scipy's matrix exponential (no CasADi).

    Parameters
    ----------
    problem : SensorProblem
        Supplies the model, the grid, the output matrices, the data and the weights.
    """

    def __init__(self, problem: SensorProblem) -> None:
        self.p = problem
        d = problem.data
        self.rows = np.searchsorted(problem.grid.nodes, np.round(d.t, 12))
        self.sens = np.searchsorted(d.sensors, d.x)
        self.nfev = 0

    def __call__(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        self.nfev += 1
        p, d = self.p, self.p.data
        X = p.states(theta)[self.rows]
        w = np.einsum("ij,ij->i", X, p.Cw[self.sens])
        res = [(d.w[d.w_measured] - w[d.w_measured]) / p.scale[0]]
        if d.psi is not None and d.psi_measured.any():
            ps = np.einsum("ij,ij->i", X, p.Cp[self.sens])
            res.append((d.psi[d.psi_measured] - ps[d.psi_measured]) / p.scale[1])
        return np.concatenate(res)


def scipy_least_squares(ex: Experiment, d: Measurements, prob: SensorProblem,
                        starts: int = 4) -> tuple[float, float]:
    """Best objective and wall time of scipy least squares from ``starts`` starts."""
    f = ExpmResidual(prob)
    th = np.array(list(ex.start().values()))
    gap = float(np.max(np.abs(f(th) - prob.r(th))))
    if gap > 1e-8:
        raise RuntimeError(f"the expm residual differs from mbopt's by {gap:.1e}")
    x0s = start_points(replace(ex, multistart=starts - 1), prob.names, prob.lower,
                       prob.upper)
    t0 = time.perf_counter()
    best = np.inf
    for x0 in x0s:
        res = least_squares(f, x0, bounds=(prob.lower, prob.upper), method="trf",
                            x_scale="jac", ftol=1e-12, xtol=1e-12, gtol=1e-12)
        best = min(best, 0.5 * float(res.fun @ res.fun))
    return best, time.perf_counter() - t0


def _mbopt(ex: Experiment, d: Measurements) -> Any:
    prob = SensorProblem(ex, d)
    prob.nlp_solver(ex.transcription)
    return identify(ex, d, problem=prob)


def _timed(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    times, out = [], None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def cases() -> list[tuple[str, Experiment, Measurements]]:
    """The test-bed: shipped data sets, then synthetic ones with several minima."""
    out = []
    for csv, toml in (("ph76_force.csv", "force.toml"), ("ph76_force_1pct.csv", "force.toml"),
                      ("ph76_torque.csv", "torque.toml"), ("lab_si/lab.csv", "lab_si/lab.toml")):
        ex = load_experiment(SENSING / toml)
        out.append((csv, ex, read_measurements(SENSING / csv, experiment=ex)))
    for label, kind, th, noise, seed in SYNTHETIC:
        ex = FORCE if kind == "force" else TORQUE
        out.append((label, ex, simulate_measurements(ex, beta1=th[0], beta2=th[1],
                                                     beta_mu=th[2], noise=noise, seed=seed)))
    return out


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    """Run the comparison and print one row per data set.

    Parameters
    ----------
    argv : list of str, optional
        ``[--repeat N]``.

    Returns
    -------
    list of dict
        Per data set: the gaps and times of the four ways, and the screen's counts.
    """
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    print("load before:", subprocess.run(["uptime"], capture_output=True, text=True,
                                         check=False).stdout.strip())
    rows = []
    for label, ex, d in cases():
        t_scr, scr = _timed(lambda ex=ex, d=d: _mbopt(ex, d), args.repeat)
        t_ex9, ex9 = _timed(lambda ex=ex, d=d: _mbopt(replace(ex, screen=0), d), args.repeat)
        t_ex32, ex32 = _timed(lambda ex=ex, d=d: _mbopt(replace(ex, screen=0, multistart=32),
                                                        d), 1)
        prob = SensorProblem(ex, d)
        lsq = [scipy_least_squares(ex, d, prob) for _ in range(max(1, args.repeat))]
        f_ls, t_ls = lsq[0][0], statistics.median(t for _, t in lsq)
        best = min(scr.objective, ex9.objective, ex32.objective, f_ls)
        rows.append({"data": label, "best": best,
                     "gap": {k: (f - best) / best for k, f in (
                         ("screened", scr.objective), ("exhaustive 9", ex9.objective),
                         ("exhaustive 32", ex32.objective), ("least_squares 4", f_ls))},
                     "time": {"screened": t_scr, "exhaustive 9": t_ex9,
                              "exhaustive 32": t_ex32, "least_squares 4": t_ls},
                     "solve": {"screened": scr.wall_s, "exhaustive 9": ex9.wall_s},
                     "screened": scr.screened, "solved": scr.starts,
                     "basins": len(scr.minima), "found_by": scr.found_by})
    print("load after: ", subprocess.run(["uptime"], capture_output=True, text=True,
                                         check=False).stdout.strip())
    print(f"\n{'data set':52s} {'gap: screened':>13s} {'exh. 9':>8s} {'exh. 32':>8s} "
          f"{'lsq 4':>8s} | {'t screened':>10s} {'exh. 9':>7s} {'lsq 4':>7s} | "
          f"{'exh9/scr':>8s} {'lsq/scr':>7s} | solved (of 65 screened)")
    for r in rows:
        g, t = r["gap"], r["time"]
        print(f"{r['data']:52s} {g['screened']:13.1e} {g['exhaustive 9']:8.1e} "
              f"{g['exhaustive 32']:8.1e} {g['least_squares 4']:8.1e} | "
              f"{t['screened']:10.3f} {t['exhaustive 9']:7.3f} {t['least_squares 4']:7.3f} | "
              f"{t['exhaustive 9'] / t['screened']:8.1f} "
              f"{t['least_squares 4'] / t['screened']:7.1f} | {r['solved']}")
    for k in ("exhaustive 9", "least_squares 4"):
        ratios = [r["time"][k] / r["time"]["screened"] for r in rows]
        print(f"median ratio {k} / screened (build + solve): {statistics.median(ratios):.1f}")
    solve = [r["solve"]["exhaustive 9"] / r["solve"]["screened"] for r in rows]
    print(f"median ratio exhaustive 9 / screened (solves alone): {statistics.median(solve):.1f}")
    worst = max(r["gap"]["screened"] for r in rows)
    print(f"largest gap of the screened default: {worst:.1e} (allowed {OBJ_RTOL:.0e})")
    return rows


if __name__ == "__main__":
    main()
