"""Benchmark: fully converged NMPC against the real-time iteration (OSQP, qpOASES).

Run ``python -m studies.benchmarks.bench_nmpc [--quick] [--steps K] [--horizon N]``.

Model A (two modes, eq 4.14's moving valley, the default :class:`NmpcProblem`) from
rest, state feedback, the same NLP (:class:`HorizonNlp`) for every controller: Ipopt
to convergence at every step (warm-started primal and dual), and one Gauss-Newton QP
per step solved by OSQP or by qpOASES through ``casadi.conic``. Printed per controller:
median and largest per-step solve time, closed-loop cost, and as ratios against the
NMPC measured in the same run: time ratio (median) and the relative cost loss.
``--quick`` (4 intervals, 6 steps) is for the test suite.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.mpc.nmpc import HorizonNlp, NmpcProblem, NonlinearMpc
from mbopt.mpc.rti import RealTimeIteration, simulate_closed_loop


def main(argv: list[str] | None = None) -> dict[str, dict[str, Any]]:
    """Run the comparison and print the table.

    Parameters
    ----------
    argv : list of str, optional
        ``[--quick] [--steps K] [--horizon N] [--substeps L] [--modes n] [--no-conic]``.

    Returns
    -------
    dict
        Controller -> ``median_s``, ``max_s``, ``cost``, ``time_ratio``, ``loss``,
        ``n_failed``.
    """
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--horizon", type=int, default=10)
    ap.add_argument("--substeps", type=int, default=4)
    ap.add_argument("--modes", type=int, default=2)
    ap.add_argument("--no-conic", action="store_true",
                    help="skip the qpOASES row (dense, cold-started: slow for large NLPs)")
    args = ap.parse_args(argv)
    if args.quick:
        args.steps, args.horizon, args.substeps = 6, 4, 2
    pb = NmpcProblem(model=ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=args.modes),
                     horizon=args.horizon, substeps=args.substeps)
    nlp = HorizonNlp(pb)
    controllers: dict[str, Any] = {"nmpc": NonlinearMpc(nlp),
                                   "rti-osqp": RealTimeIteration(nlp, qp="osqp")}
    if not args.no_conic:
        controllers["rti-qpoases"] = RealTimeIteration(nlp, qp="qpoases")
    rows: dict[str, dict[str, Any]] = {}
    for name, ctl in controllers.items():
        r = simulate_closed_loop(ctl, steps=args.steps, name=name)
        rows[name] = {"median_s": float(np.median(r.solve_s)),
                      "max_s": float(np.max(r.solve_s)), "cost": r.cost,
                      "n_failed": r.n_failed}
    ref = rows["nmpc"]
    print(f"NMPC vs RTI: model A n={args.modes}, horizon {args.horizon} x "
          f"{args.substeps} collocation sub-intervals ({nlp.nz} variables), "
          f"{args.steps} steps")
    print(f"{'controller':<12} {'median s':>10} {'max s':>10} {'cost':>12} "
          f"{'time ratio':>11} {'cost loss':>11} {'failed':>7}")
    for name, d in rows.items():
        d["time_ratio"] = d["median_s"] / ref["median_s"]
        d["loss"] = d["cost"] / ref["cost"] - 1.0
        print(f"{name:<12} {d['median_s']:>10.4f} {d['max_s']:>10.4f} {d['cost']:>12.6g} "
              f"{d['time_ratio']:>11.3f} {d['loss']:>11.2e} {d['n_failed']:>7d}")
    return rows


if __name__ == "__main__":
    main()
