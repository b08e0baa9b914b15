"""Robust distributed design: nominal against expected and worst case, on held-out scenarios.

Run ``python -m studies.design_robust [OUTDIR] [--segments K] [--scenarios N]``
(default OUTDIR ``out/design_robust``). From ``problems/design/robust_K32.toml`` (16
training scenarios) it solves

* the nominal design (the file without its ``[[scenario]]`` tables: amplitude 0.1,
  alpha2 = 1000, alpha_w = alpha_psi = 10),
* the robust design with ``aggregate = "expected"`` (weighted mean, exact Hessian),
* the robust design with ``aggregate = "worst"`` (epigraph), once with the exact
  Hessian of the Lagrangian (epigraph multipliers) and once with L-BFGS,

and evaluates every design on the training scenarios and on the 16 held-out ones of
``problems/design/robust_K32_heldout.toml`` (drawn from the same distribution with
another seed): mean and worst exact tracking cost, the largest spectral abscissa and
whether every held-out scenario keeps the margin. It writes ``design_robust.csv`` and
``design_robust.md`` (atomically), with the machine load (``uptime``) at the start and
the end.

The scenarios are drawn by :func:`draw_scenarios`; ``--write-files`` rewrites the two
problem files from the draws (they are committed; the study checks that they match).
"""

from __future__ import annotations

import argparse
import copy
import csv
import io
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from mbopt.design.problem import DesignProblem
from mbopt.design.robust import RobustDesignProblem
from mbopt.design.scenario import design_from_dict
from mbopt.io.atomic import atomic_write_text
from mbopt.io.toml import read_toml

ROOT = Path(__file__).resolve().parents[1]
TRAIN = ROOT / "problems" / "design" / "robust_K32.toml"
HELDOUT = ROOT / "problems" / "design" / "robust_K32_heldout.toml"

#: Seeds of the training and held-out draws.
SEEDS = {"train": 1, "heldout": 2}

DISTRIBUTION = ("amplitude ~ U(0.05, 0.15); alpha2 = 1000 exp(0.25 z), z ~ N(0, 1); "
                "alpha_w ~ U(6, 14); alpha_psi ~ U(6, 14); independent, drawn in that "
                "order as vectors by numpy.random.default_rng(seed) (uniform, "
                "standard_normal, uniform, uniform), rounded to 4 significant digits")


def draw_scenarios(seed: int, count: int = 16) -> list[dict[str, float]]:
    """The sampled scenarios (see :data:`DISTRIBUTION`).

    Parameters
    ----------
    seed : int
        Seed of ``numpy.random.default_rng``.
    count : int
        Number of scenarios.

    Returns
    -------
    list of dict
        ``amplitude``, ``alpha2``, ``alpha_w``, ``alpha_psi`` each.
    """
    rng = np.random.default_rng(seed)
    amp = rng.uniform(0.05, 0.15, count)
    z = rng.standard_normal(count)
    aw = rng.uniform(6.0, 14.0, count)
    ap = rng.uniform(6.0, 14.0, count)

    def r(v: float) -> float:
        return float(f"{v:.4g}")

    return [{"amplitude": r(a), "alpha2": r(1000.0 * math.exp(0.25 * zz)),
             "alpha_w": r(w), "alpha_psi": r(p)} for a, zz, w, p in zip(amp, z, aw, ap,
                                                                      strict=True)]


def _scenario_tables(which: str) -> str:
    out = []
    for i, d in enumerate(draw_scenarios(SEEDS[which])):
        out.append(f"[[scenario]]\nname = \"{which}{i:02d}\"\n" + "".join(
            f"{k} = {v!r}\n" for k, v in d.items()))
    return "\n".join(out)


def write_files() -> None:
    """Rewrite the scenario tables of the two problem files from the draws."""
    for which, path in (("train", TRAIN), ("heldout", HELDOUT)):
        text = path.read_text(encoding="utf-8")
        head = text.split("[[scenario]]", 1)[0]
        atomic_write_text(path, head + _scenario_tables(which))


def _check_files() -> None:
    for which, path in (("train", TRAIN), ("heldout", HELDOUT)):
        got = [{k: t[k] for k in ("amplitude", "alpha2", "alpha_w", "alpha_psi")}
               for t in read_toml(path, "design file")["scenario"]]
        if got != draw_scenarios(SEEDS[which]):
            raise SystemExit(f"{path} does not hold the draws of seed {SEEDS[which]}; "
                             f"run with --write-files")


def _doc(path: Path, segments: int | None, scenarios: int | None, aggregate: str,
         hessian: str = "exact", start: str | None = None) -> dict[str, Any]:
    doc = copy.deepcopy(read_toml(path, "design file"))
    dz = doc.setdefault("design", {})
    dz["aggregate"], dz["hessian"] = aggregate, hessian
    if segments is not None:
        dz["segments"] = segments
    if start is not None:
        dz["start"] = start
    if scenarios is not None:
        doc["scenario"] = doc["scenario"][:scenarios]
    return doc


def _uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True,
                              check=False).stdout.strip()
    except OSError:
        return "uptime unavailable"


