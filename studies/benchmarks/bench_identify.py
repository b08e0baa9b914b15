"""Benchmark: identification by Ipopt against Nelder-Mead and scipy least squares.

The PH76 force case of chapter 6 (2 sensors, 1 Hz, t in (0, 100], beta = 0.80, 0.19,
3.76), on noise-free data and on 4 % noise (seed 1), all methods in one process on the
same data. Two groups of peers:

* **shared residual**: Nelder-Mead and least squares (finite-difference Jacobian) call
  the very residual Ipopt uses (exact discretisation compiled by CasADi); the ratio then
  measures the optimisers alone.
* **thesis workflow**: Nelder-Mead and least squares on a residual computed as the
  thesis does, by integrating the ODE for every parameter vector (scipy ``solve_ivp``,
  LSODA, rtol 1e-9, restarted at the load switch).

Wall times are medians of ``--repeat`` solves, after a warm-up solve that builds the
NLP (its one-off build time is printed separately). Run
``python -m studies.benchmarks.bench_identify [--repeat 5] [--quick]``.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares, minimize

from mbopt.identification import Experiment, identify, simulate_measurements
from mbopt.identification.problem import SensorProblem
from studies.benchmarks._timing import median_time

TRUTH = np.array([0.80, 0.19, 3.76])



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


def _thesis_workflow(problem: SensorProblem, x0: np.ndarray, method: str) -> dict[str, Any]:
    f = OdeResidual(problem)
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
    return {"theta": np.asarray(res.x), "nfev": f.nfev,
            "rms": float(np.sqrt(r @ r / r.size))}


def main(argv: list[str] | None = None) -> dict[str, float]:
    """Run the benchmark and print the table and ratios.

    Parameters
    ----------
    argv : list of str, optional
        ``[--repeat N] [--quick]`` (quick: one repeat, no thesis-workflow peers).

    Returns
    -------
    dict
        Ratios of the peers' wall times to Ipopt's on the noisy data.
    """
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    repeat = 1 if args.quick else args.repeat
    ex = Experiment()
    from dataclasses import replace

    ratios: dict[str, float] = {}
    for label, noise in (("noise-free", 0.0), ("4 % noise", 0.04)):
        d = simulate_measurements(ex, beta1=0.80, beta2=0.19, beta_mu=3.76, noise=noise,
                                  seed=1)
        t0 = time.perf_counter()
        prob = SensorProblem(ex, d)
        t_problem = time.perf_counter() - t0
        rows = []
        for tr in ("single_shooting", "multiple_shooting"):
            ext = replace(ex, transcription=tr)
            t0 = time.perf_counter()
            identify(ext, d, problem=prob)  # warm-up: builds the NLP
            t_build = time.perf_counter() - t0
            wall, r = median_time(lambda ext=ext, d=d, prob=prob: identify(ext, d, problem=prob),
                              repeat)
            rows.append((f"ipopt ({tr.replace('_', ' ')})", wall, r.nfev, r.residual_rms,
                         r.theta, t_build))
        for m in ("least-squares", "nelder-mead"):
            wall, r = median_time(lambda m=m, d=d, prob=prob: identify(ex, d, method=m,
                                                                         problem=prob), repeat)
            rows.append((f"{m} (shared residual)", wall, r.nfev, r.residual_rms, r.theta, 0.0))
        if not args.quick:
            x0 = np.array(list(ex.start().values()))
            for m in ("least-squares", "nelder-mead"):
                wall, o = median_time(
                    lambda m=m, prob=prob, x0=x0: _thesis_workflow(prob, x0, m), 1)
                rows.append((f"{m} (ODE per evaluation)", wall, o["nfev"], o["rms"],
                             o["theta"], 0.0))
        print(f"\nPH76 force case, {label} ({d.size} measurements; problem build "
              f"{t_problem:.3f} s)")
        print(f"{'method':36s} {'wall [s]':>9s} {'evals':>6s} {'resid RMS':>10s} "
              f"{'max rel err vs truth':>21s} {'NLP build [s]':>14s}")
        for name, wall, nfev, rms, th, tb in rows:
            err = float(np.max(np.abs(th - TRUTH) / TRUTH))
            print(f"{name:36s} {wall:9.4f} {nfev:6d} {rms:10.3e} {err:21.2e} "
                  f"{tb:14.3f}")
        ref = rows[0][1]
        print("ratios to ipopt (single shooting): " + ", ".join(
            f"{name}: {wall / ref:.1f}x" for name, wall, *_ in rows[1:]))
        if noise > 0:
            ratios = {name: wall / ref for name, wall, *_ in rows[1:]}
    return ratios


if __name__ == "__main__":
    main()
