"""Reading TOML files with one-line, user-facing errors."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from mbopt.errors import ConfigError
from mbopt.io.text import read_text

__all__ = ["check_tables", "read_toml"]

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """Parse a TOML file, or raise :class:`ConfigError` naming the file and the problem.

    Parameters
    ----------
    path : str or Path
        The file.
    what : str
        What the file is ("scenario", "experiment"), for the message.

    Returns
    -------
    dict
        The document.
    """
    p = Path(path)
    text = read_text(p, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} {str(p)!r} is not valid TOML: {exc}") from None


def check_tables(data: dict[str, Any], keys: dict[str, tuple[str, ...]]) -> None:
    """Refuse unknown tables and keys.

    Parameters
    ----------
    data : dict
        Parsed document.
    keys : dict
        Allowed keys per table.
    """
    unknown = set(data) - set(keys)
    if unknown:
        raise ConfigError(f"unknown table(s) {sorted(unknown)}; expected {sorted(keys)}")
    for table, allowed in keys.items():
        sect = data.get(table, {})
        if not isinstance(sect, dict):
            raise ConfigError(f"[{table}] must be a table")
        bad = set(sect) - set(allowed)
        if bad:
            raise ConfigError(f"unknown key(s) {sorted(bad)} in [{table}]; expected some of "
                              f"{list(allowed)}")
