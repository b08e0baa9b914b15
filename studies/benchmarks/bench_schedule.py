"""Benchmark: the leg-stiffness schedule OCP, two transcriptions and a SciPy peer.

Run ``python -m studies.benchmarks.bench_schedule [--intervals 40]``.

The problem is ``problems/shape_tracking/schedule.toml`` (eq 4.14, two periods) with the
rate limits removed (set to 1e6), so that a bound-constrained peer solves the same
problem: SciPy's L-BFGS-B on the single-shooting cost of the exact discretisation (the
gains' 2N values are the only unknowns; exact gradients by CasADi through the
rolled-out recursion). The best constant gains (alpha3 = 100, alpha4 = 0) sit on the
bounds where the projected gradient vanishes, a KKT point L-BFGS-B cannot leave, so the
peer starts 1 % of the range inside (alpha3 = 99, alpha4 = 0.5); Ipopt's interior-point
method moves off the bounds by itself. Rows:
Ipopt on the exact-discretisation multiple shooting (mbopt's default), Ipopt on Radau
collocation of the generic problem, and the peer; every cost is re-simulated with the
exact discretisation. Ratios are against the default, measured in the same run.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from scipy.optimize import minimize

from mbopt.jobs.schedule.exact import interval_function, rollout
from mbopt.jobs.schedule.run import load_schedule, solve_schedule
from mbopt.ocp import Collocation

ROOT = Path(__file__).resolve().parents[2]


def _peer(pb: Any) -> dict[str, Any]:
    m, N, h, M = pb.model, pb.intervals, pb.h, pb.substeps
    step = interval_function(m, h=h, substeps=M, damping=(pb.alpha_w, pb.alpha_psi),
                             omega_star=pb.omega_star, weight_psi=pb.weight_psi,
                             max_gain=100.0)
    t0 = h * np.arange(N)
    tt = (t0[:, None] + (h / M) * np.arange(M + 1)[None, :]).ravel()
    loads = m.loads(pb.profile, tt).reshape(N, M + 1, m.nq).transpose(0, 2, 1)
    A = ca.MX.sym("A", 2, N)
    x = ca.DM.zeros(m.nx)
    cost = 0
    for k in range(N):
        x, q = step(x, A[:, k], ca.DM(loads[k]))
        cost += q
    f = ca.Function("J", [A], [cost, ca.gradient(cost, A)])
    lo = [pb.alpha3_bounds[0], pb.alpha4_bounds[0]] * N
    hi = [pb.alpha3_bounds[1], pb.alpha4_bounds[1]] * N
    z0 = np.tile([99.0, 0.5], N)  # the baseline, 1 % inside the bounds
    t = time.perf_counter()
    r = minimize(lambda z: float(f(z.reshape(N, 2).T)[0]), z0,
                 jac=lambda z: np.asarray(f(z.reshape(N, 2).T)[1]).T.ravel(),
                 method="L-BFGS-B", bounds=list(zip(lo, hi, strict=True)),
                 options={"maxiter": 2000, "ftol": 1e-15, "gtol": 1e-12})
    wall = time.perf_counter() - t
    _, c = rollout(step, np.zeros(m.nx), r.x.reshape(N, 2), loads)
    return {"wall_s": wall, "cost": c, "iterations": int(r.nit), "status": str(r.message)}


def main(argv: list[str] | None = None) -> dict[str, dict[str, Any]]:
    """Run the comparison and print the table.

    Parameters
    ----------
    argv : list of str, optional
        ``[--intervals N]``.

    Returns
    -------
    dict
        Row name -> wall time, cost, iterations, status, ratio.
    """
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--intervals", type=int, default=40)
    args = ap.parse_args(argv)
    pb = dataclasses.replace(load_schedule(str(ROOT / "problems/shape_tracking/schedule.toml")),
                             intervals=args.intervals, alpha3_rate=1e6, alpha4_rate=1e6)
    rows: dict[str, dict[str, Any]] = {}
    for name, method in (("ipopt, exact shooting", "exact"), ("ipopt, collocation", Collocation())):
        t = time.perf_counter()
        r = solve_schedule(pb, method=method)
        rows[name] = {"wall_s": time.perf_counter() - t, "cost": r.tracking_cost,
                      "iterations": r.iterations, "status": r.status,
                      "baseline": r.baseline_tracking_cost}
    rows["scipy L-BFGS-B, single shooting (peer)"] = _peer(pb)
    ref = rows["ipopt, exact shooting"]["wall_s"]
    print(f"schedule OCP, {pb.intervals} intervals, rate limits 1e6; baseline cost "
          f"{rows['ipopt, exact shooting']['baseline']:.6g}")
    print(f"{'method':40s} {'wall s':>8s} {'x default':>9s} {'cost':>12s} {'iter':>5s}")
    for name, r in rows.items():
        r["ratio"] = r["wall_s"] / ref
        print(f"{name:40s} {r['wall_s']:8.2f} {r['ratio']:9.2f} {r['cost']:12.6g} "
              f"{r['iterations']:5d}  {r['status']}")
    return rows


if __name__ == "__main__":
    main()
