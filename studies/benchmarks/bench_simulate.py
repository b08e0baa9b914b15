"""Benchmark: simulating model A with exact discretisation vs integrators.

Same model (chapter-4 valley, alpha3 = 10, alpha4 = 0, damping 10, n = 2 and n = 8),
same output grid (t in [0, 50], 1001 points), in one process:

* mbopt ``method="expm"`` (first-order-hold exact discretisation),
* mbopt ``method="cvodes"`` (CasADi's SUNDIALS integrator, rtol 1e-10),
* scipy ``solve_ivp`` (LSODA, rtol 1e-10) on the same state-space matrices,

with the error of each against the exact equilibrium at t = 50 and the ratios of the
wall times. Run: ``python -m studies.benchmarks.bench_simulate``.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from mbopt.models import ShapeTrackingModel
from mbopt.profiles import Profile
from mbopt.sim import simulate
from studies.benchmarks._timing import median_time


def main() -> dict[str, float]:
    """Run and print the comparison.

    Returns
    -------
    dict
        Ratios of scipy's and CVODES's wall time to the exact discretisation's, for n = 8.
    """
    prof = Profile.valley(amplitude=0.1)
    t = np.linspace(0.0, 50.0, 1001)
    out: dict[str, float] = {}
    for n in (2, 8):
        m = ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=n)
        p = m.parameters(alpha3=10.0, alpha4=0.0, alpha_w=10.0, alpha_psi=10.0)
        u = m.loads(prof, [0.0])[0]
        q = m.steady_state(p, u)
        A, B = m.state_space(p)
        bu = B @ u
        t_e, r_e = median_time(lambda m=m, p=p: simulate(m, prof, t, p=p, method="expm"))
        t_c, r_c = median_time(lambda m=m, p=p: simulate(m, prof, t, p=p, method="cvodes"))
        t_s, r_s = median_time(lambda A=A, bu=bu, m=m: solve_ivp(
            lambda _t, x: A @ x + bu, (0.0, 50.0), np.zeros(m.nx), method="LSODA",
            t_eval=t, rtol=1e-10, atol=1e-14))
        e_e = np.abs(r_e.x[-1, :m.nq] - q).max()
        e_c = np.abs(r_c.x[-1, :m.nq] - q).max()
        e_s = np.abs(r_s.y[:m.nq, -1] - q).max()
        print(f"n = {n}: states {m.nx}")
        print(f"  {'method':26s} {'wall [s]':>9s} {'error at t=50':>14s}")
        for name, tt, e in (("mbopt expm (exact)", t_e, e_e), ("mbopt cvodes", t_c, e_c),
                            ("scipy solve_ivp LSODA", t_s, e_s)):
            print(f"  {name:26s} {tt:9.4f} {e:14.2e}")
        print(f"  ratios: cvodes/expm = {t_c / t_e:.1f}x, scipy/expm = {t_s / t_e:.1f}x")
        out = {"cvodes_over_expm": t_c / t_e, "scipy_over_expm": t_s / t_e}
    return out


if __name__ == "__main__":
    main()
