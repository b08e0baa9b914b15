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
  (:func:`pareto_front`), drawn over all the points and listed with their parameters.

The figures are PNG files beside the report, written atomically
(:func:`mbopt.io.atomic.save_figure`), then the report itself
(:func:`mbopt.io.atomic.atomic_write_text`).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mbopt.errors import ConfigError
from mbopt.io.atomic import atomic_write_text, check_output, save_figure
from mbopt.jobs.study.table import MANIFEST, RESULTS, read_results

__all__ = ["ReportOutcome", "StudyResults", "coverage", "flatten", "load_results",
           "pareto_front", "write_report"]

#: The recorded field holding an identification's estimates.
ESTIMATES = "estimates"
_MAX_FIGURE_METRICS = 12
_MAX_FAILED = 10
_MAX_PARETO_PAIRS = 6
#: Metrics that are minimised (costs, errors, the spectral abscissa).
COST_LIKE = re.compile(r"cost|eps|error|rms|effort|abscissa|residual", re.IGNORECASE)
#: Parameters that trade one cost against another (weights, bounds, margins).
TRADE_OFF = re.compile(r"weight|margin|bound|rho|penalty|budget|limit", re.IGNORECASE)


@dataclass(frozen=True)
class StudyResults:
    """The rows of a study's folder with its definition.

    Parameters
    ----------
    folder : Path
        The study's output folder.
    name : str
        The study's name.
    job : str
        The job it ran.
    definition : dict
        The definition from ``study.json`` (``vary``, ``sample``, ``replicates``,
        ``simulate``, ``record``, ...).
    rows : list of dict
        The rows of ``results.csv``, values parsed.
    report : dict
        The study file's ``[report]`` table (``pareto`` pairs), from ``study.json``.
    """

    folder: Path
    name: str
    job: str
    definition: dict[str, Any]
    rows: list[dict[str, Any]]
    report: dict[str, Any] = field(default_factory=dict)

    @property
    def record(self) -> tuple[str, ...]:
        """The recorded fields."""
        return tuple(self.definition.get("record") or ())

    @property
    def varied(self) -> tuple[str, ...]:
        """The grid parameters that take more than one value."""
        vary = self.definition.get("vary") or {}
        return tuple(k for k, v in vary.items()
                     if len({json.dumps(x, sort_keys=True) for x in v}) > 1)

    @property
    def case_keys(self) -> tuple[str, ...]:
        """The keys of the ``[[case]]`` list (``case`` first when the cases are named)."""
        cases = self.definition.get("cases") or []
        return tuple(cases[0]) if cases else ()

    def truth_of(self, row: dict[str, Any]) -> dict[str, float]:
        """The simulated truth of one row: ``[simulate]`` with the row's
        ``simulate.<key>`` values (a case or grid point that sets the specimen).

        Parameters
        ----------
        row : dict
            A row of the table.

        Returns
        -------
        dict
            ``beta1``, ``beta2``, ``beta_mu`` where known.
        """
        out = dict(self.truth)
        for k in ("beta1", "beta2", "beta_mu"):
            v = row.get(f"simulate.{k}")
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                out[k] = float(v)
        return out

    @property
    def fixed(self) -> dict[str, Any]:
        """The grid parameters with a single value."""
        vary = self.definition.get("vary") or {}
        return {k: v[0] for k, v in vary.items() if k not in self.varied and v}

    @property
    def sampled(self) -> tuple[str, ...]:
        """The ``[sample]`` parameters."""
        sample = self.definition.get("sample") or {}
        return tuple(k for k in (sample.get("ranges") or {}) if k not in self.varied)

    @property
    def truth(self) -> dict[str, float]:
        """The simulated true parameters of identification replicates (else empty)."""
        sim = self.definition.get("simulate") or {}
        return {k: float(sim[k]) for k in ("beta1", "beta2", "beta_mu")
                if isinstance(sim.get(k), (int, float))}


