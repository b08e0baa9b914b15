"""Benchmark: the model-A MPC per step, by QP backend, against a minimal OSQP QP.

Run ``python -m studies.benchmarks.bench_mpc_a [--modes 2] [--steps 50]
[--backends osqp,casadi-qpoases,...]``.

The problem is the benchmark of ``problems/mpc/benchmark_n2.toml`` (or ``--modes 8``).
For each backend the closed loop is run for ``--steps`` steps through
:func:`mbopt.jobs.mpc.run.run_mpc` and the median and largest time per step (the whole
controller step: bounds or linear term, solve, unpacking) are reported with the
closed-loop cost over those steps. The ``condensed-*`` backends solve the condensed QP
(:mod:`mbopt.mpc.condensed`); ``condensed-pdas`` warm-starts an active-set method from
the previous step's active set. In the same run a minimal hand-written
OSQP formulation of the same QP (the discrete matrices stacked directly with
``scipy.sparse``, no slacks, no rate rows, one ``update(l, u)`` per step, warm-started)
solves the same closed loop: its per-step median is the floor that the library's
machinery is compared with (ratio = backend / minimal). If do-mpc is installed (optional,
``pip install do-mpc``), the same closed loop is also run with do-mpc (Ipopt per step).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np
import scipy.sparse as sp

from mbopt.jobs.mpc.build import build
from mbopt.jobs.mpc.run import run_mpc
from mbopt.jobs.mpc.scenario import load_mpc_scenario
from mbopt.mpc.backends import BACKENDS
from mbopt.mpc.formulation import parse_backend_name


def backend_overrides(name: str) -> dict[str, str]:
    """The scenario overrides of a combination's label (``"condensed-pdas"``).

    Parameters
    ----------
    name : str
        A label of :data:`mbopt.mpc.backends.BACKENDS`.

    Returns
    -------
    dict
        ``{"mpc.formulation": ..., "mpc.solver": ...}``.
    """
    form, solver = parse_backend_name(name)
    return {"mpc.formulation": form, "mpc.solver": solver}


def minimal_osqp(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, z0: np.ndarray,
                 *, N: int, umax: Any, steps: int, eps: float) -> dict[str, Any]:
    """Closed loop with a minimal hand-written OSQP QP (same problem, same plant).

    Parameters
    ----------
    A, B, Q, R : ndarray
        Discrete plant and weights.
    z0 : ndarray
        Initial augmented state.
    N : int
        Horizon.
    umax : float or array_like, shape (nu,)
        Input bound.
    steps : int
        Closed-loop steps.
    eps : float
        OSQP tolerance.

    Returns
    -------
    dict
        ``median_s``, ``max_s``, ``cost`` and the per-step times ``times_s``.
    """
    import osqp

    nz, nu = B.shape
    H = sp.block_diag([sp.kron(sp.eye(N + 1), Q), sp.kron(sp.eye(N), R)], format="csc") * 2
    Ax = sp.kron(sp.eye(N + 1), -sp.eye(nz)) + sp.kron(sp.eye(N + 1, k=-1), A)
    Bu = sp.kron(sp.vstack([sp.csc_matrix((1, N)), sp.eye(N)]), B)
    Aeq = sp.hstack([Ax, Bu])
    Ain = sp.hstack([sp.csc_matrix((N * nu, (N + 1) * nz)), sp.eye(N * nu)])
    Acon = sp.vstack([Aeq, Ain], format="csc")
    ub = np.tile(np.broadcast_to(np.asarray(umax, dtype=float), (nu,)), N)
    lo = np.r_[np.zeros((N + 1) * nz), -ub]
    hi = np.r_[np.zeros((N + 1) * nz), ub]
    s = osqp.OSQP()
    s.setup(sp.triu(H, format="csc"), np.zeros(H.shape[0]), Acon, lo, hi, verbose=False,
            eps_abs=eps, eps_rel=eps, polishing=True, warm_starting=True, max_iter=20000)
    z, J, ts = z0.copy(), 0.0, []
    for _ in range(steps):
        lo[:nz], hi[:nz] = -z, -z
        t0 = time.perf_counter()
        s.update(l=lo, u=hi)
        r = s.solve(raise_error=False)
        ts.append(time.perf_counter() - t0)
        u = r.x[(N + 1) * nz:(N + 1) * nz + nu]
        J += float(z @ Q @ z + u @ R @ u)
        z = A @ z + B @ u
    return {"median_s": float(np.median(ts)), "max_s": float(np.max(ts)), "cost": J,
            "times_s": ts}


def do_mpc_loop(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, z0: np.ndarray,
                *, N: int, umax: Any, steps: int, dt: float) -> dict[str, Any] | None:
    """The same closed loop with do-mpc (optional; ``None`` when it is not installed).

    do-mpc states the discrete model and the objective symbolically and solves each step
    as an NLP with Ipopt (its generic route, also for linear models).

    Parameters
    ----------
    A, B, Q, R : ndarray
        Discrete plant and weights.
    z0 : ndarray
        Initial augmented state.
    N : int
        Horizon.
    umax : float or array_like, shape (nu,)
        Input bound.
    steps : int
        Closed-loop steps.
    dt : float
        Step (do-mpc's ``t_step``).

    Returns
    -------
    dict or None
        ``median_s``, ``max_s``, ``cost``.
    """
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import do_mpc
    except ImportError:
        return None
    import casadi as ca

    nz, nu = B.shape
    model = do_mpc.model.Model("discrete")
    x = model.set_variable("_x", "x", shape=(nz, 1))
    u = model.set_variable("_u", "u", shape=(nu, 1))
    model.set_rhs("x", ca.DM(A) @ x + ca.DM(B) @ u)
    model.setup()
    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = N
    mpc.settings.t_step = dt
    mpc.settings.store_full_solution = False
    mpc.settings.supress_ipopt_output()
    mpc.set_objective(lterm=x.T @ ca.DM(Q) @ x + u.T @ ca.DM(R) @ u,
                      mterm=x.T @ ca.DM(Q) @ x)
    mpc.set_rterm(u=0.0)
    ub = np.broadcast_to(np.asarray(umax, dtype=float), (nu,))
    mpc.bounds["lower", "_u", "u"] = -ub
    mpc.bounds["upper", "_u", "u"] = ub
    mpc.setup()
    z = z0.copy()
    mpc.x0 = z
    mpc.set_initial_guess()
    J, ts = 0.0, []
    for _ in range(steps):
        t0 = time.perf_counter()
        uk = np.asarray(mpc.make_step(z.reshape(-1, 1))).ravel()
        ts.append(time.perf_counter() - t0)
        J += float(z @ Q @ z + uk @ R @ uk)
        z = A @ z + B @ uk
    return {"median_s": float(np.median(ts)), "max_s": float(np.max(ts)), "cost": J}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the backends and the minimal QP; print a table.

    Parameters
    ----------
    argv : list of str, optional
        ``[--modes 2|8] [--steps K] [--backends a,b]``.

    Returns
    -------
    dict
        Per backend: median and largest time per step, cost, failures, ratio.
    """
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--modes", type=int, default=2, choices=(2, 8))
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--backends", default=",".join(BACKENDS))
    ap.add_argument("--no-do-mpc", action="store_true", help="skip the do-mpc comparison")
    args = ap.parse_args(argv)
    sc = load_mpc_scenario(f"problems/mpc/benchmark_n{args.modes}.toml")
    b = build(sc)
    d = b.controller.plant
    mp = sc.mpc
    ref = minimal_osqp(d.A, d.B, b.controller.Q, b.controller.R, b.model.initial_state(),
                       N=mp.horizon, umax=sc.input_bound(), steps=args.steps,
                       eps=mp.eps)
    out: dict[str, Any] = {"minimal_osqp": ref}
    print(f"model A MPC, n = {args.modes}, N = {mp.horizon}, {args.steps} steps")
    print("ratio: median step / the minimal OSQP QP's; do-mpc x: do-mpc's median step / "
          "this one's")
    print(f"{'backend':18s} {'median ms':>10s} {'max ms':>10s} {'ratio':>7s} "
          f"{'do-mpc x':>8s} {'J':>12s} fail")
    print(f"{'minimal OSQP':18s} {1e3 * ref['median_s']:10.3f} {1e3 * ref['max_s']:10.2f} "
          f"{1.0:7.2f} {'':>8s} {ref['cost']:12.7g}    0")
    dm = None if args.no_do_mpc else do_mpc_loop(
        d.A, d.B, b.controller.Q, b.controller.R, b.model.initial_state(), N=mp.horizon,
        umax=sc.input_bound(), steps=args.steps, dt=mp.dt)
    if dm is not None:
        out["do_mpc"] = {**dm, "ratio": dm["median_s"] / ref["median_s"]}
        print(f"{'do-mpc (Ipopt)':18s} {1e3 * dm['median_s']:10.3f} {1e3 * dm['max_s']:10.2f} "
              f"{out['do_mpc']['ratio']:7.2f} {1.0:8.1f} {dm['cost']:12.7g}    -")
    for name in args.backends.split(","):
        if name not in BACKENDS:
            raise SystemExit(f"unknown backend {name!r}; choose from {', '.join(BACKENDS)}")
        r = run_mpc(sc, overrides={"mpc.steps": args.steps,
                                   **backend_overrides(name)}).to_dict()
        ratio = r["per_step_median_s"] / ref["median_s"]
        speedup = dm["median_s"] / r["per_step_median_s"] if dm is not None else float("nan")
        out[name] = {**{k: r[k] for k in ("per_step_median_s", "per_step_max_s",
                                           "closed_loop_cost", "failed_steps")},
                     "ratio": ratio, "do_mpc_speedup": speedup}
        print(f"{name:18s} {1e3 * r['per_step_median_s']:10.3f} "
              f"{1e3 * r['per_step_max_s']:10.2f} {ratio:7.2f} {speedup:8.1f} "
              f"{r['closed_loop_cost']:12.7g} {r['failed_steps']:4d}")
    return out


if __name__ == "__main__":
    main()
