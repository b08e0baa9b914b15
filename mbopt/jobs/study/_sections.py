"""The sections of a study's report (:func:`mbopt.jobs.study.report.write_report`):
the summary, the figures and tables chosen by the study's shape, the estimates, the
interval coverage and the Pareto fronts; each appends Markdown lines and figures to a
:class:`Writer` (internal)."""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mbopt.io.atomic import save_figure
from mbopt.jobs.study._format import (
    bool_cell,
    boolean_metrics,
    column_digits,
    fmt,
    fmt_all,
    table,
)
from mbopt.jobs.study.results import (
    StudyResults,
    coverage,
    interval_level,
    is_number,
    num,
    pareto_front,
)

__all__ = ["Writer", "boolean_metrics", "column_digits", "fmt", "fmt_all", "table"]

#: The recorded field holding an identification's estimates.
ESTIMATES = "estimates"
_MAX_FIGURE_METRICS = 12
_MAX_FAILED = 10
_MAX_PARETO_PAIRS = 6
#: Metrics that are minimised (costs, errors, the spectral abscissa).
COST_LIKE = re.compile(r"cost|eps|error|rms|effort|abscissa|residual", re.IGNORECASE)
#: Parameters that trade one cost against another (weights, bounds, margins).
TRADE_OFF = re.compile(r"weight|margin|bound|rho|penalty|budget|limit", re.IGNORECASE)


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
    if all(is_number(v) for v in vals):
        vals.sort()
    return vals


def _numeric_axis(values: Sequence[Any]) -> tuple[np.ndarray, bool]:
    """Positions for values on an axis and whether a log scale suits them."""
    if values and all(is_number(v) for v in values):
        x = np.array([float(v) for v in values])
        log = bool(np.all(x > 0) and x.max() / x.min() > 50)
        return x, log
    return np.arange(len(values), dtype=float), False


