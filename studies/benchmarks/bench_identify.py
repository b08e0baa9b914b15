"""Benchmark: the default identification against scipy least squares and Nelder-Mead.

Every row is measured in this one process, on the same data, as **build + solve**: a
fresh :class:`~mbopt.identification.problem.SensorProblem` (the CasADi residual), the
Ipopt NLP where the method needs one, and every start of the multistart. The ratio
column divides a row's time by the default's (Ipopt, single shooting, 1 + 8 starts),
so a ratio above 1 means the default is faster. Times are medians of ``--repeat`` runs.

Data sets:

* the PH76 force case of chapter 6 (2 sensors, 1 Hz, t in (0, 100], beta = 0.80, 0.19,
  3.76), noise-free and with 4 % noise (seed 1);
* the shipped files ``problems/sensing/*.csv`` with their experiments;
* ``ph76_force.csv`` with 1e-4 of jitter on its time stamps (every step different);
* longer and denser synthetic data (8 Hz: 801 nodes; t to 400; 5 sensors at 4 Hz).

Peers:

* **shared residual**: Nelder-Mead and least squares (finite-difference Jacobian) call
  the very residual Ipopt uses (exact discretisation compiled by CasADi), from the same
  9 starts; the ratio then measures the optimisers alone;
* **one start**: Ipopt's two transcriptions and the scipy methods from the initial point
  only (what the default cost before the multistart);
* **thesis workflow** (PH76 4 % only, not with ``--quick``): Nelder-Mead and least
  squares, one start, on a residual computed as the thesis does, by integrating the ODE
  for every parameter vector (scipy ``solve_ivp``, LSODA, rtol 1e-9, restarted at the
  load switch).

A last table starts both transcriptions from the 8 corners of the bound box (pulled 0.01 %
inside) and counts how many converge and how many reach the best objective.

Run ``python -m studies.benchmarks.bench_identify [--repeat 3] [--quick]``.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares, minimize

from mbopt.identification import (
    Experiment,
    Measurements,
    identify,
    read_measurements,
    simulate_measurements,
)
from mbopt.identification.problem import SensorProblem
from mbopt.identification.solvers import _solve_ipopt
from mbopt.jobs.identify.scenario import load_experiment

TRUTH = np.array([0.80, 0.19, 3.76])
SENSING = Path(__file__).resolve().parents[2] / "problems" / "sensing"
DEFAULT = "ipopt, single shooting, 9 starts (default)"


class OdeResidual:
    """The thesis's single-shooting residual: integrate the ODE for each parameter set.

    Parameters
    ----------
    problem : SensorProblem
        Supplies the model, data, weights and load.
    """

    def __init__(self, problem: SensorProblem) -> None:
        self.p = problem
        self.nfev = 0
        d = problem.data
        self.times = np.unique(d.t)
        self.rows = np.searchsorted(self.times, d.t)
        self.sens = np.searchsorted(d.sensors, d.x)

    def __call__(self, theta: np.ndarray) -> np.ndarray:
        self.nfev += 1
        pr = self.p
        A, B = pr.model.state_space(pr.full_parameters(theta))  # type: ignore[union-attr]
        bu = B @ pr.u0
        t_off = pr.experiment.t_off
        nx = A.shape[0]
        jac = lambda _t, _x: A  # noqa: E731 - the Jacobian of a linear ODE
        on = self.times[self.times <= t_off]
        ev1 = np.union1d(on, [t_off])
        s1 = solve_ivp(lambda _t, x: A @ x + bu, (0.0, t_off), np.zeros(nx), method="LSODA",
                       t_eval=ev1, rtol=1e-9, atol=1e-12, jac=jac)
        off = self.times[self.times > t_off]
        s2 = solve_ivp(lambda _t, x: A @ x, (t_off, self.times[-1]), s1.y[:, -1],
                       method="LSODA", t_eval=off, rtol=1e-9, atol=1e-12, jac=jac)
        y1 = s1.y[:, np.isin(ev1, on)]
        X = np.hstack([y1, s2.y]).T  # (times, nx)
        d = pr.data
        w = np.einsum("ij,ij->i", X[self.rows], pr.Cw[self.sens])
        res = [(d.w - w) / pr.scale[0]]
        if d.psi is not None:
            ps = np.einsum("ij,ij->i", X[self.rows], pr.Cp[self.sens])
            res.append((d.psi - ps) / pr.scale[1])
        return np.concatenate(res)


def _thesis_workflow(ex: Experiment, d: Measurements, method: str) -> dict[str, Any]:
    problem = SensorProblem(ex, d)
    f = OdeResidual(problem)
    x0 = np.array(list(ex.start().values()))
    bounds = list(zip(problem.lower, problem.upper, strict=True))
    if method == "nelder-mead":
        # tolerances above the integrator's own error (rtol 1e-9): tighter ones make the
        # simplex wander on integration noise until maxfev (seen: 40000 evaluations)
        def half_rss(th: np.ndarray) -> float:
            r = f(th)
            return 0.5 * float(r @ r)

        res = minimize(half_rss, x0, method="Nelder-Mead",
                       bounds=bounds, options={"xatol": 1e-7, "fatol": 1e-11,
                                               "maxfev": 3000, "adaptive": True})
    else:
        res = least_squares(f, x0, bounds=(problem.lower, problem.upper), method="trf",
                            x_scale="jac", ftol=1e-12, xtol=1e-12, gtol=1e-12)
    r = problem.r(np.asarray(res.x))
    return {"theta": np.asarray(res.x), "nfev": f.nfev, "objective": 0.5 * float(r @ r)}


def _jittered(d: Measurements, amount: float = 1e-4, seed: int = 0) -> Measurements:
    """``d`` with every time stamp moved by up to ``amount`` (uniform, seeded)."""
    rng = np.random.default_rng(seed)
    ut = np.unique(d.t)
    shift = dict(zip(ut.tolist(), (ut + amount * rng.uniform(-1, 1, ut.size)).tolist(),
                     strict=True))
    return Measurements(t=np.array([shift[t] for t in d.t.tolist()]), x=d.x, w=d.w,
                        psi=d.psi)


def _timed(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    times, out = [], None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def _run(ex: Experiment, d: Measurements, method: str = "ipopt") -> tuple[Any, float]:
    """Build the problem and identify; returns the result and the build time."""
    t0 = time.perf_counter()
    prob = SensorProblem(ex, d)
    if method == "ipopt":
        prob.nlp_solver(ex.transcription)
    build = time.perf_counter() - t0
    return identify(ex, d, method=method, problem=prob), build


def _cases(quick: bool) -> list[tuple[str, Experiment, Measurements]]:
    ex = Experiment()
    ph = {"beta1": 0.80, "beta2": 0.19, "beta_mu": 3.76}
    forcefile = read_measurements(SENSING / "ph76_force.csv")
    out = [("PH76 force, 4 % noise", ex, simulate_measurements(ex, **ph, noise=0.04, seed=1))]
    if quick:
        return out
    out.append(("ph76_force.csv, 1e-4 jitter", ex, _jittered(forcefile)))
    out.insert(0, ("PH76 force, noise-free", ex, simulate_measurements(ex, **ph, noise=0.0)))
    for csv, toml in (("ph76_force.csv", "force.toml"), ("ph76_force_1pct.csv", "force.toml"),
                      ("ph76_torque.csv", "torque.toml")):
        out.append((csv, load_experiment(SENSING / toml), read_measurements(SENSING / csv)))
    out += [("8 Hz, t to 100 (801 nodes)", ex, simulate_measurements(ex, **ph, rate=8)),
            ("1 Hz, t to 400", ex, simulate_measurements(ex, **ph, t_end=400.0)),
            ("5 sensors, 4 Hz", ex, simulate_measurements(
                ex, **ph, rate=4, sensors=(0.1, 0.3, 0.5, 0.7, 0.9)))]
    return out


def _far_starts(ex: Experiment, d: Measurements) -> list[str]:
    prob = SensorProblem(ex, d)
    corners = [np.array(c) for c in itertools.product(*zip(prob.lower * 1.0001,
                                                           prob.upper / 1.0001,
                                                           strict=True))]
    rows, results = [], {}
    for tr in ("single_shooting", "multiple_shooting"):
        t0 = time.perf_counter()
        prob.nlp_solver(tr)
        build = time.perf_counter() - t0
        outs, times = [], []
        for x0 in corners:
            t0 = time.perf_counter()
            outs.append(_solve_ipopt(prob, x0, tr))
            times.append(time.perf_counter() - t0)
        results[tr] = (build, outs, times)
    objs = [0.5 * float(prob.r(o["theta"]) @ prob.r(o["theta"])) for _, outs, _ in
            results.values() for o in outs if o["success"]]
    best = min(objs)
    for tr, (build, outs, times) in results.items():
        ok = [o["success"] for o in outs]
        hit = sum(1 for o in outs if o["success"] and 0.5 * float(
            prob.r(o["theta"]) @ prob.r(o["theta"])) <= best * (1 + 1e-9))
        rows.append(f"  {tr.replace('_', ' '):18s} build {build:6.3f} s, median solve "
                    f"{statistics.median(times):6.3f} s, converged {sum(ok)}/8, "
                    f"reached the best {hit}/8, median iterations "
                    f"{statistics.median(o['iterations'] for o in outs):.0f}")
    return rows


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    """Run the benchmark and print the tables and ratios.

    Parameters
    ----------
    argv : list of str, optional
        ``[--repeat N] [--quick]`` (quick: one repeat, the PH76 4 % case only, no
        thesis-workflow peers, no far-start table).

    Returns
    -------
    dict
        On the PH76 4 % case, for ``ipopt (multiple shooting)``, ``least-squares (shared
        residual)`` and ``nelder-mead (shared residual)`` (all from the default's 9
        starts): ``"ratios"``, their build + solve time divided by the default's, and
        ``"gaps"``, their best objective relative to the default's (the methods must
        reach the same minimum).
    """
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    repeat = 1 if args.quick else args.repeat
    returned: dict[str, dict[str, float]] = {}
    summary: list[str] = []
    for label, ex, d in _cases(args.quick):
        ms = replace(ex, transcription="multiple_shooting")
        one = replace(ex, multistart=0)
        variants: list[tuple[str, Callable[[], Any]]] = [
            (DEFAULT, lambda ex=ex, d=d: _run(ex, d)),
            ("ipopt, multiple shooting, 9 starts", lambda ms=ms, d=d: _run(ms, d)),
            ("least-squares (shared residual), 9 starts",
             lambda ex=ex, d=d: _run(ex, d, "least-squares")),
            ("nelder-mead (shared residual), 9 starts",
             lambda ex=ex, d=d: _run(ex, d, "nelder-mead")),
            ("ipopt, single shooting, 1 start", lambda one=one, d=d: _run(one, d)),
            ("ipopt, multiple shooting, 1 start",
             lambda one=one, d=d: _run(replace(one, transcription="multiple_shooting"), d)),
            ("least-squares (shared residual), 1 start",
             lambda one=one, d=d: _run(one, d, "least-squares")),
            ("nelder-mead (shared residual), 1 start",
             lambda one=one, d=d: _run(one, d, "nelder-mead")),
        ]
        rows = []
        for name, fn in variants:
            wall, (res, build) = _timed(fn, repeat)
            rows.append((name, wall, build, res.objective, res.nfev, len(res.minima),
                         res.theta))
        if not args.quick and label == "PH76 force, 4 % noise":
            for m in ("least-squares", "nelder-mead"):
                wall, o = _timed(lambda m=m, ex=ex, d=d: _thesis_workflow(ex, d, m), 1)
                rows.append((f"{m} (ODE per evaluation), 1 start", wall, 0.0, o["objective"],
                             o["nfev"], 1, o["theta"]))
        best = min(r[3] for r in rows)
        ref = rows[0][1]
        print(f"\n{label} ({d.size} measurements, {len(np.unique(d.t))} sample times)")
        print(f"{'method':45s} {'build+solve [s]':>15s} {'of which build':>14s} "
              f"{'ratio':>6s} {'objective':>14s} {'rel. to best':>12s} {'evals':>6s} "
              f"{'minima':>6s}")
        for name, wall, build, obj, nfev, nmin, _ in rows:
            # relative gaps mean nothing on noise-free data (objectives ~ 1e-20)
            gap = f"{(obj - best) / best:12.1e}" if best > 1e-12 else f"{'-':>12s}"
            print(f"{name:45s} {wall:15.3f} {build:14.3f} {wall / ref:6.2f} {obj:14.8e} "
                  f"{gap} {nfev:6d} {nmin:6d}")
        ratio = {name: wall / ref for name, wall, *_ in rows[1:]}
        summary.append(f"{label}: least squares {ratio[variants[2][0]]:.2f}x, "
                       f"Nelder-Mead {ratio[variants[3][0]]:.2f}x, multiple shooting "
                       f"{ratio[variants[1][0]]:.2f}x the default's build+solve time")
        if label == "PH76 force, 4 % noise":
            names = {"ipopt (multiple shooting)": 1, "least-squares (shared residual)": 2,
                     "nelder-mead (shared residual)": 3}
            returned = {"ratios": {k: ratio[variants[i][0]] for k, i in names.items()},
                        "gaps": {k: (rows[i][3] - rows[0][3]) / rows[0][3]
                                 for k, i in names.items()}}
    print("\nratios (peer build+solve / default build+solve, same 9 starts, same run):")
    for line in summary:
        print("  " + line)
    if not args.quick:
        print("\nfar starts: the 8 corners of the bound box (0.01 % inside)")
        for label, ex, d in _cases(False):
            if label in ("ph76_force.csv", "ph76_torque.csv", "8 Hz, t to 100 (801 nodes)",
                         "5 sensors, 4 Hz"):
                print(label)
                for line in _far_starts(ex, d):
                    print(line)
    return returned


if __name__ == "__main__":
    main()
