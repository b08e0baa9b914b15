"""The co-design benchmark is importable and cheap, and no peer beats the NLP."""

from __future__ import annotations

import json

import pytest

from mbopt.jobs.codesign.run import simulated_cost
from studies.benchmarks import bench_codesign

#: A peer minimises the simulated cost itself while the NLP minimises its collocation
#: transcription, so a peer may end below the NLP's (re-simulated) cost by the
#: transcription's error; on the quick problem (t = 10, 20 intervals) the NLP's and
#: the simulated tracking cost agree to 4e-8 relative (tests/test_codesign_study.py),
#: and the NLP's design is optimal to Ipopt's tol 1e-10: 1e-4 relative, the
#: benchmark's own "reached" tolerance.
RTOL = 1e-4


@pytest.mark.timeout(200)
def test_bench_codesign_quick_json(tmp_path):
    """Quick mode (t = 10, 20 intervals, a 9 x 9 grid, at most 60 simulations per
    SciPy method) writes the JSON it returns; no wall-clock assertion."""
    path = tmp_path / "bench.json"
    r = bench_codesign.main(["--quick", "--json", str(path)])
    doc = json.loads(path.read_text(encoding="utf-8"))
    assert doc["rows"].keys() == r["rows"].keys() == {
        "mbopt NLP (Ipopt, certificate)", "dense grid 9 x 9", "scipy Nelder-Mead",
        "scipy L-BFGS-B (finite differences)"}
    assert doc["problem"]["quick"] is True and doc["reach_rtol"] == 1e-4
    assert doc["target"] == pytest.approx(doc["nlp_cost"] * (1 + 1e-4), rel=1e-15)
    nlp = doc["rows"]["mbopt NLP (Ipopt, certificate)"]
    assert nlp["ratio"] == pytest.approx(1.0, rel=1e-12) and nlp["reached"] is True
    for name, row in doc["rows"].items():
        for key in ("wall_s", "evaluations", "cost", "reached", "ratio", "design", "status"):
            assert key in row, (name, key)
        assert row["wall_s"] > 0 and row["evaluations"] > 0, name
        assert row["ratio"] == pytest.approx(row["wall_s"] / nlp["wall_s"], rel=1e-12)
        assert row["cost"] >= doc["nlp_cost"] * (1 - RTOL), name
        assert row["reached"] is (row["cost"] <= doc["target"]), name
    # each reported cost is the simulated cost of the reported design (second evaluation)
    pb = bench_codesign.problem(quick=True)
    for name, row in doc["rows"].items():
        d = row["design"]
        again = simulated_cost(pb, d["alpha3"], d["alpha4"]) + pb.stiffness(d["alpha3"],
                                                                              d["alpha4"])
        assert row["cost"] == pytest.approx(again, rel=1e-12), name  # deterministic
