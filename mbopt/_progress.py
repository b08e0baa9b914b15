"""Progress of long work on stderr (rich), quiet when stderr is not a terminal (internal)."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

__all__ = ["progress", "steps", "wrote"]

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
