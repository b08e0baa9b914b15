"""Exception hierarchy of mbopt.

Every error raised on purpose by mbopt derives from :class:`MboptError`, and
also from the builtin exception a caller would naturally catch, so that
``except ValueError`` keeps working for bad input.
"""

from __future__ import annotations

__all__ = ["ConfigError", "MboptError", "SolverError", "UnstableError"]


class MboptError(Exception):
    """Base class of all errors raised by mbopt."""


class ConfigError(MboptError, ValueError):
    """Invalid input: a parameter, a scenario file or a data file.

    The message states the expected and the actual value.
    """


class SolverError(MboptError, RuntimeError):
    """A numerical solver did not succeed.

    Parameters
    ----------
    message : str
        Human-readable description, including what to try.
    status : str
        The solver's own status string.
    """

    def __init__(self, message: str, *, status: str = "unknown") -> None:
        super().__init__(message)
        self.status = status


class UnstableError(SolverError):
    """A closed-loop design is unstable, so no steady state or result exists.

    Parameters
    ----------
    message : str
        Description including the offending eigenvalue.
    max_real : float
        Largest real part of the closed-loop eigenvalues.
    """

    def __init__(self, message: str, *, max_real: float) -> None:
        super().__init__(message, status="unstable")
        self.max_real = max_real
