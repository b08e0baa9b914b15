"""Measurement files as acquisition systems write them: separators, comments, layouts.

A data file is UTF-8 text (a byte-order mark is dropped).  Lines that start with
``#`` (after blanks) and blank lines are skipped; the first other line is the header.
The separator is the one of ``,``, ``;`` or a tab that the header uses (numbers always
with a decimal point).  Two layouts:

* **long**: columns ``t, x, w[, psi]``, one row per sample and sensor (what
  ``mbopt simulate-sensor`` writes);
* **wide**: a time column (``t``, or ``[data] time``) and one column per sensor and
  quantity, named ``w@X`` or ``psi@X`` (``X`` the position), or any name mapped to such
  a label in the experiment file (``[data] columns = { laser1 = "w@0.05" }``); an empty
  cell is a sample that sensor did not take.

Either layout may carry load columns (``[input] column``) and columns to ignore
(``[data] ignore``).  ``[data] layout = "auto"`` (the default) tells the layouts apart
by the header: ``x`` means long, ``w@``/``psi@`` or mapped columns mean wide; a
header with both is refused, naming the line.
"""

from __future__ import annotations

import csv
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from mbopt._validate import choice, real
from mbopt.errors import ConfigError

__all__ = ["DataLayout", "Table", "parse_sensor_label", "parse_table", "split_layout"]

_LABEL = re.compile(r"^(w|psi)\s*@\s*([-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?)$")
_SEPARATORS = {",": "','", ";": "';'", "\t": "a tab"}


def parse_sensor_label(label: str) -> tuple[str, float] | None:
    """``"w@0.5"`` -> ``("w", 0.5)``; ``None`` if the text is not such a label.

    Parameters
    ----------
    label : str
        A column label.

    Returns
    -------
    tuple or None
        Quantity (``"w"`` or ``"psi"``) and position.
    """
    m = _LABEL.match(label.strip())
    if m is None:
        return None
    return m.group(1), float(m.group(2))


@dataclass(frozen=True)
class DataLayout:
    """How to read a data file (the ``[data]`` table of an experiment file).

    Parameters
    ----------
    layout : str
        ``"auto"``, ``"long"`` or ``"wide"``.
    time : str
        Name of the time column of the wide layout.
    columns : dict
        Column name -> sensor label ``"w@X"`` / ``"psi@X"`` (wide layout).
    ignore : tuple of str
        Columns to skip.
    units : str
        ``"model"`` (nondimensional) or ``"SI"`` (s, m, rad, N; needs ``[physical]``).
    time_origin : float
        Subtracted from every time stamp (in the file's unit) before use.
    """

    layout: str = "auto"
    time: str = "t"
    columns: dict[str, str] = field(default_factory=dict)
    ignore: tuple[str, ...] = ()
    units: str = "model"
    time_origin: float = 0.0

    def __post_init__(self) -> None:
        choice("data.layout", self.layout, ("auto", "long", "wide"))
        choice("data.units", self.units, ("model", "SI"))
        real("data.time_origin", self.time_origin)
        if not isinstance(self.time, str) or not self.time.strip():
            raise ConfigError(f"data.time must be a column name, got {self.time!r}")
        for name, label in self.columns.items():
            if not isinstance(label, str) or parse_sensor_label(label) is None:
                raise ConfigError(f"data.columns.{name} must be a sensor label like "
                                  f"'w@0.5' or 'psi@0.5', got {label!r}")
        object.__setattr__(self, "ignore", tuple(self.ignore))


@dataclass(frozen=True)
class Table:
    """A parsed data file: header, columns of numbers (NaN: empty cell), line numbers.

    Parameters
    ----------
    name : str
        File name, for messages.
    header : list of str
        Column names.
    header_line : int
        Line number of the header in the file.
    columns : dict
        Name -> values.
    lines : ndarray of int
        File line of each data row.
    separator : str
        The separator found.
    empty : dict
        Name -> which cells were empty (a ``nan`` written out is not empty).
    """

    name: str
    header: list[str]
    header_line: int
    columns: dict[str, NDArray[np.float64]]
    lines: NDArray[np.int_]
    separator: str
    empty: dict[str, NDArray[np.bool_]] = field(default_factory=dict)


def _number(cell: str, *, name: str, lineno: int, col: str, sep: str,
            allow_empty: bool) -> float:
    c = cell.strip()
    if not c:
        if allow_empty:
            return float("nan")
        raise ConfigError(f"{name} line {lineno}: {col} = '' is not a number")
    try:
        return float(c)
    except ValueError:
        if "," in c and sep != ",":
            try:
                float(c.replace(",", "."))
            except ValueError:
                pass
            else:
                raise ConfigError(f"{name} line {lineno}: {col} = {c!r} has a decimal "
                                  "comma; expected a decimal point (1.5, not 1,5)") from None
        raise ConfigError(f"{name} line {lineno}: {col} = {c!r} is not a number") from None


