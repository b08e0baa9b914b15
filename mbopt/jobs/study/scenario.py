"""The study file of ``mbopt study run``: which problem, which job, what varies, what to record.

A study is a TOML file::

    [study]
    name = "ch4_grid"                       # default: the file's stem
    problem = "problems/shape_tracking/valley.toml"   # relative to this file, or the repo
    job = "track"                           # "schedule", "follow", "identify", "codesign", "mpc"
    record = ["eps_w", "eps_psi", "stable"] # fields of the job's to_dict() (dotted: "gains.alpha3")
    data = "problems/sensing/ph76_force.csv"  # identify only: the measurements
    options = { controller = "passivity" }  # keyword arguments of the job's runner

    [vary]                                  # dotted keys of the problem's TOML: a full grid
    "gains.alpha3" = [1.0, 10.0, 100.0]
    "gains.alpha4" = [0.0, 20.0, 50.0]

    [[case]]                                # optional: a list of points, each a set of
    name = "stiff legs"                     # overrides taken together (every case has
    "gains.alpha3" = 100.0                  # the same keys; "name" labels it)
    "gains.alpha4" = 50.0

    [sample]                                # optional: seeded random or Latin-hypercube points
    kind = "lhs"                            # or "random"
    n = 20
    seed = 1
    ranges = { "gains.alpha_w" = [1.0, 100.0] }
    log = ["gains.alpha_w"]                 # sampled uniformly in log10

    [report]                                # optional: how mbopt study report draws it
    pareto = [["tracking_cost", "design.alpha3"]]   # pairs of minimised metrics

    [replicates]                            # identify only: Monte-Carlo data sets
    n = 10
    seed = 1                                # replicate r simulates its data with seed + r

    [simulate]                              # identify with [replicates]: the true parameters
    beta1 = 0.8
    beta2 = 0.19
    beta_mu = 3.76
    noise = 0.04

The points are the full grid of ``[vary]``, times the ``[[case]]`` list, times the
``[sample]`` points, times the replicates. In an identify study with replicates, the
keys of ``[vary]`` and ``[[case]]`` may also be ``simulate.<key>``: the true
parameters and the noise of the simulated data then vary too.

Every point's problem (the problem file with its overrides) is validated by the job's
own schema and loader when the study is loaded, before anything runs: an unknown key
or a bad value is a :class:`~mbopt.errors.ConfigError` (exit 2) naming it.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mbopt.errors import ConfigError
from mbopt.io.schema import REQUIRED, Key, Schema, validate, validate_value
from mbopt.io.toml import read_toml
from mbopt.jobs.overrides import apply_overrides
from mbopt.jobs.registry import STUDY_JOBS
from mbopt.jobs.registry import job as registry_job
from mbopt.jobs.study._checks import (
    SIMULATE_KEYS,
    check_record,
    refuse_nonfinite,
    simulate_key,
    simulation,
)
from mbopt.jobs.study.points import CASE, Point, cases_table, digest, expand_points

__all__ = ["JOBS", "SCHEMA", "Point", "Study", "apply_overrides", "digest", "expand_points",
           "load_study", "study_from_dict"]

#: The jobs a study can run (the registry's).
JOBS = STUDY_JOBS

#: Runner keyword arguments a study may set in ``[study] options``, per job.
OPTIONS: dict[str, dict[str, Key]] = {n: dict(registry_job(n).study_options or {})
                                      for n in JOBS}

#: The study file (``[vary]`` and ``[study] options`` are checked separately: their
#: keys are the problem's dotted keys and the runner's options).
SCHEMA: Schema = {
    "study": {
        "name": Key("str", None, max_length=200),
        "problem": Key("str", REQUIRED, max_length=4000, doc="the problem TOML"),
        "job": Key("str", REQUIRED, choices=JOBS),
        "record": Key("strs", REQUIRED, length=tuple(range(1, 201)),
                      doc="fields of the job's to_dict()"),
        "data": Key("str", None, max_length=4000, doc="identify: the measurements CSV"),
    },
    "sample": {
        "kind": Key("str", "random", choices=("random", "lhs")),
        "n": Key("int", 10, minimum=1, maximum=1_000_000),
        "seed": Key("int", 0, minimum=0, maximum=2**32 - 1),
        "ranges": Key("bounds_table", REQUIRED, minimum=-1e12, maximum=1e12),
        "log": Key("strs", (), doc="keys sampled uniformly in log10"),
    },
    "replicates": {
        "n": Key("int", REQUIRED, minimum=1, maximum=1_000_000),
        "seed": Key("int", 1, minimum=0, maximum=2**32 - 1),
    },
}


def _repo_root() -> Path:
    return Path(__file__).resolve().parents[3]


@dataclass(frozen=True)
class Study:
    """A validated study: the problem, the job, the points and what to record.

    Parameters
    ----------
    name : str
        Label (default: the study file's stem).
    job : str
        One of :data:`JOBS`.
    problem_path : Path
        The problem file as resolved.
    problem : dict
        Its parsed document.
    record : tuple of str
        Fields of the job's ``to_dict()`` kept in the table (dotted for nested ones).
    vary : dict
        ``"table.key" -> list of values`` (the grid).
    cases : tuple of dict
        The ``[[case]]`` list: each ``"table.key" -> value``, plus ``"case"`` (the
        name) when the cases are named.
    sample : dict or None
        The validated ``[sample]`` table.
    replicates : dict or None
        The validated ``[replicates]`` table (identify only).
    simulate : dict or None
        True parameters of the replicates' data.
    options : dict
        Keyword arguments of the job's runner.
    data_path : Path or None
        The measurements of an identify study without replicates.
    points : tuple of Point
        Every point, in order.
    report : dict
        The ``[report]`` table (``pareto``: pairs of metrics to draw as Pareto
        fronts); it does not change the results, so it is not in :meth:`definition`.
    """

    name: str
    job: str
    problem_path: Path
    problem: dict[str, Any]
    record: tuple[str, ...]
    vary: dict[str, list[Any]]
    cases: tuple[dict[str, Any], ...]
    sample: dict[str, Any] | None
    replicates: dict[str, Any] | None
    simulate: dict[str, Any] | None
    options: dict[str, Any]
    data_path: Path | None
    points: tuple[Point, ...] = field(default=())
    report: dict[str, Any] = field(default_factory=dict)

    @property
    def parameters(self) -> tuple[str, ...]:
        """The varied keys (grid, cases, then sampled), the table's first columns."""
        sampled = tuple(self.sample["ranges"]) if self.sample else ()
        case_keys = tuple(self.cases[0]) if self.cases else ()
        return tuple(self.vary) + case_keys + tuple(k for k in sampled if k not in self.vary)

    def definition(self) -> dict[str, Any]:
        """What the results depend on: a change refuses to mix old and new rows.

        Returns
        -------
        dict
            Job, problem content, data content, record, vary, sample, replicates,
            simulate and options.
        """
        data_hash = None
        if self.data_path is not None:
            data_hash = hashlib.sha256(self.data_path.read_bytes()).hexdigest()[:16]
        return {"job": self.job, "problem": self.problem, "data": data_hash,
                "record": list(self.record), "vary": self.vary,
                **({"cases": list(self.cases)} if self.cases else {}),
                "sample": self.sample,
                "replicates": self.replicates, "simulate": self.simulate,
                "options": self.options}

    def definition_hash(self) -> str:
        """Hash of :meth:`definition`.

        Returns
        -------
        str
            16 hex digits.
        """
        return digest(self.definition())

    def resolved(self, point: Point) -> dict[str, Any]:
        """The problem document of one point.

        Parameters
        ----------
        point : Point
            The point.

        Returns
        -------
        dict
            The problem with the point's overrides.
        """
        return apply_overrides(self.problem, problem_overrides(point.overrides))

    def simulation(self, point: Point) -> dict[str, Any] | None:
        """The simulated data's settings of one point (identify replicates).

        Parameters
        ----------
        point : Point
            The point.

        Returns
        -------
        dict or None
            ``[simulate]`` with the point's ``simulate.<key>`` overrides.
        """
        if self.simulate is None:
            return None
        return {**self.simulate, **{k.split(".", 1)[1]: v for k, v in point.overrides.items()
                                    if k.startswith(SIMULATE)}}


#: Prefix of the varied keys that set the simulated data of identify replicates.
SIMULATE = "simulate."


def problem_overrides(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """The overrides that apply to the problem document (not ``simulate.*``, ``case``).

    Parameters
    ----------
    overrides : mapping
        A point's overrides.

    Returns
    -------
    dict
        The problem's dotted keys only.

    Examples
    --------
    >>> problem_overrides({"case": "a", "simulate.noise": 0.1, "coupling.alpha4": 1.0})
    {'coupling.alpha4': 1.0}
    """
    return {k: v for k, v in overrides.items() if k != CASE and not k.startswith(SIMULATE)}


def _find(path: str, base: Path, what: str) -> Path:
    p = Path(path)
    candidates = [p] if p.is_absolute() else [base / p, Path.cwd() / p, _repo_root() / p]
    for c in candidates:
        if c.is_file():
            return c.resolve()
    raise ConfigError(f"study.{what} {path!r} not found (looked beside the study file, in "
                      "the working folder and in the repository)")


def study_from_dict(data: dict[str, Any], *, base: str | Path = ".",
                    name: str = "study") -> Study:
    """Validate a parsed study document, and every point's problem, into a :class:`Study`.

    Parameters
    ----------
    data : dict
        The parsed TOML (tables ``study``, ``vary``, ``sample``, ``replicates``,
        ``simulate``).
    base : str or Path
        Folder that relative paths start from (the study file's).
    name : str
        Default label.

    Returns
    -------
    Study
        The study, its points expanded and checked.

    Raises
    ------
    ConfigError
        For an unknown table or key, a varied key the problem's schema does not
        have, a bad value in any point, or a missing file.
    """
    base = Path(base)
    if not isinstance(data, dict):
        raise ConfigError(f"study: the document must be a table of tables, got {data!r}")
    refuse_nonfinite(data, "study")
    data = dict(data)
    vary_raw = data.pop("vary", {})
    cases_raw = data.pop("case", [])
    report_raw = data.pop("report", {})
    simulate_raw = data.pop("simulate", None)
    study_raw = data.get("study")
    options_raw: Any = {}
    if isinstance(study_raw, dict) and "options" in study_raw:
        study_raw = dict(study_raw)
        options_raw = study_raw.pop("options")
        data["study"] = study_raw
    if "study" not in data:
        raise ConfigError("study: the file needs a [study] table")
    unknown = sorted(set(data) - set(SCHEMA))
    if unknown:
        raise ConfigError(f"study: unknown table(s) {unknown}; expected some of "
                          f"{sorted([*SCHEMA, 'case', 'report', 'simulate', 'vary'])}")
    v = validate(data, {t: s for t, s in SCHEMA.items() if t in data}, what="study")
    st = v["study"]
    job = st["job"]
    sample = v["sample"] if "sample" in data else None
    replicates = v["replicates"] if "replicates" in data else None

    # runner options
    if not isinstance(options_raw, dict):
        raise ConfigError(f"study.options must be an inline table, got {options_raw!r}")
    allowed = OPTIONS[job]
    bad = sorted(set(options_raw) - set(allowed))
    if bad:
        raise ConfigError(f"study.options: unknown option(s) {bad} for job {job!r}; expected "
                          f"some of {list(allowed)}")
    options = {k: validate_value(f"study.options.{k}", x, allowed[k])
               for k, x in options_raw.items()}

    # the varied keys must be keys of the job's problem file
    spec = registry_job(job)
    known = spec.known_keys()
    if not isinstance(vary_raw, dict):
        raise ConfigError("study: [vary] must be a table")
    if spec.replicates and replicates is not None:  # the simulated data may vary too
        known = {**known, **{SIMULATE + k: simulate_key(k) for k in SIMULATE_KEYS}}
    vary: dict[str, list[Any]] = {}
    for k, vals in vary_raw.items():
        if isinstance(vals, dict):  # "gains.alpha3" written unquoted parses as a table
            raise ConfigError(f"vary: quote the dotted key, e.g. \"{k}.{next(iter(vals))}\""
                              f" = [...]")
        if k not in known:
            raise ConfigError(f"vary: unknown key {k!r} for job {job!r}; expected one of "
                              f"{sorted(known)}")
        if not isinstance(vals, list) or not vals:
            raise ConfigError(f"vary.{k} must be a non-empty list of values, got {vals!r}")
        vary[k] = list(vals)
    cases = cases_table(cases_raw, known, vary)
    if sample is not None:
        for k in sample["ranges"]:
            if k not in known:
                raise ConfigError(f"sample.ranges: unknown key {k!r} for job {job!r}; "
                                  f"expected one of {sorted(known)}")
            if known[k].kind not in ("float", "float_or_choice"):
                raise ConfigError(f"sample.ranges.{k}: only real-valued keys can be sampled")
            if k in vary or (cases and k in cases[0]):
                raise ConfigError(f"{k} is both in [vary] or [[case]] and in [sample] ranges")
        for k in sample["log"]:
            if k not in sample["ranges"]:
                raise ConfigError(f"sample.log: {k!r} is not in sample.ranges")
            if sample["ranges"][k][0] <= 0:
                raise ConfigError(f"sample.log: {k} needs a range above 0 to be sampled "
                                  f"in log10, got {list(sample['ranges'][k])}")

    # identify: the data, or simulated replicates
    data_path = None
    simulate = None
    if spec.replicates:
        if replicates is None:
            if st["data"] is None:
                raise ConfigError("study.data: an identify study needs the measurements "
                                  "(a CSV file), or [replicates] and [simulate]")
            if simulate_raw is not None:
                raise ConfigError("[simulate] needs [replicates]")
            data_path = _find(st["data"], base, "data")
            from mbopt.identification.data import read_measurements

            read_measurements(data_path)
        else:
            if st["data"] is not None:
                raise ConfigError("give either study.data or [replicates], not both")
            if simulate_raw is None:
                raise ConfigError("[replicates] needs a [simulate] table (beta1, beta2, "
                                  "beta_mu, ...)")
            simulation(simulate_raw)  # every key, its type and range
            simulate = dict(simulate_raw)  # as given: the definition's hash
    else:
        if st["data"] is not None:
            raise ConfigError(f"study.data is for identify studies, not {job!r}")
        if replicates is not None or simulate_raw is not None:
            raise ConfigError(f"[replicates] and [simulate] are for identify studies, not "
                              f"{job!r}")

    problem_path = _find(st["problem"], base, "problem")
    problem = read_toml(problem_path, "problem")
    refuse_nonfinite(problem, f"problem {str(problem_path)!r}")
    check_record(job, st["record"])
    points = expand_points(vary, sample, replicates, cases=cases)
    check = spec.check_point
    checked: set[str] = set()
    for p in points:
        ov = problem_overrides(p.overrides)
        sim = {k.split(".", 1)[1]: v for k, v in p.overrides.items() if k.startswith(SIMULATE)}
        once = digest({"ov": ov, "sim": sim})
        if once in checked:  # replicates of one setting: checked once
            continue
        checked.add(once)
        resolved = apply_overrides(problem, ov)
        try:
            check(resolved)
            if sim:
                simulation({**(simulate or {}), **sim})
        except ConfigError as exc:
            where = ", ".join(f"{k} = {x!r}" for k, x in p.overrides.items())
            raise ConfigError(f"{exc} (point {where})" if where else str(exc)) from None
    report = _report(report_raw, tuple(st["record"]))
    return Study(name=st["name"] or name, job=job, problem_path=problem_path, report=report,
                 problem=problem, record=tuple(st["record"]), vary=vary, cases=cases,
                 sample=sample,
                 replicates=replicates, simulate=simulate, options=options,
                 data_path=data_path, points=points)


def _report(raw: Any, record: tuple[str, ...]) -> dict[str, Any]:
    """Validate ``[report]``: ``pareto``, pairs of recorded metrics (``field`` or
    ``field.key`` of a recorded table)."""
    if not isinstance(raw, dict):
        raise ConfigError("study: [report] must be a table")
    bad = sorted(set(raw) - {"pareto"})
    if bad:
        raise ConfigError(f"report: unknown key(s) {bad}; expected some of ['pareto']")
    pairs = raw.get("pareto", [])
    if not isinstance(pairs, list) or not all(
            isinstance(q, list) and len(q) == 2 and all(isinstance(m, str) for m in q)
            for q in pairs):
        raise ConfigError(f"report.pareto must be a list of pairs of metric names, e.g. "
                          f"[[\"tracking_cost\", \"design.alpha3\"]], got {pairs!r}")
    for q in pairs:
        for m in q:
            if m not in record and m.rsplit(".", 1)[0] not in record:
                raise ConfigError(f"report.pareto: {m!r} is not a recorded field (nor a "
                                  f"key of one); record has {list(record)}")
        if q[0] == q[1]:
            raise ConfigError(f"report.pareto: a pair needs two metrics, got {q}")
    return {"pareto": [list(q) for q in pairs]} if pairs else {}


def load_study(path: str | Path) -> Study:
    """Read and validate a study TOML file.

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    Study
        The study.

    Raises
    ------
    ConfigError
        If the file is missing, not TOML, or any point's problem is invalid.
    """
    p = Path(path)
    return study_from_dict(read_toml(p, "study"), base=p.resolve().parent, name=p.stem)
