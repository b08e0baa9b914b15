"""Resuming an interrupted model-B co-design: each solved part of a stage (a thesis
design, a scan point, the co-design NLP, its re-simulation, a front point) is kept in a
checkpoint and loaded instead of solved again on a rerun of the same problem.

The checkpoint is a :class:`mbopt.io.checkpoint.Checkpoint` log (one JSON line per
part, synced at once; a torn last line is dropped) whose keys start with a hash of
the validated problem (:func:`fingerprint`), so that a changed file or ``--set`` never
reuses a stale part. The trajectories a part hands on (the warm start of the next
front point, the plan that is re-simulated) go to ``PATH.arrays/<hash>-<part>.npz``,
written to a temporary name and renamed into place
(:func:`mbopt.io.atomic.atomic_write_bytes`) before the part's line is appended, so a
logged part always has its arrays.
"""

from __future__ import annotations

import dataclasses
import io
import json
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mbopt.io.atomic import atomic_write_bytes
from mbopt.io.checkpoint import Checkpoint

__all__ = ["CHECKPOINT_NAME", "StageLog", "fingerprint"]

log = logging.getLogger(__name__)

#: The checkpoint's file name in the ``--out`` folder.
CHECKPOINT_NAME = "codesign-checkpoint.jsonl"

#: The key of a part's trajectories in its data.
ARRAYS = "_arrays"


def _plain(obj: Any) -> Any:
    """A JSON-ready description of a validated object (its compared dataclass fields,
    arrays as lists, CasADi expressions as their text)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {"__type__": type(obj).__name__,
                **{f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                   if f.compare}}
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    return f"{type(obj).__name__}:{obj}"


def fingerprint(problem: Any) -> str:
    """A hash of a validated problem and the package version.

    Parameters
    ----------
    problem : LocomotionCodesign
        The problem (its scenario's model, path, gains, placement and the settings).

    Returns
    -------
    str
        16 hex digits; equal for equal problems.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> fingerprint(SimpleNamespace()) == fingerprint(SimpleNamespace())
    True
    """
    import mbopt
    from mbopt.jobs.study.points import digest

    return digest({"version": mbopt.__version__, "problem": _plain(problem)})


def _normal(data: dict[str, Any]) -> dict[str, Any]:
    """``data`` as it reads back from the log (tuples as lists, numpy scalars as
    Python ones), so that a solved and a loaded part are the same."""
    out: dict[str, Any] = json.loads(json.dumps(_plain(data)))
    return out


class StageLog:
    """The solved parts of one co-design run, kept in a checkpoint (or nowhere).

    Parameters
    ----------
    path : str or Path or None
        The checkpoint log; None keeps nothing (every part is solved).
    problem : LocomotionCodesign
        The problem, whose :func:`fingerprint` prefixes the keys.

    Raises
    ------
    ConfigError
        If the log cannot be created or another run holds it.
    """

    def __init__(self, path: str | Path | None, problem: Any) -> None:
        self.path = None if path is None else Path(path)
        self.key = fingerprint(problem)
        self._log = None if self.path is None else Checkpoint(self.path)
        self._loaded: dict[str, int] = {}
        self._solved: dict[str, int] = {}
        if self._log is not None:
            other = sum(1 for k, _ in self._log.items() if not k.startswith(self.key + ":"))
            if other:
                log.info("%s: %d parts of another problem (file changed) are not reused",
                         self.path, other)

    def _arrays_file(self, name: str) -> Path:
        folder = Path(f"{self.path}.arrays")
        return folder / f"{self.key}-{name.replace('/', '-')}.npz"

    def _load(self, name: str) -> dict[str, Any] | None:
        if self._log is None or not self._log.done(f"{self.key}:{name}"):
            return None
        entry = self._log.get(f"{self.key}:{name}")
        data = dict(entry["data"])
        if entry.get("arrays"):
            try:
                with np.load(self._arrays_file(name)) as z:
                    data[ARRAYS] = {k: np.array(z[k]) for k in z.files}
            except (OSError, ValueError, KeyError) as exc:
                log.warning("%s: the arrays of %s are unreadable (%s); solving it again",
                            self.path, name, exc)
                return None
        return data

    def _store(self, name: str, data: dict[str, Any],
               arrays: dict[str, Any] | None) -> None:
        if self._log is None:
            return
        if arrays:
            buf = io.BytesIO()
            np.savez(buf, **{k: np.asarray(v, dtype=float)  # type: ignore[arg-type]
                             for k, v in arrays.items()})
            atomic_write_bytes(self._arrays_file(name), buf.getvalue())
        self._log.record(f"{self.key}:{name}", {"data": data, "arrays": bool(arrays)})

    def part(self, name: str, solve: Callable[[], dict[str, Any]]) -> dict[str, Any]:
        """The part ``name``: loaded from the checkpoint, or solved and kept.

        Parameters
        ----------
        name : str
            ``"<stage>/<part>"`` (``"gains/front/1"``).
        solve : callable
            Returns the part's JSON-ready data; its trajectories (arrays) under
            ``"_arrays"``.

        Returns
        -------
        dict
            The data (as read back from the log), with ``"_arrays"`` if it had any.
        """
        stage_name = name.split("/", 1)[0]
        got = self._load(name)
        if got is not None:
            self._loaded[stage_name] = self._loaded.get(stage_name, 0) + 1
            log.info("resumed %s from %s", name, self.path)
            return got
        data = dict(solve())
        arrays = data.pop(ARRAYS, None)
        data = _normal(data)
        self._store(name, data, arrays)
        self._solved[stage_name] = self._solved.get(stage_name, 0) + 1
        if arrays:
            data[ARRAYS] = {k: np.asarray(v, dtype=float) for k, v in arrays.items()}
        return data

    def report(self, stage_name: str) -> None:
        """Say on the log (a warning: shown without ``-v``) how much of a stage was
        loaded.

        Parameters
        ----------
        stage_name : str
            ``"head_force"`` or ``"gains"``.
        """
        n = self._loaded.get(stage_name, 0)
        if n:
            log.warning("resumed stage %s from %s (%d of %d parts loaded, not solved)",
                        stage_name, self.path, n, n + self._solved.get(stage_name, 0))

    def close(self) -> None:
        """Release the checkpoint (its content stays)."""
        if self._log is not None:
            self._log.close()
