"""The study benchmark is importable and cheap."""

from studies.benchmarks import bench_study


def test_bench_study_quick() -> None:
    """Quick mode (4 identification points; in-process, a pool of 2, a 2-worker Dask
    LocalCluster) returns the ratios it prints; no wall-clock assertion."""
    r = bench_study.main(["--quick"])
    assert r["overhead"]["points"] == 4 and r["overhead"]["bare_s"] > 0
    assert set(r["rates"]) == {"local, in-process", "local, process pool",
                               "dask LocalCluster, 2"}
    assert all(d["points_per_s"] > 0 and d["ratio"] > 0 for d in r["rates"].values())
