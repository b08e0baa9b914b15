"""The distributed-design benchmark runs in quick mode and mbopt's design is certified."""

import json

import pytest

from studies.benchmarks import bench_design


@pytest.mark.timeout(200)
def test_bench_design_quick(tmp_path):
    """K = 2, budgets of 5 s / 300 evaluations per peer; no wall-clock assertion."""
    path = tmp_path / "bench.json"
    out = bench_design.main(["--quick", "--json", str(path)])
    doc = json.loads(path.read_text(encoding="utf-8"))
    run = doc["runs"][0]
    assert run["K"] == 2 and run["variables"] == 2  # valley.toml: alpha3, alpha4
    me = run["rows"]["mbopt (Ipopt, exact gradient and Hessian)"]
    assert me["certified"] and me["abscissa"] <= -0.5
    assert set(run["rows"]) == {"mbopt (Ipopt, exact gradient and Hessian)",
                                *bench_design.PEERS}
    # no peer ends below mbopt's optimum by more than the benchmark's tolerance
    for name in bench_design.PEERS:
        row = run["rows"][name]
        if "skipped" not in row:
            assert row["best"] >= run["target"] * (1 - bench_design.RTOL)
    assert out["runs"][0]["target"] == run["target"]
