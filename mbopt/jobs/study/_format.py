"""Numbers and tables of a study's report (internal): each column printed with the
significant digits that tell its rows apart, booleans as ``true`` / ``false``."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["MAX_DIGITS", "MIN_DIGITS", "bool_cell", "boolean_metrics", "column_digits",
           "fmt", "fmt_all", "table"]

#: Fewest and most significant digits a report prints (:func:`column_digits`).
MIN_DIGITS, MAX_DIGITS = 4, 12


def fmt(v: Any, digits: int = MIN_DIGITS) -> str:
    """A value for the report: a float with ``digits`` significant digits."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "" if math.isnan(v) else str(v)
        return f"{v:.{digits}g}"
    if isinstance(v, (np.bool_, np.floating, np.integer)):
        return fmt(v.item(), digits)
    text = v if isinstance(v, str) else json.dumps(v, sort_keys=True)
    return text.replace("|", "\\|").replace("\n", " ")


def _floats(values: Sequence[Any]) -> list[float]:
    return [float(v) for v in values
            if isinstance(v, (float, np.floating)) and math.isfinite(float(v))]


def column_digits(values: Sequence[Any]) -> int:
    """The fewest significant digits, from 4 to 12, at which the distinct floats of a
    column print distinctly (so that a table tells its rows apart).

    Parameters
    ----------
    values : sequence
        A column's values (only finite floats count).

    Returns
    -------
    int
        The digits.
    """
    xs = set(_floats(values))
    for d in range(MIN_DIGITS, MAX_DIGITS + 1):
        if len({f"{x:.{d}g}" for x in xs}) == len(xs):
            return d
    return MAX_DIGITS


def fmt_all(values: Sequence[Any]) -> list[str]:
    """Values of one axis or list, printed with the digits that tell them apart."""
    d = column_digits(values)
    return [fmt(v, d) for v in values]


def table(header: Sequence[str], rows: Sequence[Sequence[Any]], *,
          by_row: bool = False) -> list[str]:
    """A Markdown table; each column's floats (each row's, with ``by_row``: the
    statistics of one metric) with the digits that tell them apart."""
    out = ["| " + " | ".join(fmt(h) for h in header) + " |",
           "|" + "|".join("---" for _ in header) + "|"]
    if by_row:
        out += ["| " + " | ".join(fmt(c, d) for c in r) + " |"
                for r, d in ((r, column_digits(r)) for r in rows)]
        return [*out, ""]
    digits = [column_digits([r[j] for r in rows if j < len(r)]) for j in range(len(header))]
    out += ["| " + " | ".join(fmt(c, digits[j] if j < len(digits) else MIN_DIGITS)
                              for j, c in enumerate(r)) + " |" for r in rows]
    return [*out, ""]


def boolean_metrics(rows: Sequence[dict[str, Any]], metrics: dict[str, np.ndarray]
                    ) -> set[str]:
    """The metrics whose recorded values are booleans (drawn as categories)."""
    out = set()
    for name in metrics:
        field, _, key = name.partition(".")
        vals = [r.get(name) if name in r else
                (r.get(field) or {}).get(key) if isinstance(r.get(field), dict) else None
                for r in rows]
        present = [v for v in vals if v is not None]
        if present and all(isinstance(v, bool) for v in present):
            out.add(name)
    return out


def bool_cell(v: float) -> Any:
    """A cell of a boolean metric: ``true``, ``false``, or the share of true rows."""
    if not math.isfinite(v):
        return None
    return True if v == 1.0 else False if v == 0.0 else v
