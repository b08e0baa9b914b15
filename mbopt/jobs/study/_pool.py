"""The local process pool of ``mbopt study run --workers N`` (internal): workers that
leave Ctrl-C to the parent, and a pool that ends its worker processes when the run
stops early (an interrupt, an error), so that none outlives the command."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor

__all__ = ["end_pool", "local_pool"]


def _ignore_sigint() -> None:
    """A pool worker's initializer: Ctrl-C is the parent's to handle (it ends the pool)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def end_pool(ex: ProcessPoolExecutor) -> None:
    """Stop a pool now: cancel what has not started, end the worker processes."""
    procs = list((getattr(ex, "_processes", None) or {}).values())
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            p.terminate()
    deadline = time.monotonic() + 3.0
    for p in procs:
        with contextlib.suppress(OSError, ValueError, AttributeError, AssertionError):
            p.join(max(0.0, deadline - time.monotonic()))
            if p.is_alive():
                p.kill()
                p.join(1.0)


@contextlib.contextmanager
def local_pool(workers: int) -> Iterator[ProcessPoolExecutor]:
    import multiprocessing

    ex = ProcessPoolExecutor(max_workers=workers, initializer=_ignore_sigint,
                             mp_context=multiprocessing.get_context("spawn"))
    try:
        yield ex
    except BaseException:  # Ctrl-C, or the run left early: no worker outlives it
        end_pool(ex)
        raise
    else:
        ex.shutdown(wait=True)