def parse_table(text: str, name: str, *, empty_ok: Sequence[str] = (),
                check_header: Callable[[list[str], int], object] | None = None) -> Table:
    """Split a data file's text into named numeric columns.

    Parameters
    ----------
    text : str
        The file's text (byte-order mark already removed).
    name : str
        File name for messages.
    empty_ok : sequence of str
        Columns whose empty cells are missing samples (NaN) rather than errors;
        ``"*"`` for every column but ``t`` and ``x``.
    check_header : callable, optional
        Called with the header and its line before the rows are read (so that a file
        of the wrong kind is refused by its header, not by its first row).

    Returns
    -------
    Table
        The columns.

    Raises
    ------
    ConfigError
        For an empty file, a header with several separators, a row with another
        number of fields than the header, or a cell that is not a number (each with
        the line number and the expected and actual content).
    """
    lines = text.splitlines()
    body = [(i + 1, ln) for i, ln in enumerate(lines)
            if ln.strip() and not ln.lstrip().startswith("#")]
    if not body:
        raise ConfigError(f"data file {name!r} is empty (no header line)")
    hline, htext = body[0]
    found = [s for s in _SEPARATORS if s in htext]
    if len(found) > 1:
        raise ConfigError(f"{name} line {hline}: the header uses both "
                          f"{' and '.join(_SEPARATORS[s] for s in found)}; expected one "
                          f"separator, got {htext.strip()!r}")
    sep = found[0] if found else ","
    header = [h.strip() for h in next(csv.reader([htext], delimiter=sep))]
    if check_header is not None:
        check_header(header, hline)
    rows: list[list[float]] = []
    blank: list[list[bool]] = []
    linenos: list[int] = []
    star = "*" in empty_ok
    allow = [(star and h not in ("t", "x")) or h in empty_ok for h in header]
    for lineno, ln in body[1:]:
        row = next(csv.reader([ln], delimiter=sep))
        if len(row) != len(header):
            other = [s for s in _SEPARATORS if s != sep and s in ln]
            hint = (f"; the line uses {_SEPARATORS[other[0]]}, the header "
                    f"{_SEPARATORS[sep]}") if other and len(row) == 1 else ""
            raise ConfigError(f"{name} line {lineno}: {len(row)} fields, expected "
                              f"{len(header)} ({','.join(header)}){hint}")
        rows.append([_number(c, name=name, lineno=lineno, col=h, sep=sep, allow_empty=a)
                     for c, h, a in zip(row, header, allow, strict=True)])
        blank.append([not c.strip() for c in row])
        linenos.append(lineno)
    arr = np.array(rows, dtype=float).reshape(len(rows), len(header))
    emp = np.array(blank, dtype=bool).reshape(len(rows), len(header))
    cols = {h: arr[:, i].copy() for i, h in enumerate(header)}
    empty = {h: emp[:, i].copy() for i, h in enumerate(header)}
    return Table(name=name, header=header, header_line=hline, columns=cols,
                 lines=np.array(linenos, dtype=int), separator=sep, empty=empty)


def split_layout(header: Sequence[str], layout: DataLayout, *, load_columns: Sequence[str],
                 name: str, header_line: int = 1) -> tuple[str, dict[str, tuple[str, float]]]:
    """Decide the layout from the header and name every sensor column.

    Parameters
    ----------
    header : sequence of str
        The column names.
    layout : DataLayout
        The ``[data]`` settings.
    load_columns : sequence of str
        Columns that hold load series.
    name : str
        File name, for messages.
    header_line : int
        Line of the header, for messages.

    Returns
    -------
    layout, sensors : (str, dict)
        ``"long"`` or ``"wide"``; for the wide layout the sensor columns,
        name -> (quantity, position).

    Raises
    ------
    ConfigError
        If the header fits neither layout, mixes them, or repeats a column.
    """
    if len(set(header)) != len(header):
        rep = sorted({h for h in header if list(header).count(h) > 1})
        raise ConfigError(f"data file {name!r} has unknown or repeated column(s) {rep}; "
                          "every column name must be unique")
    extra = set(load_columns) | set(layout.ignore)
    wide: dict[str, tuple[str, float]] = {}
    for h in header:
        label = layout.columns.get(h, h)
        parsed = parse_sensor_label(label)
        if parsed is not None and h not in extra:
            wide[h] = parsed
    longish = "x" in header and layout.layout != "wide"
    kind = layout.layout
    if kind == "auto":
        if longish and wide:
            raise ConfigError(
                f"{name} line {header_line}: the header mixes the long layout (t,x,w,psi) "
                f"and the wide layout (sensor columns {sorted(wide)}); expected one of "
                "them (set [data] layout to choose)")
        kind = "wide" if wide else "long"
    if kind == "long":
        missing = [c for c in ("t", "x", "w") if c not in header]
        if missing:
            raise ConfigError(f"data file {name!r} lacks column(s) {missing}; header must be "
                              f"t,x,w[,psi] (long layout) or {layout.time},w@X,psi@X,... "
                              f"(wide layout), got {','.join(header)}")
        unknown = [c for c in header if c not in ("t", "x", "w", "psi") and c not in extra]
        if unknown:
            raise ConfigError(f"data file {name!r} has unknown or repeated column(s) "
                              f"{unknown}; expected t,x,w[,psi] (and load or ignored "
                              "columns named in the experiment file)")
        return "long", {}
    if layout.time not in header:
        raise ConfigError(f"data file {name!r} lacks the time column {layout.time!r} of the "
                          f"wide layout; got {','.join(header)}")
    if not wide:
        raise ConfigError(f"data file {name!r} has no sensor column (w@X or psi@X, or "
                          f"names in [data] columns); got {','.join(header)}")
    unknown = [h for h in header if h != layout.time and h not in wide and h not in extra]
    if unknown:
        raise ConfigError(f"data file {name!r} has unknown or repeated column(s) {unknown}; "
                          f"expected {layout.time}, sensor columns (w@X, psi@X or names in "
                          "[data] columns), load columns ([input] column) or [data] ignore")
    missing_map = [k for k in layout.columns if k not in header]
    if missing_map:
        raise ConfigError(f"data file {name!r} lacks column(s) {missing_map} named in "
                          f"[data] columns; got {','.join(header)}")
    return "wide", wide


