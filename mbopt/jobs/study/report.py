"""The report of a study (``mbopt study report DIR``): Markdown tables and figures chosen
by the study's shape.

The report reads ``DIR/study.json`` (the definition: what varied, the replicates, the
simulated truth) and ``DIR/results.csv`` (the rows written so far, so a report of a
running study shows its finished points). The recorded fields are flattened: a number
or a boolean is a metric; a table of numbers (``estimates``) gives one metric per key
(``estimates.beta1``); a table of ``[lo, hi]`` pairs (``ci95``) is an interval per
key. Then:

- every study: the rows per status, statistics of every metric over the ``ok`` rows,
  the points' own time, and the failed points with their messages;
- two varied grid parameters: a heat map of each metric (its mean over the rows of
  each cell) and the same numbers as a table;
- one varied grid parameter: each metric against it, as lines and a table;
- more than two: each metric's mean against each parameter (main effects);
- sampled parameters (``[sample]``): each metric against each sampled parameter;
- identification replicates with a simulated truth: a histogram of each estimate
  with the truth and the mean marked, and the estimator's bias, spread and RMSE;
- recorded intervals with a known truth: the share of replicates whose interval holds
  the truth, its binomial standard error :math:`\\sqrt{p(1-p)/n}`, and the nominal
  level's (:math:`\\sqrt{q(1-q)/n}`), per grid cell when parameters vary;
- a varied weight or bound (a parameter named ``weight``, ``margin``, ``bound``,
  ``rho``, ``penalty``, ``budget``, ``limit``) and at least two cost-like metrics
  (names with ``cost``, ``eps``, ``error``, ``rms``, ``effort``, ``abscissa``,
  ``residual``, all minimised), or the pairs of the study file's ``[report] pareto``:
  for each pair, the Pareto front, the points that no other point beats in both
  (:func:`mbopt.jobs.study.results.pareto_front`), drawn over all the points and
  listed with their parameters.

The figures are PNG files beside the report, written atomically
(:func:`mbopt.io.atomic.save_figure`), then the report itself
(:func:`mbopt.io.atomic.atomic_write_text`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mbopt.io.atomic import atomic_write_text, check_output
from mbopt.jobs.study._sections import (
    Writer,
    boolean_metrics,
    coverage_section,
    estimates,
    estimates_by_group,
    fmt,
    fmt_all,
    grid_2d,
    lines,
    pareto_section,
    scatter,
    summary,
    table,
)
from mbopt.jobs.study.results import flatten, load_results
from mbopt.jobs.study.table import MANIFEST, RESULTS

__all__ = ["ReportOutcome", "write_report"]


@dataclass(frozen=True)
class ReportOutcome:
    """What :func:`write_report` wrote.

    Parameters
    ----------
    path : Path
        The Markdown report.
    figures : tuple of Path
        The figures beside it.
    shape : str
        What drove the figures: ``"grid-2d"``, ``"grid-1d"``, ``"grid-nd"``,
        ``"cases"``, ``"sample"``, ``"replicates"`` or ``"points"``.
    rows : int
        Rows in the table.
    coverage : dict
        ``field -> key -> coverage record`` (:func:`coverage`) for a single group.
    pareto : dict
        ``"x vs y" -> number of points on the front`` for each pair of cost-like
        metrics drawn (empty when no weight or bound varies).
    """

    path: Path
    figures: tuple[Path, ...]
    shape: str
    rows: int
    coverage: dict[str, dict[str, dict[str, float | int]]]
    pareto: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields.

        Returns
        -------
        dict
            ``report``, ``figures``, ``shape``, ``rows``, ``coverage``, ``pareto``.
        """
        return {"report": str(self.path), "figures": [str(f) for f in self.figures],
                "shape": self.shape, "rows": self.rows, "coverage": self.coverage,
                "pareto": self.pareto}


