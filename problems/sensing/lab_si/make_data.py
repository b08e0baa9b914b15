"""Write lab.csv: synthetic lab data of lab.toml from known substrate parameters.

The substrate is kappa1 = 8800 N/m, kappa2 = 2100 N/m, mu = 390 N s/m (beta1 = 0.8,
beta2 = 0.1909, beta_mu = 3.779).  The load cell records a 20 N push (ramps of 20 ms
from 12.52 s and from 12.70 s) with 0.1 N of noise; the beam responds to the recorded
force.  Deflections and rotation get Gaussian noise of 2 % of their largest value.
Sampling at 100 Hz for 1 s.  Run from the repository root:

    python problems/sensing/lab_si/make_data.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mbopt.identification.data import simulate_measurements
from mbopt.io.atomic import atomic_write_text
from mbopt.jobs.identify.scenario import load_experiment

HERE = Path(__file__).resolve().parent
TRUTH = {"kappa1": 8800.0, "kappa2": 2100.0, "mu": 390.0}


def main() -> None:
    """Simulate and write the file."""
    ex = load_experiment(HERE / "lab.toml")
    phys = ex.physical
    assert phys is not None
    rng = np.random.default_rng(7)
    t_s = np.round(0.01 * np.arange(0, 101), 10)  # s after the clock's 12.5 s
    force = 20.0 * np.interp(t_s, [0.0, 0.02, 0.04, 0.20, 0.22, 1.0],
                             [0.0, 0.0, 1.0, 1.0, 0.0, 0.0])
    force = force + 0.1 * rng.standard_normal(t_s.size)
    tau = phys.tau
    betas = phys.betas(**TRUTH, alpha3=ex.alpha3)
    # the model's time and the recorded force (the load's amplitude holds 1 / kAG)
    d = simulate_measurements(ex, **betas, times=t_s[1:] / tau, sensors=(0.5, 0.75),
                              noise=0.0, series={"F": (t_s / tau, force)})
    n = t_s.size - 1
    w = d.w.reshape(n, 2) * phys.length  # m
    psi = d.psi.reshape(n, 2)[:, 1] if d.psi is not None else np.zeros(n)
    w = w + 0.02 * np.abs(w).max() * rng.standard_normal(w.shape)
    psi = psi + 0.02 * np.abs(psi).max() * rng.standard_normal(psi.shape)
    temp = 21.0 + 0.05 * rng.standard_normal(n + 1)
    lines = ["# rig: soft beam on legs over substrate sample S-7 (synthetic, see make_data.py)",
             "# channels: lasers at 0.10 m and 0.15 m [m], inclinometer at 0.15 m [rad],",
             "#           load cell at 0.10 m [N], temperature [C]",
             "time_s;laser_mid;laser_3q;incl_3q;F;temp_C"]
    lines.append(f"{12.5:.4f};;;;{force[0]:.5f};{temp[0]:.2f}")  # t = 0: load only
    for k in range(n):
        lines.append(f"{12.5 + t_s[k + 1]:.4f};{w[k, 0]:.6e};{w[k, 1]:.6e};{psi[k]:.6e};"
                     f"{force[k + 1]:.5f};{temp[k + 1]:.2f}")
    atomic_write_text(HERE / "lab.csv", "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
