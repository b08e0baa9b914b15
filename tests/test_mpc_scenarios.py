"""NMPC and RTI reached from a scenario file: ``[controller]`` / ``[estimator]`` tables.

The shipped scenarios ``problems/mpc/nmpc_stiffness.toml`` and ``rti_stiffness.toml``
are run through the CLI (``python -m mbopt mpc FILE --json``), the output is checked
against ``docs/schemas/mpc.schema.json``, and the closed loop is compared with the same
controller built directly from the library (second method: the scenario's mapping of
the reference, damping and bounds onto :class:`NmpcProblem` is then what is tested).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from mbopt.errors import ConfigError
from mbopt.jobs.mpc.result import MpcResult, NonlinearMpcResult
from mbopt.jobs.mpc.run import run_mpc
from mbopt.jobs.mpc.scenario import load_mpc_scenario, mpc_scenario_from_dict
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.mpc.nmpc import NmpcProblem, NonlinearMpc
from mbopt.mpc.rti import OutputFeedback, RealTimeIteration, simulate_closed_loop
from mbopt.profiles.profile import Profile

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems" / "mpc"
SCHEMA = json.loads((ROOT / "docs" / "schemas" / "mpc.schema.json").read_text())
ALPHA = {"alpha1": 0.1, "alpha2": 1000.0}


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "mbopt", "mpc", *args], capture_output=True,
                          text=True, timeout=120, cwd=ROOT)


def _problem(n: int = 2) -> NmpcProblem:
    # the shipped files' problem written directly against the library (eq 4.14 profile)
    return NmpcProblem(model=ShapeTrackingModel(**ALPHA, n=n),
                       profile=Profile.valley_sin(amplitude=0.1, frequency=0.5),
                       horizon=4, h=np.pi / 5, substeps=2, omega_star=0.5)


@pytest.mark.timeout(120)
@pytest.mark.parametrize(("name", "backend"), [("nmpc_stiffness", "ipopt"),
                                               ("rti_stiffness", "rti-osqp")])
def test_cli_json_matches_schema_and_library(name: str, backend: str) -> None:
    proc = _cli(str(PROBLEMS / f"{name}.toml"), "--json")
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    jsonschema.validate(d, SCHEMA)
    assert d["status"] == "ok" and d["backend"] == backend and d["failed_steps"] == 0
    assert d["steps"] == 6 and d["horizon"] == 4
    # the applied gains are clipped to the box and the rate bound is a constraint of
    # the NLP: no violation beyond the floor (1e-7, solver tolerance)
    assert d["max_constraint_violation"] == 0.0
    if name == "nmpc_stiffness":
        ref = simulate_closed_loop(NonlinearMpc(_problem()), steps=6)
        assert d["plant_modes"] == 2
    else:
        ref = simulate_closed_loop(RealTimeIteration(_problem()), steps=6,
                                   plant=ShapeTrackingModel(**ALPHA, n=3),
                                   feedback=OutputFeedback(noise_std=1e-4, seed=0))
        assert d["plant_modes"] == 3 and d["estimator"] == "kalman"
    # same controller, same deterministic loop (same noise seed): the costs agree to
    # the solvers' tolerances (Ipopt tol 1e-8 / OSQP 1e-7 polished on a unit-size
    # objective), so 1e-6 relative; the scenario's reference is the text expression
    # 0.1 (x**2 - x) sin(0.5 t), the library's Profile.valley_sin its CasADi form
    assert d["closed_loop_cost"] == pytest.approx(ref.cost, rel=1e-6)
    assert d["tracking_cost"] == pytest.approx(ref.tracking_cost, rel=1e-6)


@pytest.mark.timeout(60)
def test_rti_follows_nmpc_from_the_scenarios(tmp_path: Path) -> None:
    nm = run_mpc(PROBLEMS / "nmpc_stiffness.toml")
    sc = mpc_scenario_from_dict({**load_mpc_scenario(PROBLEMS / "nmpc_stiffness.toml")
                                 .document(),
                                 "controller": {"kind": "rti", "horizon": 4, "substeps": 2}})
    rt = run_mpc(sc)
    assert isinstance(nm, NonlinearMpcResult) and isinstance(rt, NonlinearMpcResult)
    loss = rt.to_dict()["closed_loop_cost"] / nm.to_dict()["closed_loop_cost"] - 1.0
    # the RTI starts from a converged solution (30 initial SQP iterations) and tracks
    # the NMPC: tests/test_nmpc.py bounds the loss by 5 % on this problem (measured 9e-4
    # over 10 steps); it cannot beat the converged NMPC beyond the solver tolerances
    assert -1e-3 < loss < 0.05
    out = rt.plot(tmp_path / "rti.png")
    assert out.stat().st_size > 0


def test_linear_default_unchanged() -> None:
    sc = load_mpc_scenario(PROBLEMS / "benchmark_n2.toml")
    assert sc.controller.kind == "linear"
    res = run_mpc(sc)
    assert isinstance(res, MpcResult)
    # independent implementation's J = 0.039121 (problems/mpc/benchmark_n2.toml), 5 digits
    assert res.to_dict()["closed_loop_cost"] == pytest.approx(0.039121, rel=1e-4)


def test_bad_keys_are_config_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="horizn"):
        mpc_scenario_from_dict({"controller": {"kind": "nmpc", "horizn": 4}})
    with pytest.raises(ConfigError, match=r"controller\.kind"):
        mpc_scenario_from_dict({"controller": {"kind": "pid"}})
    with pytest.raises(ConfigError, match="substeps must be even"):
        mpc_scenario_from_dict({"controller": {"kind": "rti", "substeps": 3}})
    with pytest.raises(ConfigError, match="alpha_nominal"):
        mpc_scenario_from_dict({"controller": {"kind": "nmpc", "alpha_nominal": [500.0, 1.0]}})
    with pytest.raises(ConfigError, match=r"plant\.delay"):
        mpc_scenario_from_dict({"controller": {"kind": "nmpc"}, "plant": {"delay": 1}})
    with pytest.raises(ConfigError, match="estimator"):
        mpc_scenario_from_dict({"estimator": {"kind": "ukf"}})
    bad = tmp_path / "bad.toml"
    bad.write_text('[controller]\nkind = "rti"\nqp = "gurobi"\n')
    proc = _cli(str(bad), "--json")
    # the CLI contract: exit 2 for bad input, the key named
    assert proc.returncode == 2
    assert "controller.qp" in proc.stdout + proc.stderr


@pytest.mark.timeout(120)
@pytest.mark.parametrize(("edit", "named"), [
    (("shape = \"x**2 - x\"", "shape = \"1/x\""), "reference.shape '1/x'"),
    (("shape = \"x**2 - x\"", "shape = \"sqrt(0.5-x)\""), "reference.shape 'sqrt(0.5-x)'"),
    (("forces = [0.0, 0.5, 1.0]", "forces = [0.0, 1.0]\nforce_patterns = [\"1/(x-0.5)\"]"),
     "actuator pattern '1/(x-0.5)'"),
])
def test_non_finite_expressions_are_refused_naming_the_input(tmp_path: Path, edit: tuple,
                                                            named: str) -> None:
    """A shape or load pattern that is not finite somewhere on [0, 1] is bad input (one
    line, exit 2, the input named), not a run with J = 1.5e11 (before: exit 0)."""
    text = (PROBLEMS / "benchmark_n2.toml").read_text()
    assert edit[0] in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(edit[0], edit[1]).replace("steps = 200", "steps = 3"))
    proc = _cli(str(bad))
    assert proc.returncode == 2, proc.stderr
    assert named in proc.stderr and "not finite on [0, 1]" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


@pytest.mark.timeout(120)
def test_a_diverging_closed_loop_is_a_failure_and_absurd_disturbances_bad_input(
        tmp_path: Path) -> None:
    text = (PROBLEMS / "benchmark_n2.toml").read_text().replace("steps = 200", "steps = 3")
    bad = tmp_path / "bad.toml"
    bad.write_text(text + "\n[plant]\ninput_disturbance = [1e200, 0, 0]\n")
    proc = _cli(str(bad), "--json")
    assert proc.returncode == 2 and "plant.input_disturbance" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


@pytest.mark.timeout(180)
@pytest.mark.parametrize(("name", "edit"), [
    ("benchmark_n2.toml", ("input_weight = 1e-3", "input_weight = 1e-300")),
    ("nmpc_stiffness.toml", ("[controller]", "[controller]\niterations = 1")),
])
def test_a_run_whose_every_step_fails_is_one_line_and_exit_3(tmp_path: Path, name: str,
                                                             edit: tuple) -> None:
    """Each failed step is logged at info level (-v), not as a warning per step: a run
    whose every step fails ends with the one error line (before: 4 and 7 lines)."""
    text = (PROBLEMS / name).read_text()
    assert edit[0] in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(edit[0], edit[1]).replace("steps = 200", "steps = 4"))
    proc = _cli(str(bad))
    assert proc.returncode == 3, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "MPC steps failed" in proc.stderr


@pytest.mark.timeout(180)
def test_condensed_pdas_failure_status_is_named(tmp_path: Path) -> None:
    """A failed condensed-pdas step names why: the warm-started active set's failure
    and DAQP's (the fallback's) exit as a word (before: the string "0")."""
    text = (PROBLEMS / "benchmark_n2.toml").read_text()
    assert 'solver = "pdas"' in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("input_weight = 1e-3", "input_weight = 1e-300")
                   .replace("steps = 200", "steps = 2"))
    proc = _cli(str(bad), "--json")
    assert proc.returncode == 3, proc.stderr
    status = json.loads(proc.stdout)["solver_status"]
    assert status == "pdas max_iterations, daqp_fallback_failed: setup_failed", status
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
