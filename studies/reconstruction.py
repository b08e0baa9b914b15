"""Substrate reconstruction on profiles nobody tuned for: error against sensors, noise, legs.

Run ``python -m studies.reconstruction [OUTDIR] [--profiles 20] [--quick]``. Each point
draws a seeded random smooth profile (:func:`mbopt.reconstruct.synthetic.random_profile`,
RMS depth 0.05: a sine-cosine series, not the reconstruction's Legendre basis),
simulates the body's equilibrium on it with 12 elastic modes plus the rigid-body modes,
adds Gaussian noise to ``w`` and ``psi`` at equally spaced sensors, and reconstructs
with 10 modes and 12 basis terms (:func:`mbopt.reconstruct.reconstruct_static`). It
records the relative RMS error and the share of the profile inside the 95 % band.
Points are logged as they finish (``points.jsonl``) so a rerun resumes; the summary
``summary.md`` (median and quartiles over the profiles) and the figure
``reconstruction.png`` are written atomically.
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np

from mbopt._progress import steps, wrote
from mbopt.io.atomic import atomic_write_text, save_figure
from mbopt.io.checkpoint import Checkpoint
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.reconstruct.basis import ProfileBasis
from mbopt.reconstruct.static import Prior, reconstruct_static
from mbopt.reconstruct.synthetic import random_profile, static_readings

DEPTH = 0.05
SENSORS = (2, 3, 4, 6, 8, 12, 16)
NOISE = (1e-4, 1e-3, 1e-2)          # relative to the RMS depth
ALPHA3 = (1.0, 10.0, 100.0, 1000.0)


def _point(plant: ShapeTrackingModel, model: ShapeTrackingModel, seed: int, a3: float,
           ns: int, noise: float) -> dict[str, Any]:
    gains = {"alpha3": a3, "alpha4": 1.0, "alpha_w": 10.0, "alpha_psi": 10.0}
    prof = random_profile(seed, amplitude=DEPTH)
    xs = np.linspace(0.0, 1.0, ns)
    sd = noise * DEPTH
    w, p = static_readings(plant, plant.parameters(**gains), prof, xs, noise=sd, seed=seed)
    r = reconstruct_static(model, model.parameters(**gains), sensors=xs, w=w, psi=p,
                           noise_w=sd, noise_psi=sd, basis=ProfileBasis(terms=12),
                           prior=Prior(scale=DEPTH, length=0.2), verify=False)
    truth = prof.eta(r.x, 0.0)
    return {"error": r.error_against(truth), "coverage": r.coverage_of(truth),
            "band": float(r.band.mean()), "rank": r.observable_rank,
            "residual_rms": r.residual_rms}


def run(outdir: Path, *, profiles: int, sensors: tuple[int, ...], noise: tuple[float, ...],
        alpha3: tuple[float, ...]) -> list[dict[str, Any]]:
    """Run (or resume) the sweep.

    Parameters
    ----------
    outdir : Path
        Output folder.
    profiles : int
        Random profiles per setting.
    sensors, noise, alpha3 : tuple
        The grid.

    Returns
    -------
    list of dict
        One record per point.
    """
    plant = ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=12, rigid=True)
    model = ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=10, rigid=True)
    ck = Checkpoint(outdir / "points.jsonl")
    grid = list(itertools.product(alpha3, sensors, noise, range(profiles)))
    rows = []
    for a3, ns, nz, seed in steps(grid, "reconstruction"):
        key = f"a3={a3},sensors={ns},noise={nz},seed={seed}"
        if not ck.done(key):
            ck.record(key, _point(plant, model, seed, a3, ns, nz))
        rows.append({"alpha3": a3, "sensors": ns, "noise": nz, "seed": seed, **ck.get(key)})
    ck.close()
    return rows


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Median and quartiles of the error, and the mean coverage, per setting.

    Parameters
    ----------
    rows : list of dict
        Point records.

    Returns
    -------
    list of dict
        One entry per ``(alpha3, sensors, noise)``.
    """
    keys = sorted({(r["alpha3"], r["sensors"], r["noise"]) for r in rows})
    out = []
    for a3, ns, nz in keys:
        sel = [r for r in rows if (r["alpha3"], r["sensors"], r["noise"]) == (a3, ns, nz)]
        e = np.array([r["error"] for r in sel])
        out.append({"alpha3": a3, "sensors": ns, "noise": nz, "profiles": len(sel),
                    "error_median": float(np.median(e)),
                    "error_q1": float(np.quantile(e, 0.25)),
                    "error_q3": float(np.quantile(e, 0.75)),
                    "coverage": float(np.mean([r["coverage"] for r in sel]))})
    return out


