"""The jobs' constructors and runners behind one signature each (internal to
:mod:`mbopt.jobs.registry`).

Every constructor is ``(data, *, name, base) -> scenario``: ``data`` the parsed (and
overridden) document, ``name`` its label (the file's stem), ``base`` the folder its
relative paths start from. Every runner is ``(scenario, **options) -> result``, the
result's ``to_dict()`` being the job's ``--json`` fields. A job whose solver fails
outright raises :class:`~mbopt.errors.SolverError` here, so the command line, the
study runner and the Python API report it alike.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mbopt.errors import ConfigError, SolverError

__all__: list[str] = []


def _model_b(data: dict[str, Any]) -> bool:
    cd = data.get("codesign")
    return isinstance(cd, dict) and cd.get("model") == "B"


# ----- constructors: (data, *, name, base) -> scenario


def track_from_dict(data: dict[str, Any], *, name: str, base: Path) -> Any:
    from mbopt.jobs.track.scenario import scenario_from_dict

    return scenario_from_dict(data, name=name)


def experiment_from_dict(data: dict[str, Any], *, name: str, base: Path) -> Any:
    from mbopt.jobs.identify.scenario import experiment_from_dict as from_dict

    return from_dict(data, name=name, base_dir=base)


def schedule_from_dict(data: dict[str, Any], *, name: str, base: Path) -> Any:
    from mbopt.jobs.schedule.scenario import schedule_from_dict as from_dict

    return from_dict(data, name=name)


def codesign_from_dict(data: dict[str, Any], *, name: str, base: Path) -> Any:
    """Model A's co-design (the design formulation, :mod:`mbopt.design`, or the
    trajectory one, :mod:`mbopt.jobs.codesign`: :func:`choose_formulation`), or model
    B's for ``[codesign] model = "B"``."""
    if _model_b(data):
        from mbopt.jobs.codesign_locomotion.scenario import locomotion_from_dict

        return locomotion_from_dict(data, base=base, name=name)
    from mbopt.jobs.codesign.formulation import choose_formulation

    if choose_formulation(data) == "design":
        from mbopt.design.scenario import design_from_dict

        return design_from_dict(data, name=name)
    from mbopt.jobs.codesign.scenario import codesign_from_dict as from_dict

    return from_dict(data, name=name)


def follow_from_dict(data: dict[str, Any], *, name: str, base: Path) -> Any:
    from mbopt.jobs.follow.scenario import scenario_from_dict

    return scenario_from_dict(data, name=name)


def mpc_from_dict(data: dict[str, Any], *, name: str, base: Path) -> Any:
    from mbopt.jobs.mpc.scenario import mpc_scenario_from_dict

    return mpc_scenario_from_dict(data, name=name)


def reconstruct_from_dict(data: dict[str, Any], *, name: str, base: Path) -> Any:
    from mbopt.jobs.reconstruct.scenario import reconstruct_from_dict as from_dict

    return from_dict(data, name=name)


def modes_from_dict(data: dict[str, Any], *, name: str, base: Path) -> Any:
    from mbopt.io.schema import validate
    from mbopt.jobs.modes.scenario import ModesScenario

    return ModesScenario(**validate(data, modes_schema(), what="modes")["modes"])


def study_from_dict(data: dict[str, Any], *, name: str, base: Path) -> Any:
    from mbopt.jobs.study.scenario import study_from_dict as from_dict

    return from_dict(data, base=base, name=name)


# ----- document schemas that are not one module's SCHEMA


def modes_schema() -> Any:
    """The document of a modes request (the command line takes flags instead)."""
    from mbopt.io.schema import Key

    return {"modes": {"alpha1": Key("float", 0.1), "alpha2": Key("float", 1000.0),
                      "alpha3": Key("float", 0.0), "n": Key("int", 7),
                      "show_all": Key("bool", False)}}


