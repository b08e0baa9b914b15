"""Commands that need no solver start without importing one (no wall-clock asserted)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("casadi", "scipy.linalg", "scipy.integrate", "cvxpy", "osqp", "matplotlib")


def _imported(*args: str) -> set[str]:
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "mbopt", *args],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    names = set()
    for line in proc.stderr.splitlines():
        if line.startswith("import time:") and "|" in line:
            names.add(line.rsplit("|", 1)[1].strip())
    return names


@pytest.mark.timeout(120)
@pytest.mark.parametrize("args", [("--help",), ("modes",), ("modes", "--json", "-n", "3")])
def test_no_solver_is_imported(args: tuple[str, ...]) -> None:
    """``mbopt modes`` (the transfer-matrix root search) and ``--help`` load numpy and the
    CLI only: casadi, scipy.linalg (0.5 s of imports alone), the QP solvers and
    matplotlib stay out."""
    heavy = sorted(n for n in _imported(*args)
                   if any(n == h or n.startswith(h + ".") for h in HEAVY))
    assert heavy == [], heavy
