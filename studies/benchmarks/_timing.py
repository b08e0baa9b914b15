"""Median wall time of repeated calls (shared by the benchmarks)."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any


def median_time(fn: Callable[[], Any], repeat: int = 3) -> tuple[float, Any]:
    """Median wall time of ``repeat`` calls of ``fn`` and the last result.

    Parameters
    ----------
    fn : callable
        No-argument function.
    repeat : int
        Number of calls (>= 1).

    Returns
    -------
    (float, object)
        Seconds, and what the last call returned.
    """
    times, out = [], None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out
