"""The points of a study: the grid of ``[vary]``, the ``[[case]]`` list, the ``[sample]``
points and the replicates, each a :class:`Point` with a stable key."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mbopt.errors import ConfigError
from mbopt.io.schema import Key

__all__ = ["CASE", "MAX_POINTS", "Point", "cases_table", "digest", "expand_points"]

#: Most points a study may have.
MAX_POINTS = 1_000_000
#: The column of a named case.
CASE = "case"


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False,
                      default=list)


def digest(obj: Any, n: int = 16) -> str:
    """A short SHA-256 of a JSON-ready object (its canonical JSON).

    Parameters
    ----------
    obj : object
        Dicts, lists, numbers, strings.
    n : int
        Number of hex digits.

    Returns
    -------
    str
        The hex digest, cut to ``n`` digits.

    Examples
    --------
    >>> digest({"b": 2, "a": 1}) == digest({"a": 1, "b": 2})
    True
    """
    return hashlib.sha256(_canonical(obj).encode()).hexdigest()[:n]


@dataclass(frozen=True)
class Point:
    """One point of a study.

    Parameters
    ----------
    key : str
        Stable identifier (a hash of the overrides and the replicate).
    overrides : dict
        ``"table.key" -> value`` applied to the problem (``simulate.<key>``: to the
        simulated data of replicates; ``case``: the case's name).
    seed : int or None
        The data seed (replicates) or the sampling seed (``[sample]``).
    replicate : int or None
        Replicate number.
    """

    key: str
    overrides: dict[str, Any]
    seed: int | None = None
    replicate: int | None = None


def _sample_points(sample: dict[str, Any]) -> list[dict[str, float]]:
    names = list(sample["ranges"])
    n, d = sample["n"], len(names)
    rng = np.random.default_rng(sample["seed"])
    if sample["kind"] == "random":
        u = rng.random((n, d))
    else:  # Latin hypercube: one sample in each of n strata per dimension
        u = np.empty((n, d))
        for j in range(d):
            u[:, j] = (rng.permutation(n) + rng.random(n)) / n
    out = []
    for row in u:
        pt = {}
        for j, name in enumerate(names):
            lo, hi = sample["ranges"][name]
            if name in sample["log"]:
                pt[name] = float(10.0 ** (math.log10(lo) + row[j] * (math.log10(hi) -
                                                                    math.log10(lo))))
            else:
                pt[name] = float(lo + row[j] * (hi - lo))
        out.append(pt)
    return out


def expand_points(vary: Mapping[str, list[Any]], sample: dict[str, Any] | None = None,
                  replicates: dict[str, Any] | None = None, *,
                  cases: Sequence[Mapping[str, Any]] = ()) -> tuple[Point, ...]:
    """The points of a study: the grid, times the cases, times the samples, times the
    replicates.

    Parameters
    ----------
    vary : mapping
        ``"table.key" -> list of values``.
    cases : sequence of mapping
        Points given as a list (each a mapping of overrides taken together).
    sample : dict, optional
        ``kind``, ``n``, ``seed``, ``ranges``, ``log`` (validated ``[sample]``).
    replicates : dict, optional
        ``n`` and ``seed``.

    Returns
    -------
    tuple of Point
        In grid order (the last key varies fastest), then sample, then replicate.

    Examples
    --------
    >>> pts = expand_points({"gains.alpha3": [1.0, 10.0], "gains.alpha4": [0.0, 5.0]})
    >>> [p.overrides["gains.alpha4"] for p in pts]
    [0.0, 5.0, 0.0, 5.0]
    """
    names = list(vary)
    grid = [dict(zip(names, combo, strict=True))
            for combo in itertools.product(*(vary[k] for k in names))]
    grid = [{**g, **dict(c)} for g in grid for c in (cases or [{}])]
    samples = _sample_points(sample) if sample else [{}]
    reps: list[int | None] = list(range(replicates["n"])) if replicates else [None]
    total = len(grid) * len(samples) * len(reps)
    if total > MAX_POINTS:
        raise ConfigError(f"the study has {total} points; at most {MAX_POINTS}")
    points = []
    seen: set[str] = set()
    for g in grid:
        for s in samples:
            for r in reps:
                ov = {**g, **s}
                seed = None
                if replicates is not None and r is not None:
                    seed = replicates["seed"] + r
                elif sample is not None:
                    seed = sample["seed"]
                key = digest({"overrides": ov, "replicate": r}, 12)
                if key in seen:
                    raise ConfigError(f"the study repeats a point: {ov}"
                                      + ("" if r is None else f", replicate {r}"))
                seen.add(key)
                points.append(Point(key=key, overrides=ov, seed=seed, replicate=r))
    return tuple(points)


def cases_table(raw: Any, known: Mapping[str, Key],
                vary: Mapping[str, Any]) -> tuple[dict[str, Any], ...]:
    """Validate the ``[[case]]`` list: the same keys in every case, known keys only.

    Parameters
    ----------
    raw : object
        The parsed ``[[case]]`` array (``[]`` or ``None``: no cases).
    known : mapping
        The problem's dotted keys.
    vary : mapping
        The ``[vary]`` grid (a case may not set its keys).

    Returns
    -------
    tuple of dict
        Each case's overrides, with ``"case"`` (its name) when the cases are named.
    """
    if raw in ([], None):
        return ()
    if not isinstance(raw, list) or not all(isinstance(c, dict) for c in raw):
        raise ConfigError("study: [[case]] must be an array of tables (write [[case]] "
                          "before each one)")
    out = []
    first: list[str] | None = None
    for i, c in enumerate(raw):
        c = dict(c)
        name = c.pop("name", None)
        for k, v in c.items():
            if isinstance(v, dict):
                raise ConfigError(f"case {i}: quote the dotted key, e.g. "
                                  f"\"{k}.{next(iter(v))}\" = ...")
            if k not in known:
                raise ConfigError(f"case {i}: unknown key {k!r}; expected one of "
                                  f"{sorted(known)}")
            if k in vary:
                raise ConfigError(f"case {i}: {k} is also in [vary]")
        keys = ([CASE] if name is not None else []) + list(c)
        if first is None:
            first = keys
            if not c:
                raise ConfigError("case 0: a case needs at least one key to override")
        elif keys != first:
            raise ConfigError(f"case {i}: every case must set the same keys in the same "
                              f"order, {first}; got {keys}")
        if name is not None and (not isinstance(name, str) or not name.strip()):
            raise ConfigError(f"case {i}: name must be a non-empty string, got {name!r}")
        out.append(({CASE: name} if name is not None else {}) | c)
    names = [c.get(CASE) for c in out]
    if names[0] is not None and len(set(names)) != len(names):
        raise ConfigError(f"[[case]]: the case names repeat: {names}")
    return tuple(out)
