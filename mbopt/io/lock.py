"""An exclusive lock on a file, held by one run at a time.

A run that writes a result log or a study's table holds ``PATH.lock`` for as long as
it writes; a second run on the same output is refused at once (the lock is never
waited for) instead of doing the work twice. The operating system releases the lock
when the process dies. Where ``fcntl`` is missing (not POSIX) nothing is locked.

The lock file is removed on release, while the lock is still held, so no empty
``*.lock`` is left behind. A run that opened the file just before it was removed then
locks an unlinked file: after taking the lock, the acquirer checks that the path
still names the file it locked and starts again if not.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from mbopt.errors import ConfigError

__all__ = ["FileLock"]

#: Tries to lock a file that a releasing holder keeps removing (each loses a race).
_ATTEMPTS = 100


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
        self._locked = False
        for _ in range(_ATTEMPTS):
            fd = self._open()
            try:
                import fcntl

                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except ImportError:  # pragma: no cover - not POSIX: no lock
                self._fd = fd
                return
            except OSError:
                os.close(fd)
                raise ConfigError(f"{in_use} (lock {str(self.path)!r})") from None
            if self._names(fd):
                self._fd, self._locked = fd, True
                return
            os.close(fd)  # the holder removed the file after we opened it: again
        raise ConfigError(f"{in_use} (lock {str(self.path)!r} keeps being replaced)")

    def _open(self) -> int:
        try:
            return os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise ConfigError(f"cannot create lock {str(self.path)!r}: "
                              f"{exc.strerror or exc}") from None

    def _names(self, fd: int) -> bool:
        """Whether :attr:`path` is (still) the file open on ``fd``."""
        try:
            st = os.stat(self.path)
        except OSError:
            return False
        own = os.fstat(fd)
        return (st.st_dev, st.st_ino) == (own.st_dev, own.st_ino)

    @property
    def held(self) -> bool:
        """Whether this object still holds the lock."""
        return self._fd is not None

    def release(self) -> None:
        """Remove the lock file and release the lock (again: nothing)."""
        if self._fd is not None:
            if self._locked and self._names(self._fd):
                with contextlib.suppress(OSError):  # still unlocked by the close below
                    os.unlink(self.path)
            os.close(self._fd)
            self._fd = None
