"""Progress of long work on stderr (rich), quiet when stderr is not a terminal (internal)."""

from __future__ import annotations

import contextlib
import logging
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import TypeVar

__all__ = ["progress", "steps", "warn_failed_steps", "wrote"]

T = TypeVar("T")


@contextlib.contextmanager
def progress(description: str, *, total: float = 1.0) -> Iterator[Callable[[float], None]]:
    """A progress bar with the count, the rate and an ETA, on stderr.

    Parameters
    ----------
    description : str
        What is running.
    total : float
        The amount of work (``1.0``: the callback takes the fraction done).

    Yields
    ------
    callable
        ``update(done)``: the amount done so far.
    """
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    console = Console(stderr=True)
    if not console.is_terminal:
        yield lambda done: None
        return
    cols = [TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn()
            if total != 1.0 else TextColumn("{task.percentage:>3.0f}%"),
            TimeElapsedColumn(), TimeRemainingColumn()]
    with Progress(*cols, console=console, transient=True) as bar:
        task = bar.add_task(description, total=total)
        yield lambda done: bar.update(task, completed=done)


def steps(items: Iterable[T], description: str, *, total: int | None = None) -> Iterator[T]:
    """Iterate with a progress bar.

    Parameters
    ----------
    items : iterable
        The work items.
    description : str
        What is running.
    total : int, optional
        Number of items (default ``len(items)``).

    Yields
    ------
    object
        The items, in order.
    """
    seq = list(items)
    n = len(seq) if total is None else total
    with progress(description, total=float(n)) as update:
        for i, item in enumerate(seq):
            yield item
            update(i + 1)


def wrote(*paths: object) -> None:
    """Tell the user, on stderr, where results were written.

    Parameters
    ----------
    *paths : path
        The files or folders.
    """
    for p in paths:
        print(f"wrote {p}", file=sys.stderr)


def warn_failed_steps(logger: logging.Logger, what: str, steps: int,
                      failed_statuses: Sequence[str]) -> None:
    """One warning for a run in which some (not all) steps failed.

    Each failed step is logged at info level where it happens; a run whose every step
    failed is the caller's error (exit 3), not a warning.

    Parameters
    ----------
    logger : logging.Logger
        Where to warn.
    what : str
        The controller's name for the message.
    steps : int
        Steps of the run.
    failed_statuses : sequence of str
        The solver status of each failed step.
    """
    failed = len(failed_statuses)
    if 0 < failed < steps:
        bad = sorted(set(failed_statuses))
        logger.warning("%s: %d of %d steps failed (%s); each applied the previous plan",
                       what, failed, steps, ", ".join(bad))
