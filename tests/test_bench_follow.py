"""The path-following benchmark is importable and cheap, and its two integrators agree."""

from studies.benchmarks import bench_follow


def test_bench_follow_quick():
    """Quick mode (10-unit horizon, one repetition; about 5 s, mostly the SciPy peer)
    returns the ratios it prints for both jobs; no wall-clock assertion. CVODES and
    SciPy agree to within SciPy's own error on that run (1.3e-8 in the state and 1.9e-6
    relative in the effort for the closed loop, 1.4e-9 and 4.3e-8 for the tracked plan,
    measured): 1e-7 and 1e-5."""
    r = bench_follow.main(["--quick"])
    assert set(r) == {"passivity", "baseline", "track"}
    for d in r.values():
        assert d["ratio"] > 0 and d["cvodes_s"] > 0 and d["scipy_s"] > 0
        assert d["dxi"] < 1e-7 and d["effort_rel"] < 1e-5
