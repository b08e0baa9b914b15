"""The results table of a study: one CSV file, one row per point, appended as points finish.

``DIR/results.csv`` has a header, then one physical line per finished point. Only the
process that runs the study writes it (workers return rows, they never write), each
row in one ``write`` followed by ``fsync``, so a kill leaves at worst a torn last line.
Opening the table reads it back: a line without its newline, with the wrong number
of fields, or repeating a point already read is dropped and the file is rewritten
atomically (:mod:`mbopt.io.atomic`) with the good rows only, so the next row never
lands on a fragment. ``DIR/study.json`` (written atomically) holds the study's
definition hash and the columns: a table written for another definition is refused.
One run at a time holds ``DIR/results.csv.lock``.

CSV rather than Parquet: an append of one line is the unit of durability, readable
with any tool while the study runs, and it needs no dependency; a Parquet table
would need part files and a compaction step to get the same guarantees.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mbopt.errors import ConfigError
from mbopt.io.atomic import atomic_write_text
from mbopt.io.lock import FileLock
from mbopt.jobs.study.manifest import read_manifest

__all__ = ["META_COLUMNS", "ResultsTable", "read_results"]

log = logging.getLogger(__name__)

#: Columns after the varied parameters and the recorded metrics.
META_COLUMNS = ("status", "error", "wall_s", "seed", "replicate", "mbopt_version",
                "casadi_version", "problem_hash")
RESULTS = "results.csv"
MANIFEST = "study.json"


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return " ".join(value.split())  # one physical line per row
    if hasattr(value, "tolist"):
        value = value.tolist()
    return json.dumps(value, sort_keys=True, allow_nan=False, default=str)


def _parse(text: str) -> Any:
    if text == "":
        return None
    try:
        return json.loads(text)
    except ValueError:
        return text


def _encode(row: Sequence[str]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(row)
    return buf.getvalue()


class ResultsTable:
    """The append-only results table of a study in a folder.

    Parameters
    ----------
    folder : str or Path
        The output folder (created if missing).
    columns : sequence of str
        ``point``, the varied parameters, the metrics, then :data:`META_COLUMNS`.
    definition_hash : str
        Hash of the study's definition.
    restart : bool
        Discard rows written for another definition instead of refusing.
    meta : dict, optional
        More fields for ``study.json`` (name, job, the definition itself).

    Raises
    ------
    ConfigError
        If the folder holds results of another definition (and not ``restart``), or
        another run holds the lock.
    """

    def __init__(self, folder: str | Path, columns: Sequence[str], definition_hash: str, *,
                 restart: bool = False, meta: dict[str, Any] | None = None) -> None:
        self.folder = Path(folder)
        self.columns = tuple(columns)
        self.path = self.folder / RESULTS
        self.recovered = 0
        if self.folder.exists() and not self.folder.is_dir():
            raise ConfigError(f"--out {str(self.folder)!r} is a file, expected a folder")
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"cannot create {str(self.folder)!r}: "
                              f"{exc.strerror or exc}") from None
        self._lock: FileLock | None = FileLock(
            self.folder / (RESULTS + ".lock"),
            in_use=f"{str(self.folder)!r} is in use by another study run; wait for it or "
                   "choose another --out")
        manifest = self.folder / MANIFEST
        old: dict[str, Any] | None = None
        if manifest.exists():
            try:
                old = read_manifest(manifest)
            except ConfigError as exc:  # a foreign or damaged file: never read as ours
                if not restart:
                    self.close()
                    raise ConfigError(f"{exc}; rerun with --restart to discard the folder's "
                                      "results, or choose another --out") from None
                old = {}
        fresh = not self.path.exists()
        if not fresh and (old is None or old.get("definition_hash") != definition_hash or
                          tuple(old.get("columns", ())) != self.columns):
            if not restart:
                self.close()
                was = "unknown" if old is None else old.get("definition_hash")
                raise ConfigError(
                    f"{str(self.folder)!r} holds results of another definition of this study "
                    f"(definition {was}, now {definition_hash}); rerun with --restart to "
                    "discard them, or choose another --out")
            fresh = True
        # the manifest first: a table without one is never taken for this study's
        atomic_write_text(manifest, json.dumps(
            {"definition_hash": definition_hash, "columns": list(self.columns),
             **(meta or {})}, indent=1, sort_keys=True, default=str) + "\n")
        if fresh:
            atomic_write_text(self.path, _encode(self.columns))
        self.rows: dict[str, dict[str, Any]] = {}
        self._load()

    def _load(self) -> None:
        raw = self.path.read_bytes()
        lines = raw.decode("utf-8", "replace").splitlines(keepends=True)
        good = [lines[0]] if lines else [_encode(self.columns)]
        bad = 0 if lines and lines[0].rstrip("\n") == _encode(self.columns).rstrip("\n") \
            else 1
        if bad:
            raise ConfigError(f"{str(self.path)!r} does not start with the study's header; "
                              "rerun with --restart or choose another --out")
        for i, line in enumerate(lines[1:], start=2):
            fields = next(csv.reader([line.rstrip("\n")]), []) if line.endswith("\n") \
                else []
            if len(fields) != len(self.columns) or not fields[0] or fields[0] in self.rows:
                log.warning("%s: dropping unreadable or torn line %d", self.path, i)
                bad += 1
                continue
            self.rows[fields[0]] = {c: (f if c in ("point", "status", "error") else _parse(f))
                                    for c, f in zip(self.columns, fields, strict=True)}
            good.append(line)
        if bad:
            atomic_write_text(self.path, "".join(good))
            self.recovered = bad

    def done(self, key: str) -> bool:
        """Whether point ``key`` has a row.

        Parameters
        ----------
        key : str
            The point's key.

        Returns
        -------
        bool
            True if it was recorded.
        """
        return key in self.rows

    def append(self, row: dict[str, Any]) -> None:
        """Append one row and sync it to disk.

        Parameters
        ----------
        row : dict
            Column -> value (missing columns are empty).
        """
        line = _encode([_cell(row.get(c)) for c in self.columns])
        with self.path.open("ab") as fh:
            fh.write(line.encode("utf-8"))
            fh.flush()
            os.fsync(fh.fileno())
        fields = next(csv.reader([line.rstrip("\n")]))
        self.rows[fields[0]] = {c: (f if c in ("point", "status", "error") else _parse(f))
                                for c, f in zip(self.columns, fields, strict=True)}

    def close(self) -> None:
        """Release the lock."""
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def __enter__(self) -> ResultsTable:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_results(folder: str | Path) -> list[dict[str, Any]]:
    """The rows of a study's results table, values parsed back.

    Parameters
    ----------
    folder : str or Path
        The study's output folder (or its ``results.csv``).

    Returns
    -------
    list of dict
        One dict per complete row, in file order; numbers and booleans parsed, an
        empty cell as ``None``.
    """
    p = Path(folder)
    if p.is_dir():
        p = p / RESULTS
    text = p.read_text(encoding="utf-8")
    lines = text.splitlines(keepends=True)
    if not lines:
        return []
    header = next(csv.reader([lines[0].rstrip("\n")]))
    out = []
    for line in lines[1:]:
        if not line.endswith("\n"):
            continue
        fields = next(csv.reader([line.rstrip("\n")]), [])
        if len(fields) != len(header):
            continue
        out.append({c: (f if c in ("point", "status", "error") else _parse(f))
                    for c, f in zip(header, fields, strict=True)})
    return out
