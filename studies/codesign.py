"""Co-design study: the co-designed leg stiffnesses against the thesis's nine grid designs.

Run ``python -m studies.codesign [OUTDIR] [--quick] [--pareto K]`` (default OUTDIR
``out/codesign``, K = 8). For ``problems/design/valley.toml`` (the valley step of
Tables 4.2, 4.3) and ``problems/design/valley_sin.toml`` (the moving valley of eq 4.14)
it

* solves the co-design with its Pareto front (:func:`solve_codesign` with
  ``pareto=K``: the epsilon-constraint sweep of the tracking cost against the
  stiffness measure ``S = alpha3^2 + alpha4^2``),
* simulates the thesis's nine grid designs (:func:`grid_designs`), and
* computes the tracking errors ``eps_w``, ``eps_psi`` at ``t = 50`` of the nine
  designs and of the co-designed one the way ``studies/ch4_tables.py`` does for
  Tables 4.2, 4.3 (exact discretisation on ``linspace(0, 50, 1001)``, last sample),
  with the scenario's own model, damping, ``omega*`` and profile,

and writes ``codesign_pareto.png`` (tracking cost against ``S``, log axes: the front,
the nine grid designs and the optimum, one panel per scenario) and
``codesign_table.md`` (per scenario: the nine designs and the optimum, their simulated
costs and errors, and the thesis's printed Table 4.2/4.3 values for the valley step).
Every finished piece is recorded in ``codesign.jsonl`` (:class:`Checkpoint`) and
skipped on a re-run; Ctrl-C ends with exit 130 and the next run resumes. ``--quick``
(for the tests) cuts the horizon to 10 and the intervals to 20, and K to 3.

All costs are simulated (:func:`simulated_cost`), not the NLP's.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from mbopt._progress import steps, wrote
from mbopt.io.atomic import atomic_write_text
from mbopt.io.checkpoint import Checkpoint
from mbopt.jobs.codesign.grid import grid_designs
from mbopt.jobs.codesign.run import solve_codesign
from mbopt.jobs.codesign.scenario import CodesignProblem, load_codesign
from mbopt.sim import simulate
from studies.ch4_tables import ALPHA3, ALPHA4, THESIS_4_2, THESIS_4_3

ROOT = Path(__file__).resolve().parents[1]
#: Scenario name -> problem file.
SCENARIOS = {"valley": ROOT / "problems" / "design" / "valley.toml",
             "valley_sin": ROOT / "problems" / "design" / "valley_sin.toml"}
#: The scenario whose setting is that of the thesis's Tables 4.2, 4.3.
THESIS_SCENARIO = "valley"
#: Time of the errors in Tables 4.2, 4.3.
T_ERRORS = 50.0
#: ``--quick``: horizon, intervals and Pareto points.
QUICK: dict[str, int] = {"t_end": 10, "intervals": 20, "pareto": 3}


def load(name: str, *, quick: bool = False) -> CodesignProblem:
    """One of the study's scenarios, cut down for ``--quick``.

    Parameters
    ----------
    name : str
        A key of :data:`SCENARIOS`.
    quick : bool
        Horizon ``min(t_end, 10)`` and 20 intervals.

    Returns
    -------
    CodesignProblem
        The problem.
    """
    pb = load_codesign(SCENARIOS[name])
    if quick:
        pb = dataclasses.replace(pb, t_end=min(pb.t_end, float(QUICK["t_end"])),
                                 intervals=QUICK["intervals"])
    return pb


def errors_at(problem: CodesignProblem, alpha3: float, alpha4: float, *,
              t_end: float = T_ERRORS, omega_star: float | None = None) -> dict[str, float]:
    """``eps_w`` and ``eps_psi`` at ``t_end``, as ``studies/ch4_tables.py`` computes them.

    Parameters
    ----------
    problem : CodesignProblem
        Model, damping, ``omega*`` and profile.
    alpha3, alpha4 : float
        The design.
    t_end : float
        Time of the errors (50, Tables 4.2, 4.3).
    omega_star : float, optional
        Replace the problem's ``omega*`` (chapter 4 uses ``omega_1``).

    Returns
    -------
    dict
        ``eps_w``, ``eps_psi`` (NaN if the design is unstable) and ``max_real``.
    """
    m = problem.model
    p = problem.gains(alpha3, alpha4)
    if omega_star is not None:
        p[4] = omega_star
    out = {"max_real": float(m.eigenvalues(p)[0].real), "eps_w": math.nan,
           "eps_psi": math.nan}
    if m.is_stable(p):
        r = simulate(m, problem.profile, np.linspace(0.0, t_end, 1001), p=p)
        out.update(eps_w=float(r.eps_w[-1]), eps_psi=float(r.eps_psi[-1]))
    return out


def _num(v: Any) -> float:
    """A logged number (non-finite values are logged as ``null``)."""
    return math.inf if v is None else float(v)


def _pieces(name: str, mode: str) -> list[tuple[str, str]]:
    return [(f"{name}|{mode}|{piece}", piece) for piece in ("codesign", "grid", "errors")]


def _compute(piece: str, problem: CodesignProblem, k: int,
             done: dict[str, Any]) -> Any:
    if piece == "codesign":
        return solve_codesign(problem, pareto=k).to_dict()
    if piece == "grid":
        return grid_designs(problem)
    opt = done["codesign"]["design"]
    designs = [(g["design"]["alpha3"], g["design"]["alpha4"]) for g in done["grid"]]
    errs = [errors_at(problem, a3, a4) for a3, a4 in designs]
    grid: list[dict[str, Any]] = [{"design": {"alpha3": a3, "alpha4": a4}, **e}
                                  for (a3, a4), e in zip(designs, errs, strict=True)]
    # the thesis's chapter 4 takes omega* = omega_1: how much that changes the errors
    om1 = problem.model.omega1
    rel = [abs(errors_at(problem, a3, a4, omega_star=om1)[q] / e[q] - 1.0)
           for (a3, a4), e in zip(designs, errs, strict=True) for q in ("eps_w", "eps_psi")
           if math.isfinite(e[q]) and e[q] > 0]
    return {"grid": grid, "codesign": errors_at(problem, opt["alpha3"], opt["alpha4"]),
            "omega1_max_rel": max(rel, default=math.nan)}


def _fmt(v: Any, scale: float = 1.0, spec: str = ".4g") -> str:
    x = _num(v)
    if math.isnan(x):
        return "unstable"
    if math.isinf(x):
        return "inf"
    return format(x / scale, spec)


def table(results: dict[str, dict[str, Any]], problems: dict[str, CodesignProblem],
          *, k: int) -> str:
    """The Markdown comparison of the co-designed optimum with the thesis's grid.

    Parameters
    ----------
    results : dict
        Scenario name -> ``{"codesign", "grid", "errors"}`` as logged.
    problems : dict
        Scenario name -> problem.
    k : int
        Pareto points.

    Returns
    -------
    str
        The tables.
    """
    lines = ["# Co-design against the thesis's grid (mbopt, all costs simulated)", "",
             "Costs: `int_0^T ||F_w - M1 a||^2 dt` by simulation (exact discretisation, "
             "Simpson's rule) plus `rho_s (alpha3^2 + alpha4^2)`. `eps_w`, `eps_psi`: "
             f"the tracking errors at t = {T_ERRORS:g} computed as in "
             "`studies/ch4_tables.py` (Tables 4.2, 4.3: exact discretisation on "
             "`linspace(0, 50, 1001)`, last sample) with the scenario's own damping, "
             "`omega*` and profile; in brackets the thesis's printed values (Table 4.2: "
             "eps_w x 1e3, Table 4.3: eps_psi x 1e2), only for the valley step, whose "
             "setting is the tables'. The grid's errors are those of "
             "`studies/ch4_tables.py` (antisymmetric rule `end`); where they differ "
             "from the thesis, see docs/reproduction.md. Chapter 4 takes omega* = "
             "omega_1 where the scenario files take 1/2: the largest relative change "
             "of a grid design's errors at t = 50 when omega* = omega_1 is given per "
             "scenario below.", ""]
    for name, res in results.items():
        pb = problems[name]
        cd, grid, err = res["codesign"], res["grid"], res["errors"]
        thesis = name == THESIS_SCENARIO
        rho = pb.weight_stiffness
        lines += [f"## `{SCENARIOS[name].relative_to(ROOT)}`", "",
                  f"t_end = {pb.t_end:g}, {pb.intervals} intervals, rho_s = {rho:g}, "
                  f"margin {pb.margin}, damping alpha_w = {pb.alpha_w:g}, "
                  f"alpha_psi = {pb.alpha_psi:g}, omega* = {pb.omega_star:g}; "
                  f"Pareto front with K = {k} points. With omega* = omega_1 the grid "
                  f"designs' errors at t = 50 change by at most "
                  f"{_num(err.get('omega1_max_rel')):.1e} relative.", "",
                  "| design (alpha3, alpha4) | spectral abscissa | meets margin | S | "
                  "tracking cost | total cost | vs optimum | eps_w x 1e3 at t=50 | "
                  "eps_psi x 1e2 at t=50 |",
                  "|---|---|---|---|---|---|---|---|---|"]
        opt_cost = float(cd["cost"])
        by_design = {(e["design"]["alpha3"], e["design"]["alpha4"]): e for e in err["grid"]}
        for g in grid:
            a3, a4 = g["design"]["alpha3"], g["design"]["alpha4"]
            tc = _num(g["tracking_cost"])
            total = tc + rho * g["stiffness"]
            e = by_design[(a3, a4)]
            ew, ep = _fmt(e["eps_w"], 1e-3, ".3f"), _fmt(e["eps_psi"], 1e-2, ".2f")
            if thesis and a3 in ALPHA3 and a4 in ALPHA4:
                i, j = ALPHA4.index(a4), ALPHA3.index(a3)
                ew += f" ({THESIS_4_2[i, j] / 1e-3:g})"
                ep += f" ({THESIS_4_3[i, j] / 1e-2:g})"
            rel = f"{total / opt_cost:.4g} x" if math.isfinite(total) else "-"
            lines.append(f"| ({a3:g}, {a4:g}) | {g['spectral_abscissa']:.3f} | "
                         f"{'yes' if g['feasible'] else 'no'} | {g['stiffness']:.4g} | "
                         f"{_fmt(tc)} | {_fmt(total)} | {rel} | {ew} | {ep} |")
        a3, a4 = cd["design"]["alpha3"], cd["design"]["alpha4"]
        ec = err["codesign"]
        lines.append(f"| **co-designed ({a3:.4g}, {a4:.3g})** | "
                     f"{cd['spectral_abscissa']:.3f} | yes (certified) | "
                     f"{a3**2 + a4**2:.4g} | {_fmt(cd['tracking_cost'])} | "
                     f"{_fmt(opt_cost)} | 1 x | {_fmt(ec['eps_w'], 1e-3, '.3f')} | "
                     f"{_fmt(ec['eps_psi'], 1e-2, '.2f')} |")
        gb = cd.get("grid_best")
        if gb:
            lines += ["", f"Best grid design meeting the margin: "
                      f"({gb['design']['alpha3']:g}, {gb['design']['alpha4']:g}), cost "
                      f"{gb['cost']:.6g}; the co-designed optimum costs {opt_cost:.6g} "
                      f"({100 * (1 - opt_cost / gb['cost']):.2f} % less). Solver: "
                      f"{cd['solver_status']}, {cd['iterations']} iterations."]
        front = cd.get("pareto") or []
        if front:
            lines += ["", "Pareto front (epsilon-constraint on S, simulated tracking cost):",
                      "", "| S | design (alpha3, alpha4) | tracking cost | "
                      "spectral abscissa |", "|---|---|---|---|"]
            lines += [f"| {p['stiffness']:.5g} | ({p['design']['alpha3']:.4g}, "
                      f"{p['design']['alpha4']:.3g}) | {p['tracking_cost']:.5g} | "
                      f"{p['spectral_abscissa']:.3f} |" for p in front]
        lines.append("")
    return "\n".join(lines)


def figure(results: dict[str, dict[str, Any]], path: Path) -> Path:
    """Tracking cost against the stiffness measure: front, grid designs, optimum.

    Parameters
    ----------
    results : dict
        Scenario name -> ``{"codesign", "grid", "errors"}`` as logged.
    path : Path
        The figure to write (atomically).

    Returns
    -------
    Path
        The file written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mbopt.io.atomic import save_figure

    fig, axes = plt.subplots(1, len(results), figsize=(5.5 * len(results), 4.5),
                             squeeze=False)
    try:
        for ax, (name, res) in zip(axes[0], results.items(), strict=True):
            cd, grid = res["codesign"], res["grid"]
            front = cd.get("pareto") or []
            if front:
                ax.plot([p["stiffness"] for p in front], [p["tracking_cost"] for p in front],
                        "r.-", label=f"Pareto front (K = {len(front)})")
            shown = [g for g in grid if math.isfinite(_num(g["tracking_cost"]))]
            for feasible, style, label in ((True, "kx", "thesis grid"),
                                           (False, "o", "thesis grid, below margin")):
                sel = [g for g in shown if bool(g["feasible"]) is feasible]
                if sel:
                    kw = {"mfc": "none", "color": "gray"} if not feasible else {}
                    ax.plot([g["stiffness"] for g in sel],
                            [_num(g["tracking_cost"]) for g in sel], style, label=label,
                            **kw)
            for g in shown:
                ax.annotate(f"({g['design']['alpha3']:g}, {g['design']['alpha4']:g})",
                            (g["stiffness"], _num(g["tracking_cost"])), fontsize=7,
                            xytext=(3, 3), textcoords="offset points")
            a3, a4 = cd["design"]["alpha3"], cd["design"]["alpha4"]
            ax.plot([a3**2 + a4**2], [cd["tracking_cost"]], "b*", ms=13,
                    label=f"co-designed ({a3:.3g}, {a4:.2f})")
            ax.set(xscale="log", yscale="log", xlabel="stiffness measure S = alpha3^2 + "
                   "alpha4^2", ylabel="tracking cost (simulated)",
                   title=SCENARIOS[name].name)
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
        fig.tight_layout()
        save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the study (resumable) and write its table and figure.

    Parameters
    ----------
    argv : list of str, optional
        ``[OUTDIR] [--quick] [--pareto K]``.

    Returns
    -------
    dict
        ``results`` (scenario -> logged pieces), ``table``, ``figure``, ``log`` (paths)
        and ``computed`` (the keys computed in this run, not read from the log).
    """
    ap = argparse.ArgumentParser(prog="python -m studies.codesign",
                                 description="Co-design against the thesis's grid.")
    ap.add_argument("outdir", nargs="?", default="out/codesign")
    ap.add_argument("--quick", action="store_true",
                    help=f"horizon {QUICK['t_end']:g}, {QUICK['intervals']} intervals, "
                         f"K = {QUICK['pareto']} (for tests)")
    ap.add_argument("--pareto", type=int, default=None, help="Pareto points (default 8)")
    args = ap.parse_args(argv)
    k = args.pareto if args.pareto is not None else (QUICK["pareto"] if args.quick else 8)
    if k < 2:
        ap.error(f"--pareto must be at least 2, got {k}")
    mode = f"{'quick' if args.quick else 'full'},K={k}"
    out = Path(args.outdir)
    out.mkdir(parents=True, exist_ok=True)
    problems = {name: load(name, quick=args.quick) for name in SCENARIOS}
    work = [(name, key, piece) for name in SCENARIOS for key, piece in _pieces(name, mode)]
    results: dict[str, dict[str, Any]] = {name: {} for name in SCENARIOS}
    computed: list[str] = []
    with Checkpoint(out / "codesign.jsonl") as ck:
        for name, key, piece in steps(work, "co-design study"):
            if ck.done(key):
                results[name][piece] = ck.get(key)
                print(f"{key}: from the log", file=sys.stderr)
                continue
            t0 = time.perf_counter()
            rec = _compute(piece, problems[name], k, results[name])
            ck.record(key, rec)
            results[name][piece] = ck.get(key)
            computed.append(key)
            print(f"{key}: done in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        log_path = ck.path
    tpath = atomic_write_text(out / "codesign_table.md", table(results, problems, k=k))
    fpath = figure(results, out / "codesign_pareto.png")
    wrote(tpath, fpath, log_path)
    return {"results": results, "table": tpath, "figure": fpath, "log": log_path,
            "computed": computed}


if __name__ == "__main__":
    from mbopt._contract import run_main

    run_main(main)
