"""Benchmark: receding-horizon MPC steps, the hand-built OSQP QP against cvxpy.

Run ``python -m studies.benchmarks.bench_mpc [--steps 100] [--horizon 40]``.

The controller is the one of ``tests/test_mpc.py``: model B's rigid body (6 states, 3 head
forces, |F_i| <= 0.5) linearised at theta = 0, tracking a target moving along a line from
the thesis's initial offset. Every step solves the same QP twice: with
:meth:`mbopt.control.mpc.LinearMPC.solve` (matrices built once, OSQP warm-started, only
the initial state and reference updated) and with
:meth:`~mbopt.control.mpc.LinearMPC.solve_cvxpy` (the same QP stated once in cvxpy with the initial
state and the reference as parameters, re-solved by Clarabel at every step: a careful
cvxpy prototype). The
closed loop uses the OSQP inputs; the two applied inputs are compared at every step.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from mbopt.control.mpc import LinearMPC
from mbopt.models.floating import FloatingFrameModel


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
    mpc = LinearMPC.from_continuous(Ac, Bc, dt=dt, Q=np.diag([10, 10, 10, 1, 1, 1.0]),
                                    R=0.01 * np.eye(3), horizon=N,
                                    u_lower=[-0.5] * 3, u_upper=[0.5] * 3)
    y = np.array([0.1, -0.2, 0.1, 0.0, 0.0, 0.0])
    t_osqp, t_cvx, diff = [], [], 0.0
    for k in range(args.steps):
        t = k * dt
        ref = np.array([[v * (t + j * dt), 0, 0, v, 0, 0] for j in range(N + 1)])
        t0 = time.perf_counter()
        a = mpc.solve(y, ref)
        t_osqp.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        b = mpc.solve_cvxpy(y, ref)
        t_cvx.append(time.perf_counter() - t0)
        diff = max(diff, float(np.abs(a.u[0] - b.u[0]).max()))
        y = mpc.A @ y + mpc.B @ a.u[0]  # the linear model (the plant test is in tests/)
    err = float(np.abs(y[:3] - np.array([v * args.steps * dt, 0, 0])).max())
    out = {"osqp_ms": 1e3 * float(np.median(t_osqp)), "cvxpy_ms": 1e3 * float(np.median(t_cvx)),
           "max_input_difference": diff, "final_error": err}
    out["ratio"] = out["cvxpy_ms"] / out["osqp_ms"]
    print(f"MPC on model B's rigid body, horizon {N}, {args.steps} steps")
    print(f"hand-built OSQP QP (warm start):   {out['osqp_ms']:8.3f} ms per step")
    print(f"cvxpy (parametrised) + Clarabel:   {out['cvxpy_ms']:8.3f} ms per step "
          f"({out['ratio']:.0f}x)")
    print(f"largest difference of the applied inputs {diff:.1e}; final error {err:.1e}")
    return out


if __name__ == "__main__":
    main()
