"""Whether this process's run was interrupted by Ctrl-C, and what a swallowed Ctrl-C looks like.

The SIGINT handler of the exit-code contract (:mod:`mbopt._contract`) records the
interrupt here; code below the CLI (the study runner) asks :func:`is_interrupt` whether a
solver failure is really the user's Ctrl-C. Kept apart from the contract so that the
jobs can ask without importing the CLI layer.
"""

from __future__ import annotations

from mbopt.errors import SolverError

__all__ = ["INTERRUPT_STATUSES", "Interrupts", "is_interrupt"]

#: Statuses an interrupted solve reports (Ipopt catches SIGINT and returns one of them).
INTERRUPT_STATUSES = ("NonIpopt_Exception_Thrown", "User_Requested_Stop", "interrupted")


class Interrupts:
    """Whether SIGINT arrived during this process's run (set by the contract's handler)."""

    seen = False


def is_interrupt(exc: SolverError) -> bool:
    """Whether a solver failure is a Ctrl-C that the solver caught.

    Ipopt (and the wrappers around it) catch SIGINT and return a status instead of
    raising :class:`KeyboardInterrupt`; such a failure is the user's interrupt, not the
    problem's answer.

    Parameters
    ----------
    exc : SolverError
        The failure.

    Returns
    -------
    bool
        ``True`` when SIGINT arrived during this process's run and the failure's status
        is one an interrupted solve reports (``NonIpopt_Exception_Thrown``,
        ``User_Requested_Stop`` or ``interrupted``).
    """
    return Interrupts.seen and exc.status in INTERRUPT_STATUSES
