"""Trajectory tables of a job's result: named columns written to Parquet or CSV.

A result's :meth:`tables` returns ``{table name: {column name: 1-D array}}``, one
table per concept in long (tidy) layout: one row per observation (a time, or a time
and a sensor or a mode), one named column per variable. :func:`write_tables` writes
each table to ``DIR/<name>.parquet`` (or ``.csv``) and the result's JSON to
``DIR/result.json``; every file goes to a temporary name in ``DIR`` and is renamed into
place (:mod:`mbopt.io.atomic`), so a reader never sees half a file.

Examples
--------
>>> import tempfile, numpy as np
>>> from mbopt.io.tables import read_csv, write_table
>>> p = write_table(tempfile.mkdtemp() + "/e.csv", {"t": np.array([0.0, 0.1]),
...                                                   "e": np.array([1.0, np.nan])},
...                 fmt="csv")
>>> read_csv(p)["e"]
array([ 1., nan])
"""

from __future__ import annotations

import csv
import io
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt.errors import ConfigError
from mbopt.io.atomic import atomic_open, atomic_write_text

__all__ = ["FORMATS", "check_columns", "check_directory", "read_csv", "records_table",
           "write_table", "write_tables"]

#: The table formats: Parquet (the default, typed and compressed) and CSV.
FORMATS = ("parquet", "csv")

#: The JSON copy of the result beside the tables.
RESULT_JSON = "result.json"

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def check_columns(name: str, columns: Mapping[str, ArrayLike]) -> dict[str, NDArray[Any]]:
    """Validate one table: named 1-D columns of equal length, numbers finite or NaN.

    Parameters
    ----------
    name : str
        The table's name (letters, digits, underscores).
    columns : mapping
        ``column name -> values``; numbers, booleans or strings.

    Returns
    -------
    dict
        The columns as new 1-D arrays (the caller's are not touched).

    Raises
    ------
    ConfigError
        For a bad name, no column, a column not 1-D, unequal lengths, an infinite
        number or a type other than number, boolean or string.
    """
    if not _NAME.match(name):
        raise ConfigError(f"table name must be letters, digits and underscores, got {name!r}")
    if not columns:
        raise ConfigError(f"table {name!r} has no column")
    out: dict[str, NDArray[Any]] = {}
    length: int | None = None
    for col, values in columns.items():
        if not _NAME.match(col):
            raise ConfigError(f"column name of table {name!r} must be letters, digits and "
                              f"underscores, got {col!r}")
        arr = np.array(values)
        if arr.ndim != 1:
            raise ConfigError(f"column {name}.{col} must be 1-D, got shape {arr.shape}")
        if arr.dtype.kind == "c":
            raise ConfigError(f"column {name}.{col} is complex; split it into real and "
                              "imaginary columns")
        if arr.dtype.kind == "O":
            arr = arr.astype(str) if all(isinstance(v, str) for v in arr) else \
                arr.astype(float)
        if arr.dtype.kind not in "fiubU":
            raise ConfigError(f"column {name}.{col} must hold numbers, booleans or strings, "
                              f"got dtype {arr.dtype}")
        if arr.dtype.kind == "f" and np.isinf(arr).any():
            raise ConfigError(f"column {name}.{col} must be finite or NaN, got an infinity")
        if length is not None and arr.shape[0] != length:
            first = next(iter(out))
            raise ConfigError(f"columns of table {name!r} must have equal lengths: "
                              f"{first} has {length}, {col} has {arr.shape[0]}")
        length = arr.shape[0]
        out[col] = arr
    return out


def _flat(prefix: str, value: Any, into: dict[str, Any]) -> None:
    if isinstance(value, Mapping):
        for k, v in value.items():
            _flat(str(k), v, into)  # nested keys by their own name (design.alpha3 -> alpha3)
    elif isinstance(value, (list, tuple, np.ndarray)):
        arr = np.asarray(value, dtype=object).ravel()
        if all(isinstance(v, (int, float, np.number)) and not isinstance(v, bool)
               for v in arr):
            for i, v in enumerate(arr, start=1):
                into[f"{prefix}{i}"] = float(v)
    elif value is None or isinstance(value, (bool, int, float, str, np.number)):
        into[prefix] = value


