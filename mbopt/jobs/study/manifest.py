"""``study.json`` read back: the shape and the types of a study folder's manifest.

``mbopt study run`` writes ``DIR/study.json`` (the definition hash, the table's
columns, the study's name, job, definition and ``[report]``); resuming a run and
``mbopt study report`` read it back. A file of another shape (a foreign file, a hand
edit) is refused with a :class:`~mbopt.errors.ConfigError` naming the file and what
is wrong, never used as if it were one.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from mbopt.errors import ConfigError

__all__ = ["check_manifest", "read_manifest"]


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _strs(v: Any) -> bool:
    return isinstance(v, list) and all(isinstance(x, str) for x in v)


def _problems(meta: Any) -> list[str]:
    """What is wrong with a manifest, one phrase per fault (empty: none)."""
    if not isinstance(meta, dict):
        return [f"it holds a JSON {type(meta).__name__}, expected an object"]
    out = []
    if not isinstance(meta.get("definition_hash"), str):
        out.append(f"definition_hash must be a string, got {meta.get('definition_hash')!r}")
    cols = meta.get("columns")
    if not _strs(cols) or not cols or cols[0] != "point" or "status" not in cols:
        out.append(f"columns must be a list of column names starting with 'point' and "
                   f"holding 'status', got {cols!r}")
    for k in ("name", "job"):
        if k in meta and not isinstance(meta[k], str):
            out.append(f"{k} must be a string, got {meta[k]!r}")
    if "report" in meta:
        rep = meta["report"]
        pairs = rep.get("pareto", []) if isinstance(rep, dict) else None
        if not isinstance(pairs, list) or not all(
                _strs(q) and len(q) == 2 for q in pairs):
            out.append(f"report must be an object whose pareto is a list of pairs of "
                       f"metric names, got {rep!r}")
    if "definition" in meta:
        out += _definition(meta["definition"])
    return out


def _definition(d: Any) -> list[str]:
    if not isinstance(d, dict):
        return [f"definition must be an object, got {d!r}"]
    out = []

    def bad(key: str, expected: str) -> None:
        out.append(f"definition.{key} must be {expected}, got {d[key]!r}")

    if "job" in d and not isinstance(d["job"], str):
        bad("job", "a string")
    if "record" in d and not _strs(d["record"]):
        bad("record", "a list of field names")
    if "vary" in d and not (isinstance(d["vary"], dict) and all(
            isinstance(v, list) and v for v in d["vary"].values())):
        bad("vary", "an object of non-empty lists")
    if "cases" in d:
        cases = d["cases"]
        if not (isinstance(cases, list) and cases and all(isinstance(c, dict)
                                                         for c in cases)
                and all(list(c) == list(cases[0]) for c in cases)):
            bad("cases", "a non-empty list of objects with the same keys")
    if d.get("sample") is not None:
        s = d["sample"]
        ranges = s.get("ranges") if isinstance(s, dict) else None
        if not (isinstance(s, dict) and isinstance(ranges, dict)
                and all(isinstance(r, list) and len(r) == 2 and all(map(_is_num, r))
                        for r in ranges.values())
                and all(_is_int(s.get(k, 0)) for k in ("n", "seed"))
                and isinstance(s.get("kind", ""), str) and _strs(list(s.get("log", [])))):
            bad("sample", "null or an object with kind, n, seed, ranges ({key: [lo, hi]}) "
                          "and log")
    if d.get("replicates") is not None:
        r = d["replicates"]
        if not (isinstance(r, dict) and _is_int(r.get("n")) and _is_int(r.get("seed", 0))):
            bad("replicates", "null or an object with integers n and seed")
    if d.get("simulate") is not None:
        s = d["simulate"]
        if not isinstance(s, dict) or not all(
                _is_num(s[k]) for k in ("beta1", "beta2", "beta_mu") if k in s):
            bad("simulate", "null or an object of the simulated data's settings")
    for k, what in (("options", "an object"), ("problem", "an object")):
        if k in d and not isinstance(d[k], dict):
            bad(k, what)
    if d.get("data") is not None and not isinstance(d["data"], str):
        bad("data", "null or a string")
    return out


def check_manifest(meta: Any, path: str | Path) -> dict[str, Any]:
    """Check the shape and the types of a parsed ``study.json``.

    Parameters
    ----------
    meta : object
        The parsed JSON.
    path : str or Path
        The file, for the message.

    Returns
    -------
    dict
        ``meta``, checked.

    Raises
    ------
    ConfigError
        Naming the file and what is wrong with it.

    Examples
    --------
    >>> check_manifest({"definition_hash": "h", "columns": ["point", "status"]}, "s.json")
    {'definition_hash': 'h', 'columns': ['point', 'status']}
    >>> check_manifest([1], "s.json")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    mbopt.errors.ConfigError: 's.json' is not a study's manifest: it holds a JSON list, ...
    """
    faults = _problems(meta)
    if faults:
        raise ConfigError(f"{str(path)!r} is not a study's manifest: {'; '.join(faults)}")
    out: dict[str, Any] = meta
    return out


def read_manifest(path: str | Path) -> dict[str, Any]:
    """Read and check a ``study.json``.

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    dict
        The manifest.

    Raises
    ------
    ConfigError
        If it cannot be read, is not JSON, or is not a manifest's shape.
    """
    p = Path(path)
    try:
        meta = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ConfigError(f"{str(p)!r} is not readable JSON: {exc}") from None
    return check_manifest(meta, p)
