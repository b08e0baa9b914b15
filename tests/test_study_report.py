"""``mbopt study report``: the figures and tables chosen by a study's shape (a heat map
over two parameters, lines over one, histograms and interval coverage for replicates)
and bad folders refused with exit 2."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import tomllib

from mbopt.errors import ConfigError
from mbopt.jobs.study import load_study, read_results, run_study
from mbopt.jobs.study.report import write_report
from mbopt.jobs.study.results import coverage
from mbopt.jobs.study.scenario import study_from_dict

ROOT = Path(__file__).resolve().parents[1]
VALLEY = str(ROOT / "problems/shape_tracking/valley.toml")


def _track(tmp_path: Path, vary: dict, name: str) -> Path:
    lines = ["[study]", f"problem = {json.dumps(VALLEY)}", 'job = "track"',
             'record = ["eps_w", "eps_psi", "stable"]', "[vary]"]
    lines += [f"{json.dumps(k)} = {json.dumps(v)}" for k, v in vary.items()]
    p = tmp_path / f"{name}.toml"
    p.write_text("\n".join(lines) + "\n")
    return p


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mbopt", *args], capture_output=True,
                          text=True, timeout=120, cwd=ROOT)


def test_binomial_coverage() -> None:
    lo = np.array([0.0] * 19 + [2.0] + [math.nan])
    c = coverage(lo, np.full(21, 3.0), 1.0, level=0.95)
    assert (c["n"], c["missing"], c["covered"]) == (20, 1, 19)
    assert c["coverage"] == pytest.approx(0.95) and c["z"] == pytest.approx(0.0)
    assert c["se"] == pytest.approx(math.sqrt(0.95 * 0.05 / 20))


def test_grid_reports_heat_map_and_lines(tmp_path: Path) -> None:
    p2 = _track(tmp_path, {"gains.alpha3": [1.0, 100.0], "gains.alpha4": [0.0, 20.0],
                           "gains.alpha_w": [10.0]}, "two")
    run_study(load_study(p2), tmp_path / "two")
    r = _cli("study", "report", str(tmp_path / "two"), "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["status"] == "ok" and d["shape"] == "grid-2d" and d["rows"] == 4
    md = (tmp_path / "two" / "report.md").read_text()
    assert "heatmap_eps_w.png" in md and "| gains.alpha3 | 0 | 20 |" in md
    assert "| gains.alpha_w | fixed | 10 |" in md
    rows = {(x["gains.alpha3"], x["gains.alpha4"]): x["eps_w"]
            for x in read_results(tmp_path / "two")}
    assert f"| 100 | {rows[(100.0, 0.0)]:.4g} | {rows[(100.0, 20.0)]:.4g} |" in md
    for f in d["figures"]:
        assert Path(f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    p1 = _track(tmp_path, {"gains.alpha3": [1.0, 10.0, 100.0]}, "one")
    run_study(load_study(p1), tmp_path / "one")
    out = tmp_path / "rep" / "one.md"
    rep = write_report(tmp_path / "one", out)
    assert rep.shape == "grid-1d" and rep.path == out
    assert [f.name for f in rep.figures] == ["one_lines_gains_alpha3.png"]
    assert "![metrics against gains.alpha3](one_lines_gains_alpha3.png)" in out.read_text()


def test_replicates_report_estimates_and_coverage(tmp_path: Path) -> None:
    doc = tomllib.loads((ROOT / "studies/ch6_coverage.toml").read_text())
    assert doc["replicates"]["n"] == 1000 and "ci95" in doc["study"]["record"]
    doc["replicates"]["n"] = 6
    st = study_from_dict(doc, base=ROOT / "studies", name="cov")
    run_study(st, tmp_path / "cov")
    rep = write_report(tmp_path / "cov")
    assert rep.shape == "replicates"
    assert {f.name for f in rep.figures} == {"report_hist_estimates.png",
                                             "report_coverage_ci95.png"}
    rows = read_results(tmp_path / "cov")
    truth = {"beta1": 0.80, "beta2": 0.19, "beta_mu": 3.76}
    for k, t in truth.items():
        hit = sum(r["ci95"][k][0] <= t <= r["ci95"][k][1] for r in rows)
        assert rep.coverage["ci95"][k]["covered"] == hit and \
            rep.coverage["ci95"][k]["n"] == 6
    md = rep.path.read_text()
    assert "## Estimates" in md and "## Interval coverage" in md
    mean = np.mean([r["estimates"]["beta2"] for r in rows])
    assert f"| beta2 | 0.19 | 6 | {mean:.4g} |" in md


def test_bad_folders_are_exit_2(tmp_path: Path) -> None:
    r = _cli("study", "report", str(tmp_path / "missing"))
    assert r.returncode == 2 and "does not exist" in r.stderr and r.stderr.count("\n") == 1
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match="not a study's output folder"):
        write_report(tmp_path / "empty")
    (tmp_path / "f.txt").write_text("x")
    with pytest.raises(ConfigError, match="is not a folder"):
        write_report(tmp_path / "f.txt")
    (tmp_path / "empty" / "results.csv").write_text("point\n")
    (tmp_path / "empty" / "study.json").write_text("{")
    with pytest.raises(ConfigError, match="not readable JSON"):
        write_report(tmp_path / "empty")


def test_pareto_front_matches_brute_force() -> None:
    rng = np.random.default_rng(7)
    x = np.round(rng.random(300), 1)  # rounded: many ties and exact copies
    y = np.round(rng.random(300), 1)
    x[5] = np.nan
    from mbopt.jobs.study.results import pareto_front

    got = pareto_front(x, y)
    # brute force: dominated if another point is <= in both and < in one
    want = np.zeros(x.size, dtype=bool)
    for i in range(x.size):
        if not (np.isfinite(x[i]) and np.isfinite(y[i])):
            continue
        dom = (x <= x[i]) & (y <= y[i]) & ((x < x[i]) | (y < y[i]))
        want[i] = not dom.any()
    assert np.array_equal(got, want) and 1 <= got.sum() < 300
    assert not got[5]


def test_a_weight_sweep_reports_its_pareto_front(tmp_path: Path) -> None:
    from mbopt.jobs.study.run import META_COLUMNS
    from mbopt.jobs.study.table import ResultsTable

    # the weighted-sum front of min_a (a - 1)^2 + w a^2 over a in R: a = 1/(1 + w),
    # tracking (a - 1)^2, stiffness a^2, every weight on the front; two extra,
    # dominated designs (a = 2, a = -0.5) must be left off it
    weights = [0.0, 0.25, 1.0, 4.0, 16.0, 100.0, 200.0]
    designs = [1 / (1 + w) for w in weights[:5]] + [2.0, -0.5]
    cols = ("point", "codesign.weight_stiffness", "tracking_cost", "stiffness_cost",
            *META_COLUMNS)
    definition = {"job": "codesign", "record": ["tracking_cost", "stiffness_cost"],
                  "vary": {"codesign.weight_stiffness": weights}}
    with ResultsTable(tmp_path / "w", cols, "h", meta={"name": "w", "job": "codesign",
                                                      "definition": definition}) as t:
        for i, (wt, a) in enumerate(zip(weights, designs, strict=True)):
            t.append({"point": f"p{i}", "codesign.weight_stiffness": wt,
                      "tracking_cost": (a - 1) ** 2, "stiffness_cost": a ** 2,
                      "status": "ok", "wall_s": 0.1})
    rep = write_report(tmp_path / "w")
    assert rep.pareto == {"tracking_cost vs stiffness_cost": 5}
    name = "report_pareto_tracking_cost_vs_stiffness_cost.png"
    assert name in {f.name for f in rep.figures}
    md = rep.path.read_text()
    assert "## Pareto fronts" in md and f"]({name})" in md
    front = md.split("### `tracking_cost` against `stiffness_cost`")[1]
    assert "| 200 |" not in front and "| 100 |" not in front  # the dominated designs
    assert "| 16 |" in front and "| 0 |" in front