def codesign_schema() -> Any:
    """The tables of a co-design file: model A's (both formulations) and model B's
    (``model = "B"``)."""
    from mbopt.design.scenario import SCHEMA as DS
    from mbopt.jobs.codesign.scenario import SCHEMA as AS
    from mbopt.jobs.codesign_locomotion.scenario import SCHEMA as BS

    names = [*AS, *(t for t in DS if t not in AS), *(t for t in BS if t not in AS and
                                                      t not in DS)]
    return {t: {**DS.get(t, {}), **AS.get(t, {}), **BS.get(t, {})} for t in names}


# ----- the study's per-point checks (cheaper than the constructor where it is costly)


def check_schedule(d: dict[str, Any]) -> Any:
    """The scheduling file's schema (the model is built when the point runs)."""
    from mbopt.io.schema import validate
    from mbopt.jobs.schedule.scenario import SCHEMA

    return validate(d, SCHEMA)


def check_follow(d: dict[str, Any]) -> Any:
    """The path-following file's schema (building the model-B plant is costly: it is
    built when the point runs)."""
    from mbopt.io.schema import validate
    from mbopt.jobs.follow.scenario import SCHEMA

    return validate(d, SCHEMA)


def check_codesign(d: dict[str, Any]) -> Any:
    """The co-design file's schema and its design bounds (the model is built when the
    point runs)."""
    from mbopt.io.schema import validate

    if _model_b(d):
        from mbopt.jobs.codesign_locomotion.scenario import SCHEMA as BS

        return validate(d, BS, what="co-design file")
    from mbopt.jobs.codesign.formulation import choose_formulation

    if choose_formulation(d) == "design":
        from mbopt.design.scenario import SCHEMA as DS

        if "scenario" in d:
            from mbopt.design.scenarios import split_scenarios

            d = split_scenarios(d)[0]
        v = validate(d, DS, what="co-design file")
        for name in ("alpha3_bounds", "alpha4_bounds"):
            lo, hi = v["codesign"][name]
            if not hi >= lo:
                raise ConfigError(f"codesign.{name} is inverted: [{lo}, {hi}]")
        return v
    from mbopt.jobs.codesign.scenario import SCENARIO_SCHEMA
    from mbopt.jobs.codesign.scenario import SCHEMA as CS

    d = dict(d)
    scenarios = d.pop("scenario", [])
    if not isinstance(scenarios, list) or not all(isinstance(t, dict) for t in scenarios):
        raise ConfigError("[[scenario]] must be an array of tables")
    v = validate(d, CS)
    for i, t in enumerate(scenarios):
        validate({"scenario": t}, SCENARIO_SCHEMA, what=f"[[scenario]] {i}")
    for name in ("alpha3_bounds", "alpha4_bounds", "alpha_w_bounds", "alpha_psi_bounds"):
        lo, hi = v["codesign"][name]
        if not hi >= lo:
            raise ConfigError(f"codesign.{name} is inverted: [{lo}, {hi}]")
    return v


# ----- runners: (scenario, **options) -> result


def run_track(scenario: Any) -> Any:
    from mbopt.jobs.track.run import run_tracking

    return run_tracking(scenario)


def run_identify(experiment: Any, *, data: Any, method: str = "ipopt",
                 profile: bool | None = None, multistart: int | None = None,
                 level: float | None = None,
                 estimate_initial_state: bool | None = None) -> Any:
    from mbopt.identification.data import read_measurements
    from mbopt.jobs.identify.run import run_identify as run

    if isinstance(data, (str, Path)):
        data = read_measurements(data, experiment=experiment)
    return run(experiment, data, method=method, profile=profile, multistart=multistart,
               level=level, estimate_initial_state=estimate_initial_state)


def run_simulate_sensor(sim: Any, *, experiment: Any = None,
                        output: str | Path | None = None) -> Any:
    from mbopt.jobs.identify.scenario import load_experiment
    from mbopt.jobs.simulate_sensor.run import run_simulate_sensor as run

    ex = load_experiment(None) if experiment is None else experiment
    return run(ex, sim, output=output)


def run_schedule(problem: Any, *, method: str = "collocation", max_iter: int = 200) -> Any:
    from dataclasses import replace

    from mbopt.jobs.schedule.run import solve_schedule

    return replace(solve_schedule(problem, method=method, max_iter=max_iter),
                   transcription=method)


