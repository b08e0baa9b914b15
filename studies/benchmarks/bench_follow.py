"""Benchmark: path-following runs on the fused CasADi plant with CVODES against SciPy.

Run ``python -m studies.benchmarks.bench_follow [--quick] [--repeat 3] [--t-end T]``.

The scenario is ``a3_20_v0.03`` (0.2 off the path at t = 0). Three jobs, each run by
both integrators of :class:`mbopt.control.PathFollowing` in this process:

* ``passivity``: the passivity closed loop on the scenario's equally spaced output
  times (what ``mbopt follow`` runs);
* ``baseline``: the same loop on the output grid of ``mbopt follow --controller
  optimal`` (those times and the OCP mesh: uneven spacing);
* ``track``: the execution of a force plan by the tracking law on that grid, with the
  passivity run's interval-mean forces on the OCP mesh as the feedforward and its mesh
  states as the reference (what ``--controller optimal`` executes after Ipopt, without
  the solve).

The peer is ``integrator="scipy"``: the numerical plant (scan-and-polish closest
points, six CasADi calls per right-hand side) under SciPy's BDF with finite-difference
Jacobians, one solve per mesh interval for ``track``. The measured path is the default
``integrator="cvodes"``: one CasADi function for closest points, target, rigid blocks
and law, integrated by CVODES with its exact Jacobian. Rows: wall time (median of
``repeat`` calls; ``first`` is CVODES's first call, which for ``passivity`` builds the
fused plant and for ``passivity`` and ``track`` the integrators at their tolerance),
the largest difference of the rigid coordinates and the relative difference of the
effort between the two; the ratio is SciPy's time over CVODES's.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from mbopt.control.optimal import HeadForceOCP, passivity_guess
from mbopt.jobs.follow import load_follow
from studies.benchmarks._timing import median_time

ROOT = Path(__file__).resolve().parents[2]


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run and print the comparison.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (``--quick``: a 10-unit horizon and one repetition).

    Returns
    -------
    dict
        Per job (``passivity``, ``baseline``, ``track``): ``ratio`` (SciPy's wall time over
        CVODES's), ``cvodes_s``, ``scipy_s``, ``first_s`` (CVODES's first call),
        ``dxi`` and ``effort_rel`` (CVODES against SciPy).
    """
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="10-unit horizon, one repetition")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--t-end", type=float, default=None, help="horizon (default: the "
                    "scenario's, 500)")
    args = ap.parse_args(argv)
    sc = load_follow(ROOT / "problems/locomotion/a3_20_v0.03.toml")
    t_end = args.t_end or (10.0 if args.quick else sc.t_end)
    repeat = 1 if args.quick else args.repeat
    dt_max = float(sc.optimal.get("dt_max", 2.5))
    mesh = HeadForceOCP(follow=sc.controller, t_end=t_end, dt_max=dt_max).mesh
    t_all = np.union1d(np.linspace(0.0, t_end, sc.samples), mesh)
    fl, xi0 = sc.controller, sc.xi0

    def pas(integrator: str) -> Any:
        return fl.simulate(t_end, xi0=xi0, samples=sc.samples, integrator=integrator)

    def sim(integrator: str) -> Any:
        return fl.simulate(t_end, xi0=xi0, t_eval=t_all, integrator=integrator)

    def trk(integrator: str) -> Any:
        return fl.track(mesh, X, U, xi0=xi0, t_eval=t_all, integrator=integrator)

    first: dict[str, float] = {}
    t0 = time.perf_counter()
    pas("cvodes")  # builds the fused plant and the integrators at rtol 1e-7
    first["passivity"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    base = sim("cvodes")
    first["baseline"] = time.perf_counter() - t0
    X, U = passivity_guess(base, mesh)
    t0 = time.perf_counter()
    trk("cvodes")  # builds the integrators at rtol 1e-8
    first["track"] = time.perf_counter() - t0
    out: dict[str, Any] = {}
    print(f"a3_20_v0.03 on [0, {t_end:g}]: {sc.samples} or {t_all.size} output times, "
          f"{mesh.size - 1} mesh intervals, median of {repeat}")
    print(f"  {'job':9s} {'cvodes [s]':>10s} {'first [s]':>10s} {'scipy [s]':>10s} "
          f"{'ratio':>7s} {'max |dxi|':>10s} {'effort rel':>11s}")
    for name, fn in (("passivity", pas), ("baseline", sim), ("track", trk)):
        t_c, r_c = median_time(lambda fn=fn: fn("cvodes"), repeat)
        t_s, r_s = median_time(lambda fn=fn: fn("scipy"), repeat)
        d = {"cvodes_s": t_c, "scipy_s": t_s, "first_s": first[name], "ratio": t_s / t_c,
             "dxi": float(np.abs(r_c.xi - r_s.xi).max()),
             "effort_rel": abs(r_c.effort / r_s.effort - 1.0)}
        out[name] = d
        print(f"  {name:9s} {t_c:10.3f} {first[name]:10.3f} {t_s:10.3f} {d['ratio']:6.1f}x "
              f"{d['dxi']:10.1e} {d['effort_rel']:11.1e}")
    return out


if __name__ == "__main__":
    main()
