"""The command group and the helpers every command module shares (internal): the
finite-number check, ``--plot`` paths, ``--set``, loading a scenario through the jobs
registry, printing a table. :mod:`mbopt.cli` and :mod:`mbopt._cli_sensing` add their
commands to :data:`cli`; neither imports the other's commands back."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import click

from mbopt import __version__
from mbopt._cli_verbose import VerboseGroup, group_verbose_option

__all__ = ["FIGURES", "cli"]

FIGURES = (".png", ".pdf", ".svg")


def _finite(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        raise click.BadParameter(f"must be finite, got {value}")
    return value


def _plot_path(plot: str | None, *inputs: str | None) -> Path | None:
    from mbopt.io.atomic import check_output

    return None if plot is None else check_output(plot, option="--plot", suffixes=FIGURES,
                                                  inputs=inputs)


def _set_option(fn: Any) -> Any:
    return click.option("--set", "sets", multiple=True, metavar="KEY=VALUE",
                        help="Override a dotted key of the file (repeatable; the value is "
                             "TOML: --set gains.alpha3=10 --set profile.kind='\"valley\"').")(fn)


def _load(job: str, path: str | Path | None, sets: Sequence[str], *,
          default: Any = None) -> Any:
    """The job's scenario from its file and ``--set`` overrides (the registry's loader);
    ``default`` when there is neither a file nor an override."""
    from mbopt.jobs.overrides import parse_set
    from mbopt.jobs.registry import job as registry_job

    spec = registry_job(job)
    overrides = parse_set(sets)
    if path is not None:
        return spec.load(path, overrides=overrides)
    if not overrides and default is not None:
        return default()
    return spec.from_dict({}, overrides=overrides, name="defaults")


def _print_table(table: Any) -> None:
    from rich.console import Console

    con = Console()
    if not con.is_terminal:  # piped: as wide as the table needs, no wrapping
        con = Console(width=max(160, con.width), soft_wrap=True)
    con.print(table)


@click.group(cls=VerboseGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="mbopt")
@group_verbose_option
def cli() -> None:
    """mbopt: models of a millipede-inspired Timoshenko-beam robot."""


