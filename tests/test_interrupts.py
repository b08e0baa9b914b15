"""Ctrl-C inside Ipopt: exit 130 and one line on stderr, for every kind of solve.

Each test starts the CLI with the progress display as plain lines at every update
(``MBOPT_PROGRESS=lines``, ``MBOPT_PROGRESS_EVERY=0``), waits for a line that shows the
run inside the solve it is about (an Ipopt iteration, a profile point or an MPC step),
sends SIGINT and requires exit 130 with stderr, apart from those progress lines, the
single line ``mbopt: error: interrupted`` (no CasADi warning, no blank line, no
traceback). A run that finished before the signal landed is started again.
"""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(os.name != "posix", reason="signals")

ROOT = Path(__file__).resolve().parents[1]
INTERRUPTED = "mbopt: error: interrupted"


def _is_progress(line: str) -> bool:
    return line.startswith("mbopt: ") and not line.startswith("mbopt: error:")


def _interrupt_once(args: list[str], marker: str, out: Path, *, wait_s: float = 600.0
                    ) -> tuple[int, list[str], bool]:
    env = {**os.environ, "MBOPT_PROGRESS": "lines", "MBOPT_PROGRESS_EVERY": "0"}
    with out.open("w") as fh:
        proc = subprocess.Popen([sys.executable, "-m", "mbopt", *args], cwd=ROOT, env=env,
                                stdout=fh, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    lines: queue.Queue[str | None] = queue.Queue()

    def pump() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            lines.put(line.rstrip("\n"))
        lines.put(None)

    reader = threading.Thread(target=pump, daemon=True)
    reader.start()
    seen: list[str] = []
    end = time.monotonic() + wait_s
    found = False
    while time.monotonic() < end:
        try:
            line = lines.get(timeout=1.0)
        except queue.Empty:
            continue
        if line is None:
            break
        seen.append(line)
        if marker in line:
            found = True
            break
    if not found:
        proc.kill()
        proc.wait(timeout=60)
        pytest.fail(f"the run never showed {marker!r}; stderr: {seen[-20:]}")
    time.sleep(0.2)  # inside the solve (the marker is printed from within it)
    proc.send_signal(signal.SIGINT)
    try:
        rc = proc.wait(timeout=300)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail("the run did not end within 300 s of Ctrl-C")
    reader.join(timeout=60)
    while True:
        try:
            line = lines.get_nowait()
        except queue.Empty:
            break
        if line is not None:
            seen.append(line)
    # finished before the signal landed: the result was printed (then exit 0, or the
    # signal's own -2 during the interpreter's shutdown)
    return rc, seen, rc in (0, -signal.SIGINT) and bool(out.read_text().strip())


def _check_interrupt(args: list[str], marker: str, tmp: Path) -> None:
    for _ in range(3):  # a slow start can let a short solve finish before the signal
        rc, err, finished = _interrupt_once(args, marker, tmp / "stdout.txt")
        if not finished:
            break
    assert rc == 130, (rc, err[-20:])
    rest = [x for x in err if not _is_progress(x)]
    assert rest == [INTERRUPTED], "\n".join(repr(x) for x in err[-6:])
    assert err[-1] == INTERRUPTED


def test_design_experiment_ctrl_c(tmp_path: Path) -> None:
    _check_interrupt(["design-experiment", "--sensors", "12"], "design-experiment: solve",
                     tmp_path)


def test_codesign_ctrl_c(tmp_path: Path) -> None:
    # the trajectory formulation: the design one solves in a tenth of a second
    _check_interrupt(["codesign", "problems/design/valley.toml", "--pareto", "20", "--set",
                      "codesign.formulation=\"trajectory\""],
                     "codesign model A: solve 1, iteration", tmp_path)


def test_nmpc_ctrl_c(tmp_path: Path) -> None:
    # warm-started NMPC steps: the loop stops, it does not log a failed step and go on
    _check_interrupt(["mpc", "problems/mpc/nmpc_stiffness.toml", "--steps", "2000"],
                     "mbopt: MPC: 3/", tmp_path)


def test_identify_profile_ctrl_c(tmp_path: Path) -> None:
    _check_interrupt(["identify", "problems/sensing/ph76_force.csv", "--profile"],
                     "profile of", tmp_path)


def test_casadi_interrupt_warning_goes_to_the_log() -> None:
    """CasADi's ``KeyboardInterruptException`` warning (written through
    ``sys.stderr``) is logged; other text, also split across writes, passes."""
    import io

    from mbopt._contract import _CasadiToLog

    out = io.StringIO()
    f = _CasadiToLog(out)
    f.write("progress 1\nCasADi - 2026 WARNING(\"KeyboardInterrupt")
    f.write("Exception\") [ipopt_nlp.cpp:95]\n")
    f.write("Cas")
    f.write("tle\n")
    f.write("CasADi - 2026 WARNING(\"other\")\nend")
    f.flush()
    assert out.getvalue() == "progress 1\nCastle\nCasADi - 2026 WARNING(\"other\")\nend"