def records_table(records: Any) -> dict[str, NDArray[Any]]:
    """One table from a list of JSON-like records (a Pareto front, a scan).

    Scalars become columns; a nested table's entries become columns by their own
    names (``{"design": {"alpha3": ..}}`` -> ``alpha3``); a list of numbers becomes
    numbered columns (``L = [4, 10, 20]`` -> ``L1, L2, L3``); other lists are dropped.
    A number missing from a record, or ``None``, is NaN.

    Parameters
    ----------
    records : list of dict
        The records.

    Returns
    -------
    dict
        ``column name -> values``, one row per record (empty for no record).

    Examples
    --------
    >>> records_table([{"design": {"alpha3": 1.0}, "cost": 2.0}, {"cost": None}])
    {'alpha3': array([ 1., nan]), 'cost': array([ 2., nan])}
    """
    flat = []
    for r in records or []:
        row: dict[str, Any] = {}
        _flat("value", r, row)
        flat.append(row)
    names: dict[str, None] = {}
    for row in flat:
        names.update(dict.fromkeys(row))
    out: dict[str, NDArray[Any]] = {}
    for name in names:
        vals = [row.get(name) for row in flat]
        if any(isinstance(v, str) for v in vals):
            out[name] = np.array(["" if v is None else str(v) for v in vals], dtype=str)
        else:
            out[name] = np.array([np.nan if v is None else float(v) for v in vals])
    return out


def _cell(v: Any) -> Any:
    if isinstance(v, (bool, np.bool_)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return repr(float(v))  # shortest text that reads back to the same double
    if isinstance(v, np.integer):
        return int(v)
    return str(v)


def write_table(path: str | Path, columns: Mapping[str, ArrayLike], *,
                fmt: str = "parquet") -> Path:
    """Write one table atomically.

    Parameters
    ----------
    path : str or Path
        Destination file.
    columns : mapping
        ``column name -> 1-D values`` (see :func:`check_columns`).
    fmt : {"parquet", "csv"}
        Parquet, or CSV with a header row, numbers at full precision (``nan`` for
        NaN, booleans as 0 and 1).

    Returns
    -------
    Path
        The destination.

    Raises
    ------
    ConfigError
        For an unknown format or an invalid table.
    """
    if fmt not in FORMATS:
        raise ConfigError(f"format must be one of {FORMATS}, got {fmt!r}")
    dest = Path(path)
    cols = check_columns(dest.stem, columns)
    if fmt == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.table({k: pa.array(v) for k, v in cols.items()})
        with atomic_open(dest, "wb") as fh:
            pq.write_table(table, fh)
        return dest
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(list(cols))
    for row in zip(*cols.values(), strict=True):
        writer.writerow([_cell(v) for v in row])
    return atomic_write_text(dest, buf.getvalue(), newline="")


def read_csv(path: str | Path) -> dict[str, NDArray[Any]]:
    """Read a table written by :func:`write_table` as CSV.

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    dict
        ``column name -> array`` (numbers as float, other columns as strings).
    """
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    out: dict[str, NDArray[Any]] = {}
    for j, col in enumerate(header):
        cells = [r[j] for r in body]
        try:
            out[col] = np.array([float(c) for c in cells])
        except ValueError:
            out[col] = np.array(cells, dtype=str)
    return out


def check_directory(path: str | Path, *, option: str = "--out") -> Path:
    """Validate an output folder before any computation.

    Parameters
    ----------
    path : str or Path
        The folder (created when written; may exist).
    option : str
        The option that named it, for the message.

    Returns
    -------
    Path
        The folder.

    Raises
    ------
    ConfigError
        If the path is a file, or its nearest existing folder is not writable.
    """
    dest = Path(path)
    probe = dest
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        what = "is a file" if probe == dest else f"is inside {str(probe)!r}, a file"
        raise ConfigError(f"{option} {str(dest)!r} {what}; expected a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(f"{option} {str(dest)!r}: folder {str(probe)!r} is not writable")
    return dest


def write_tables(result: Any, directory: str | Path, *, fmt: str = "parquet",
                 document: Mapping[str, Any] | None = None) -> list[Path]:
    """Write a result's trajectory tables and its JSON into a folder.

    Parameters
    ----------
    result : object
        A job's result with ``tables()`` and ``to_dict()``.
    directory : str or Path
        The folder (created if missing; files of the same names are replaced).
    fmt : {"parquet", "csv"}
        Format of the tables.
    document : mapping, optional
        The JSON object to write as ``result.json`` (the CLI passes its ``--json``
        object); default: ``result.to_dict()``.

    Returns
    -------
    list of Path
        The files written, ``result.json`` last.

    Raises
    ------
    ConfigError
        For a folder that is a file, an unknown format or an invalid table.
    """
    from mbopt.jobs.report import to_json

    if fmt not in FORMATS:
        raise ConfigError(f"format must be one of {FORMATS}, got {fmt!r}")
    folder = check_directory(directory, option="directory")
    tables = result.tables()
    checked = {name: check_columns(name, cols) for name, cols in tables.items()}
    folder.mkdir(parents=True, exist_ok=True)
    written = [write_table(folder / f"{name}.{fmt}", cols, fmt=fmt)
               for name, cols in checked.items()]
    doc = dict(result.to_dict() if document is None else document)
    written.append(atomic_write_text(folder / RESULT_JSON, to_json(doc) + "\n"))
    return written
