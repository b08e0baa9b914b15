"""The ``--out DIR`` / ``--format`` options of the job commands (internal).

:func:`out_option` adds both options to a command and hands it one ``outputs`` argument
(``None`` without ``--out``), the folder checked before any computation (a file given
as the folder is exit 2); :func:`emit` writes the result's tables and the ``--json``
object (``DIR/result.json``) there, then prints as :meth:`JobContext.emit` does.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import click

from mbopt._contract import JobContext
from mbopt.io.tables import FORMATS, check_directory

__all__ = ["Outputs", "emit", "out_option"]


@dataclass(frozen=True)
class Outputs:
    """Where and how ``--out`` writes.

    Parameters
    ----------
    directory : Path
        The folder.
    fmt : str
        ``"parquet"`` or ``"csv"``.
    """

    directory: Path
    fmt: str


def out_option(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Add ``--out DIR`` and ``--format`` to a command; it receives ``outputs``.

    Parameters
    ----------
    fn : callable
        The command's function, with an ``outputs`` keyword.

    Returns
    -------
    callable
        The decorated function.
    """
    @functools.wraps(fn)
    def wrapper(*args: Any, out_dir: str | None, out_format: str, **kwargs: Any) -> Any:
        out = None if out_dir is None else Outputs(check_directory(out_dir), out_format)
        return fn(*args, outputs=out, **kwargs)

    wrapper = click.option("--format", "out_format", type=click.Choice(FORMATS),
                           default="parquet", show_default=True,
                           help="Format of the --out tables.")(wrapper)
    return click.option("--out", "out_dir", metavar="DIR",
                        help="Write the run's trajectories (one table per concept) and "
                             "result.json (the --json object) into DIR.")(wrapper)


def emit(job: JobContext, result: Any, payload: dict[str, Any], out: Outputs | None, *,
         solver_status: str | None = None) -> bool:
    """Write ``--out`` if asked, then print the JSON if asked.

    Parameters
    ----------
    job : JobContext
        The command's context.
    result : object
        The job's result (``tables()``).
    payload : dict
        Its ``to_dict()``.
    out : Outputs or None
        The ``--out`` folder and format.
    solver_status : str, optional
        As for :meth:`JobContext.emit`.

    Returns
    -------
    bool
        Whether JSON was printed.
    """
    if out is not None:
        from mbopt.io.tables import write_tables
        from mbopt.jobs.report import envelope

        fields = dict(payload)
        status = fields.pop("solver_status", None)
        if solver_status is not None:
            status = solver_status
        write_tables(result, out.directory, fmt=out.fmt,
                     document=envelope(job.command, fields, solver_status=status))
    return job.emit(payload, solver_status=solver_status)
