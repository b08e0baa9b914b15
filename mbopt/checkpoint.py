"""Append-only result logs that let long studies resume after an interruption.

Each finished unit of work is appended as one JSON line and flushed to disk at
once; on restart, :meth:`Checkpoint.done` tells which keys to skip.  A torn
last line (the process died while writing) is ignored, not fatal.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = ["Checkpoint"]

log = logging.getLogger(__name__)


class Checkpoint:
    """A JSON-lines log of finished work items, keyed by a string.

    Parameters
    ----------
    path : str or Path
        The log file; created (with its folder) if missing.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "run.jsonl"
    >>> ck = Checkpoint(p)
    >>> ck.record("a3=1", {"eps_w": 0.1})
    >>> Checkpoint(p).get("a3=1")
    {'eps_w': 0.1}
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._data: dict[str, Any] = {}
        if self.path.exists():
            for i, line in enumerate(self.path.read_text(encoding="utf-8").splitlines()):
                try:
                    item = json.loads(line)
                    self._data[str(item["key"])] = item["value"]
                except (json.JSONDecodeError, KeyError, TypeError):
                    log.warning("%s: ignoring unreadable line %d", self.path, i + 1)
        log.info("%s: %d finished items", self.path, len(self._data))

    def done(self, key: str) -> bool:
        """Whether ``key`` has been recorded.

        Parameters
        ----------
        key : str
            Work-item key.

        Returns
        -------
        bool
            True if a result exists.
        """
        return key in self._data

    def get(self, key: str) -> Any:
        """The recorded value of ``key``.

        Parameters
        ----------
        key : str
            Work-item key.

        Returns
        -------
        object
            The JSON value recorded.
        """
        return self._data[key]

    def record(self, key: str, value: Any) -> None:
        """Append a finished item and flush it to disk immediately.

        Parameters
        ----------
        key : str
            Work-item key.
        value : object
            JSON-serialisable result.
        """
        line = json.dumps({"key": key, "value": value})
        with self.path.open("a", encoding="utf-8") as fh:
            fh.write(line + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        self._data[key] = value

    def items(self) -> Iterator[tuple[str, Any]]:
        """All recorded ``(key, value)`` pairs.

        Returns
        -------
        iterator
            In recording order.
        """
        return iter(list(self._data.items()))

    def __len__(self) -> int:
        return len(self._data)