def load_results(folder: str | Path) -> StudyResults:
    """Read a study's output folder.

    Parameters
    ----------
    folder : str or Path
        The folder ``mbopt study run --out`` wrote.

    Returns
    -------
    StudyResults
        The definition and the rows.

    Raises
    ------
    ConfigError
        If the folder is missing, is not a study's output folder, or holds no rows.
    """
    p = Path(folder)
    if not p.exists():
        raise ConfigError(f"study folder {str(p)!r} does not exist")
    if not p.is_dir():
        raise ConfigError(f"{str(p)!r} is not a folder; give the study's output folder "
                          "(mbopt study run --out)")
    manifest, table = p / MANIFEST, p / RESULTS
    if not table.is_file() or not manifest.is_file():
        raise ConfigError(f"{str(p)!r} is not a study's output folder (no {RESULTS} and "
                          f"{MANIFEST}); run mbopt study run first")
    try:
        meta = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ConfigError(f"{str(manifest)!r} is not readable JSON: {exc}") from None
    if not isinstance(meta, dict) or not isinstance(meta.get("definition"), dict) or \
            not isinstance(meta.get("columns"), list):
        raise ConfigError(f"{str(manifest)!r} holds no study definition; rerun "
                          "mbopt study run")
    try:
        rows = read_results(table)
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read {str(table)!r}: {exc}") from None
    if rows and set(rows[0]) != set(meta["columns"]):
        raise ConfigError(f"{str(table)!r} does not have the columns {str(manifest)!r} "
                          "names; rerun mbopt study run")
    if not rows:
        raise ConfigError(f"{str(table)!r} has no rows yet")
    opts: dict[str, Any] = meta["report"] if isinstance(meta.get("report"), dict) else {}
    return StudyResults(folder=p, name=str(meta.get("name") or p.name),
                        job=str(meta.get("job") or meta["definition"].get("job", "?")),
                        definition=meta["definition"], rows=rows, report=opts)


# ---------------------------------------------------------------- flattening


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_pair(v: Any) -> bool:
    return isinstance(v, list) and len(v) == 2 and all(x is None or _is_number(x) for x in v)


def _bound(v: Any, i: int) -> float:
    return _num(v[i]) if _is_pair(v) else math.nan


def _num(v: Any) -> float:
    if isinstance(v, bool):
        return float(v)
    return float(v) if _is_number(v) else math.nan


def flatten(rows: Sequence[dict[str, Any]], record: Sequence[str]) -> tuple[
        dict[str, np.ndarray], dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]]:
    """The recorded fields of some rows as metrics and intervals.

    Parameters
    ----------
    rows : sequence of dict
        Rows of the results table.
    record : sequence of str
        The recorded fields.

    Returns
    -------
    metrics : dict
        ``name -> array`` over the rows (NaN where missing); a number or boolean field
        by its name, a table of numbers as ``field.key``.
    intervals : dict
        ``field -> key -> (lo, hi)`` arrays for tables of ``[lo, hi]`` pairs (a missing
        bound is NaN).

    Examples
    --------
    >>> m, i = flatten([{"e": {"a": 1.0}, "ci95": {"a": [0.5, 1.5]}, "ok": True}],
    ...                ["e", "ci95", "ok"])
    >>> sorted(m), float(m["e.a"][0]), [float(x[0]) for x in i["ci95"]["a"]]
    (['e.a', 'ok'], 1.0, [0.5, 1.5])
    """
    metrics: dict[str, np.ndarray] = {}
    intervals: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
    for f in record:
        values = [r.get(f) for r in rows]
        present = [v for v in values if v is not None]
        if not present:
            continue
        if all(isinstance(v, (bool, int, float)) for v in present):
            metrics[f] = np.array([_num(v) for v in values])
            continue
        if not all(isinstance(v, dict) for v in present):
            continue  # lists and strings are kept in the table, not summarised
        keys: list[str] = []
        for v in present:
            keys.extend(k for k in v if k not in keys)
        for k in keys:
            sub = [v.get(k) if isinstance(v, dict) else None for v in values]
            sub_present = [x for x in sub if x is not None]
            if sub_present and all(isinstance(x, (bool, int, float)) for x in sub_present):
                metrics[f"{f}.{k}"] = np.array([_num(x) for x in sub])
            elif sub_present and all(_is_pair(x) for x in sub_present):
                lo = np.array([_bound(x, 0) for x in sub])
                hi = np.array([_bound(x, 1) for x in sub])
                intervals.setdefault(f, {})[k] = (lo, hi)
    return metrics, intervals


