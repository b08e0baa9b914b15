"""Progress display: plain lines for logs, a summary warning for failed steps."""

from __future__ import annotations

import logging

import pytest

from mbopt import _progress
from mbopt._progress import progress, warn_failed_steps


@pytest.mark.timeout(30)
def test_plain_lines_after_the_first_interval(monkeypatch, capsys) -> None:
    monkeypatch.setenv("MBOPT_PROGRESS", "lines")
    clock = iter([0.0, 1.0, 20.0, 25.0, 60.0])
    monkeypatch.setattr(_progress.time, "monotonic", lambda: next(clock))
    with progress("codesign", total=4.0) as update:
        update(1)  # t = 1 s: before the first line
        update(2)  # t = 20 s: a line, half done, 20 s left
        update(3)  # t = 25 s: within the interval, nothing
        update(4)  # t = 60 s: a line
    err = capsys.readouterr().err.splitlines()
    assert err == ["mbopt: codesign: 2/4, 0:20 elapsed, about 0:20 left",
                   "mbopt: codesign: 4/4, 1:00 elapsed"]


@pytest.mark.timeout(30)
def test_off_prints_nothing(monkeypatch, capsys) -> None:
    monkeypatch.setenv("MBOPT_PROGRESS", "off")
    with progress("x") as update:
        update(0.5)
    assert capsys.readouterr().err == ""


@pytest.mark.timeout(30)
def test_one_summary_warning_for_some_failed_steps(caplog) -> None:
    log = logging.getLogger("mbopt.test")
    with caplog.at_level(logging.WARNING):
        warn_failed_steps(log, "MPC", 10, ["max_iter", "max_iter", "infeasible"])
        warn_failed_steps(log, "MPC", 3, ["a", "b", "c"])  # all failed: the caller's error
        warn_failed_steps(log, "MPC", 3, [])
    assert [r.getMessage() for r in caplog.records] == [
        "MPC: 3 of 10 steps failed (infeasible, max_iter); each applied the previous plan"]
