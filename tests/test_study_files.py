"""Every shipped study file loads and validates (points expanded, every point's overrides
checked by its job's loader, nothing run); ``[[case]]`` lists; the co-design job of the
runner against ``mbopt codesign`` itself."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import tomllib

from mbopt.errors import ConfigError
from mbopt.jobs.study import expand_points, load_study, run_study
from mbopt.jobs.study.run import _tasks, to_toml
from mbopt.jobs.study.scenario import JOBS, study_from_dict

ROOT = Path(__file__).resolve().parents[1]
STUDIES = sorted((ROOT / "studies").glob("*.toml"))


@pytest.mark.timeout(180)
@pytest.mark.parametrize("path", STUDIES, ids=[p.stem for p in STUDIES])
def test_every_shipped_study_file_loads_and_validates(path: Path) -> None:
    st = load_study(path)  # the job's schema and loader on every point: ConfigError if not
    assert st.job in JOBS and st.points and st.record
    assert len({p.key for p in st.points}) == len(st.points)
    doc = tomllib.loads(path.read_text())
    # the points are the grid x cases x replicates the file declares
    grid = 1
    for v in doc.get("vary", {}).values():
        grid *= len(v)
    n = grid * max(1, len(doc.get("case", []))) * doc.get("replicates", {}).get("n", 1) \
        * doc.get("sample", {}).get("n", 1)
    assert len(st.points) == n
    # each point's overrides, then the resolved document, hold the declared values
    for p in st.points[:50]:
        resolved = st.resolved(p)
        for k, v in p.overrides.items():
            if k == "case" or k.startswith("simulate."):
                continue
            table, key = k.split(".", 1)
            assert resolved[table][key] == v
    # the file's own run line names it
    assert f"studies/{path.name}" in path.read_text()


def test_the_converted_sweeps_hold_the_thesis_settings() -> None:
    conv = load_study(ROOT / "studies/ch4_convergence.toml")
    assert [p.overrides["beam.modes"] for p in conv.points] == [2, 4, 6, 8]  # Table 4.4
    ch5 = load_study(ROOT / "studies/ch5_scenarios.toml")
    files = sorted(p.stem for p in (ROOT / "problems/locomotion").glob("a3_*.toml"))  # chapter 5
    assert sorted(p.overrides["case"] for p in ch5.points) == files
    for p in ch5.points:  # each case is its problem file's (alpha3, v, dt_max)
        text = (ROOT / "problems/locomotion" / f"{p.overrides['case']}.toml").read_text()
        for k in ("legs.alpha3", "motion.speed", "optimal.dt_max"):
            name = k.split(".")[1]
            m = re.search(rf"^{name} = (.*)$", text, flags=re.MULTILINE)
            assert m is not None and float(m.group(1)) == p.overrides[k]
    ch6 = load_study(ROOT / "studies/ch6_tables.toml")
    assert len(ch6.cases) == 12 and ch6.replicates == {"n": 50, "seed": 1}
    # Table 6.1's specimens reach the simulated data of their cases
    tasks = _tasks(ch6, [p for p in ch6.points if p.replicate == 0])
    sims = {t["row"]["case"]: t["simulate"] for t in tasks}
    assert (sims["6.5 PH56"]["beta1"], sims["6.5 PH56"]["beta2"],
            sims["6.5 PH56"]["beta_mu"]) == (0.56, 0.48, 5.54)
    assert sims["6.4 noise 10%"]["noise"] == 0.10
    torque = next(t for t in tasks if t["row"]["case"] == "6.3 torque, alpha4=20")
    assert torque["problem"]["input"]["kind"] == "distributed_torque"
    assert torque["problem"]["input"]["amplitude"] == 5.0
    assert torque["problem"]["coupling"]["alpha4"] == 20.0
    assert "case" not in torque["problem"] and "simulate" not in torque["problem"]


def test_cases_are_points_taken_together() -> None:
    cases = [{"case": "a", "g.x": 1, "g.y": 2}, {"case": "b", "g.x": 3, "g.y": 4}]
    pts = expand_points({"g.z": [0, 1]}, cases=cases)
    assert [(p.overrides["g.z"], p.overrides["case"]) for p in pts] == \
        [(0, "a"), (0, "b"), (1, "a"), (1, "b")]
    assert all((p.overrides["g.x"], p.overrides["g.y"]) in ((1, 2), (3, 4)) for p in pts)
    base = {"study": {"problem": str(ROOT / "problems/shape_tracking/valley.toml"),
                      "job": "track", "record": ["eps_w"]}}
    st = study_from_dict({**base, "case": [{"name": "soft", "gains.alpha3": 1.0},
                                           {"name": "stiff", "gains.alpha3": 100.0}]})
    assert st.parameters == ("case", "gains.alpha3") and len(st.points) == 2
    with pytest.raises(ConfigError, match="the same keys"):
        study_from_dict({**base, "case": [{"gains.alpha3": 1.0}, {"gains.alpha4": 1.0}]})
    with pytest.raises(ConfigError, match=r"unknown key 'gains\.alpha5'"):
        study_from_dict({**base, "case": [{"gains.alpha5": 1.0}]})
    with pytest.raises(ConfigError, match="also in \\[vary\\]"):
        study_from_dict({**base, "case": [{"gains.alpha3": 1.0}],
                         "vary": {"gains.alpha3": [2.0]}})
    with pytest.raises(ConfigError, match="names repeat"):
        study_from_dict({**base, "case": [{"name": "a", "gains.alpha3": 1.0},
                                          {"name": "a", "gains.alpha3": 2.0}]})
    with pytest.raises(ConfigError, match=r"gains\.alpha3 must be in"):
        study_from_dict({**base, "case": [{"gains.alpha3": -1.0}]})
    # simulate.* only where there are simulated replicates
    with pytest.raises(ConfigError, match=r"unknown key 'simulate\.noise'"):
        study_from_dict({**base, "case": [{"simulate.noise": 0.1}]})


def test_co_design_documents_round_trip_as_toml() -> None:
    doc = tomllib.loads((ROOT / "problems/design/valley_sin.toml").read_text())
    doc["scenario"] = [{"kind": "valley", "amplitude": 0.1, "weight": 2.0},
                       {"kind": "valley", "amplitude": 0.05, "name": "small"}]
    assert tomllib.loads(to_toml(doc)) == doc


@pytest.mark.timeout(240)
def test_a_codesign_point_is_mbopt_codesign(tmp_path: Path) -> None:
    import mbopt

    small = tmp_path / "valley.toml"  # (intervals: read by the trajectory formulation only)
    small.write_text((ROOT / "problems/design/valley.toml").read_text()
                     .replace("intervals = 100", "intervals = 20"))
    st = study_from_dict({"study": {"problem": str(small), "job": "codesign",
                                    "record": ["tracking_cost", "spectral_abscissa",
                                               "design.alpha3", "design.alpha4",
                                               "solver_status"]},
                          "vary": {"codesign.margin": [1.5]}})
    row = run_study(st, tmp_path / "o").rows[0]
    assert row["status"] == "ok", row["error"]
    edited = tmp_path / "edited.toml"
    edited.write_text(small.read_text().replace("margin = 0.5", "margin = 1.5"))
    d = mbopt.run(mbopt.load(edited)).to_dict()
    # the same NLP from the same start: the same Ipopt iterates, to the last digit
    assert (row["design.alpha3"], row["design.alpha4"], row["tracking_cost"]) == \
        (d["design"]["alpha3"], d["design"]["alpha4"], d["tracking_cost"])
    # the margin is met, checked with numpy's eigenvalues (the job's own 1e-6 relative
    # check); the optimum has 2.76 > 1.5, so it is not active here
    assert row["spectral_abscissa"] <= -1.5 * (1 - 1e-6)
    assert row["solver_status"] == "Solve_Succeeded"
    with pytest.raises(ConfigError, match="inverted"):
        study_from_dict({"study": {"problem": str(small), "job": "codesign",
                                   "record": ["cost"]},
                         "vary": {"codesign.alpha3_bounds": [[5.0, 1.0]]}})
    json.dumps(row)  # a row is plain JSON


def test_report_pareto_pairs_are_checked_against_record() -> None:
    base = {"study": {"problem": str(ROOT / "problems/shape_tracking/valley.toml"),
                      "job": "track", "record": ["eps_w", "gains"]},
            "vary": {"gains.alpha3": [1.0, 10.0]}}
    st = study_from_dict({**base, "report": {"pareto": [["eps_w", "gains.alpha3"]]}})
    assert st.report == {"pareto": [["eps_w", "gains.alpha3"]]}
    # [report] changes how results are drawn, not the results: not in the definition
    assert st.definition_hash() == study_from_dict(base).definition_hash()
    with pytest.raises(ConfigError, match="not a recorded field"):
        study_from_dict({**base, "report": {"pareto": [["eps_w", "eps_psi"]]}})
    with pytest.raises(ConfigError, match="list of pairs"):
        study_from_dict({**base, "report": {"pareto": ["eps_w"]}})
    with pytest.raises(ConfigError, match="unknown key"):
        study_from_dict({**base, "report": {"heatmap": True}})
