"""Benchmark: the head-force OCP with Ipopt against SciPy's SLSQP on the same NLP.

Run ``python -m studies.benchmarks.bench_ocp [--t-end 5] [--quick]``.

The problem is the chapter-5 scenario ``a3_20_v0.03`` on a shortened horizon, transcribed
once by Radau collocation; the peer sees the same NLP (objective, constraints, exact
gradients and constraint Jacobians from the same CasADi graph) and starts from the same
passivity warm start, so the ratio measures the solver (sparse interior point with exact
Hessians against dense SQP with BFGS), not the modelling. Ipopt with L-BFGS is a third
row. Each row reports wall time, objective and the largest constraint violation; the
ratios are against Ipopt measured in the same run.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from scipy.optimize import minimize

from mbopt.control.optimal import HeadForceOCP, passivity_guess
from mbopt.jobs.follow import load_follow
from mbopt.ocp import Collocation, Ipopt

ROOT = Path(__file__).resolve().parents[2]


def _setup(t_end: float, dt_max: float) -> tuple[Any, ...]:
    sc = load_follow(ROOT / "problems/locomotion/a3_20_v0.03.toml")
    follow, xi0 = sc.controller, sc.xi0
    hf = HeadForceOCP(follow=follow, t_end=t_end, dt_max=dt_max)
    mesh = hf.mesh
    base = follow.simulate(t_end, xi0=xi0, t_eval=mesh)
    ocp = hf.problem(xi0, force_bound=np.abs(base.force).max(axis=0), budget=base.effort)
    tr = Collocation().transcribe(ocp)
    return tr, tr.pack(*passivity_guess(base, mesh))


def _ipopt(tr: Any, z0: np.ndarray, hessian: str) -> dict[str, Any]:
    opts = Ipopt(hessian=hessian, max_iter=3000).options()  # type: ignore[arg-type]
    nlp = ca.nlpsol("bench", "ipopt", tr.nlp, opts)
    t0 = time.perf_counter()
    sol = nlp(x0=z0, lbx=tr.lbx, ubx=tr.ubx, lbg=tr.lbg, ubg=tr.ubg)
    wall = time.perf_counter() - t0
    g = np.asarray(sol["g"]).ravel()
    return {"wall_s": wall, "objective": float(sol["f"]),
            "violation": max(tr.violations(g).values()),
            "status": str(nlp.stats()["return_status"]),
            "iterations": int(nlp.stats()["iter_count"])}


def _slsqp(tr: Any, z0: np.ndarray, max_iter: int) -> dict[str, Any]:
    z = tr.nlp["x"]
    f = ca.Function("f", [z], [tr.nlp["f"], ca.gradient(tr.nlp["f"], z)])
    g = ca.Function("g", [z], [tr.nlp["g"], ca.jacobian(tr.nlp["g"], z)])
    eq = np.flatnonzero(tr.lbg == tr.ubg)
    lo = np.flatnonzero((tr.lbg != tr.ubg) & np.isfinite(tr.lbg))
    hi = np.flatnonzero((tr.lbg != tr.ubg) & np.isfinite(tr.ubg))

    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def gval(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # one evaluation per iterate for the four callbacks (fair to the peer)
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            v, J = g(x)
            cache[key] = (np.asarray(v).ravel(), np.asarray(J.full()))
        return cache[key]

    cons = [
        {"type": "eq", "fun": lambda x: gval(x)[0][eq] - tr.lbg[eq],
         "jac": lambda x: gval(x)[1][eq]},
        {"type": "ineq", "fun": lambda x: np.r_[gval(x)[0][lo] - tr.lbg[lo],
                                                 tr.ubg[hi] - gval(x)[0][hi]],
         "jac": lambda x: np.r_[gval(x)[1][lo], -gval(x)[1][hi]]},
    ]
    bounds = [(a if np.isfinite(a) else None, b if np.isfinite(b) else None)
              for a, b in zip(tr.lbx, tr.ubx, strict=True)]
    t0 = time.perf_counter()
    r = minimize(lambda x: float(f(x)[0]), z0, jac=lambda x: np.asarray(f(x)[1]).ravel(),
                 method="SLSQP", bounds=bounds, constraints=cons,
                 options={"maxiter": max_iter, "ftol": 1e-12})
    wall = time.perf_counter() - t0
    gv = gval(r.x)[0]
    return {"wall_s": wall, "objective": float(r.fun),
            "violation": max(tr.violations(gv).values()),
            "status": str(r.message), "iterations": int(r.nit)}


def main(argv: list[str] | None = None) -> dict[str, dict[str, Any]]:
    """Run the comparison and print a table with ratios against Ipopt.

    Parameters
    ----------
    argv : list of str, optional
        ``[--t-end T] [--dt-max H] [--quick]``.

    Returns
    -------
    dict
        Row name -> wall time, objective, violation, status, iterations, ratio.
    """
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--t-end", type=float, default=5.0)
    ap.add_argument("--dt-max", type=float, default=1.0)
    ap.add_argument("--quick", action="store_true", help="short horizon (tests)")
    args = ap.parse_args(argv)
    t_end = 0.5 if args.quick else args.t_end
    tr, z0 = _setup(t_end, args.dt_max)
    rows = {"ipopt, exact Hessian": _ipopt(tr, z0, "exact"),
            "ipopt, L-BFGS": _ipopt(tr, z0, "limited-memory"),
            "scipy SLSQP (peer)": _slsqp(tr, z0, 500 if args.quick else 2000)}
    ref = rows["ipopt, exact Hessian"]["wall_s"]
    print(f"head-force OCP, t_end = {t_end:g}, {tr.nlp['x'].shape[0]} variables, "
          f"{tr.nlp['g'].shape[0]} constraints")
    print(f"{'method':24s} {'wall s':>8s} {'x ipopt':>8s} {'objective':>12s} "
          f"{'violation':>10s} {'iter':>5s}  status")
    for name, r in rows.items():
        r["ratio"] = r["wall_s"] / ref
        print(f"{name:24s} {r['wall_s']:8.3f} {r['ratio']:8.1f} {r['objective']:12.6g} "
              f"{r['violation']:10.1e} {r['iterations']:5d}  {r['status']}")
    return rows


if __name__ == "__main__":
    main()