def long_rows(table: Table, layout: str, sensors: Mapping[str, tuple[str, float]],
              time: str) -> dict[str, NDArray[np.float64]]:
    """The measurements as long-layout arrays ``t, x, w, psi`` (NaN: not measured).

    Parameters
    ----------
    table : Table
        The parsed file.
    layout : str
        ``"long"`` or ``"wide"``.
    sensors : mapping
        Wide layout's sensor columns.
    time : str
        The time column.

    Returns
    -------
    dict
        ``t, x, w, psi`` (``psi`` absent when no column holds it), ``w_empty``,
        ``psi_empty`` (cells not measured) and ``line`` (the file line of each row).
    """
    c, e = table.columns, table.empty
    if layout == "long":
        out = {"t": c["t"], "x": c["x"], "w": c["w"], "w_empty": e["w"],
               "line": table.lines.astype(float)}
        if "psi" in c:
            out["psi"], out["psi_empty"] = c["psi"], e["psi"]
        return out
    positions = sorted({p for _, p in sensors.values()})
    has_psi = any(q == "psi" for q, _ in sensors.values())
    by: dict[tuple[str, float], str] = {}
    for col, key in sensors.items():
        if key in by:
            raise ConfigError(f"data file {table.name!r}: columns {by[key]!r} and {col!r} "
                              f"both hold {key[0]}@{key[1]:g}")
        by[key] = col
    n = table.lines.size
    t = c[time]
    ts, xs, ws, ps, ls, we, pe = [], [], [], [], [], [], []
    for x in positions:
        w = c[by[("w", x)]] if ("w", x) in by else np.zeros(n)
        p = c[by[("psi", x)]] if ("psi", x) in by else np.zeros(n)
        w_e = e[by[("w", x)]] if ("w", x) in by else np.ones(n, dtype=bool)
        p_e = e[by[("psi", x)]] if ("psi", x) in by else np.ones(n, dtype=bool)
        keep = ~(w_e & p_e)
        ts.append(t[keep])
        xs.append(np.full(int(keep.sum()), x))
        ws.append(w[keep])
        ps.append(p[keep])
        we.append(w_e[keep])
        pe.append(p_e[keep])
        ls.append(table.lines[keep].astype(float))
    order = np.lexsort((np.concatenate(xs), np.concatenate(ts)))
    out = {"t": np.concatenate(ts)[order], "x": np.concatenate(xs)[order],
           "w": np.concatenate(ws)[order], "w_empty": np.concatenate(we)[order],
           "line": np.concatenate(ls)[order]}
    if has_psi:
        out["psi"] = np.concatenate(ps)[order]
        out["psi_empty"] = np.concatenate(pe)[order]
    return out


def load_series(table: Table, column: str, time_values: NDArray[np.float64],
                layout: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A load column as a series ``(t, v)`` (one value per distinct time).

    Parameters
    ----------
    table : Table
        The parsed file.
    column : str
        The load column.
    time_values : ndarray
        The time of each row (already shifted and scaled).
    layout : str
        ``"long"`` (the value repeats for every sensor at a time, and must agree) or
        ``"wide"``.

    Returns
    -------
    (ndarray, ndarray)
        Sorted distinct times and the values (empty cells skipped).
    """
    v = table.columns[column]
    keep = ~table.empty[column]
    t, v, lines = time_values[keep], v[keep], table.lines[keep]
    order = np.argsort(t, kind="stable")
    t, v, lines = t[order], v[order], lines[order]
    ut, first = np.unique(t, return_index=True)
    uv = v[first]
    back = np.searchsorted(ut, t)
    bad = np.abs(v - uv[back]) > 1e-12 * max(1.0, float(np.abs(v).max(initial=0.0)))
    if np.any(bad):
        i = int(np.argmax(bad))
        raise ConfigError(f"{table.name} line {int(lines[i])}: load column {column!r} = "
                          f"{v[i]:g}, but another row at the same time has {uv[back[i]]:g}; "
                          "expected one load value per time")
    if ut.size == 0:
        raise ConfigError(f"{table.name}: load column {column!r} has no values")
    return ut, uv
