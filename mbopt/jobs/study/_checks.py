"""Checks of a study file done before anything runs (internal): finite numbers, the
``[simulate]`` table of identification replicates, and the recorded fields against the
fields the job's result has (its published JSON Schema)."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import fields
from functools import cache
from typing import Any

from mbopt.errors import ConfigError
from mbopt.io.schema import REQUIRED, Key, validate

__all__ = ["ENVELOPE", "SIMULATE_KEYS", "check_record", "refuse_nonfinite",
           "result_fields", "simulation"]

#: Fields of a job's ``--json`` output that are the envelope's, not the result's
#: (``status`` and ``error`` are the table's own columns; ``solver_status`` is the
#: result's, kept).
ENVELOPE = ("mbopt_version", "command", "status", "error")


def refuse_nonfinite(obj: Any, where: str) -> None:
    """Refuse NaN and infinities anywhere in a parsed document.

    Parameters
    ----------
    obj : object
        Tables, lists and scalars as parsed from TOML.
    where : str
        Dotted name of ``obj`` for the message.

    Raises
    ------
    ConfigError
        Naming the first non-finite value's key.

    Examples
    --------
    >>> refuse_nonfinite({"vary": {"gains.alpha3": [1.0, float("nan")]}}, "study")
    Traceback (most recent call last):
    ...
    mbopt.errors.ConfigError: study: vary."gains.alpha3"[1] must be a finite number, got nan
    """
    def name(parent: str, key: str) -> str:
        part = json.dumps(key) if "." in key or not key else key
        return f"{parent}.{part}" if parent else part

    def walk(v: Any, path: str) -> None:
        if isinstance(v, float) and not math.isfinite(v):
            raise ConfigError(f"{where}: {path} must be a finite number, got {v!r}")
        if isinstance(v, dict):
            for k, x in v.items():
                walk(x, name(path, str(k)))
        elif isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                walk(x, f"{path}[{i}]")

    walk(obj, "")


def _simulate_schema() -> dict[str, Key]:
    """The keys of ``[simulate]``: :class:`SensorSimulation`'s, with its ranges."""
    from mbopt.jobs.simulate_sensor.scenario import _KEYS, SensorSimulation

    defaults = {f.name: f.default for f in fields(SensorSimulation)}
    out: dict[str, Key] = {}
    for n in SIMULATE_KEYS:
        base = _KEYS.get(n, Key("bool"))  # with_psi: a boolean
        default = defaults.get(n, REQUIRED)
        if n in ("beta1", "beta2", "beta_mu"):
            default = REQUIRED
        out[n] = Key(base.kind, default, minimum=base.minimum, maximum=base.maximum,
                     strict=base.strict, length=base.length, doc=base.doc)
    return out


#: The keys of ``[simulate]`` (and of ``simulate.<key>`` in ``[vary]`` / ``[[case]]``).
SIMULATE_KEYS = ("beta1", "beta2", "beta_mu", "noise", "t_end", "rate", "sensors",
                 "with_psi")


def simulate_key(name: str) -> Key:
    """The declaration of one ``[simulate]`` key.

    Parameters
    ----------
    name : str
        One of :data:`SIMULATE_KEYS`.

    Returns
    -------
    Key
        Its type and range.
    """
    return _simulate_schema()[name]


def simulation(raw: Any, where: str = "simulate") -> dict[str, Any]:
    """Validate the settings of simulated data (``[simulate]``, with a point's overrides).

    Parameters
    ----------
    raw : object
        The parsed table.
    where : str
        Its name for the message.

    Returns
    -------
    dict
        Every key, defaults filled in, converted (``sensors`` a list).

    Raises
    ------
    ConfigError
        For a missing true parameter, an unknown key, a wrong type (``with_psi`` must be
        true or false) or a value out of range.
    """
    if not isinstance(raw, dict):
        raise ConfigError(f"[{where}] must be a table (beta1, beta2, beta_mu, ...), got "
                          f"{raw!r}")
    schema = _simulate_schema()
    bad = sorted(set(raw) - set(schema))
    if bad:
        raise ConfigError(f"{where}: unknown key(s) {bad}; expected some of {list(schema)}")
    missing = [k for k, key in schema.items() if key.default is REQUIRED and k not in raw]
    if missing:
        raise ConfigError(f"[{where}] needs {', '.join(missing)} (the true parameters of "
                          f"the simulated data); got {sorted(raw)}")
    v = validate({where: raw}, {where: schema}, what="study")[where]
    from mbopt.jobs.simulate_sensor.scenario import SensorSimulation

    SensorSimulation(**v)  # the checks across keys (distinct sensors, samples)
    return {k: list(x) if isinstance(x, tuple) else x for k, x in v.items()}


def _props(node: Any) -> dict[str, Any]:
    """The properties a JSON Schema object declares, with those of its sub-schemas."""
    out: dict[str, Any] = {}
    if not isinstance(node, dict):
        return out
    for k, v in (node.get("properties") or {}).items():
        out.setdefault(k, v)
    for sub in ("allOf", "anyOf", "oneOf"):
        for s in node.get(sub) or ():
            for k, v in _props(s).items():
                out.setdefault(k, v)
    for sub in ("if", "then", "else"):
        for k, v in _props(node.get(sub)).items():
            out.setdefault(k, v)
    return out


def _open(node: Any) -> bool:
    """Whether an object of the schema may hold keys it does not name."""
    return isinstance(node, dict) and "object" in json.dumps(node.get("type")) and (
        not node.get("properties") or node.get("additionalProperties", True) is not False)


@cache
def _schema(job: str) -> dict[str, Any] | None:
    from mbopt.jobs.registry import job as registry_job

    path = registry_job(job).json_schema
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):  # an install without the docs: no check
        return None
    return doc if isinstance(doc, dict) else None


def result_fields(job: str) -> tuple[str, ...] | None:
    """The fields of a job's result a study may record (its JSON Schema's properties).

    Parameters
    ----------
    job : str
        A study job.

    Returns
    -------
    tuple of str or None
        Top-level fields, sorted, without the envelope's; ``None`` when the schema is
        not installed.
    """
    doc = _schema(job)
    if doc is None:
        return None
    return tuple(sorted(k for k in _props(doc) if k not in ENVELOPE))


def check_record(job: str, record: Iterable[str]) -> None:
    """Refuse recorded fields the job's result does not have.

    A field is a top-level field of the result, or ``field.key`` of a table the schema
    names (``gains.alpha3``) or leaves open (``estimates.beta1``).

    Parameters
    ----------
    job : str
        A study job.
    record : iterable of str
        ``[study] record``.

    Raises
    ------
    ConfigError
        Naming the unknown field and listing the fields the job produces.
    """
    doc = _schema(job)
    if doc is None:
        return
    top = {k: v for k, v in _props(doc).items() if k not in ENVELOPE}
    for name in record:
        node: Any = {"properties": top, "type": "object", "additionalProperties": False}
        parts = name.split(".")
        for i, part in enumerate(parts):
            props = _props(node)
            if part in props and (i > 0 or part in top):
                node = props[part]
                continue
            if i > 0 and _open(node):
                break
            where = ".".join(parts[:i])
            inner = (f" ({where} has no key {part!r}; its keys are {sorted(props)})"
                     if i and props else f" ({where} is not a table)" if i else "")
            raise ConfigError(f"study.record: the job {job!r} produces no field {name!r}"
                              f"{inner}; it produces {sorted(top)}")
