"""Dotted-key overrides of a scenario document, in one place: ``--set KEY=VALUE`` on the
command line, ``overrides=`` in the Python API and a study's ``[vary]`` all go through
:func:`apply_overrides` (the registry and each job entry call it)."""

from __future__ import annotations

import copy
import sys
from collections.abc import Iterable, Mapping
from typing import Any

from mbopt.errors import ConfigError

__all__ = ["apply_overrides", "parse_set"]


def apply_overrides(document: Mapping[str, Any], overrides: Mapping[str, Any], *,
                    known: Iterable[str] | None = None) -> dict[str, Any]:
    """A copy of a parsed document with dotted keys replaced (the caller's is untouched).

    Parameters
    ----------
    document : mapping
        The parsed TOML document.
    overrides : mapping
        ``"table.key" -> value``.
    known : iterable of str, optional
        The dotted keys that may be set (a job's :meth:`Job.known_keys`); ``None``
        accepts any.

    Returns
    -------
    dict
        The resolved document.

    Raises
    ------
    ConfigError
        For a key without a dot, a key not in ``known`` (the message lists them), or
        a table of the document that is not a table.

    Examples
    --------
    >>> apply_overrides({"gains": {"alpha3": 1.0}}, {"gains.alpha3": 5.0, "beam.modes": 3})
    {'gains': {'alpha3': 5.0}, 'beam': {'modes': 3}}
    """
    allowed = None if known is None else set(known)
    out = copy.deepcopy(dict(document))
    for dotted, value in overrides.items():
        if not isinstance(dotted, str) or "." not in dotted:
            raise ConfigError(f"override key must be 'table.key', got {dotted!r}")
        if allowed is not None and dotted not in allowed:
            raise ConfigError(f"unknown key {dotted!r}; expected one of {sorted(allowed)}")
        table, key = dotted.split(".", 1)
        sect = out.setdefault(table, {})
        if not isinstance(sect, dict):
            raise ConfigError(f"[{table}] of the document is not a table")
        sect[key] = copy.deepcopy(value)
    return out


def parse_set(items: Iterable[str]) -> dict[str, Any]:
    """Parse ``--set KEY=VALUE`` options, each value a TOML value.

    Parameters
    ----------
    items : iterable of str
        ``"gains.alpha3=10"``, ``'solver.kind="x"'``.

    Returns
    -------
    dict
        ``"table.key" -> value``, in order (a repeated key: the last one).

    Raises
    ------
    ConfigError
        For an item without ``=`` or a value that is not TOML.

    Examples
    --------
    >>> parse_set(["gains.alpha3=10", 'profile.kind="valley"', "beam.modes = 3"])
    {'gains.alpha3': 10, 'profile.kind': 'valley', 'beam.modes': 3}
    """
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib

    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--set expects KEY=VALUE, got {item!r}")
        try:
            out[key] = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            raise ConfigError(f"--set {key}: {text.strip()!r} is not a TOML value (quote "
                              f"strings: {key}='\"{text.strip()}\"')") from None
    return out
