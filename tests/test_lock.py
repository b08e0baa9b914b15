"""The file lock of result logs and study tables: exclusive, and no file left behind."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from mbopt.errors import ConfigError
from mbopt.io.lock import FileLock

pytestmark = pytest.mark.skipif(os.name != "posix", reason="flock")


def test_release_removes_the_lock_file(tmp_path: Path) -> None:
    p = tmp_path / "out.csv.lock"
    lock = FileLock(p, in_use="out is in use")
    assert p.exists()
    with pytest.raises(ConfigError, match="in use"):
        FileLock(p, in_use="out is in use")
    assert p.exists()  # a refused second run leaves the holder's file alone
    lock.release()
    assert not p.exists()
    lock.release()  # again: nothing
    again = FileLock(p, in_use="out is in use")
    again.release()
    assert list(tmp_path.iterdir()) == []


def test_checkpoint_leaves_no_lock_file(tmp_path: Path) -> None:
    from mbopt.io.checkpoint import Checkpoint

    p = tmp_path / "log.jsonl"
    with Checkpoint(p) as ck:
        ck.record("a", 1)
        assert (tmp_path / "log.jsonl.lock").exists()
    assert sorted(q.name for q in tmp_path.iterdir()) == ["log.jsonl"]


def test_acquirer_of_a_removed_file_locks_the_new_one(tmp_path: Path) -> None:
    """The race: B opens the file, A releases (removes it), B then locks the removed
    file. B must notice and lock the file at the path, so that a third run C is
    refused."""
    import fcntl

    p = tmp_path / "t.lock"
    a = FileLock(p, in_use="in use")
    stale = os.open(p, os.O_RDWR)  # B's open, before A's release
    a.release()
    fcntl.flock(stale, fcntl.LOCK_EX | fcntl.LOCK_NB)  # B locks the unlinked file ...
    os.close(stale)
    b = FileLock(p, in_use="in use")  # ... what FileLock does instead: check, again
    assert os.stat(p).st_ino == os.fstat(b._fd).st_ino  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        FileLock(p, in_use="in use")
    b.release()
    assert not p.exists()


def test_a_lock_whose_file_is_replaced_after_open_is_taken_again(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    p = tmp_path / "r.lock"
    opened = []
    real_open = FileLock._open

    def racing_open(self: FileLock) -> int:
        fd = real_open(self)
        if not opened:  # the first open loses the race: the holder removes the file
            os.unlink(self.path)
        opened.append(fd)
        return fd

    monkeypatch.setattr(FileLock, "_open", racing_open)
    lock = FileLock(p, in_use="in use")
    assert len(opened) == 2 and p.exists()
    lock.release()
    assert not p.exists()
