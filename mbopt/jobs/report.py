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

__all__ = ["STATUSES", "ShortRepr", "envelope", "failure", "short_repr", "to_json"]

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


#: At most this many lines of fields in :func:`short_repr` (plus a header and a tail).
_REPR_LINES = 8
_REPR_WIDTH = 88


def _brief(value: Any) -> str | None:
    """One short text for a field, ``None`` for what only the summary line counts."""
    if value is None or isinstance(value, (bool, int, str)):
        text = repr(value)
        return text if len(text) <= 40 else text[:36] + "...'"
    if isinstance(value, float):
        return f"{value:.6g}"
    if hasattr(value, "tolist") and not hasattr(value, "shape"):  # numpy scalar
        return _brief(value.tolist())
    if isinstance(value, dict):
        parts = [f"{k}={_brief(v)}" for k, v in value.items()
                 if isinstance(v, (bool, int, float, str)) or v is None]
        if len(parts) == len(value) and len(value) <= 4:
            return "{" + ", ".join(parts) + "}"
        return f"<dict of {len(value)}>"
    import numpy as np

    try:
        arr = np.asarray(value)
    except (ValueError, TypeError):  # ragged
        arr = None
    if arr is not None and arr.dtype.kind in "biufcU" and arr.ndim >= 1:
        if arr.ndim == 1 and arr.size <= 4:
            return "[" + ", ".join(_brief(v.item()) or "?" for v in arr) + "]"
        return f"<array shape {arr.shape}>"
    return f"<list of {len(value)}>" if isinstance(value, (list, tuple)) else \
        f"<{type(value).__name__}>"


def short_repr(result: Any) -> str:
    """A few lines describing a job's result: its type, status and headline numbers.

    Built from ``result.to_dict()``: scalars and short lists are shown, arrays as
    ``<array shape (200, 8)>``, nested tables summarised; at most about ten lines.

    Parameters
    ----------
    result : object
        A job's result (with ``to_dict()``).

    Returns
    -------
    str
        The text.

    Examples
    --------
    >>> class R(ShortRepr):
    ...     def to_dict(self):
    ...         return {"cost": 1.5, "x": [[0.0] * 8] * 200, "solver_status": "solved"}
    >>> print(R())
    R(status='ok', solver_status='solved')
      cost=1.5  x=<array shape (200, 8)>
    """
    d = dict(result.to_dict())
    status = d.pop("status", None)
    solver = d.pop("solver_status", None)
    if solver is None:
        solver = getattr(result, "solver_status", None)
    if status not in STATUSES:  # a solver's word, or none: the job itself ran
        solver = status if solver is None else solver
        status = "ok"
    head = f"{type(result).__name__}(status={status!r}"
    head += ")" if solver is None else f", solver_status={_brief(solver)})"
    scalars: list[str] = []
    others: list[str] = []
    for k, v in d.items():
        text = f"{k}={_brief(v)}"
        (others if text.endswith(">") else scalars).append(text)
    lines: list[str] = []
    shown = 0
    for item in scalars + others:
        if lines and len(lines[-1]) + 2 + len(item) <= _REPR_WIDTH:
            lines[-1] += "  " + item
        elif len(lines) < _REPR_LINES:
            lines.append("  " + item)
        else:
            break
        shown += 1
    if shown < len(d):
        lines.append(f"  ... {len(d) - shown} more fields (to_dict())")
    return "\n".join([head, *lines])


class ShortRepr:
    """Mixin: a result's ``repr`` is :func:`short_repr` (a dataclass using it needs
    ``repr=False``)."""

    __slots__ = ()

    def __repr__(self) -> str:
        return short_repr(self)
