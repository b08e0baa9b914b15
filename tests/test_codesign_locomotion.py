"""Co-design of model B: leg stiffness with head forces, and with the law's gains.

One short co-design (a 4-unit horizon of the a3_20_v0.03 scenario, 5 scan points, a
2-point front) is solved once for the module; the other tests are cheap.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from mbopt.errors import ConfigError
from mbopt.io.toml import read_toml
from mbopt.jobs.codesign_locomotion.problems import (
    leg_matrix,
    leg_stiffness_deformation,
    stiffness_price,
    with_leg_stiffness,
)
from mbopt.jobs.codesign_locomotion.run import run_codesign_locomotion
from mbopt.jobs.codesign_locomotion.scenario import (
    load_codesign_locomotion,
    locomotion_from_dict,
)

ROOT = Path(__file__).resolve().parents[1]
FILE = ROOT / "problems" / "design" / "locomotion.toml"


def _doc(**over: dict) -> dict:
    d = copy.deepcopy(read_toml(FILE, "co-design file"))
    for table, keys in over.items():
        d.setdefault(table, {}).update(keys)
    return d


@pytest.fixture(scope="module")
def problem():
    # 4 time units: the initial error (offset 0.2) is still decaying, so every design
    # variable matters; a coarse mesh keeps the two NLPs small
    d = _doc(codesign={"t_end": 4.0, "dt_max": 1.0, "dt_min": 0.05, "growth": 1.3},
             evidence={"scan_points": 5, "front_weights": [1e-3, 1e-1]})
    return locomotion_from_dict(d, base=FILE.parent)


@pytest.fixture(scope="module")
def checkpointed(problem, tmp_path_factory):
    """The module's uninterrupted run, keeping its checkpoint (writing one changes no
    number: every part goes through the same JSON round trip with or without it)."""
    ck = tmp_path_factory.mktemp("resume") / "ck.jsonl"
    return ck, run_codesign_locomotion(problem, checkpoint=ck)


@pytest.fixture(scope="module")
def result(checkpointed):
    return checkpointed[1]


def test_problem_file_loads():
    p = load_codesign_locomotion(FILE)
    assert p.t_end == 60.0
    assert p.settings["design"]["alpha3_bounds"] == (0.1, 50.0)
    assert p.scenario.controller.alpha3 == 20.0  # the scenario file's reference


@pytest.mark.parametrize(("table", "key", "value", "named"), [
    ("design", "alpha3_bound", [0.1, 50.0], "alpha3_bound"),      # unknown key
    ("design", "alpha3_bounds", [0.1, -1.0], "design.alpha3_bounds"),
    ("design", "alpha3_bounds", [50.0, 0.1], "design.alpha3_bounds"),
    ("design", "L_bounds", [1.0], "design.L_bounds"),
    ("codesign", "model", "A", "codesign.model"),
    ("gains", "weight_effort", -1.0, "gains.weight_effort"),
    ("codesign", "scenario", "../locomotion/none.toml", "codesign.scenario"),
    ("design", "stiffness_cost", "cubic", "design.stiffness_cost"),
])
def test_bad_input_names_the_key(table, key, value, named):
    with pytest.raises(ConfigError, match=named.replace(".", r"\.")):
        locomotion_from_dict(_doc(**{table: {key: value}}), base=FILE.parent)


def test_unknown_table_is_refused():
    d = _doc()
    d["legs"] = {"alpha3": 1.0}
    with pytest.raises(ConfigError, match="legs"):
        locomotion_from_dict(d, base=FILE.parent)


def test_stiffness_price():
    # J_s = c alpha3 or c / alpha3 on the first design variable (exact arithmetic)
    assert float(stiffness_price("linear", 2.0, 3)([4.0, 9.0, 9.0])) == 8.0
    assert float(stiffness_price("inverse", 2.0, 1)(4.0)) == 0.5
    assert stiffness_price("inverse", 0.0, 1) is None


def test_symbolic_leg_stiffness_matches_the_scenario(problem):
    # independent second method: PathFollowing builds A = (K + alpha3 H)^-1 with numpy
    # and its own quasi_static function; agreement to rounding (1e-12)
    fl = problem.scenario.controller
    fun = leg_stiffness_deformation(fl)
    np.testing.assert_allclose(np.linalg.inv(fl.model.stiffness + fl.alpha3 * leg_matrix(fl)),
                               fl.projection["A"], rtol=1e-12, atol=1e-12)
    rng = np.random.default_rng(3)
    for a3 in (0.5, 47.0):
        ref = with_leg_stiffness(fl, a3).quasi_static()
        for _ in range(3):
            s = rng.uniform(0.2, 3.0)
            xi = fl.target(s / fl.speed)[0] + rng.normal(scale=0.1, size=3)
            q, head = (np.asarray(v).ravel() for v in fun(xi, s, a3))
            q_ref, head_ref = (np.asarray(v).ravel() for v in ref(xi, s))
            np.testing.assert_allclose(q, q_ref, rtol=1e-10, atol=1e-12)
            np.testing.assert_allclose(head, head_ref, rtol=1e-12, atol=1e-12)
            # and the numerical plant (scan-and-polish closest points), to its 1e-9
            np.testing.assert_allclose(q, with_leg_stiffness(fl, a3).deformation(xi),
                                       rtol=1e-7, atol=1e-9)


@pytest.mark.timeout(600)
@pytest.mark.parametrize("stage", ["head_force", "gains"])
def test_optimum_beats_both_thesis_stiffnesses(result, stage):
    r = getattr(result, stage)
    assert r["solver_status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    costs = {t["design"]["alpha3"]: t["cost"] for t in r["thesis_designs"]}
    assert set(costs) == {20.0, 0.5}
    # the thesis designs are feasible points of the same problem: the optimum is lower
    # by more than the error of the comparison. Head forces: both are solves of the same
    # transcription (the thesis's alpha3 fixed), so Ipopt's tol 1e-8 on a cost of ~2e-2
    # bounds it (1e-6 relative; the measured gap to alpha3 = 0.5 is 8e-5). Gains: the
    # thesis designs are simulated, so the transcription error counts too (1e-4, the
    # re-simulation bound below; the measured gap is 30 %).
    tol = 1e-6 if stage == "head_force" else 1e-4
    for a3, c in costs.items():
        assert r["cost"] < c * (1 - tol), (stage, a3, r["cost"], c)
    # the measured ordering: softer legs follow better (head = frame + deflection)
    assert costs[0.5] < costs[20.0]


@pytest.mark.timeout(600)
@pytest.mark.parametrize("stage", ["head_force", "gains"])
def test_scan_brackets_the_optimum(result, stage):
    r = getattr(result, stage)
    a = np.array([p["alpha3"] for p in r["scan"]])
    c = np.array([p["cost"] for p in r["scan"]])
    assert a.size == 5
    # no scanned stiffness beats the optimum (gains: the scan holds the optimal gains;
    # head forces: each point is a fixed-alpha3 OCP); 1e-6 relative: Ipopt's tol 1e-8
    # on a cost of ~1e-2, plus the simulation's 1e-7 in the gains case
    assert c.min() >= r["cost"] * (1 - 1e-6)
    i = int(np.argmin(c))
    lo, hi = a[max(i - 1, 0)], a[min(i + 1, a.size - 1)]
    assert lo <= r["design"]["alpha3"] <= hi


@pytest.mark.timeout(600)
@pytest.mark.parametrize("stage", ["head_force", "gains"])
def test_resimulation_matches_the_nlp(result, stage):
    # independent check: the design executed by mbopt follow's simulator (CVODES on
    # the fused plant at rtol 1e-7; head forces: the tracked execution of the plan).
    # Gains: the cost agrees to the Radau transcription's accuracy on this coarse mesh,
    # measured 4.8e-6 relative, so 1.5e-5; flipping the sign of the law's smallest
    # term (mu_Cx (xi_d' + Lambda gamma)) gives 2.7e-5 and fails, flipping the effort
    # term of the running cost fails the second check by 1e3 (both run by mutation).
    # Head forces: the orientation term is integrated from 201 samples (Simpson), 1e-4.
    r = getattr(result, stage)
    chk = r["resimulation"]
    tol = 1.5e-5 if stage == "gains" else 1e-4
    assert chk["relative_difference"] < tol
    np.testing.assert_allclose(r["nlp_cost"], chk["cost"], rtol=tol)
    # the two terms separately: 1e-4 (each carries the transcription error alone)
    np.testing.assert_allclose(chk["tracking_cost"], r["tracking_cost"], rtol=1e-4)
    np.testing.assert_allclose(chk["effort_cost"], r["effort_cost"], rtol=1e-4)


@pytest.mark.timeout(600)
def test_front_trades_head_error_for_effort(result):
    f = result.gains["front"]
    assert [p["weight_effort"] for p in f] == [1e-3, 1e-1]
    # a larger effort weight buys less effort with more head error (exact for optimal
    # points of a weighted sum; 1e-9 slack for the solver's tolerance)
    assert f[1]["effort"] < f[0]["effort"]
    assert f[1]["tracking_cost"] > f[0]["tracking_cost"] - 1e-9


@pytest.mark.timeout(600)
def test_result_dict(result):
    d = result.to_dict()
    assert d["model"] == "B" and d["status"] == "ok"
    assert set(d["design"]) == {"alpha3", "Lambda", "L"}
    assert all(v > 0 for v in d["design"]["Lambda"] + d["design"]["L"])
    lo, hi = 0.1, 50.0
    assert lo <= d["design"]["alpha3"] <= hi
    for key in ("tracking_cost", "effort_cost", "thesis_designs", "solver_status",
                "iterations", "wall_s", "head_force", "gains"):
        assert key in d
    for t in d["thesis_designs"]:
        assert {"design", "tracking_cost", "effort_cost"} <= set(t)
    np.testing.assert_allclose(d["tracking_cost"] + d["effort_cost"] + d["stiffness_cost"],
                               d["cost"], rtol=1e-12)


# --- resuming an interrupted run (the checkpoint of mbopt.jobs.codesign_locomotion.resume)

def _numbers(d):
    """A result's dict without its wall times (a loaded part keeps the first run's)."""
    if isinstance(d, dict):
        return {k: _numbers(v) for k, v in d.items() if k != "wall_s"}
    if isinstance(d, list):
        return [_numbers(v) for v in d]
    return d


def _keep(path, drop):
    """Rewrite the checkpoint without the parts whose key contains one of ``drop``."""
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(x for x in lines if not any(k in x for k in drop)))


@pytest.fixture(scope="module")
def full_checkpoint(problem, checkpointed, tmp_path_factory):
    """A checkpoint interrupted by Ctrl-C after the head-force stage, then resumed with
    the head-force NLP made to fail if it is built: the resumed result must equal the
    module's uninterrupted one. The gains stage's NLP and its scan are kept from the
    full run (the costly parts); its thesis designs, re-simulation and front are
    solved again."""
    import shutil

    import mbopt.jobs.codesign_locomotion.run as job

    ck = tmp_path_factory.mktemp("interrupted") / "ck.jsonl"
    shutil.copy(checkpointed[0], ck)
    shutil.copytree(f"{checkpointed[0]}.arrays", f"{ck}.arrays")
    _keep(ck, ["gains/"])
    mp = pytest.MonkeyPatch()

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt  # Ctrl-C after the head-force stage

    mp.setattr(job, "_gains_stage", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_codesign_locomotion(problem, checkpoint=ck)
    mp.undo()
    keys = [json.loads(x)["key"].split(":", 1)[1] for x in ck.read_text().splitlines()]
    # the head-force stage's solved parts were kept: 2 thesis, 5 scan, design, check
    assert len(keys) == 9 and all(k.startswith("head_force/") for k in keys)
    kept = [x for x in checkpointed[0].read_text().splitlines(keepends=True)
            if ':gains/design"' in x or ':gains/scan/' in x]
    assert len(kept) == 6, "the full run's checkpoint has the gains NLP and 5 scan points"
    with ck.open("a") as f:
        f.writelines(kept)

    def not_again(*args, **kwargs):
        raise AssertionError("the completed head-force stage was solved again")

    mp.setattr(job, "head_force_problem", not_again)
    try:
        again = run_codesign_locomotion(problem, checkpoint=ck)
    finally:
        mp.undo()
    return ck, again


@pytest.mark.timeout(600)
def test_resumed_run_equals_the_uninterrupted_one(full_checkpoint, result):
    again = full_checkpoint[1]
    # the same numbers (Ipopt is deterministic and a part reads back exactly: floats
    # in JSON and the warm-start trajectories in .npz round-trip bit for bit)
    assert _numbers(again.to_dict()) == _numbers(result.to_dict())
    assert {k: set(v) for k, v in again.tables().items()} == \
        {k: set(v) for k, v in result.tables().items()}


@pytest.mark.timeout(600)
def test_resume_inside_the_front(problem, result, full_checkpoint, tmp_path, caplog):
    # lose the last front point: it is solved again from the stored solution of the
    # point before (its warm start); everything else is loaded
    import logging
    import shutil

    ck = tmp_path / "ck.jsonl"
    shutil.copy(full_checkpoint[0], ck)
    shutil.copytree(f"{full_checkpoint[0]}.arrays", f"{ck}.arrays")
    _keep(ck, ["gains/front/1"])
    with caplog.at_level(logging.WARNING):
        again = run_codesign_locomotion(problem, checkpoint=ck)
    assert _numbers(again.to_dict()) == _numbers(result.to_dict())
    msgs = [r.getMessage() for r in caplog.records]
    assert any(m.startswith(f"resumed stage head_force from {ck}") for m in msgs), msgs
    assert any(m.startswith(f"resumed stage gains from {ck}") and "(10 of 11 parts" in m
               for m in msgs), msgs


def test_changed_problem_does_not_reuse_the_checkpoint(problem):
    from mbopt.jobs.codesign_locomotion.resume import fingerprint

    d = _doc(codesign={"t_end": 4.0, "dt_max": 1.0, "dt_min": 0.05, "growth": 1.3},
             evidence={"scan_points": 5, "front_weights": [1e-3, 1e-1]})
    assert fingerprint(locomotion_from_dict(d, base=FILE.parent)) == fingerprint(problem)
    d["gains"]["weight_effort"] = 2e-2
    assert fingerprint(locomotion_from_dict(d, base=FILE.parent)) != fingerprint(problem)


@pytest.mark.timeout(600)
def test_cli_out_folder_holds_the_checkpoint(full_checkpoint, result, tmp_path):
    # mbopt codesign --out DIR resumes from DIR/codesign-checkpoint.jsonl: with every
    # part there, nothing is solved and the numbers are the library's
    import shutil
    import subprocess
    import sys

    out = tmp_path / "run"
    out.mkdir()
    shutil.copy(full_checkpoint[0], out / "codesign-checkpoint.jsonl")
    shutil.copytree(f"{full_checkpoint[0]}.arrays", out / "codesign-checkpoint.jsonl.arrays")
    sets = ["codesign.t_end=4.0", "codesign.dt_max=1.0", "codesign.dt_min=0.05",
            "codesign.growth=1.3", "evidence.scan_points=5",
            "evidence.front_weights=[1e-3, 1e-1]"]
    r = subprocess.run([sys.executable, "-m", "mbopt", "codesign", str(FILE), "--json",
                        "--out", str(out), *[a for s in sets for a in ("--set", s)]],
                       capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr
    lines = r.stderr.splitlines()
    assert len(lines) == 2, lines
    assert lines[0].endswith(f"resumed stage head_force from {out / 'codesign-checkpoint.jsonl'}"
                             " (9 of 9 parts loaded, not solved)"), lines
    assert "resumed stage gains" in lines[1]
    d = json.loads(r.stdout)
    assert d["cost"] == result.to_dict()["cost"]
    assert d["gains"]["front"] == _numbers(result.to_dict()["gains"]["front"])
