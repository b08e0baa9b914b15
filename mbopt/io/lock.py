"""An exclusive lock on a file, held by one run at a time.

A run that writes a result log or a study's table holds ``PATH.lock`` for as long as
it writes; a second run on the same output is refused at once (the lock is never
waited for) instead of doing the work twice. The operating system releases the lock
when the process dies. Where ``fcntl`` is missing (not POSIX) nothing is locked.
"""

from __future__ import annotations

import os
from pathlib import Path

from mbopt.errors import ConfigError

__all__ = ["FileLock"]


class FileLock:
    """An exclusive, non-blocking ``flock`` on a file, held until :meth:`release`.

    Parameters
    ----------
    path : str or Path
        The lock file; created if missing (its folder must exist).
    in_use : str
        The message of the :class:`~mbopt.errors.ConfigError` raised when another
        process holds the lock: what is in use, and what to do about it.

    Raises
    ------
    ConfigError
        If the lock file cannot be created, or another process holds the lock.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "out.lock"
    >>> lock = FileLock(p, in_use="out is in use")
    >>> lock.held
    True
    >>> lock.release()
    >>> lock.held
    False
    """

    def __init__(self, path: str | Path, *, in_use: str) -> None:
        self.path = Path(path)
        self._fd: int | None = None
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise ConfigError(f"cannot create lock {str(self.path)!r}: "
                              f"{exc.strerror or exc}") from None
        try:
            import fcntl

            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except ImportError:  # pragma: no cover - not POSIX: no lock
            pass
        except OSError:
            os.close(fd)
            raise ConfigError(f"{in_use} (lock {str(self.path)!r})") from None
        self._fd = fd

    @property
    def held(self) -> bool:
        """Whether this object still holds the lock."""
        return self._fd is not None

    def release(self) -> None:
        """Release the lock (again: nothing)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