def _nanmean(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else math.nan


class Writer:
    """Figures and Markdown lines of one report."""

    def __init__(self, res: StudyResults, out: Path, dpi: int) -> None:
        self.res = res
        self.out = out
        self.dpi = dpi
        self.lines: list[str] = []
        self.figures: list[Path] = []
        #: The metrics that are booleans (:func:`boolean_metrics`).
        self.booleans: set[str] = set()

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


def summary(w: Writer, ok: list[dict[str, Any]], metrics: dict[str, np.ndarray]) -> None:
    res = w.res
    counts: dict[str, int] = {}
    for r in res.rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    walls = np.array([num(r.get("wall_s")) for r in res.rows])
    versions = sorted({str(r.get("mbopt_version")) for r in res.rows})
    w.lines += ["## Summary", ""]
    w.lines += table(["status", "rows"], sorted(counts.items()))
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
        w.lines += table(["metric", "n", "mean", "std", "min", "median", "max"], body,
                         by_row=True)
    failed = [r for r in res.rows if r["status"] != "ok"]
    if failed:
        w.lines += [f"Failed points ({len(failed)}"
                    + (f", the first {_MAX_FAILED}" if len(failed) > _MAX_FAILED else "")
                    + "):", ""]
        params = [*res.varied, *res.case_keys, *res.sampled]
        w.lines += table(["point", *params, "replicate", "error"],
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


def grid_2d(w: Writer, ok: list[dict[str, Any]], metrics: dict[str, np.ndarray]) -> None:
    px, py = w.res.varied[:2]
    lx, ly = _levels(ok, px), _levels(ok, py)
    w.lines += [f"## Over `{px}` and `{py}`", ""]
    for name, x in list(metrics.items())[:_MAX_FIGURE_METRICS]:
        z = _cells(ok, (px, py), x, (lx, ly))  # z[i, j]: px = lx[i], py = ly[j]
        fig, axes = _new_figure(5.2, 4.2)
        ax = axes[0, 0]
        boolean = name in w.booleans
        if boolean:
            _categories(fig, ax, z)
        else:
            im = ax.imshow(z.T, origin="lower", aspect="auto", cmap="viridis")
            fig.colorbar(im, ax=ax)
        ax.set_xticks(range(len(lx)), fmt_all(lx))
        ax.set_yticks(range(len(ly)), fmt_all(ly))
        ax.set_xlabel(px)
        ax.set_ylabel(py)
        ax.set_title(name)
        if z.size <= 100 and not boolean:
            finite = z[np.isfinite(z)]
            mid = (finite.min() + finite.max()) / 2 if finite.size else 0.0
            d = min(column_digits(list(finite)), 6)
            for i in range(len(lx)):
                for j in range(len(ly)):
                    if math.isfinite(z[i, j]):
                        ax.text(i, j, fmt(float(z[i, j]), d), ha="center", va="center",
                                fontsize=8, color="white" if z[i, j] < mid else "black")
        w.lines += [f"### {name}", ""]
        w.figure(fig, "categories" if boolean else "heatmap", name,
                 f"{name} over {px} and {py}")
        w.lines += [f"`{name}` (rows: `{px}`, columns: `{py}`"
                    + ("; a share where the rows of a cell differ" if boolean else "")
                    + "):", ""]
        cell = bool_cell if boolean else float
        w.lines += table([px, *ly], [[v, *(cell(c) for c in z[i])]
                                     for i, v in enumerate(lx)])


#: The colours of a boolean metric's cells: false, some rows true, true.
_CATEGORY_COLOURS = ("#d95f02", "#bdbdbd", "#1b9e77")


def _categories(fig: Any, ax: Any, z: np.ndarray) -> None:
    """A boolean metric's grid as three categories (false, mixed, true), with a legend."""
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    cat = np.full(z.shape, np.nan)
    cat[z == 0.0] = 0.0
    cat[(z > 0.0) & (z < 1.0)] = 1.0
    cat[z == 1.0] = 2.0
    cmap = ListedColormap(list(_CATEGORY_COLOURS))
    ax.imshow(np.ma.masked_invalid(cat.T), origin="lower", aspect="auto", cmap=cmap,
              norm=BoundaryNorm([-0.5, 0.5, 1.5, 2.5], 3), interpolation="nearest")
    labels = ("false", "some rows true", "true")
    present = [k for k in range(3) if np.any(cat == k)]
    ax.legend(handles=[Patch(color=_CATEGORY_COLOURS[k], label=labels[k]) for k in present],
              fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    if z.size <= 100:
        for (i, j), v in np.ndenumerate(z):
            if 0.0 < v < 1.0:
                ax.text(i, j, f"{v:.0%}", ha="center", va="center", fontsize=8)


def lines(w: Writer, ok: list[dict[str, Any]], metrics: dict[str, np.ndarray],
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
                if name in w.booleans:  # a category: markers on false / true
                    ax.plot(xpos, means[name], "o", ms=7)
                    ax.set_yticks([0.0, 1.0], ["false", "true"])
                    ax.set_ylim(-0.15, 1.15)
                else:
                    ax.plot(xpos, means[name], "o-")
                ax.set_xlabel(p)
                ax.set_title(name, fontsize=10)
                if log:
                    ax.set_xscale("log")
                if not all(is_number(v) for v in lv):
                    ax.set_xticks(xpos, fmt_all(lv))
            for k in range(len(items), nrows * ncols):
                axes[k // ncols, k % ncols].set_visible(False)
            w.figure(fig, "lines", p, f"metrics against {p}")
        counts = [sum(_key(r.get(p)) == _key(v) for r in ok) for v in lv]
        w.lines += table([p, "rows", *metrics],
                          [[v, counts[i], *((bool_cell if m in w.booleans else float)(
                              means[m][i]) for m in metrics)] for i, v in enumerate(lv)])


def scatter(w: Writer, ok: list[dict[str, Any]], metrics: dict[str, np.ndarray]) -> None:
    params = w.res.sampled
    w.lines += ["## Against the sampled parameters", ""]
    sample = w.res.definition.get("sample") or {}
    logs = set(sample.get("log") or ())
    for name, x in list(metrics.items())[:_MAX_FIGURE_METRICS]:
        fig, axes = _new_figure(4.2, 3.2, len(params), 1)
        for k, p in enumerate(params):
            ax = axes[0, k]
            ax.plot([num(r.get(p)) for r in ok], x, "o", ms=4, alpha=0.7)
            ax.set_xlabel(p)
            ax.set_ylabel(name)
            if p in logs:
                ax.set_xscale("log")
        w.figure(fig, "scatter", name, f"{name} against the sampled parameters")


def estimates(w: Writer, ok: list[dict[str, Any]], metrics: dict[str, np.ndarray]) -> None:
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
    w.lines += table(["parameter", "truth", "n", "mean", "bias", "std", "RMSE", "median"],
                      body)


def estimates_by_group(w: Writer, ok: list[dict[str, Any]],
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
        w.lines += table([*label_keys, "parameter", "truth", "n", "mean", "bias", "std",
                           "RMSE", "median"], body)


def _groups(ok: list[dict[str, Any]], params: Sequence[str]) -> list[tuple[Any, list[int]]]:
    out: dict[str, tuple[Any, list[int]]] = {}
    for i, r in enumerate(ok):
        label = tuple(r.get(p) for p in params)
        out.setdefault(_key(label), (label, []))[1].append(i)
    return list(out.values())


def coverage_section(w: Writer, ok: list[dict[str, Any]],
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
        level = interval_level(f)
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
        w.lines += table([*shown, "parameter", "n", "missing", "covered", "coverage",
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


def pareto_section(w: Writer, ok: list[dict[str, Any]],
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
            digits = {p: column_digits([ok[i].get(p) for i in idx]) for p in params}
            for i in idx:
                label = ", ".join(fmt(ok[i].get(p), digits[p]) for p in params)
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
        w.lines += table([*allp, a, b], [[*(ok[i].get(p) for p in allp), x[i], y[i]]
                                          for i in idx])
    return out
