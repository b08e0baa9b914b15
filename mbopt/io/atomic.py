"""Atomic file output: write to a temporary file in the same folder, then rename.

A kill, a full disk or a concurrent writer leaves either the old file or the whole
new one, never a mixture: the data go to a uniquely named temporary file beside the
destination, are flushed and synced, and :func:`os.replace` puts them in place (an
atomic rename on POSIX and Windows). On any error the temporary file is removed and
the destination is untouched.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, Any

from mbopt.errors import ConfigError

__all__ = ["atomic_open", "atomic_write_bytes", "atomic_write_text", "check_output",
           "save_figure"]

FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w", *, encoding: str | None = "utf-8",
                newline: str | None = None) -> Iterator[IO[Any]]:
    """Open a temporary file that replaces ``path`` when the block ends without error.

    Parameters
    ----------
    path : str or Path
        Destination; its folder is created if missing.
    mode : str
        ``"w"`` (text) or ``"wb"`` (binary).
    encoding, newline : str, optional
        As for :func:`open` (text mode only).

    Yields
    ------
    file object
        The temporary file.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "a.txt"
    >>> with atomic_open(p) as fh:
    ...     _ = fh.write("done\\n")
    >>> p.read_text()
    'done\\n'
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    dest = Path(path)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
    try:
        if mode == "wb":
            fh: IO[Any] = os.fdopen(fd, "wb")
        else:
            fh = os.fdopen(fd, "w", encoding=encoding, newline=newline)
        with fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        if dest.exists():
            with contextlib.suppress(OSError):
                os.chmod(tmp, dest.stat().st_mode & 0o7777)
        else:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, dest)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | Path, text: str, *, newline: str | None = None) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically.

    Parameters
    ----------
    path : str or Path
        Destination.
    text : str
        Content.
    newline : str, optional
        As for :func:`open`.

    Returns
    -------
    Path
        The destination.
    """
    with atomic_open(path, "w", newline=newline) as fh:
        fh.write(text)
    return Path(path)


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically.

    Parameters
    ----------
    path : str or Path
        Destination.
    data : bytes
        Content.

    Returns
    -------
    Path
        The destination.
    """
    with atomic_open(path, "wb") as fh:
        fh.write(data)
    return Path(path)


def save_figure(fig: Any, path: str | Path, **savefig: Any) -> Path:
    """Save a matplotlib figure atomically, in the format its suffix names.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or Path
        Destination ending in ``.png``, ``.pdf`` or ``.svg``.
    **savefig
        Passed to :meth:`~matplotlib.figure.Figure.savefig` (``dpi`` ...).

    Returns
    -------
    Path
        The destination.
    """
    dest = Path(path)
    fmt = dest.suffix.lower().lstrip(".")
    with atomic_open(dest, "wb") as fh:
        fig.savefig(fh, format=fmt, **savefig)
    return dest


def check_output(path: str | Path, *, option: str, suffixes: Iterable[str] | None = None,
                 inputs: Iterable[str | Path | None] = ()) -> Path:
    """Validate an output path before any computation.

    Parameters
    ----------
    path : str or Path
        The output the user asked for.
    option : str
        The option that named it (``"--plot"``), for the message.
    suffixes : iterable of str, optional
        Accepted suffixes (lower case, with the dot); ``None`` accepts any.
    inputs : iterable of path
        The command's input files: writing over one of them is refused.

    Returns
    -------
    Path
        The path.

    Raises
    ------
    ConfigError
        For a wrong suffix, a folder, an input file, or a folder that cannot be
        created or written.
    """
    dest = Path(path)
    if suffixes is not None:
        allowed = tuple(suffixes)
        if dest.suffix.lower() not in allowed:
            raise ConfigError(f"{option} must end in {', '.join(allowed)}, got {str(dest)!r}")
    if dest.is_dir():
        raise ConfigError(f"{option} {str(dest)!r} is a folder, expected a file name")
    for src in inputs:
        if src is None:
            continue
        s = Path(src)
        same = dest.resolve() == s.resolve()
        if not same and dest.exists() and s.exists():
            with contextlib.suppress(OSError):
                same = os.path.samefile(dest, s)
        if same:
            raise ConfigError(f"{option} {str(dest)!r} is one of the command's inputs; "
                              "choose another file")
    parent = dest.parent
    probe = parent
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigError(f"{option} {str(dest)!r}: {str(probe)!r} is not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(f"{option} {str(dest)!r}: folder {str(probe)!r} is not writable")
    return dest


