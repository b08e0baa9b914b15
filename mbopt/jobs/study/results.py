"""A study's results read back: the rows and the definition of ``mbopt study run``'s
folder, their recorded fields flattened into metrics and intervals, and the two
statistics the report draws from them (interval coverage, Pareto fronts).

A number or a boolean is a metric; a table of numbers (``estimates``) gives one metric
per key (``estimates.beta1``); a table of ``[lo, hi]`` pairs (``ci95``) is an interval
per key. :mod:`mbopt.jobs.study.report` writes the report from these.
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
from mbopt.jobs.study.manifest import read_manifest
from mbopt.jobs.study.table import MANIFEST, RESULTS, read_results

__all__ = ["StudyResults", "coverage", "flatten", "load_results", "pareto_front"]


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
    meta = read_manifest(manifest)  # its shape and types, or a message naming the fault
    if not isinstance(meta.get("definition"), dict):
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


def is_number(v: Any) -> bool:
    """Whether a parsed value is a number (a boolean is not).

    Parameters
    ----------
    v : object
        A value of the table.

    Returns
    -------
    bool
        True for an int or a float.
    """
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_pair(v: Any) -> bool:
    return isinstance(v, list) and len(v) == 2 and all(x is None or is_number(x) for x in v)


def _end(v: Any, i: int) -> float:
    return num(v[i]) if _is_pair(v) else math.nan


def num(v: Any) -> float:
    """A parsed value as a float: a number or a boolean, else NaN.

    Parameters
    ----------
    v : object
        A value of the table.

    Returns
    -------
    float
        The value, 1.0 or 0.0 for a boolean, NaN for anything else.
    """
    if isinstance(v, bool):
        return float(v)
    return float(v) if is_number(v) else math.nan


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
            metrics[f] = np.array([num(v) for v in values])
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
                metrics[f"{f}.{k}"] = np.array([num(x) for x in sub])
            elif sub_present and all(_is_pair(x) for x in sub_present):
                lo = np.array([_end(x, 0) for x in sub])
                hi = np.array([_end(x, 1) for x in sub])
                intervals.setdefault(f, {})[k] = (lo, hi)
    return metrics, intervals


def interval_level(field: str) -> float:
    """The nominal level of an interval field named by its percentage (``ci95``: 0.95).

    Parameters
    ----------
    field : str
        The recorded field.

    Returns
    -------
    float
        Its two digits over 100, else 0.95.
    """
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