def _level(field: str) -> float:
    m = re.search(r"(\d{2})", field)
    return int(m.group(1)) / 100.0 if m else 0.95


def coverage(lo: np.ndarray, hi: np.ndarray, truth: float,
             level: float = 0.95) -> dict[str, float | int]:
    """The share of intervals that hold the truth, with its binomial standard error.

    Parameters
    ----------
    lo, hi : ndarray
        The intervals' bounds (NaN: no interval, left out and counted).
    truth : float
        The true value.
    level : float
        The intervals' nominal level.

    Returns
    -------
    dict
        ``n`` (intervals), ``missing``, ``covered``, ``coverage`` :math:`p`, ``se``
        :math:`\\sqrt{p(1-p)/n}`, ``nominal``, ``nominal_se`` :math:`\\sqrt{q(1-q)/n}`
        and ``z`` (:math:`(p - q)` in nominal standard errors).

    Examples
    --------
    >>> c = coverage(np.array([0.0, 0.0, 2.0, np.nan]), np.array([2.0, 2.0, 3.0, 1.0]), 1.0)
    >>> c["n"], c["missing"], c["covered"], round(c["coverage"], 3)
    (3, 1, 2, 0.667)
    """
    ok = np.isfinite(lo) & np.isfinite(hi)
    n = int(ok.sum())
    covered = int(((lo[ok] <= truth) & (hi[ok] >= truth)).sum())
    p = covered / n if n else math.nan
    se = math.sqrt(p * (1 - p) / n) if n else math.nan
    nse = math.sqrt(level * (1 - level) / n) if n else math.nan
    return {"n": n, "missing": int((~ok).sum()), "covered": covered, "coverage": p,
            "se": se, "nominal": level, "nominal_se": nse,
            "z": (p - level) / nse if n and nse > 0 else math.nan}


