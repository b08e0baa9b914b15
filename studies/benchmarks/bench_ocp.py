"""Benchmark: the head-force OCP with Ipopt against SciPy's SLSQP on the same NLP, and
the current formulation of the OCP against the earlier one.

Run ``python -m studies.benchmarks.bench_ocp [--t-end 5] [--dt-max 1] [--quick]
[--no-peer] [--repeat 3]``.

The problem is the chapter-5 scenario ``a3_20_v0.03`` on a shortened horizon, transcribed
by Radau collocation; the peer sees the same NLP (objective, constraints, exact
gradients and constraint Jacobians from the same CasADi graph) and starts from the same
passivity warm start, so the ratio measures the solver (sparse interior point with exact
Hessians against dense SQP with BFGS), not the modelling. Ipopt with L-BFGS is another
row.

The earlier formulation is the same NLP built as it was before: dynamics and running
cost as two functions (the closest points computed twice per collocation point),
derivatives through all unrolled Newton iterations, no common-subexpression
elimination. Ipopt solves it from the same start; the old/new ratios of its solve
time, of the NLP construction (``casadi.nlpsol``) and of Ipopt's Hessian, constraint
Jacobian and gradient timers are measured in the same run (medians of ``--repeat``
solves of each).

Each row reports wall time, objective and the largest constraint violation; the
ratios are against Ipopt on the current formulation.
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
    """The current and the earlier transcription of one OCP, and the warm start."""
    sc = load_follow(ROOT / "problems/locomotion/a3_20_v0.03.toml")
    follow, xi0 = sc.controller, sc.xi0
    hf = HeadForceOCP(follow=follow, t_end=t_end, dt_max=dt_max)
    mesh = hf.mesh
    base = follow.simulate(t_end, xi0=xi0, t_eval=mesh)
    kw = {"force_bound": np.abs(base.force).max(axis=0), "budget": base.effort}
    tr = Collocation().transcribe(hf.problem(xi0, **kw))
    old = Collocation(cse=False).transcribe(
        hf.problem(xi0, shared=False, derivatives="unrolled", **kw))
    return tr, old, tr.pack(*passivity_guess(base, mesh))


#: Ipopt's timers of the function evaluations (CPU seconds), as reported.
_PHASES = {"hessian_s": "t_proc_nlp_hess_l", "jacobian_s": "t_proc_nlp_jac_g",
           "gradient_s": "t_proc_nlp_grad_f"}


def _ipopt(tr: Any, z0: np.ndarray, hessian: str, repeat: int = 1) -> dict[str, Any]:
    """Ipopt on ``tr`` from ``z0``, ``repeat`` times: the median of every timing."""
    runs = [_ipopt_once(tr, z0, hessian) for _ in range(repeat)]
    out = dict(runs[-1])
    for k in ("wall_s", "cpu_s", "build_s", *_PHASES):
        out[k] = float(np.median([r[k] for r in runs]))
    return out


def _ipopt_once(tr: Any, z0: np.ndarray, hessian: str) -> dict[str, Any]:
    opts = Ipopt(hessian=hessian, max_iter=3000).options()  # type: ignore[arg-type]
    c0 = time.process_time()
    nlp = ca.nlpsol("bench", "ipopt", tr.nlp, opts)
    build = time.process_time() - c0
    t0, c0 = time.perf_counter(), time.process_time()
    sol = nlp(x0=z0, lbx=tr.lbx, ubx=tr.ubx, lbg=tr.lbg, ubg=tr.ubg)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    g = np.asarray(sol["g"]).ravel()
    st = nlp.stats()
    return {"wall_s": wall, "cpu_s": cpu, "build_s": build, "objective": float(sol["f"]),
            "violation": max(tr.violations(g).values()),
            "duality_gap": duality_gap(tr, np.asarray(sol["x"]).ravel(), g,
                                       np.asarray(sol["lam_x"]).ravel(),
                                       np.asarray(sol["lam_g"]).ravel()),
            "status": str(st["return_status"]), "iterations": int(st["iter_count"]),
            **{k: float(st.get(v, np.nan)) for k, v in _PHASES.items()}}


def duality_gap(tr: Any, x: np.ndarray, g: np.ndarray, lam_x: np.ndarray,
                lam_g: np.ndarray) -> float:
    """Sum of |multiplier| x distance to the bound over inequalities and bounds.

    An interior-point solution keeps every slack positive, so its objective lies above
    the local optimum by this complementarity gap to first order (Lagrangian duality
    at the KKT point); an active-set solution (SLSQP) has gap 0 by construction.
    """
    def gap(v: np.ndarray, lo: np.ndarray, hi: np.ndarray, lam: np.ndarray) -> float:
        free = lo != hi  # equalities carry no gap
        d = np.minimum(np.where(np.isfinite(lo), v - lo, np.inf),
                       np.where(np.isfinite(hi), hi - v, np.inf))
        d = np.where(np.isfinite(d), np.abs(d), 0.0)
        return float(np.sum(np.abs(lam[free]) * d[free]))

    return gap(x, tr.lbx, tr.ubx, lam_x) + gap(g, tr.lbg, tr.ubg, lam_g)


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
    return {"wall_s": wall, "cpu_s": wall, "objective": float(r.fun),
            "violation": max(tr.violations(gv).values()), "duality_gap": 0.0,
            "status": str(r.message), "iterations": int(r.nit)}


def main(argv: list[str] | None = None) -> dict[str, dict[str, Any]]:
    """Run the comparison and print a table with ratios against Ipopt.

    Parameters
    ----------
    argv : list of str, optional
        ``[--t-end T] [--dt-max H] [--quick] [--no-peer] [--repeat R]``.

    Returns
    -------
    dict
        Row name -> wall and CPU time (Ipopt: medians of ``--repeat`` runs,
        default 3), objective, violation, status, iterations,
        ratio; the Ipopt rows also their construction time and the CPU time of the
        Hessian, constraint Jacobian and gradient evaluations. The earlier
        formulation's row has under ``"formulation"`` the earlier/current ratios of
        the solve's CPU time, the construction time and those timers.
    """
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--t-end", type=float, default=5.0)
    ap.add_argument("--dt-max", type=float, default=1.0)
    ap.add_argument("--quick", action="store_true", help="short horizon (tests)")
    ap.add_argument("--no-peer", action="store_true",
                    help="skip SLSQP and L-BFGS (long horizons: dense SQP is slow)")
    ap.add_argument("--repeat", type=int, default=3,
                    help="Ipopt runs per formulation (medians are reported)")
    args = ap.parse_args(argv)
    rep = max(1, args.repeat)
    t_end = 0.5 if args.quick else args.t_end
    tr, old, z0 = _setup(t_end, args.dt_max)
    rows = {"ipopt, exact Hessian": _ipopt(tr, z0, "exact", rep),
            "ipopt, earlier formulation": _ipopt(old, z0, "exact", rep)}
    if not args.no_peer:
        rows["ipopt, L-BFGS"] = _ipopt(tr, z0, "limited-memory")
        rows["scipy SLSQP (peer)"] = _slsqp(tr, z0, 500 if args.quick else 2000)
    new_r, old_r = rows["ipopt, exact Hessian"], rows["ipopt, earlier formulation"]
    ref = new_r["wall_s"]
    print(f"head-force OCP, t_end = {t_end:g}, {tr.nlp['x'].shape[0]} variables, "
          f"{tr.nlp['g'].shape[0]} constraints")
    print(f"{'method':28s} {'wall s':>8s} {'x ipopt':>8s} {'objective':>12s} "
          f"{'violation':>10s} {'iter':>5s}  status")
    for name, r in rows.items():
        r["ratio"] = r["wall_s"] / ref
        print(f"{name:28s} {r['wall_s']:8.3f} {r['ratio']:8.1f} {r['objective']:12.6g} "
              f"{r['violation']:10.1e} {r['iterations']:5d}  {r['status']}")
    form = {"solve": old_r["cpu_s"] / new_r["cpu_s"],
            "build": old_r["build_s"] / new_r["build_s"],
            **{k: old_r[k] / new_r[k] for k in _PHASES}}
    print("earlier/current formulation, CPU: solve "
          f"{old_r['cpu_s']:.3f}/{new_r['cpu_s']:.3f} s = {form['solve']:.2f}x, "
          f"construction {old_r['build_s']:.3f}/{new_r['build_s']:.3f} s = "
          f"{form['build']:.2f}x; Hessian {form['hessian_s']:.2f}x, constraint Jacobian "
          f"{form['jacobian_s']:.2f}x, gradient {form['gradient_s']:.2f}x")
    old_r["formulation"] = form
    return rows


if __name__ == "__main__":
    main()
