"""Benchmark: receding-horizon MPC steps, the package's sparse QP on OSQP against cvxpy.

Run ``python -m studies.benchmarks.bench_mpc [--steps 100] [--horizon 40]``.

The controller is the one of ``tests/test_mpc.py``: model B's rigid body (6 states, 3 head
forces, |F_i| <= 0.5) linearised at theta = 0, tracking a target moving along a line from
the thesis's initial offset (the ramp as the reference's exosystem,
:func:`mbopt.mpc.tracking.track`). Every step solves the same QP twice: with
:meth:`mbopt.mpc.qp.ModelAMpc.plan` (``formulation = "sparse"``, ``solver = "osqp"``:
matrices built once, OSQP warm-started, only the initial state's rows updated) and with
:meth:`mbopt.mpc.cvxpy_qp.CvxpyMpc.plan` (the same QP stated once in cvxpy with the
initial state as a parameter, re-solved by Clarabel at every step: a careful cvxpy
prototype). The closed loop uses the OSQP inputs; the two applied inputs are compared at
every step.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from mbopt.models.floating import FloatingFrameModel
from mbopt.mpc.cvxpy_qp import CvxpyMpc
from mbopt.mpc.qp import ModelAMpc, MpcSettings
from mbopt.mpc.tracking import track, zoh_plant


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the closed loop and print the per-step times and their ratio.

    Parameters
    ----------
    argv : list of str, optional
        ``[--steps K] [--horizon N]``.

    Returns
    -------
    dict
        Median step times, ratio, largest input difference, final error.
    """
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--horizon", type=int, default=40)
    args = ap.parse_args(argv)
    m = FloatingFrameModel(n=1, frame="fixed", alpha3=20.0)
    blocks = m.rigid_blocks()
    Minv = np.linalg.inv(np.asarray(blocks(np.zeros(6), np.zeros(3))[0]))
    Ac = np.block([[np.zeros((3, 3)), np.eye(3)], [np.zeros((3, 6))]])
    Bc = np.vstack([np.zeros((3, 3)), Minv])
    dt, v, N = 0.2, 0.03, args.horizon
    C = np.zeros((6, 2))
    C[0, 0] = C[3, 1] = 1.0  # r = (v t, 0, 0, v, 0, 0) from sigma = (v t, v)
    plant, Qz = track(zoh_plant(Ac, Bc, dt=dt), np.diag([10, 10, 10, 1, 1, 1.0]),
                      S=[[1.0, dt], [0.0, 1.0]], C=C)
    mpc = ModelAMpc(plant, Qz, 0.01 * np.eye(3),
                    MpcSettings(horizon=N, u_lower=-0.5, u_upper=0.5),
                    formulation="sparse", solver="osqp", eps=1e-8)
    cvx = CvxpyMpc(mpc)
    z = np.array([0.1, -0.2, 0.1, 0.0, 0.0, 0.0, 0.0, v])
    t_osqp, t_cvx, diff = [], [], 0.0
    for _ in range(args.steps):
        t0 = time.perf_counter()
        a = mpc.plan(z)
        t_osqp.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        b = cvx.plan(z)
        t_cvx.append(time.perf_counter() - t0)
        diff = max(diff, float(np.abs(a.u[0] - b.u[0]).max()))
        z = plant.A @ z + plant.B @ a.u[0]  # the linear model (the plant test is in tests/)
    y = z[:6]
    err = float(np.abs(y[:3] - np.array([v * args.steps * dt, 0, 0])).max())
    out = {"osqp_ms": 1e3 * float(np.median(t_osqp)), "cvxpy_ms": 1e3 * float(np.median(t_cvx)),
           "max_input_difference": diff, "final_error": err}
    out["ratio"] = out["cvxpy_ms"] / out["osqp_ms"]
    print(f"MPC on model B's rigid body, horizon {N}, {args.steps} steps")
    print(f"sparse QP on OSQP (warm start):   {out['osqp_ms']:8.3f} ms per step")
    print(f"cvxpy (parametrised) + Clarabel:   {out['cvxpy_ms']:8.3f} ms per step "
          f"({out['ratio']:.0f}x)")
    print(f"largest difference of the applied inputs {diff:.1e}; final error {err:.1e}")
    return out


if __name__ == "__main__":
    main()