def _costs(pb: RobustDesignProblem, x: np.ndarray) -> dict[str, Any]:
    j = pb.tracking_costs(x)
    per = [p.margin_met(x) for p in pb.problems]
    return {"mean": float(pb._w @ j), "worst": float(np.max(j)),
            "abscissa": max(a for _, a in per), "all_met": all(m for m, _ in per)}


def run(outdir: Path, *, segments: int | None = None, scenarios: int | None = None
        ) -> list[dict[str, Any]]:
    """Solve the designs, evaluate them, write the table.

    Parameters
    ----------
    outdir : Path
        Where ``design_robust.csv`` and ``design_robust.md`` go.
    segments : int, optional
        Override of ``[design] segments`` (default the file's, 32).
    scenarios : int, optional
        Use only the first this many training scenarios.

    Returns
    -------
    list of dict
        One row per design.
    """
    up0 = _uptime()
    nominal_doc = _doc(TRAIN, segments, scenarios, "expected")
    del nominal_doc["scenario"]
    train = design_from_dict(_doc(TRAIN, segments, scenarios, "expected", start="given"))
    held = design_from_dict(_doc(HELDOUT, segments, None, "expected", start="given"))
    if not (isinstance(train, RobustDesignProblem) and isinstance(held, RobustDesignProblem)):
        raise SystemExit("the scenario files must hold [[scenario]] tables")
    rows = []
    cases: list[tuple[str, Any]] = [
        ("nominal", lambda: design_from_dict(nominal_doc)),
        ("expected (exact Hessian)",
         lambda: design_from_dict(_doc(TRAIN, segments, scenarios, "expected"))),
        ("worst (exact Hessian)",
         lambda: design_from_dict(_doc(TRAIN, segments, scenarios, "worst"))),
        ("worst (L-BFGS)", lambda: design_from_dict(
            _doc(TRAIN, segments, scenarios, "worst", hessian="limited-memory")))]
    for label, make in cases:
        t0 = time.perf_counter()
        pb = make()
        t_load = time.perf_counter() - t0
        res = pb.solve()
        kind = "single" if isinstance(pb, DesignProblem) else pb.aggregate
        tr, ho = _costs(train, res.x), _costs(held, res.x)
        reg = train.regularisation(res.x)
        rows.append({"design": label, "kind": kind, "load_s": t_load, "solve_s": res.wall_s,
                     "iterations": res.iterations, "status": res.status,
                     "objective": res.objective, "regularisation": reg,
                     "train_mean": tr["mean"], "train_worst": tr["worst"],
                     "heldout_mean": ho["mean"], "heldout_worst": ho["worst"],
                     "heldout_mean_objective": ho["mean"] + reg,
                     "heldout_worst_objective": ho["worst"] + reg,
                     "heldout_abscissa": ho["abscissa"],
                     "heldout_margin_met": ho["all_met"]})
        print(f"{label}: {res.status}, {res.iterations} it, {res.wall_s:.2f} s, held-out "
              f"mean {ho['mean']:.6g}, worst {ho['worst']:.6g}", file=sys.stderr)
    up1 = _uptime()
    _write(outdir, rows, up0, up1, len(train.problems), train.design.segments)
    return rows


def _write(outdir: Path, rows: list[dict[str, Any]], up0: str, up1: str, ns: int,
           k: int) -> None:
    outdir.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(outdir / "design_robust.csv", buf.getvalue())
    lines = [f"K = {k}, {ns} training scenarios, 16 held-out. `uptime` at the start: "
             f"`{up0}`; at the end: `{up1}`.", "",
             "Costs in 1e-6. J: exact tracking cost; R: stiffness price plus smoothness.",
             "",
             "| design | load s | solve s (iterations) | status | R | train mean J, worst J "
             "| held-out mean J, worst J | held-out mean J + R | held-out worst J + R "
             "| held-out abscissa (margin met) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]

    def u(v: float) -> str:
        return f"{1e6 * v:.4f}"

    for r in rows:
        lines.append(f"| {r['design']} | {r['load_s']:.1f} | {r['solve_s']:.2f} "
                     f"({r['iterations']}) | {r['status']} | {u(r['regularisation'])} | "
                     f"{u(r['train_mean'])}, {u(r['train_worst'])} | "
                     f"{u(r['heldout_mean'])}, {u(r['heldout_worst'])} | "
                     f"{u(r['heldout_mean_objective'])} | {u(r['heldout_worst_objective'])} | "
                     f"{r['heldout_abscissa']:.4g} ({r['heldout_margin_met']}) |")
    atomic_write_text(outdir / "design_robust.md", "\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    """Command line of the study.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status.
    """
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("outdir", nargs="?", default="out/design_robust", type=Path)
    ap.add_argument("--segments", type=int, default=None)
    ap.add_argument("--scenarios", type=int, default=None)
    ap.add_argument("--write-files", action="store_true",
                    help="rewrite the problem files' [[scenario]] tables from the draws")
    a = ap.parse_args(argv)
    if a.write_files:
        write_files()
        return 0
    _check_files()
    run(a.outdir, segments=a.segments, scenarios=a.scenarios)
    return 0


if __name__ == "__main__":
    sys.exit(main())
