"""Reading user files as text, with one-line errors for what is not UTF-8 text."""

from __future__ import annotations

from pathlib import Path

from mbopt.errors import ConfigError

__all__ = ["MAX_INPUT_BYTES", "read_text"]

#: Largest input file read (scenarios, experiments, data): 256 MiB.
MAX_INPUT_BYTES = 256 * 2**20


def read_text(path: str | Path, what: str) -> str:
    """Read a UTF-8 text file (a leading byte-order mark is accepted and dropped).

    Parameters
    ----------
    path : str or Path
        The file.
    what : str
        What the file is ("scenario", "data"), for the message.

    Returns
    -------
    str
        The text, with ``\\r\\n`` line ends kept as read.

    Raises
    ------
    ConfigError
        If the file cannot be read, is a folder, is larger than
        :data:`MAX_INPUT_BYTES`, holds NUL bytes (a binary file) or is not UTF-8.
    """
    p = Path(path)
    try:
        if p.is_dir():
            raise ConfigError(f"{what} {str(p)!r} is a folder, expected a file")
        size = p.stat().st_size
        if size > MAX_INPUT_BYTES:
            raise ConfigError(f"{what} {str(p)!r} is {size} bytes; at most "
                              f"{MAX_INPUT_BYTES} are read")
        raw = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {str(p)!r}: {exc.strerror or exc}") from None
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise ConfigError(f"{what} {str(p)!r} is UTF-16 text; save it as UTF-8")
    if b"\x00" in raw:
        raise ConfigError(f"{what} {str(p)!r} is a binary file (NUL bytes), expected text")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what} {str(p)!r} is not UTF-8 text (byte 0x{raw[exc.start]:02x} "
                          f"at offset {exc.start}); save it as UTF-8") from None