def write_report(folder: str | Path, out: str | Path | None = None, *,
                 dpi: int = 120) -> ReportOutcome:
    """Write the Markdown report of a study's results, with its figures beside it.

    Parameters
    ----------
    folder : str or Path
        The study's output folder (``results.csv``, ``study.json``).
    out : str or Path, optional
        The report, ending in ``.md`` (default ``DIR/report.md``); the figures are
        ``<stem>_<kind>_<what>.png`` in its folder.
    dpi : int
        Resolution of the figures.

    Returns
    -------
    ReportOutcome
        The paths written and the study's shape.

    Raises
    ------
    ConfigError
        For a folder that is not a study's output (missing, no table or definition,
        no rows) or an unusable ``out``.
    """
    res = load_results(folder)
    dest = check_output(Path(out) if out is not None else res.folder / "report.md",
                        option="--out", suffixes=(".md",),
                        inputs=(res.folder / RESULTS, res.folder / MANIFEST))
    dest.parent.mkdir(parents=True, exist_ok=True)
    w = Writer(res, dest, dpi)
    ok = [r for r in res.rows if r["status"] == "ok"]
    metrics, intervals = flatten(ok, res.record)
    w.booleans = boolean_metrics(ok, metrics)
    d = res.definition
    n_rep = (d.get("replicates") or {}).get("n")
    w.lines += [f"# Study `{res.name}` ({res.job})", "",
                f"Results of `{res.folder}`: {len(res.rows)} rows, {len(ok)} `ok`."
                + (f" {n_rep} replicates"
                   + (" per grid point." if res.varied or res.sampled else ".")
                   if n_rep else ""), ""]
    about = []
    if res.varied:
        about += [[p, "grid", ", ".join(fmt_all((d.get("vary") or {})[p]))]
                  for p in res.varied]
    if res.sampled:
        s = d.get("sample") or {}
        about += [[p, f"{s.get('kind')} (n = {s.get('n')}, seed {s.get('seed')})",
                   f"[{fmt(s['ranges'][p][0])}, {fmt(s['ranges'][p][1])}]"
                   + (" log10" if p in (s.get("log") or ()) else "")]
                  for p in res.sampled]
    if res.case_keys:
        cases = d.get("cases") or []
        about += [[p, f"{len(cases)} cases", ", ".join(fmt_all([c.get(p) for c in cases]))]
                  for p in res.case_keys]
    about += [[p, "fixed", fmt(v)] for p, v in res.fixed.items()]
    about += [[k, "truth" if not any(c.startswith("simulate.") for c in res.case_keys)
               else "truth ([simulate]; the cases set their own)", fmt(v)]
              for k, v in res.truth.items()]
    if about:
        w.lines += table(["parameter", "how", "values"], about)
    summary(w, ok, metrics)
    shape = "points"
    if ok and res.case_keys:
        shape = "cases"
        by = [*res.varied, "case"] if res.case_keys[0] == "case" else \
            [*res.varied, *res.case_keys]
        lines(w, ok, metrics, by, "## Over the cases" if not res.varied else
               "## Main effects (each metric's mean over the other parameters)")
    elif ok and len(res.varied) == 2:
        shape = "grid-2d"
        grid_2d(w, ok, metrics)
    elif ok and len(res.varied) == 1:
        shape = "grid-1d"
        lines(w, ok, metrics, res.varied, f"## Over `{res.varied[0]}`")
    elif ok and len(res.varied) > 2:
        shape = "grid-nd"
        lines(w, ok, metrics, res.varied,
               "## Main effects (each metric's mean over the other parameters)")
    if ok and res.sampled:
        shape = "sample" if shape == "points" else shape
        scatter(w, ok, metrics)
    cov: dict[str, dict[str, dict[str, float | int]]] = {}
    if ok and n_rep:
        shape = "replicates" if shape == "points" else shape
        if not res.varied and not res.sampled and not res.case_keys:
            estimates(w, ok, metrics)
        else:
            estimates_by_group(w, ok, metrics)
        cov = coverage_section(w, ok, intervals)
    fronts = pareto_section(w, ok, metrics) if ok else {}
    atomic_write_text(dest, "\n".join(w.lines).rstrip("\n") + "\n")
    return ReportOutcome(path=dest, figures=tuple(w.figures), shape=shape, rows=len(res.rows),
                         coverage=cov, pareto=fronts)
