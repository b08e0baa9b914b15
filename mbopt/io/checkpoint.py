"""Append-only result logs that let long studies resume after an interruption.

Each finished unit of work is appended as one JSON line and synced to disk at
once; on restart, :meth:`Checkpoint.done` tells which keys to skip.  A torn last
line (the process died while writing) or an unreadable line is skipped with a
warning and cut off before the next record, so the next record is never glued to
a fragment.  A log is held by one run at a time: a second run on the same log is
refused (an exclusive lock on ``PATH.lock``) instead of doing the work twice.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from mbopt.errors import ConfigError
from mbopt.io.lock import FileLock

__all__ = ["Checkpoint"]

log = logging.getLogger(__name__)


def _finite(value: Any) -> Any:
    """Replace non-finite floats by ``None`` so that the log stays strict JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


class Checkpoint:
    """A JSON-lines log of finished work items, keyed by a string.

    Parameters
    ----------
    path : str or Path
        The log file; created (with its folder) if missing.
    lock : bool
        Take an exclusive lock on ``PATH.lock`` for the life of the object
        (released by :meth:`close`, at exit, or when the process dies).

    Raises
    ------
    ConfigError
        If ``path`` is a folder, cannot be created, or another run holds the lock.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "run.jsonl"
    >>> ck = Checkpoint(p)
    >>> ck.record("a3=1", {"eps_w": 0.1})
    >>> ck.close()
    >>> Checkpoint(p).get("a3=1")
    {'eps_w': 0.1}
    """

    def __init__(self, path: str | Path, *, lock: bool = True) -> None:
        self.path = Path(path)
        self._lock: FileLock | None = None
        if self.path.is_dir():
            raise ConfigError(f"result log {str(self.path)!r} is a folder, expected a file")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"cannot create the folder of {str(self.path)!r}: "
                              f"{exc.strerror or exc}") from None
        if lock:
            self._lock = FileLock(
                self.path.with_name(self.path.name + ".lock"),
                in_use=f"result log {str(self.path)!r} is in use by another run; wait for "
                       "it or use another output folder")
        self._data: dict[str, Any] = {}
        self._good_bytes = 0
        if self.path.exists():
            self._load()
        log.info("%s: %d finished items", self.path, len(self._data))

    def _load(self) -> None:
        try:
            raw = self.path.read_bytes()
        except OSError as exc:
            raise ConfigError(f"cannot read result log {str(self.path)!r}: "
                              f"{exc.strerror or exc}") from None
        pos = 0
        for i, line in enumerate(raw.splitlines(keepends=True), start=1):
            complete = line.endswith(b"\n")
            try:
                item = json.loads(line.decode("utf-8"))
                key = item["key"]
                value = item["value"]
                if not isinstance(key, str) or not complete:
                    raise TypeError
            except (UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError):
                log.warning("%s: skipping unreadable line %d", self.path, i)
            else:
                self._data[key] = value
            pos += len(line)
            if complete:
                self._good_bytes = pos
        self._torn = self._good_bytes < len(raw)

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
        """Append a finished item and sync it to disk immediately.

        Parameters
        ----------
        key : str
            Work-item key.
        value : object
            JSON-serialisable result (non-finite floats are stored as ``null``).
        """
        line = json.dumps({"key": key, "value": _finite(value)}, allow_nan=False)
        with self.path.open("ab") as fh:
            if getattr(self, "_torn", False):
                # cut the torn fragment so the new record starts on its own line
                fh.truncate(self._good_bytes)
                self._torn = False
            fh.write((line + "\n").encode("utf-8"))
            fh.flush()
            os.fsync(fh.fileno())
            self._good_bytes = fh.tell()
        self._data[key] = _finite(value)

    def items(self) -> Iterator[tuple[str, Any]]:
        """All recorded ``(key, value)`` pairs.

        Returns
        -------
        iterator
            In recording order.
        """
        return iter(list(self._data.items()))

    def close(self) -> None:
        """Release the lock (the log stays readable)."""
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def __enter__(self) -> Checkpoint:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        self.close()

    def __len__(self) -> int:
        return len(self._data)
