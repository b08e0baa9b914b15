"""One entry of the jobs registry (:mod:`mbopt.jobs.registry`): a job's scenario type,
constructor, runner, result type and schemas, named by ``"module:name"`` and imported
when used, so that the table costs nothing to import."""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mbopt.errors import ConfigError
from mbopt.io.schema import Key, Schema, dotted_keys
from mbopt.jobs.overrides import apply_overrides

__all__ = ["Job"]

_ROOT = Path(__file__).resolve().parents[2]


def _resolve(ref: str) -> Any:
    module, _, attr = ref.partition(":")
    return getattr(importlib.import_module(module), attr)


@dataclass(frozen=True)
class Job:
    """One job of the table.

    Parameters
    ----------
    name : str
        The command's name (``"track"``, ``"simulate-sensor"``).
    scenario : str
        ``"module:Class"`` of the scenario type.
    result : str
        ``"module:Class"`` of the result type (its ``to_dict()`` is the ``--json``
        payload).
    constructor : str or None
        ``"module:function"`` ``(data, *, name, base) -> scenario``; ``None``: the job
        has no scenario document (its scenario is built from options).
    runner : str
        ``"module:function"`` ``(scenario, **options) -> result``.
    schema : str or None
        ``"module:NAME"`` of the document's schema (the keys overrides may set).
    study_options : dict or None
        The runner options a study may set (``[study] options``); ``None``: a study
        cannot run the job.
    check : str or None
        ``"module:function"`` validating a study point's document before anything
        runs (default: the constructor; cheaper where building the model is costly).
    markers : tuple of str
        Tables that identify the job's files (:func:`infer_job`).
    noun : str
        What its file is called in messages (``"experiment"``).
    replicates : bool
        Whether its runner takes measurements (``data=``) that a study may give as a
        file (``study.data``) or simulate (``[replicates]`` with ``[simulate]``).
    """

    name: str
    scenario: str
    result: str
    constructor: str | None
    runner: str
    schema: str | None = None
    study_options: Mapping[str, Key] | None = None
    check: str | None = None
    markers: tuple[str, ...] = field(default=())
    noun: str = "scenario"
    replicates: bool = False

    def __post_init__(self) -> None:
        for what in ("scenario", "result", "runner", "constructor", "schema", "check"):
            ref = getattr(self, what)
            if ref is not None and (not isinstance(ref, str) or ":" not in ref):
                raise ConfigError(f"job {self.name}: {what} must be 'module:name', got "
                                  f"{ref!r}")

    @property
    def scenario_type(self) -> type:
        """The scenario class."""
        cls: type = _resolve(self.scenario)
        return cls

    @property
    def result_type(self) -> type:
        """The result class."""
        cls: type = _resolve(self.result)
        return cls

    @property
    def json_schema(self) -> Path:
        """The published JSON Schema of the job's ``--json`` output."""
        return _ROOT / "docs" / "schemas" / f"{self.name}.schema.json"

    def document_schema(self) -> Schema:
        """The schema of the job's scenario document (empty: no document).

        Returns
        -------
        Schema
            ``table -> key -> Key``.
        """
        if self.schema is None:
            return {}
        schema = _resolve(self.schema)
        out: Schema = schema() if callable(schema) else schema
        return out

    def known_keys(self) -> dict[str, Key]:
        """The dotted keys an override may set.

        Returns
        -------
        dict
            ``"table.key" -> Key``.
        """
        return dotted_keys(self.document_schema())

    def from_dict(self, data: Mapping[str, Any], *,
                  overrides: Mapping[str, Any] | None = None, name: str = "scenario",
                  base: str | Path = ".") -> Any:
        """Build the job's scenario from a parsed document.

        Parameters
        ----------
        data : mapping
            The document (the tables of the job's scenario file).
        overrides : mapping, optional
            Dotted keys (``"gains.alpha3"``) replacing values of the document.
        name : str
            Label of the scenario.
        base : str or Path
            Folder that relative paths of the document start from.

        Returns
        -------
        object
            The validated scenario (:attr:`scenario_type`).

        Raises
        ------
        ConfigError
            For an unknown override key, table or key, or a bad value.
        """
        if self.constructor is None:
            raise ConfigError(f"job {self.name!r} has no scenario document; build its "
                              f"scenario ({self.scenario.split(':')[1]}) directly")
        doc = apply_overrides(data, overrides or {}, known=self.known_keys())
        return _resolve(self.constructor)(doc, name=name, base=Path(base))

    def load(self, path: str | Path, overrides: Mapping[str, Any] | None = None) -> Any:
        """Read and validate the job's scenario file.

        Parameters
        ----------
        path : str or Path
            The TOML file.
        overrides : mapping, optional
            Dotted keys replacing values of the file.

        Returns
        -------
        object
            The scenario, named after the file.

        Raises
        ------
        ConfigError
            If the file is missing, not TOML, or invalid (with its overrides).
        """
        from mbopt.io.toml import read_toml

        p = Path(path)
        return self.from_dict(read_toml(p, self.noun), overrides=overrides, name=p.stem,
                              base=p.resolve().parent)

    def check_point(self, data: Mapping[str, Any]) -> Any:
        """Validate a study point's document (without running it).

        Parameters
        ----------
        data : mapping
            The resolved document.

        Returns
        -------
        object
            What the check returns (the scenario, or the validated tables).
        """
        if self.check is None:
            return self.from_dict(data)
        return _resolve(self.check)(dict(data))

    def run(self, scenario: Any, **options: Any) -> Any:
        """Run the job on a scenario.

        Parameters
        ----------
        scenario : object
            The job's scenario (:meth:`load`, :meth:`from_dict`).
        **options
            The runner's keyword options (the command's flags: ``controller``,
            ``method``, ``data``, ...).

        Returns
        -------
        object
            The result; its ``to_dict()`` is the command's ``--json`` output without
            ``mbopt_version``, ``command``, ``status`` and ``solver_status``.

        Raises
        ------
        SolverError
            When the job's solver fails.
        """
        return _resolve(self.runner)(scenario, **options)
