"""The ``-v/--verbose`` option of every command (internal): after the command as well as
before it (``mbopt modes -v`` and ``mbopt -v modes``), with the same meaning."""

from __future__ import annotations

import logging
from typing import Any

import click

__all__ = ["VERBOSE_HELP", "VerboseGroup", "group_verbose_option", "verbose_option"]

VERBOSE_HELP = "Log progress (-v info, -vv debug)."


def _start_logging(ctx: click.Context, param: click.Parameter, value: int) -> int:
    """The group's ``-v``: configure logging, and keep the count for the commands'."""
    ctx.meta["mbopt.verbose"] = value
    logging.basicConfig(level=logging.WARNING - 10 * min(value, 2),
                        format="%(levelname)s %(name)s: %(message)s")
    return value


def group_verbose_option(fn: Any) -> Any:
    """The group's ``-v/--verbose`` option (before the command).

    Parameters
    ----------
    fn : callable
        The group's function.

    Returns
    -------
    callable
        With the option (its value is not passed on).
    """
    return click.option("-v", "--verbose", count=True, expose_value=False,
                        callback=_start_logging, help=VERBOSE_HELP)(fn)


def _more_verbose(ctx: click.Context, param: click.Parameter, value: int) -> int:
    """``-v`` after a command: counts with the group's (``mbopt -v modes -v`` is -vv)."""
    if value:
        meta = ctx.find_root().meta
        meta["mbopt.verbose"] = meta.get("mbopt.verbose", 0) + value
        logging.getLogger().setLevel(logging.WARNING - 10 * min(meta["mbopt.verbose"], 2))
    return value


def verbose_option(fn: Any) -> Any:
    """The ``-v/--verbose`` option of every command, with the group's meaning.

    Parameters
    ----------
    fn : callable or click.Command
        What to decorate.

    Returns
    -------
    callable or click.Command
        With the option (its value is not passed on).
    """
    return click.option("-v", "--verbose", count=True, expose_value=False,
                        callback=_more_verbose, help=VERBOSE_HELP)(fn)


class VerboseGroup(click.Group):
    """A group whose every command (and sub-group) also takes ``-v`` after its name."""

    group_class = type  # sub-groups are VerboseGroup too

    def add_command(self, cmd: click.Command, name: str | None = None) -> None:
        """Register ``cmd`` with the shared ``-v`` option added.

        Parameters
        ----------
        cmd : click.Command
            The command (or group).
        name : str, optional
            Its name (default: the command's).
        """
        if not any(p.name == "verbose" for p in cmd.params):
            verbose_option(cmd)
        super().add_command(cmd, name)