def _figure(summary: list[dict[str, Any]], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a3s = sorted({s["alpha3"] for s in summary})
    nzs = sorted({s["noise"] for s in summary})
    a3_ref = 100.0 if 100.0 in a3s else a3s[-1]
    fig, ax = plt.subplots(1, 2, figsize=(9.5, 3.6))
    for nz in nzs:
        sel = sorted((s for s in summary if s["alpha3"] == a3_ref and s["noise"] == nz),
                     key=lambda s: s["sensors"])
        ns = [s["sensors"] for s in sel]
        ax[0].plot(ns, [s["error_median"] for s in sel], "o-", label=f"noise {nz:g}")
        ax[0].fill_between(ns, [s["error_q1"] for s in sel], [s["error_q3"] for s in sel],
                           alpha=0.2)
    ax[0].set(xscale="log", yscale="log", xlabel="sensors (w and psi each)",
              ylabel="relative RMS error", title=f"alpha3 = {a3_ref:g}")
    ax[0].legend(fontsize=8)
    nz_ref = 1e-3 if 1e-3 in nzs else nzs[0]
    for ns in sorted({s["sensors"] for s in summary}):
        sel = sorted((s for s in summary if s["sensors"] == ns and s["noise"] == nz_ref),
                     key=lambda s: s["alpha3"])
        ax[1].plot([s["alpha3"] for s in sel], [s["error_median"] for s in sel], "o-",
                   label=f"{ns} sensors")
    ax[1].set(xscale="log", yscale="log", xlabel="leg stiffness alpha3",
              ylabel="relative RMS error", title=f"noise {nz_ref:g} of the depth")
    ax[1].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    out = save_figure(fig, path, dpi=120)
    plt.close(fig)
    return Path(out)


def _table(summary: list[dict[str, Any]]) -> str:
    lines = ["| alpha3 | sensors | noise | profiles | error median [q1, q3] | coverage of "
             "the 95 % band |", "| --- | --- | --- | --- | --- | --- |"]
    for s in summary:
        lines.append(f"| {s['alpha3']:g} | {s['sensors']} | {s['noise']:g} | "
                     f"{s['profiles']} | {s['error_median']:.3g} [{s['error_q1']:.3g}, "
                     f"{s['error_q3']:.3g}] | {s['coverage']:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    """Run the study and write the summary, the table and the figure.

    Parameters
    ----------
    argv : list of str, optional
        ``[OUTDIR] [--profiles N] [--quick]``.

    Returns
    -------
    list of dict
        The summary.
    """
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("outdir", nargs="?", default="out/reconstruction")
    ap.add_argument("--profiles", type=int, default=20)
    ap.add_argument("--quick", action="store_true", help="A small grid (for tests).")
    args = ap.parse_args(argv)
    if args.profiles < 1:
        raise SystemExit(2)
    out = Path(args.outdir)
    grid = ((2, 8), (1e-3,), (10.0, 100.0)) if args.quick else (SENSORS, NOISE, ALPHA3)
    rows = run(out, profiles=args.profiles, sensors=grid[0], noise=grid[1], alpha3=grid[2])
    summary = summarise(rows)
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1))
    atomic_write_text(out / "summary.md", _table(summary))
    fig = _figure(summary, out / "reconstruction.png")
    wrote(out / "summary.md", fig)
    return summary


if __name__ == "__main__":
    from mbopt._contract import run_main

    run_main(main)
