"""One table of mbopt's jobs: what each one reads, how it is built and run, what it returns.

Every front end goes through this table: the command line (:mod:`mbopt.cli`) loads
its scenario with :meth:`Job.load`, the study runner (:mod:`mbopt.jobs.study`)
validates and runs its points with :meth:`Job.check` and :meth:`Job.run`, and the
Python API (:func:`mbopt.load`, :func:`mbopt.run`, ``mbopt.track``, ...) is the table
itself. A scenario file and a parsed document take the same path: the document, its
dotted-key overrides applied by :func:`apply_overrides` (the one place they are
applied), then the job's constructor, which validates it.

Examples
--------
>>> from mbopt.jobs.registry import JOBS, job
>>> job("track").scenario_type.__name__
'TrackScenario'
>>> [name for name, j in JOBS.items() if j.study_options is not None]
['track', 'identify', 'schedule', 'codesign', 'follow', 'mpc']
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mbopt.errors import ConfigError
from mbopt.io.schema import Key
from mbopt.jobs.job import Job

__all__ = ["JOBS", "STUDY_JOBS", "Job", "infer_job", "job", "load", "run"]

_A = "mbopt.jobs._adapters:"


def _opt(kind: str, default: Any, **kw: Any) -> Key:
    return Key(kind, default, **kw)


def _mpc_choices() -> tuple[tuple[str, ...], tuple[str, ...]]:
    from mbopt.mpc.formulation import FORMULATIONS, all_solvers

    return FORMULATIONS, all_solvers()


#: Every job, by command name.
JOBS: dict[str, Job] = {j.name: j for j in (
    Job("modes", "mbopt.jobs.modes.scenario:ModesScenario", "mbopt.jobs.modes.run:ModesResult",
        _A + "modes_from_dict", _A + "run_modes", schema=_A + "modes_schema",
        markers=("modes",)),
    Job("track", "mbopt.jobs.track.scenario:TrackScenario",
        "mbopt.jobs.track.run:TrackingOutcome", _A + "track_from_dict", _A + "run_track",
        schema="mbopt.jobs.track.scenario:SCHEMA", study_options={}),
    Job("identify", "mbopt.identification.experiment:Experiment",
        "mbopt.jobs.identify.run:IdentifyOutcome", _A + "experiment_from_dict",
        _A + "run_identify", schema="mbopt.jobs.identify.scenario:SCHEMA",
        study_options={"method": _opt("str", "ipopt", choices=("ipopt", "nelder-mead",
                                                                "least-squares")),
                       "profile": _opt("bool", None),
                       "multistart": _opt("int", None, minimum=0, maximum=100)},
        markers=("coupling", "damping", "substrate", "input", "physical", "data",
                 "identify"), noun="experiment", replicates=True),
    Job("simulate-sensor", "mbopt.jobs.simulate_sensor.scenario:SensorSimulation",
        "mbopt.jobs.simulate_sensor.run:SensorDataOutcome", None, _A + "run_simulate_sensor"),
    Job("schedule", "mbopt.jobs.schedule.scenario:ScheduleProblem",
        "mbopt.jobs.schedule.run:ScheduleResult", _A + "schedule_from_dict",
        _A + "run_schedule", schema="mbopt.jobs.schedule.scenario:SCHEMA",
        study_options={"method": _opt("str", "collocation", choices=("collocation", "exact")),
                       "max_iter": _opt("int", 200, minimum=1, maximum=100_000)},
        check=_A + "check_schedule", markers=("schedule",)),
    Job("codesign", "mbopt.jobs.codesign.scenario:CodesignProblem",
        "mbopt.jobs.codesign.result:CodesignResult", _A + "codesign_from_dict",
        _A + "run_codesign", schema=_A + "codesign_schema",
        study_options={"max_iter": _opt("int", 300, minimum=1, maximum=100_000)},
        check=_A + "check_codesign", markers=("codesign",)),
    Job("follow", "mbopt.jobs.follow.scenario:FollowScenario",
        "mbopt.jobs.follow.run:FollowOutcome", _A + "follow_from_dict", _A + "run_follow",
        schema="mbopt.jobs.follow.scenario:SCHEMA",
        study_options={"controller": _opt("str", "passivity",
                                          choices=("passivity", "optimal")),
                       "transcription": _opt("str", None, choices=("collocation",
                                                                   "multiple-shooting"))},
        check=_A + "check_follow",
        markers=("legs", "path", "motion", "initial", "gait", "optimal")),
    Job("mpc", "mbopt.jobs.mpc.scenario:MpcScenario", "mbopt.jobs.mpc.result:MpcResult",
        _A + "mpc_from_dict", _A + "run_mpc", schema="mbopt.jobs.mpc.scenario:SCHEMA",
        study_options={"steps": _opt("int", None, minimum=1, maximum=1_000_000),
                       "formulation": _opt("str", None, choices=_mpc_choices()[0]),
                       "solver": _opt("str", None, choices=_mpc_choices()[1])},
        markers=("reference", "actuators", "mpc", "constraints", "plant", "estimator",
                 "controller"), noun="MPC scenario"),
    Job("design-experiment", "mbopt.identification.experiment:Experiment",
        "mbopt.jobs.design_experiment.run:DesignResult", _A + "experiment_from_dict",
        _A + "run_design_experiment", schema="mbopt.jobs.identify.scenario:SCHEMA",
        noun="experiment"),
    Job("reconstruct", "mbopt.jobs.reconstruct.scenario:ReconstructScenario",
        "mbopt.jobs.reconstruct.run:ReconstructOutcome", _A + "reconstruct_from_dict",
        _A + "run_reconstruct", schema="mbopt.jobs.reconstruct.scenario:SCHEMA",
        markers=("reconstruct",)),
    Job("study", "mbopt.jobs.study.scenario:Study", "mbopt.jobs.study.run:StudyOutcome",
        _A + "study_from_dict", _A + "run_study", schema="mbopt.jobs.study.scenario:SCHEMA",
        markers=("study",), noun="study"),
)}

#: The jobs a study may run.
STUDY_JOBS: tuple[str, ...] = tuple(n for n, j in JOBS.items() if j.study_options is not None)

#: The order in which :func:`infer_job` tries the jobs (most specific tables first;
#: model A's shape tracking takes what is left).
_INFER_ORDER = ("study", "codesign", "reconstruct", "schedule", "mpc", "follow", "identify",
                "modes")


def job(name: str) -> Job:
    """The table's entry of a job.

    Parameters
    ----------
    name : str
        The command's name.

    Returns
    -------
    Job
        Its entry.

    Raises
    ------
    ConfigError
        For an unknown name.
    """
    try:
        return JOBS[name]
    except KeyError:
        raise ConfigError(f"unknown job {name!r}; expected one of {list(JOBS)}") from None


def infer_job(document: Mapping[str, Any]) -> str:
    """The job of a scenario document, from its tables.

    Parameters
    ----------
    document : mapping
        The parsed TOML.

    Returns
    -------
    str
        The first job (most specific first) whose marker tables the document has and
        whose schema has all its tables; ``"track"`` for model A's common tables.

    Raises
    ------
    ConfigError
        If no job's scenario has those tables.

    Examples
    --------
    >>> infer_job({"beam": {}, "gains": {}, "schedule": {}})
    'schedule'
    """
    tables = set(document)
    for name in _INFER_ORDER:
        j = JOBS[name]
        allowed = set(j.document_schema()) | ({"scenario"} if name == "codesign" else set())
        if name == "study":
            allowed |= {"vary", "case", "report", "simulate"}
        if tables & set(j.markers) and (name in ("codesign", "study") or tables <= allowed):
            return name
    if tables <= set(JOBS["track"].document_schema()):
        return "track"
    raise ConfigError(f"cannot tell the job of a document with tables {sorted(tables)}; "
                      f"give job= one of {list(JOBS)}")


def load(path: str | Path, overrides: Mapping[str, Any] | None = None, *,
         job: str | None = None) -> Any:
    """Read a scenario file into the typed scenario of its job.

    Parameters
    ----------
    path : str or Path
        The TOML file.
    overrides : mapping, optional
        Dotted keys replacing values of the file (``{"gains.alpha3": 10.0}``).
    job : str, optional
        The job (default: inferred from the file's tables, :func:`infer_job`).

    Returns
    -------
    object
        The validated scenario (``TrackScenario``, ``CodesignProblem``, ...).

    Raises
    ------
    ConfigError
        If the file is missing or invalid, or an override key is unknown.
    """
    from mbopt.io.toml import read_toml

    p = Path(path)
    given = None if job is None else globals()["job"](job)
    doc = read_toml(p, "scenario" if given is None else given.noun)
    j = JOBS[infer_job(doc)] if given is None else given
    return j.from_dict(doc, overrides=overrides, name=p.stem, base=p.resolve().parent)


def _job_of(scenario: Any) -> Job:
    for j in JOBS.values():
        if j.name == "design-experiment":  # an Experiment runs identify unless asked
            continue
        cls = j.scenario_type
        if isinstance(scenario, cls):
            return j
    from mbopt.design.problem import DesignProblem
    from mbopt.design.robust import RobustDesignProblem
    from mbopt.jobs.codesign_locomotion.scenario import LocomotionCodesign

    if isinstance(scenario, (LocomotionCodesign, DesignProblem, RobustDesignProblem)):
        return JOBS["codesign"]
    raise ConfigError(f"no job runs a {type(scenario).__name__}; expected a scenario of "
                      f"one of {list(JOBS)}")


def run(scenario: Any, *, job: str | None = None, **options: Any) -> Any:
    """Run a scenario with its job's runner.

    Parameters
    ----------
    scenario : object
        A scenario from :func:`load` (or built directly).
    job : str, optional
        The job (default: the one whose scenario type it is; an ``Experiment`` runs
        ``identify``, ``job="design-experiment"`` designs it).
    **options
        The runner's keyword options (the command's flags).

    Returns
    -------
    object
        The result (its ``to_dict()``: the command's ``--json`` fields).
    """
    j = _job_of(scenario) if job is None else globals()["job"](job)
    return j.run(scenario, **options)