def pareto_front(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The non-dominated points of two minimised objectives.

    A point is dominated when another is no worse in both objectives and better in
    one; points with a NaN objective are never on the front. Equal points are all
    kept. One sort and one sweep: :math:`O(n \\log n)`.

    Parameters
    ----------
    x, y : ndarray
        The two objectives (smaller is better), one entry per point.

    Returns
    -------
    ndarray of bool
        True for the points on the front.

    Examples
    --------
    >>> pareto_front(np.array([1.0, 2.0, 3.0, 2.0]), np.array([3.0, 1.0, 0.5, 2.0]))
    array([ True,  True,  True, False])
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ConfigError(f"pareto_front needs two 1-D arrays of one length, got shapes "
                          f"{x.shape} and {y.shape}")
    keep = np.zeros(x.size, dtype=bool)
    ok = np.flatnonzero(np.isfinite(x) & np.isfinite(y))
    order = ok[np.lexsort((y[ok], x[ok]))]  # by x, then y
    best_y, best_x = math.inf, math.nan
    for i in order:
        if y[i] < best_y:
            keep[i] = True
            best_y, best_x = float(y[i]), float(x[i])
        elif y[i] == best_y and x[i] == best_x:
            keep[i] = True  # a copy of a front point
    return keep


# ---------------------------------------------------------------- formatting


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "" if math.isnan(v) else str(v)
        return f"{v:.4g}"
    if isinstance(v, (np.floating, np.integer)):
        return _fmt(v.item())
    text = v if isinstance(v, str) else json.dumps(v, sort_keys=True)
    return text.replace("|", "\\|").replace("\n", " ")


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    out = ["| " + " | ".join(_fmt(h) for h in header) + " |",
           "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(_fmt(c) for c in r) + " |" for r in rows]
    return [*out, ""]


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_") or "x"


def _key(v: Any) -> str:
    return json.dumps(v, sort_keys=True)


def _levels(rows: Sequence[dict[str, Any]], param: str) -> list[Any]:
    """The distinct values of a parameter, sorted when they are numbers."""
    seen: dict[str, Any] = {}
    for r in rows:
        seen.setdefault(_key(r.get(param)), r.get(param))
    vals = list(seen.values())
    if all(_is_number(v) for v in vals):
        vals.sort()
    return vals


def _numeric_axis(values: Sequence[Any]) -> tuple[np.ndarray, bool]:
    """Positions for values on an axis and whether a log scale suits them."""
    if values and all(_is_number(v) for v in values):
        x = np.array([float(v) for v in values])
        log = bool(np.all(x > 0) and x.max() / x.min() > 50)
        return x, log
    return np.arange(len(values), dtype=float), False


def _nanmean(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else math.nan


# ---------------------------------------------------------------- the report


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


class _Writer:
    """Figures and Markdown lines of one report."""

    def __init__(self, res: StudyResults, out: Path, dpi: int) -> None:
        self.res = res
        self.out = out
        self.dpi = dpi
        self.lines: list[str] = []
        self.figures: list[Path] = []

    def figure(self, fig: Any, kind: str, what: str, caption: str) -> None:
        name = f"{self.out.stem}_{kind}_{_slug(what)}.png"
        fig.tight_layout()
        self.figures.append(save_figure(fig, self.out.parent / name, dpi=self.dpi))
        self.lines += [f"![{caption}]({name})", ""]


def _new_figure(w: float = 5.0, h: float = 3.6, ncols: int = 1, nrows: int = 1) -> Any:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w * ncols, h * nrows))
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _summary(w: _Writer, ok: list[dict[str, Any]], metrics: dict[str, np.ndarray]) -> None:
    res = w.res
    counts: dict[str, int] = {}
    for r in res.rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    walls = np.array([_num(r.get("wall_s")) for r in res.rows])
    versions = sorted({str(r.get("mbopt_version")) for r in res.rows})
    w.lines += ["## Summary", ""]
    w.lines += _table(["status", "rows"], sorted(counts.items()))
    w.lines += [f"Points' own time: {np.nansum(walls):.4g} s in all, "
                f"{_nanmean(walls):.4g} s per point (median {np.nanmedian(walls):.4g} s). "
                f"mbopt {', '.join(versions)}.", ""]
    if metrics:
        w.lines += ["Metrics over the `ok` rows:", ""]
        body = []
        for name, x in metrics.items():
            f = x[np.isfinite(x)]
            if f.size:
                body.append([name, f.size, f.mean(), f.std(ddof=1) if f.size > 1 else None,
                             f.min(), np.median(f), f.max()])
            else:
                body.append([name, 0, None, None, None, None, None])
        w.lines += _table(["metric", "n", "mean", "std", "min", "median", "max"], body)
    failed = [r for r in res.rows if r["status"] != "ok"]
    if failed:
        w.lines += [f"Failed points ({len(failed)}"
                    + (f", the first {_MAX_FAILED}" if len(failed) > _MAX_FAILED else "")
                    + "):", ""]
        params = [*res.varied, *res.case_keys, *res.sampled]
        w.lines += _table(["point", *params, "replicate", "error"],
                          [[r["point"], *(r.get(p) for p in params), r.get("replicate"),
                            r.get("error")] for r in failed[:_MAX_FAILED]])


def _cells(ok: list[dict[str, Any]], params: Sequence[str], x: np.ndarray,
           levels: Sequence[Sequence[Any]]) -> np.ndarray:
    """Mean of a metric over the rows of each combination of the parameters' levels."""
    shape = tuple(len(lv) for lv in levels)
    total, count = np.zeros(shape), np.zeros(shape)
    index = [{_key(v): i for i, v in enumerate(lv)} for lv in levels]
    for r, v in zip(ok, x, strict=True):
        if not math.isfinite(v):
            continue
        ix = tuple(index[j][_key(r.get(p))] for j, p in enumerate(params))
        total[ix] += v
        count[ix] += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def _grid_2d(w: _Writer, ok: list[dict[str, Any]], metrics: dict[str, np.ndarray]) -> None:
    px, py = w.res.varied[:2]
    lx, ly = _levels(ok, px), _levels(ok, py)
    w.lines += [f"## Over `{px}` and `{py}`", ""]
    for name, x in list(metrics.items())[:_MAX_FIGURE_METRICS]:
        z = _cells(ok, (px, py), x, (lx, ly))  # z[i, j]: px = lx[i], py = ly[j]
        fig, axes = _new_figure(5.2, 4.2)
        ax = axes[0, 0]
        im = ax.imshow(z.T, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(lx)), [_fmt(v) for v in lx])
        ax.set_yticks(range(len(ly)), [_fmt(v) for v in ly])
        ax.set_xlabel(px)
        ax.set_ylabel(py)
        ax.set_title(name)
        fig.colorbar(im, ax=ax)
        if z.size <= 100:
            finite = z[np.isfinite(z)]
            mid = (finite.min() + finite.max()) / 2 if finite.size else 0.0
            for i in range(len(lx)):
                for j in range(len(ly)):
                    if math.isfinite(z[i, j]):
                        ax.text(i, j, f"{z[i, j]:.3g}", ha="center", va="center",
                                fontsize=8, color="white" if z[i, j] < mid else "black")
        w.lines += [f"### {name}", ""]
        w.figure(fig, "heatmap", name, f"{name} over {px} and {py}")
        w.lines += [f"`{name}` (rows: `{px}`, columns: `{py}`):", ""]
        w.lines += _table([px, *ly], [[v, *z[i]] for i, v in enumerate(lx)])


