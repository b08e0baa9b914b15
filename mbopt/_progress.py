"""Progress of long work on stderr: a bar on a terminal, plain lines in a log (internal)."""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any, TypeVar

__all__ = ["PROGRESS_ENV", "PROGRESS_EVERY_ENV", "progress", "solver_progress", "steps",
           "warn_failed_steps", "wrote"]

T = TypeVar("T")


#: Environment variable choosing the progress display: ``auto`` (default: a bar on a
#: terminal, plain lines otherwise), ``bar``, ``lines`` or ``off``.
PROGRESS_ENV = "MBOPT_PROGRESS"
#: Plain-line mode: the first line after this many seconds, then one per interval.
LINE_FIRST_S = 15.0
LINE_EVERY_S = 30.0
#: Environment variable overriding both intervals of the plain lines (seconds >= 0;
#: ``0``: a line at every update).
PROGRESS_EVERY_ENV = "MBOPT_PROGRESS_EVERY"


def _line_times() -> tuple[float, float]:
    raw = os.environ.get(PROGRESS_EVERY_ENV, "").strip()
    try:
        every = float(raw)
    except ValueError:
        return LINE_FIRST_S, LINE_EVERY_S
    return (every, every) if every >= 0 else (LINE_FIRST_S, LINE_EVERY_S)


def _mode() -> str:
    mode = os.environ.get(PROGRESS_ENV, "auto").strip().lower() or "auto"
    return mode if mode in ("auto", "bar", "lines", "off") else "auto"


def _clock(seconds: float) -> str:
    m, s_ = divmod(round(seconds), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s_:02d}" if h else f"{m}:{s_:02d}"


class _Lines:
    """Progress as plain lines on stderr, for logs: the first after
    :data:`LINE_FIRST_S`, then every :data:`LINE_EVERY_S` (quick runs print none)."""

    def __init__(self, description: str, total: float) -> None:
        self.description, self.total = description, total
        self.t0 = time.monotonic()
        self.first, self.every = _line_times()
        self.next = self.t0 + self.first

    def __call__(self, done: float, note: str | None = None) -> None:
        now = time.monotonic()
        if now < self.next:
            return
        self.next = now + self.every
        el = now - self.t0
        frac = done / self.total if self.total > 0 else 0.0
        part = (f"{100 * frac:.0f}%" if self.total == 1.0
                else f"{done:g}/{self.total:g}")
        left = (f", about {_clock(el * (1 - frac) / frac)} left" if 0 < frac < 1 else "")
        extra = f", {note}" if note else ""
        # one write: a Ctrl-C cannot leave the line without its end
        print(f"mbopt: {self.description}: {part}{extra}, {_clock(el)} elapsed{left}\n",
              end="", file=sys.stderr, flush=True)


@contextlib.contextmanager
def progress(description: str, *, total: float = 1.0) -> Iterator[Callable[[float], None]]:
    """Progress of long work on stderr: a bar (count, rate, ETA) on a terminal, plain
    lines in a log.

    The display is chosen by the environment variable ``MBOPT_PROGRESS``: ``auto`` (the
    default: a bar when stderr is a terminal, else a line after 15 s and every 30 s
    with the fraction done, the time elapsed and an estimate of the time left),
    ``bar``, ``lines`` or ``off``; ``MBOPT_PROGRESS_EVERY=SECONDS`` sets both
    intervals of the lines.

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

    mode = _mode()
    console = Console(stderr=True)
    if mode == "off":
        yield lambda done: None
        return
    if mode == "lines" or (mode == "auto" and not console.is_terminal):
        yield _Lines(description, total)
        return
    cols = [TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn()
            if total != 1.0 else TextColumn("{task.percentage:>3.0f}%"),
            TimeElapsedColumn(), TimeRemainingColumn()]
    with Progress(*cols, console=console, transient=True) as bar:
        task = bar.add_task(description, total=total)
        yield lambda done: bar.update(task, completed=done)


class _Iterations:
    """Ipopt's iterations as a display note: solves so far, the iteration, objective,
    constraint violation and the stage (:func:`mbopt.ocp._watch.stage`)."""

    def __init__(self, description: str, show: Callable[[str], None], *,
                 lines: bool) -> None:
        self.description, self.show, self.lines = description, show, lines
        self.solves = 0
        self.t0 = time.monotonic()
        first, self.every = _line_times()
        self.next = self.t0 + first if lines else 0.0

    def __call__(self, it: Any) -> None:
        from mbopt.ocp._watch import current_stage

        if it.iteration == 0:
            self.solves += 1
        now = time.monotonic()
        if now < self.next:
            return
        self.next = now + (self.every if self.lines else 0.1)
        where = current_stage()
        self.show(f"{where + ': ' if where else ''}solve {max(self.solves, 1)}, iteration "
                  f"{it.iteration}, objective {it.objective:.6g}, constraint violation "
                  f"{it.violation:.1e}, {_clock(now - self.t0)} elapsed")


@contextlib.contextmanager
def solver_progress(description: str) -> Iterator[None]:
    """Progress of the Ipopt solves inside the block, as iterations so far (no total).

    Every solve through :func:`mbopt.ocp.ipopt.run_nlpsol` in this thread reports its
    iterations here: a spinner with the stage, the solve count, the iteration, the
    objective and the constraint violation on a terminal; plain lines in a log (the
    intervals of :func:`progress`); nothing with ``MBOPT_PROGRESS=off``.

    Parameters
    ----------
    description : str
        What is running.

    Yields
    ------
    None
    """
    from mbopt.ocp._watch import reporting

    mode = _mode()
    if mode == "off":
        yield
        return
    from rich.console import Console

    console = Console(stderr=True)
    if mode == "lines" or (mode == "auto" and not console.is_terminal):
        def line(note: str) -> None:
            print(f"mbopt: {description}: {note}\n", end="", file=sys.stderr, flush=True)

        with reporting(_Iterations(description, line, lines=True)):
            yield
        return
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    with Progress(SpinnerColumn(), TextColumn("{task.description}"),
                  TextColumn("{task.fields[note]}"), TimeElapsedColumn(), console=console,
                  transient=True) as bar:
        task = bar.add_task(description, total=None, note="")
        with reporting(_Iterations(description, lambda note: bar.update(task, note=note),
                                   lines=False)):
            yield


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
