# Study runner: the coverage study is studies/ch6_coverage.toml (1,000 replicates,
# coverage with its binomial error in mbopt study report; "simulate.noise" in [vary]
# gives noise levels, options = { profile = true } and "profile_ci95" in record the
# profile intervals). This script is kept because docs/reproduction.md and
# docs/tutorial-identify.md cite its numbers and options. See docs/studies.md.
"""Coverage of mbopt's 95 % intervals over many noisy replicates (PH76, force input).

Run ``python -m studies.ch6_coverage [OUTDIR] [--replicates 400] [--profile 0]``.
Each replicate is one noise realisation of the thesis's experiment (2 sensors, 1 Hz,
t in (0, 100]); the fraction of replicates whose interval contains the truth should be
close to 0.95 (binomial standard error sqrt(0.95 0.05 / N) = 0.011 for N = 400).
Replicates are logged as they finish (``coverage.jsonl``), so a rerun resumes.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from mbopt._progress import wrote
from mbopt.identification import Experiment, identify, simulate_measurements
from mbopt.identification.problem import SensorProblem
from mbopt.io.atomic import atomic_write_text
from mbopt.io.checkpoint import Checkpoint

TRUTH = np.array([0.80, 0.19, 3.76])


def coverage(noise: float, replicates: int, ck: Checkpoint, *,
             profile: int = 0) -> dict[str, Any]:
    """Coverage of the Gauss-Newton (and optionally profile) intervals at one noise level.

    Parameters
    ----------
    noise : float
        Relative noise level.
    replicates : int
        Number of realisations.
    ck : Checkpoint
        Resumable log.
    profile : int
        How many of the replicates also get profile-likelihood intervals.

    Returns
    -------
    dict
        Coverage per parameter, its binomial standard error, and the share of
        replicates flagged weakly identifiable.
    """
    ex = replace(Experiment(), transcription="single_shooting")
    betas = dict(zip(("beta1", "beta2", "beta_mu"), TRUTH, strict=True))
    prob = SensorProblem(ex, simulate_measurements(ex, **betas, noise=noise, seed=0))
    gn, pl, weak = [], [], 0
    for k in range(replicates):
        key = f"noise={noise},seed={k},profile={k < profile}"
        if not ck.done(key):
            d = simulate_measurements(ex, **betas, noise=noise, seed=10_000 + k,
                                      model=prob.model)
            r = identify(ex, d, problem=prob.with_data(d), profile=k < profile)
            rec = {"gn": ((r.ci95[:, 0] <= TRUTH) & (r.ci95[:, 1] >= TRUTH)).tolist(),
                   "weak": not r.identifiable}
            if r.profile_ci95 is not None:
                lo = np.nan_to_num(r.profile_ci95[:, 0], nan=-np.inf)
                hi = np.nan_to_num(r.profile_ci95[:, 1], nan=np.inf)
                rec["profile"] = ((lo <= TRUTH) & (hi >= TRUTH)).tolist()
            ck.record(key, rec)
        rec = ck.get(key)
        gn.append(rec["gn"])
        weak += rec["weak"]
        if "profile" in rec:
            pl.append(rec["profile"])
    out: dict[str, Any] = {"noise": noise, "replicates": replicates,
                           "gn_coverage": np.mean(gn, axis=0).tolist(),
                           "binomial_se": float(np.sqrt(0.95 * 0.05 / replicates)),
                           "weak_fraction": weak / replicates}
    if pl:
        out["profile_coverage"] = np.mean(pl, axis=0).tolist()
        out["profile_replicates"] = len(pl)
    return out


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    """Run the study and write ``coverage.json``.

    Parameters
    ----------
    argv : list of str, optional
        ``[OUTDIR] [--replicates N] [--profile K] [--noise a,b]``.

    Returns
    -------
    list of dict
        One summary per noise level.
    """
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("outdir", nargs="?", default="out/ch6")
    ap.add_argument("--replicates", type=int, default=400)
    ap.add_argument("--profile", type=int, default=0)
    ap.add_argument("--noise", default="0.01,0.02,0.04")
    args = ap.parse_args(argv)
    out = Path(args.outdir)
    ck = Checkpoint(out / "coverage.jsonl")
    res = [coverage(float(n), args.replicates, ck, profile=args.profile)
           for n in args.noise.split(",")]
    atomic_write_text(out / "coverage.json", json.dumps(res, indent=1))
    ck.close()
    wrote(out / "coverage.json", ck.path)
    for r in res:
        print(json.dumps(r))
    return res


if __name__ == "__main__":
    from mbopt._contract import run_main

    run_main(main)
