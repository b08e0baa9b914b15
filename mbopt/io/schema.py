"""One validator for every scenario file: a table of typed, ranged keys.

Each job declares its scenario file as a :data:`Schema`, a mapping ``table -> key ->``
:class:`Key`; :func:`validate` walks a parsed TOML document against it and returns
every key, defaults filled in, converted and checked: types (a boolean is not a
number, a string is not a list), finiteness, physical ranges, choices and list
lengths, with a one-line message naming ``table.key``, the accepted values and the
value received. A job cannot forget a check, because a key it reads is a key it
declared. Unknown tables and keys are refused. :func:`dotted_keys` lists the keys
by their dotted path (``beam.alpha3``), the address that studies override.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from numbers import Real
from typing import Any

from mbopt.errors import ConfigError

__all__ = ["REQUIRED", "Key", "Schema", "dotted_keys", "validate", "validate_value"]


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: Marker default of a key that must be given.
REQUIRED: Any = _Required()

_KINDS = ("float", "int", "str", "bool", "floats", "float_or_choice", "float_table",
          "bounds_table", "strs")


@dataclass(frozen=True)
class Key:
    """One key of a scenario table.

    Parameters
    ----------
    kind : str
        ``"float"`` (finite real, not a boolean), ``"int"``, ``"str"``, ``"bool"``,
        ``"floats"`` (a list of finite reals, or one real if ``scalar`` is set),
        ``"strs"`` (a list of strings), ``"float_or_choice"`` (one of ``choices`` or a
        finite real), ``"float_table"`` (an inline table ``name -> real``),
        ``"bounds_table"`` (``name -> [lo, hi]`` with ``lo < hi``).
    default : object
        Value when the key is absent (:data:`REQUIRED`: it must be given).
    minimum, maximum : float, optional
        Accepted range of numbers (and of every element of a list).
    strict : bool
        Whether ``minimum`` itself is excluded.
    choices : tuple of str, optional
        Accepted strings (``"str"``, ``"strs"``, ``"float_or_choice"``) or accepted
        names of a table's entries.
    length : tuple of int, optional
        Accepted list lengths (``"floats"``, ``"strs"``).
    scalar : bool
        Whether a ``"floats"`` key accepts a single number (returned as a 1-tuple).
    max_length : int
        Longest string accepted (``"str"``).
    doc : str
        One line for the documentation.
    """

    kind: str
    default: Any = REQUIRED
    minimum: float | None = None
    maximum: float | None = None
    strict: bool = False
    choices: tuple[str, ...] | None = None
    length: tuple[int, ...] | None = None
    scalar: bool = False
    max_length: int = 10_000
    doc: str = ""

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise ValueError(f"Key.kind must be one of {_KINDS}, got {self.kind!r}")


#: A scenario file's layout: ``table -> key -> Key``.
Schema = Mapping[str, Mapping[str, Key]]


def _range(key: Key) -> str:
    lo = "-inf" if key.minimum is None else f"{key.minimum:g}"
    hi = "inf" if key.maximum is None else f"{key.maximum:g}"
    return f"{'(' if key.strict or key.minimum is None else '['}{lo}, {hi}" + (
        ")" if key.maximum is None else "]")


def _number(name: str, v: Any, key: Key, *, integer: bool = False) -> float | int:
    if isinstance(v, bool) or not isinstance(v, Real) or (integer and not isinstance(v, int)):
        what = "an integer" if integer else "a number"
        raise ConfigError(f"{name} must be {what}, got {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise ConfigError(f"{name} must be finite, got {v!r}")
    lo, hi = key.minimum, key.maximum
    if (lo is not None and (x < lo or (key.strict and x == lo))) or (
            hi is not None and x > hi):
        raise ConfigError(f"{name} must be in {_range(key)}, got {v!r}")
    return int(v) if integer else x


def validate_value(name: str, v: Any, key: Key) -> Any:
    """Check and convert one value against its :class:`Key`.

    Parameters
    ----------
    name : str
        Dotted name for the message (``"beam.alpha3"``).
    v : object
        The value as parsed.
    key : Key
        Its declaration.

    Returns
    -------
    object
        ``float``, ``int``, ``str``, ``bool``, a tuple, or a dict.
    """
    k = key.kind
    if k == "float":
        return _number(name, v, key)
    if k == "int":
        return _number(name, v, key, integer=True)
    if k == "bool":
        if not isinstance(v, bool):
            raise ConfigError(f"{name} must be true or false, got {v!r}")
        return v
    if k == "str":
        if not isinstance(v, str):
            raise ConfigError(f"{name} must be a string, got {v!r}")
        if len(v) > key.max_length:
            raise ConfigError(f"{name} must have at most {key.max_length} characters, got "
                              f"{len(v)}")
        if key.choices is not None and v not in key.choices:
            raise ConfigError(f"{name} must be one of {', '.join(map(repr, key.choices))}, "
                              f"got {v!r}")
        return v
    if k == "float_or_choice":
        if isinstance(v, str):
            if key.choices is None or v not in key.choices:
                raise ConfigError(f"{name} must be a number or one of "
                                  f"{', '.join(map(repr, key.choices or ()))}, got {v!r}")
            return v
        return _number(name, v, key)
    if k in ("floats", "strs"):
        if k == "floats" and key.scalar and not isinstance(v, (list, tuple)):
            return (_number(name, v, key),)
        if not isinstance(v, (list, tuple)):
            raise ConfigError(f"{name} must be a list, got {v!r}")
        if key.length is not None and len(v) not in key.length:
            n = " or ".join(map(str, key.length))
            raise ConfigError(f"{name} must have {n} entries, got {len(v)}")
        if k == "floats":
            return tuple(_number(f"{name}[{i}]", x, key) for i, x in enumerate(v))
        sub = Key("str", choices=key.choices)
        out = tuple(validate_value(f"{name}[{i}]", x, sub) for i, x in enumerate(v))
        if len(set(out)) != len(out):
            raise ConfigError(f"{name} has repeated entries: {list(out)}")
        return out
    # tables
    if not isinstance(v, dict):
        raise ConfigError(f"{name} must be an inline table, got {v!r}")
    bad = [n for n in v if key.choices is not None and n not in key.choices]
    if bad:
        raise ConfigError(f"{name} has unknown entries {bad}; expected some of "
                          f"{list(key.choices or ())}")
    if k == "float_table":
        return {n: _number(f"{name}.{n}", x, key) for n, x in v.items()}
    out_b: dict[str, tuple[float, float]] = {}
    for n, pair in v.items():
        if not isinstance(pair, (list, tuple)) or len(pair) != 2:
            raise ConfigError(f"{name}.{n} must be [lo, hi], got {pair!r}")
        lo = _number(f"{name}.{n}[0]", pair[0], key)
        hi = _number(f"{name}.{n}[1]", pair[1], key)
        if not lo < hi:
            raise ConfigError(f"{name}.{n} must have lo < hi, got [{lo:g}, {hi:g}]")
        out_b[n] = (float(lo), float(hi))
    return out_b


def validate(data: Mapping[str, Any], schema: Schema, *,
             what: str = "scenario") -> dict[str, dict[str, Any]]:
    """Validate a parsed document against a schema.

    Parameters
    ----------
    data : mapping
        The parsed TOML document.
    schema : Schema
        Its declaration.
    what : str
        What the document is, for the message.

    Returns
    -------
    dict
        ``table -> key -> value`` for every declared key, defaults filled in
        (a :data:`REQUIRED` key that is absent raises). Keys that default to
        ``None`` and are absent stay ``None``.

    Raises
    ------
    ConfigError
        For an unknown table or key, a missing required key, or a bad value.

    Examples
    --------
    >>> s = {"beam": {"alpha3": Key("float", 10.0, minimum=0.0)}}
    >>> validate({"beam": {"alpha3": 2}}, s)
    {'beam': {'alpha3': 2.0}}
    >>> validate({"beam": {"alpha3": True}}, s)
    Traceback (most recent call last):
    ...
    mbopt.errors.ConfigError: beam.alpha3 must be a number, got True
    """
    unknown = sorted(set(data) - set(schema))
    if unknown:
        raise ConfigError(f"{what}: unknown table(s) {unknown}; expected some of "
                          f"{sorted(schema)}")
    out: dict[str, dict[str, Any]] = {}
    for table, keys in schema.items():
        sect = data.get(table, {})
        if not isinstance(sect, dict):
            raise ConfigError(f"{what}: [{table}] must be a table, got {sect!r}")
        bad = sorted(set(sect) - set(keys))
        if bad:
            raise ConfigError(f"{what}: unknown key(s) {bad} in [{table}]; expected some of "
                              f"{list(keys)}")
        vals: dict[str, Any] = {}
        for name, key in keys.items():
            if name in sect:
                vals[name] = validate_value(f"{table}.{name}", sect[name], key)
            elif key.default is REQUIRED:
                raise ConfigError(f"{what}: [{table}] needs {name}")
            else:
                vals[name] = key.default
        out[table] = vals
    return out


def dotted_keys(schema: Schema) -> dict[str, Key]:
    """Every key of a schema by its dotted path.

    Parameters
    ----------
    schema : Schema
        The declaration.

    Returns
    -------
    dict
        ``"table.key" -> Key``.
    """
    return {f"{t}.{k}": key for t, keys in schema.items() for k, key in keys.items()}
