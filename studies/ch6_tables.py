# Study runner: the identifications of Tables 6.2-6.5 (every experiment and specimen,
# over Monte-Carlo replicates) are studies/ch6_tables.toml, with per-case bias, spread
# and interval coverage in mbopt study report. This script stays a script for its
# comparison with the thesis's printed estimates (is the thesis's estimate inside
# mbopt's interval) and the table of docs/reproduction.md. See docs/studies.md.
"""Chapter 6: the scenarios of Tables 6.2-6.5, identified by mbopt.

Run ``python -m studies.ch6_tables [OUTDIR] [--replicates N]`` (default ``out/ch6``,
50 replicates). For every row: the truth (Table 6.1), the thesis's estimate, mbopt's
estimate on one noise realisation (seed 1) with its 95 % Gauss-Newton interval, and
the spread of mbopt's estimates over ``N`` further noise realisations (median and
2.5-97.5 % range), which shows how much a single realisation can say. Results are
logged to ``rows.jsonl`` as each row finishes and a rerun resumes.

Settings (section 6.5): alpha1 = 0.1, alpha2 = 1000, n = 2, alpha3 = 10,
alpha_w = alpha_psi = 10, omega* = omega_1, d = 1, sensors x = 0.5 and 0.75 measuring
w and psi, 1 Hz on t in (0, 100], load on t in [0, 20), noise relative to each
quantity's max |signal|.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from mbopt._progress import steps, wrote
from mbopt.identification import Experiment, identify, simulate_measurements
from mbopt.identification.problem import SensorProblem
from mbopt.io.atomic import atomic_write_text
from mbopt.io.checkpoint import Checkpoint

SPECIMENS = {"PH45": (0.68, 0.39, 2.14), "PH56": (0.56, 0.48, 5.54),
             "PH76": (0.80, 0.19, 3.76)}

# (table, label, specimen, input kind, amplitude, alpha4, noise, thesis estimate)
ROWS: list[tuple[str, str, str, str, float, float, float, tuple[float, float, float]]] = [
    ("6.2", "force, alpha4=1", "PH76", "boundary_force", 1.0, 1.0, 0.04, (0.81, 0.19, 3.77)),
    ("6.2", "force, alpha4=10", "PH76", "boundary_force", 1.0, 10.0, 0.04, (0.79, 0.22, 3.72)),
    ("6.2", "force, alpha4=20", "PH76", "boundary_force", 1.0, 20.0, 0.04, (0.78, 0.22, 3.71)),
    ("6.3", "torque, alpha4=1", "PH76", "distributed_torque", 5.0, 1.0, 0.04,
     (0.81, 0.19, 3.77)),
    ("6.3", "torque, alpha4=10", "PH76", "distributed_torque", 5.0, 10.0, 0.04,
     (0.81, 0.19, 3.76)),
    ("6.3", "torque, alpha4=20", "PH76", "distributed_torque", 5.0, 20.0, 0.04,
     (0.79, 0.182, 3.76)),
    ("6.4", "noise 2%", "PH76", "boundary_force", 1.0, 10.0, 0.02, (0.81, 0.19, 3.76)),
    ("6.4", "noise 6%", "PH76", "boundary_force", 1.0, 10.0, 0.06, (0.81, 0.19, 3.77)),
    ("6.4", "noise 10%", "PH76", "boundary_force", 1.0, 10.0, 0.10, (0.84, 0.21, 3.82)),
    ("6.5", "PH45", "PH45", "boundary_force", 1.0, 10.0, 0.04, (0.67, 0.38, 2.13)),
    ("6.5", "PH56", "PH56", "boundary_force", 1.0, 10.0, 0.04, (0.56, 0.47, 5.54)),
    ("6.5", "PH76", "PH76", "boundary_force", 1.0, 10.0, 0.04, (0.81, 0.19, 3.76)),
]


def run_row(row: tuple[Any, ...], *, replicates: int) -> dict[str, Any]:
    """Identify one table row: a single realisation with intervals, plus replicates.

    Parameters
    ----------
    row : tuple
        An entry of :data:`ROWS`.
    replicates : int
        Further noise realisations.

    Returns
    -------
    dict
        JSON-ready record.
    """
    table, label, spec, kind, amp, a4, noise, thesis = row
    truth = SPECIMENS[spec]
    ex = replace(Experiment(), alpha4=a4, input_kind=kind, amplitude=amp,
                 transcription="single_shooting")
    betas = dict(zip(("beta1", "beta2", "beta_mu"), truth, strict=True))
    d1 = simulate_measurements(ex, **betas, noise=noise, seed=1)
    prob = SensorProblem(ex, d1)
    r = identify(ex, d1, problem=prob)
    est = []
    for k in range(replicates):
        d = simulate_measurements(ex, **betas, noise=noise, seed=100 + k, model=prob.model)
        est.append(identify(ex, d, problem=prob.with_data(d)).theta)
    E = np.array(est) if est else np.empty((0, 3))
    inside = [bool(lo <= v <= hi) for v, (lo, hi) in zip(truth, r.ci95, strict=True)]
    thesis_in = [bool(lo <= v <= hi) for v, (lo, hi) in zip(thesis, r.ci95, strict=True)]
    return {"table": table, "label": label, "specimen": spec, "truth": list(truth),
            "thesis": list(thesis), "estimate": r.theta.tolist(), "ci95": r.ci95.tolist(),
            "identifiable": r.identifiable, "truth_in_ci": inside, "thesis_in_ci": thesis_in,
            "replicate_median": np.median(E, axis=0).tolist() if est else None,
            "replicate_p2_5": np.percentile(E, 2.5, axis=0).tolist() if est else None,
            "replicate_p97_5": np.percentile(E, 97.5, axis=0).tolist() if est else None,
            "replicates": replicates}


def markdown(records: list[dict[str, Any]]) -> str:
    """Format the records as the table of docs/reproduction.md.

    Parameters
    ----------
    records : list of dict
        Output of :func:`run_row`.

    Returns
    -------
    str
        A Markdown table.
    """
    lines = ["| table | case | truth | thesis | mbopt, seed 1 [95% CI] | replicates: median "
             "(2.5-97.5%) |", "|---|---|---|---|---|---|"]
    for rec in records:
        est = "<br>".join(f"{v:.3g} [{lo:.3g}, {hi:.3g}]" for v, (lo, hi)
                          in zip(rec["estimate"], rec["ci95"], strict=True))
        if rec["replicate_median"] is not None:
            rep = "<br>".join(f"{m:.3g} ({a:.3g}-{b:.3g})" for m, a, b in zip(
                rec["replicate_median"], rec["replicate_p2_5"], rec["replicate_p97_5"],
                strict=True))
        else:
            rep = "-"
        flag = "" if rec["identifiable"] else " (weak)"
        lines.append(f"| {rec['table']} | {rec['label']}{flag} | "
                     f"{', '.join(f'{v:g}' for v in rec['truth'])} | "
                     f"{', '.join(f'{v:g}' for v in rec['thesis'])} | {est} | {rep} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    """Run every row (resumably) and write ``table_6.md``.

    Parameters
    ----------
    argv : list of str, optional
        ``[OUTDIR] [--replicates N] [--rows K]``.

    Returns
    -------
    list of dict
        The records.
    """
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("outdir", nargs="?", default="out/ch6")
    ap.add_argument("--replicates", type=int, default=50)
    ap.add_argument("--rows", type=int, default=len(ROWS), help="first K rows only")
    args = ap.parse_args(argv)
    out = Path(args.outdir)
    ck = Checkpoint(out / "rows.jsonl")
    records = []
    for row in steps(ROWS[: args.rows], "chapter-6 rows"):
        key = f"{row[0]}|{row[1]}|reps={args.replicates}"
        if not ck.done(key):
            ck.record(key, run_row(row, replicates=args.replicates))
        records.append(ck.get(key))
    atomic_write_text(out / "table_6.md", markdown(records))
    ck.close()
    wrote(out / "table_6.md", ck.path)
    return records


if __name__ == "__main__":
    from mbopt._contract import run_main

    run_main(main)
