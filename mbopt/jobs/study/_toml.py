"""A scenario document written back as TOML (internal; :func:`to_toml` is re-exported
by :mod:`mbopt.jobs.study.run`)."""

from __future__ import annotations

from typing import Any

from mbopt.errors import ConfigError

__all__ = ["to_toml"]


def _toml_value(v: Any) -> str:
    import json

    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}"
                               for k, x in v.items()) + "}"
    raise ConfigError(f"cannot write {v!r} as TOML")


def to_toml(doc: dict[str, Any]) -> str:
    """Write a scenario document (tables of scalars, lists and inline tables) as TOML.

    Parameters
    ----------
    doc : dict
        ``table -> key -> value``.

    Returns
    -------
    str
        TOML text that parses back to ``doc``.

    Examples
    --------
    >>> print(to_toml({"gains": {"alpha3": 10.0, "omega_star": "fundamental"}}), end="")
    [gains]
    "alpha3" = 10.0
    "omega_star" = "fundamental"
    """
    import json

    out = []
    arrays = []
    for table, keys in doc.items():
        if isinstance(keys, list) and all(isinstance(t, dict) for t in keys):
            arrays.append((table, keys))  # [[table]]: after the plain tables
            continue
        if not isinstance(keys, dict):
            raise ConfigError(f"[{table}] must be a table")
        out.append(f"[{json.dumps(table)[1:-1]}]")
        out.extend(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in keys.items())
    for table, items in arrays:
        for t in items:
            out.append(f"[[{json.dumps(table)[1:-1]}]]")
            out.extend(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in t.items())
    return "\n".join(out) + "\n"