def _lines(w: _Writer, ok: list[dict[str, Any]], metrics: dict[str, np.ndarray],
           params: Sequence[str], title: str) -> None:
    w.lines += [title, ""]
    items = list(metrics.items())[:_MAX_FIGURE_METRICS]
    for p in params:
        lv = _levels(ok, p)
        xpos, log = _numeric_axis(lv)
        means = {name: _cells(ok, (p,), x, (lv,)) for name, x in metrics.items()}
        if items:
            ncols = min(3, len(items))
            nrows = math.ceil(len(items) / ncols)
            fig, axes = _new_figure(4.2, 3.2, ncols, nrows)
            for k, (name, _) in enumerate(items):
                ax = axes[k // ncols, k % ncols]
                ax.plot(xpos, means[name], "o-")
                ax.set_xlabel(p)
                ax.set_title(name, fontsize=10)
                if log:
                    ax.set_xscale("log")
                if not all(_is_number(v) for v in lv):
                    ax.set_xticks(xpos, [_fmt(v) for v in lv])
            for k in range(len(items), nrows * ncols):
                axes[k // ncols, k % ncols].set_visible(False)
            w.figure(fig, "lines", p, f"metrics against {p}")
        counts = [sum(_key(r.get(p)) == _key(v) for r in ok) for v in lv]
        w.lines += _table([p, "rows", *metrics],
                          [[v, counts[i], *(means[m][i] for m in metrics)]
                           for i, v in enumerate(lv)])


def _scatter(w: _Writer, ok: list[dict[str, Any]], metrics: dict[str, np.ndarray]) -> None:
    params = w.res.sampled
    w.lines += ["## Against the sampled parameters", ""]
    sample = w.res.definition.get("sample") or {}
    logs = set(sample.get("log") or ())
    for name, x in list(metrics.items())[:_MAX_FIGURE_METRICS]:
        fig, axes = _new_figure(4.2, 3.2, len(params), 1)
        for k, p in enumerate(params):
            ax = axes[0, k]
            ax.plot([_num(r.get(p)) for r in ok], x, "o", ms=4, alpha=0.7)
            ax.set_xlabel(p)
            ax.set_ylabel(name)
            if p in logs:
                ax.set_xscale("log")
        w.figure(fig, "scatter", name, f"{name} against the sampled parameters")


def _estimates(w: _Writer, ok: list[dict[str, Any]], metrics: dict[str, np.ndarray]) -> None:
    truth = w.res.truth
    names = [k for k in truth if f"{ESTIMATES}.{k}" in metrics]
    if not names:
        return
    w.lines += ["## Estimates", "",
                f"{len(ok)} replicates; the truth is the simulated data's "
                + ", ".join(f"`{k}` = {truth[k]:g}" for k in names) + ".", ""]
    fig, axes = _new_figure(4.2, 3.2, len(names), 1)
    body = []
    for k, p in enumerate(names):
        x = metrics[f"{ESTIMATES}.{p}"]
        f = x[np.isfinite(x)]
        ax = axes[0, k]
        ax.hist(f, bins=max(5, min(50, int(math.sqrt(max(f.size, 1))) * 2)),
                color="0.7", edgecolor="0.3")
        ax.axvline(truth[p], color="C3", lw=2, label="truth")
        if f.size:
            ax.axvline(float(f.mean()), color="C0", ls="--", label="mean")
        ax.set_xlabel(p)
        ax.set_ylabel("replicates")
        ax.legend(fontsize=8)
        t = truth[p]
        body.append([p, t, f.size, f.mean() if f.size else None,
                     f.mean() - t if f.size else None,
                     f.std(ddof=1) if f.size > 1 else None,
                     float(np.sqrt(np.mean((f - t) ** 2))) if f.size else None,
                     np.median(f) if f.size else None])
    w.figure(fig, "hist", ESTIMATES, "histograms of the estimates, truth marked")
    w.lines += _table(["parameter", "truth", "n", "mean", "bias", "std", "RMSE", "median"],
                      body)


def _estimates_by_group(w: _Writer, ok: list[dict[str, Any]],
                        metrics: dict[str, np.ndarray]) -> None:
    """Bias, spread and RMSE of the estimates in each grid cell or case."""
    params = [*w.res.varied, *w.res.case_keys, *w.res.sampled]
    if not params or not any(m.startswith(f"{ESTIMATES}.") for m in metrics):
        return
    label_keys = [w.res.case_keys[0]] if w.res.case_keys[:1] == ("case",) and \
        not w.res.varied else params
    body = []
    for label, idx in _groups(ok, params):
        truth = w.res.truth_of(ok[idx[0]])
        ix = np.array(idx, dtype=int)
        for k, t in truth.items():
            x = metrics.get(f"{ESTIMATES}.{k}")
            if x is None:
                continue
            f = x[ix][np.isfinite(x[ix])]
            show = [label[params.index(p)] for p in label_keys]
            body.append([*show, k, t, f.size, f.mean() if f.size else None,
                         f.mean() - t if f.size else None,
                         f.std(ddof=1) if f.size > 1 else None,
                         float(np.sqrt(np.mean((f - t) ** 2))) if f.size else None,
                         np.median(f) if f.size else None])
    if body:
        w.lines += ["## Estimates per point", "",
                    "Each grid point's or case's replicates against its own truth.", ""]
        w.lines += _table([*label_keys, "parameter", "truth", "n", "mean", "bias", "std",
                           "RMSE", "median"], body)


def _groups(ok: list[dict[str, Any]], params: Sequence[str]) -> list[tuple[Any, list[int]]]:
    out: dict[str, tuple[Any, list[int]]] = {}
    for i, r in enumerate(ok):
        label = tuple(r.get(p) for p in params)
        out.setdefault(_key(label), (label, []))[1].append(i)
    return list(out.values())


def _coverage(w: _Writer, ok: list[dict[str, Any]],
              intervals: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]
              ) -> dict[str, dict[str, dict[str, float | int]]]:
    params = [*w.res.varied, *w.res.case_keys, *w.res.sampled]
    groups = _groups(ok, params) if params else [((), list(range(len(ok))))]
    truths = [w.res.truth_of(ok[idx[0]]) if idx else w.res.truth for _, idx in groups]
    known = set().union(*map(set, truths)) if truths else set()
    found = {f: {k: v for k, v in keys.items() if k in known}
             for f, keys in intervals.items()}
    found = {f: keys for f, keys in found.items() if keys}
    single: dict[str, dict[str, dict[str, float | int]]] = {}
    if not found:
        return single
    # named cases: the name stands for the case's keys
    shown = ["case", *w.res.sampled] if w.res.case_keys[:1] == ("case",) and \
        not w.res.varied else params
    w.lines += ["## Interval coverage", "",
                "The share of replicates whose interval holds the truth, $p$, with its "
                "binomial standard error $\\sqrt{p(1-p)/n}$; the nominal level $q$ has "
                "$\\sqrt{q(1-q)/n}$, and $z = (p - q)/\\sqrt{q(1-q)/n}$. Replicates "
                "without a finite interval are left out of $n$ and counted.", ""]
    for f, keys in found.items():
        level = _level(f)
        body = []
        for (label, idx), truth in zip(groups, truths, strict=True):
            ix = np.array(idx, dtype=int)
            for k, (lo, hi) in keys.items():
                if k not in truth:
                    continue
                c = coverage(lo[ix], hi[ix], truth[k], level)
                if len(groups) == 1:
                    single.setdefault(f, {})[k] = c
                body.append([*(label[params.index(p)] for p in shown), k, c["n"],
                             c["missing"], c["covered"], c["coverage"], c["se"], c["nominal"],
                             c["nominal_se"], c["z"]])
        w.lines += [f"`{f}` (nominal {level:g}):", ""]
        w.lines += _table([*shown, "parameter", "n", "missing", "covered", "coverage",
                           "s.e.", "nominal", "nominal s.e.", "z"], body)
        if len(groups) == 1:
            cs = single[f]
            fig, axes = _new_figure(4.6, 3.4)
            ax = axes[0, 0]
            xs = np.arange(len(cs))
            p = np.array([c["coverage"] for c in cs.values()], dtype=float)
            se = np.array([c["se"] for c in cs.values()], dtype=float)
            nse = float(next(iter(cs.values()))["nominal_se"])
            ax.axhspan(level - 1.96 * nse, level + 1.96 * nse, color="C2", alpha=0.2,
                       label=f"nominal {level:g} ± 1.96 s.e.")
            ax.axhline(level, color="C2")
            ax.errorbar(xs, p, yerr=se, fmt="o", capsize=4, color="C0",
                        label="coverage ± 1 s.e.")
            ax.set_xticks(xs, list(cs))
            ax.set_ylabel("coverage")
            ax.set_title(f"{f}: n = {next(iter(cs.values()))['n']}")
            ax.legend(fontsize=8, loc="lower left")
            w.figure(fig, "coverage", f, f"coverage of {f} with its binomial error")
    return single


def _pareto(w: _Writer, ok: list[dict[str, Any]],
            metrics: dict[str, np.ndarray]) -> dict[str, int]:
    allp = [*w.res.varied, *w.res.case_keys, *w.res.sampled]
    declared = [tuple(q) for q in (w.res.report.get("pareto") or [])
                if len(q) == 2 and all(m in metrics for m in q)]
    out: dict[str, int] = {}
    if declared:  # the study file's [report] pareto pairs
        params = allp
        pairs = declared
    else:
        params = [p for p in allp if TRADE_OFF.search(p)]
        costs = [m for m, x in metrics.items() if COST_LIKE.search(m)
                 and np.isfinite(x).sum() >= 2 and np.nanmax(x) > np.nanmin(x)]
        if not params or len(costs) < 2:
            return out
        pairs = [(a, b) for i, a in enumerate(costs)
                 for b in costs[i + 1:]][:_MAX_PARETO_PAIRS]
    w.lines += ["## Pareto fronts", "",
                f"The points that no other point beats in both metrics (both minimised), "
                f"over {', '.join(f'`{p}`' for p in params)}: the front in colour, "
                "labelled with the varied values, the other points in grey.", ""]
    for a, b in pairs:
        x, y = metrics[a], metrics[b]
        front = pareto_front(x, y)
        out[f"{a} vs {b}"] = int(front.sum())
        idx = np.flatnonzero(front)
        idx = idx[np.argsort(x[idx], kind="stable")]
        fig, axes = _new_figure(5.4, 4.0)
        ax = axes[0, 0]
        rest = ~front & np.isfinite(x) & np.isfinite(y)
        ax.plot(x[rest], y[rest], "o", color="0.65", ms=5, label="dominated")
        ax.step(x[idx], y[idx], where="post", color="C3", lw=1)
        ax.plot(x[idx], y[idx], "o", color="C3", ms=6, label="Pareto front")
        if idx.size <= 30:
            for i in idx:
                label = ", ".join(_fmt(ok[i].get(p)) for p in params)
                ax.annotate(label, (x[i], y[i]), textcoords="offset points", xytext=(4, 4),
                            fontsize=7)
        for axis, v in (("x", x), ("y", y)):
            f = v[np.isfinite(v)]
            if f.size and np.all(f > 0) and f.max() / f.min() > 50:
                getattr(ax, f"set_{axis}scale")("log")
            else:
                ax.ticklabel_format(axis=axis, style="sci", scilimits=(-3, 4))
        ax.set_xlabel(a)
        ax.set_ylabel(b)
        ax.set_title(f"{a} vs {b}: {idx.size} of {int(np.isfinite(x + y).sum())} on the front",
                     fontsize=9)
        ax.legend(fontsize=8)
        w.lines += [f"### `{a}` against `{b}`", ""]
        w.figure(fig, "pareto", f"{a}_vs_{b}", f"Pareto front of {a} and {b}")
        w.lines += _table([*allp, a, b], [[*(ok[i].get(p) for p in allp), x[i], y[i]]
                                          for i in idx])
    return out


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
    w = _Writer(res, dest, dpi)
    ok = [r for r in res.rows if r["status"] == "ok"]
    metrics, intervals = flatten(ok, res.record)
    d = res.definition
    n_rep = (d.get("replicates") or {}).get("n")
    w.lines += [f"# Study `{res.name}` ({res.job})", "",
                f"Results of `{res.folder}`: {len(res.rows)} rows, {len(ok)} `ok`."
                + (f" {n_rep} replicates"
                   + (" per grid point." if res.varied or res.sampled else ".")
                   if n_rep else ""), ""]
    about = []
    if res.varied:
        about += [[p, "grid", ", ".join(_fmt(v) for v in (d.get("vary") or {})[p])]
                  for p in res.varied]
    if res.sampled:
        s = d.get("sample") or {}
        about += [[p, f"{s.get('kind')} (n = {s.get('n')}, seed {s.get('seed')})",
                   f"[{_fmt(s['ranges'][p][0])}, {_fmt(s['ranges'][p][1])}]"
                   + (" log10" if p in (s.get("log") or ()) else "")]
                  for p in res.sampled]
    if res.case_keys:
        cases = d.get("cases") or []
        about += [[p, f"{len(cases)} cases", ", ".join(_fmt(c.get(p)) for c in cases)]
                  for p in res.case_keys]
    about += [[p, "fixed", _fmt(v)] for p, v in res.fixed.items()]
    about += [[k, "truth" if not any(c.startswith("simulate.") for c in res.case_keys)
               else "truth ([simulate]; the cases set their own)", _fmt(v)]
              for k, v in res.truth.items()]
    if about:
        w.lines += _table(["parameter", "how", "values"], about)
    _summary(w, ok, metrics)
    shape = "points"
    if ok and res.case_keys:
        shape = "cases"
        by = [*res.varied, "case"] if res.case_keys[0] == "case" else \
            [*res.varied, *res.case_keys]
        _lines(w, ok, metrics, by, "## Over the cases" if not res.varied else
               "## Main effects (each metric's mean over the other parameters)")
    elif ok and len(res.varied) == 2:
        shape = "grid-2d"
        _grid_2d(w, ok, metrics)
    elif ok and len(res.varied) == 1:
        shape = "grid-1d"
        _lines(w, ok, metrics, res.varied, f"## Over `{res.varied[0]}`")
    elif ok and len(res.varied) > 2:
        shape = "grid-nd"
        _lines(w, ok, metrics, res.varied,
               "## Main effects (each metric's mean over the other parameters)")
    if ok and res.sampled:
        shape = "sample" if shape == "points" else shape
        _scatter(w, ok, metrics)
    cov: dict[str, dict[str, dict[str, float | int]]] = {}
    if ok and n_rep:
        shape = "replicates" if shape == "points" else shape
        if not res.varied and not res.sampled and not res.case_keys:
            _estimates(w, ok, metrics)
        else:
            _estimates_by_group(w, ok, metrics)
        cov = _coverage(w, ok, intervals)
    fronts = _pareto(w, ok, metrics) if ok else {}
    atomic_write_text(dest, "\n".join(w.lines).rstrip("\n") + "\n")
    return ReportOutcome(path=dest, figures=tuple(w.figures), shape=shape, rows=len(res.rows),
                         coverage=cov, pareto=fronts)