def run_codesign(problem: Any, *, max_iter: int = 300, pareto: int = 0,
                 progress: Any = None, checkpoint: Any = None) -> Any:
    from mbopt.design.problem import DesignProblem
    from mbopt.design.robust import RobustDesignProblem
    from mbopt.jobs.codesign_locomotion.scenario import LocomotionCodesign

    if isinstance(problem, (DesignProblem, RobustDesignProblem)):
        from mbopt.design.run import run_design

        if checkpoint is not None:
            raise ConfigError("checkpoint applies to model-B co-design only (model A's "
                              "solve is one NLP)")
        return run_design(problem, max_iter=max_iter, pareto=pareto)
    if isinstance(problem, LocomotionCodesign):
        from mbopt.jobs.codesign_locomotion.run import run_codesign_locomotion

        if pareto:
            raise ConfigError("--pareto applies to model-A co-design only; the model-B "
                              "file's [codesign] table sets its effort front")
        return run_codesign_locomotion(problem, progress=progress, checkpoint=checkpoint)
    if checkpoint is not None:
        raise ConfigError("checkpoint applies to model-B co-design only (model A's solve "
                          "is one NLP)")
    from mbopt.jobs.codesign.run import solve_codesign

    return solve_codesign(problem, max_iter=max_iter, pareto=pareto)


def check_follow_options(controller: str, transcription: str | None) -> None:
    """Refuse a transcription the controller would ignore (only the optimal following
    solves one OCP whose transcription can be chosen)."""
    if transcription is not None and controller != "optimal":
        raise ConfigError(f"--transcription applies to --controller optimal only, not to "
                          f"{controller!r} (it would be ignored)")


def run_follow(scenario: Any, *, controller: str = "passivity",
               transcription: str | None = None, progress: Any = None) -> Any:
    check_follow_options(controller, transcription)
    if controller == "mpc":
        from mbopt.jobs.follow.mpc import run_follow_mpc

        out = run_follow_mpc(scenario, scenario.mpc)
        d = out.to_dict()
        if d["status"] != "ok":
            raise SolverError(f"head-force MPC: {d['failed_steps']} of {d['steps']} steps "
                              f"failed, replay defect {d['replay_defect']:.2g}",
                              status="mpc_failed")
        return out
    from mbopt.jobs.follow.run import run_follow as run

    return run(scenario, controller=controller, transcription=transcription,
               progress=progress)


def run_mpc(scenario: Any, *, steps: int | None = None, formulation: str | None = None,
            solver: str | None = None, callback: Any = None) -> Any:
    from mbopt.jobs.mpc.run import run_mpc as run

    # a study's options are overrides of the scenario's keys (the registry's one path)
    given = {"mpc.steps": steps, "mpc.formulation": formulation, "mpc.solver": solver}
    res = run(scenario, overrides={k: v for k, v in given.items() if v is not None},
              callback=callback)
    res.raise_if_failed()  # every step failed, or the closed loop diverged
    return res


def run_design_experiment(experiment: Any = None, *, sensors: int = 2,
                          criterion: str = "D") -> Any:
    from mbopt.jobs.design_experiment import DesignSettings
    from mbopt.jobs.design_experiment import run_design_experiment as run

    return run(experiment, settings=DesignSettings(sensors=sensors, criterion=criterion))


def run_reconstruct(scenario: Any, *, data: str | Path) -> Any:
    from mbopt.jobs.reconstruct import run_reconstruct as run

    return run(data, scenario)


def run_modes(scenario: Any) -> Any:
    from mbopt.jobs.modes.run import run_modes as run

    return run(scenario)


def run_study(study: Any, *, out: str | Path | None = None, workers: int = 1,
              scheduler: Any = None, restart: bool = False, progress: Any = None) -> Any:
    from mbopt.jobs.study.run import run_study as run

    folder = Path(out) if out is not None else Path("out") / study.name
    return run(study, folder, workers=workers, scheduler=scheduler, restart=restart,
               progress=progress)
