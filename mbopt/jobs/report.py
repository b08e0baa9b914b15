"""What every job prints: one status vocabulary, the version, strict JSON.

Every command's JSON object carries ``mbopt_version``, ``command`` and ``status``,
one of :data:`STATUSES`:

- ``"ok"``: the job ran and its answer is in the object (an unstable design is an
  answer: ``"stable": false``);
- ``"failed"``: a solver did not succeed (exit code 3); ``solver_status`` holds the
  solver's own status and ``error`` the message;
- ``"interrupted"``: the user pressed Ctrl-C (exit code 130).

The solver's own word (Ipopt's ``Solve_Succeeded``, OSQP's ``solved``) is kept in
``solver_status``, never in ``status``. Non-finite numbers are written as ``null``:
the output is strict JSON.
"""

from __future__ import annotations

import json
import math
from typing import Any

__all__ = ["STATUSES", "envelope", "failure", "to_json"]

#: The status vocabulary shared by every command.
STATUSES = ("ok", "failed", "interrupted")


def _strict(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v) for v in value]
    if hasattr(value, "tolist"):  # numpy scalars and arrays
        return _strict(value.tolist())
    return value


def envelope(command: str, payload: dict[str, Any], *, status: str = "ok",
             solver_status: str | None = None) -> dict[str, Any]:
    """Wrap a job's fields with the common header.

    Parameters
    ----------
    command : str
        The CLI command (``"track"``).
    payload : dict
        The job's own fields (its result's ``to_dict()``).
    status : str
        One of :data:`STATUSES`.
    solver_status : str, optional
        The solver's own status string, if a solver ran.

    Returns
    -------
    dict
        ``mbopt_version, command, status, solver_status`` then the payload.

    Examples
    --------
    >>> d = envelope("modes", {"omega": [2.07]})
    >>> d["status"], d["command"]
    ('ok', 'modes')
    """
    from mbopt import __version__

    if status not in STATUSES:
        raise ValueError(f"status must be one of {STATUSES}, got {status!r}")
    payload = {k: v for k, v in payload.items() if k not in ("status", "solver_status")}
    return {"mbopt_version": __version__, "command": command, "status": status,
            "solver_status": solver_status, **payload}


def failure(command: str, error: str, *, status: str = "failed",
            solver_status: str | None = None) -> dict[str, Any]:
    """The JSON object of a job that did not finish.

    Parameters
    ----------
    command : str
        The CLI command.
    error : str
        One-line message.
    status : str
        ``"failed"`` or ``"interrupted"``.
    solver_status : str, optional
        The solver's own status.

    Returns
    -------
    dict
        The header with ``error``.
    """
    return envelope(command, {"error": error}, status=status, solver_status=solver_status)


def to_json(obj: dict[str, Any]) -> str:
    """Serialise to strict JSON (``NaN`` and infinities become ``null``).

    Parameters
    ----------
    obj : dict
        The object.

    Returns
    -------
    str
        One line of JSON.

    Examples
    --------
    >>> to_json({"eps_w": float("nan")})
    '{"eps_w": null}'
    """
    return json.dumps(_strict(obj), allow_nan=False)
