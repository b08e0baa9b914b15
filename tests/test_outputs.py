"""``--out DIR``: trajectory tables (Parquet or CSV) and result.json beside them; short
reprs of the job results."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
P = ROOT / "problems"

#: command, arguments: the cheapest shipped problems, shortened.
RUNS = {
    "track": ["track", str(P / "shape_tracking" / "valley.toml"), "--t-end", "5"],
    "follow": ["follow", str(P / "locomotion" / "a3_20_v0.03.toml"),
               "--set", "simulation.samples=31"],
    "identify": ["identify", str(P / "sensing" / "ph76_force.csv"), "--experiment",
                 str(P / "sensing" / "force.toml"), "--no-profile", "--multistart", "0"],
    "codesign": ["codesign", str(P / "design" / "valley.toml"), "--pareto", "2"],
    "mpc": ["mpc", str(P / "mpc" / "tutorial_constrained.toml"), "--set", "mpc.steps=5"],
}


def run(*args):
    return subprocess.run([sys.executable, "-m", "mbopt", *args], capture_output=True,
                          text=True, timeout=240)


def read(path: Path, fmt: str) -> dict:
    if fmt == "parquet":
        import pyarrow.parquet as pq

        return {k: np.asarray(v) for k, v in pq.read_table(path).to_pydict().items()}
    from mbopt.io.tables import read_csv

    return read_csv(path)


@pytest.fixture(scope="module", params=sorted(RUNS))
def written(request, tmp_path_factory):
    """Each command run once with --json and --out in each format."""
    cmd = request.param
    out = {}
    for fmt in ("parquet", "csv"):
        d = tmp_path_factory.mktemp(f"{cmd}_{fmt}") / "out"
        r = run(*RUNS[cmd], "--json", "--out", str(d), "--format", fmt)
        assert r.returncode == 0, r.stderr
        out[fmt] = (d, json.loads(r.stdout))
    return cmd, out


def test_out_files(written):
    """result.json is the --json object; every table reads back, equal column lengths."""
    cmd, out = written
    for fmt, (d, printed) in out.items():
        assert json.loads((d / "result.json").read_text()) == printed
        files = sorted(d.glob(f"*.{fmt}"))
        assert files, f"{cmd}: no table written"
        assert not list(d.glob(".*.tmp")), "temporary files left behind"
        for f in files:
            cols = read(f, fmt)
            lengths = {len(v) for v in cols.values()}
            assert len(lengths) == 1 and lengths.pop() > 0, (f, lengths)
        if fmt == "csv":  # numeric tables load with numpy too
            first = files[0].read_text().splitlines()
            assert "," in first[0] and not first[0][0].isdigit()


def test_formats_agree(written):
    """The CSV holds the Parquet numbers to full precision."""
    cmd, out = written
    (dp, _), (dc, _) = out["parquet"], out["csv"]
    for f in sorted(dp.glob("*.parquet")):
        a, b = read(f, "parquet"), read(dc / f"{f.stem}.csv", "csv")
        assert list(a) == list(b)
        for k in a:
            if a[k].dtype.kind in "fiub" and cmd in ("track", "identify"):  # deterministic
                np.testing.assert_array_equal(a[k].astype(float), b[k])


def test_cross_checks(written):
    """Numbers of the tables against the JSON."""
    cmd, out = written
    d, js = out["csv"]
    if cmd == "mpc":
        steps = read(d / "steps.csv", "csv")
        assert len(steps["t"]) == js["steps"] == 5
        assert abs(steps["stage_cost"].sum() - js["closed_loop_cost"]) <= \
            1e-12 * abs(js["closed_loop_cost"])
        np.loadtxt(d / "outputs.csv", delimiter=",", skiprows=1)
    elif cmd == "track":
        e = np.loadtxt(d / "errors.csv", delimiter=",", skiprows=1)
        assert e[-1, 0] == js["t_end"] and e[-1, 1] == js["eps_w"] and e[-1, 2] == js["eps_psi"]
        modal = read(d / "modal.csv", "csv")
        assert set(modal["component"]) == {"w", "psi"}
    elif cmd == "follow":
        tr = read(d / "trajectory.csv", "csv")
        assert tr["head_error"].max() == js["max_head_error"]
        assert tr["t"][-1] == js["t_end"]
    elif cmd == "identify":
        fit = read(d / "fit.csv", "csv")
        est = read(d / "estimates.csv", "csv")
        assert dict(zip(est["parameter"], est["estimate"], strict=True)) == js["estimates"]
        np.testing.assert_allclose(fit["w_residual"], fit["w_measured"] - fit["w_fitted"])
        assert np.isfinite(fit["w_fitted"]).all()
    elif cmd == "codesign":
        ev = read(d / "eigenvalues.csv", "csv")
        assert ev["real"].max() == pytest.approx(js["spectral_abscissa"], rel=1e-12)
        par = read(d / "pareto.csv", "csv")
        assert list(par["alpha3_mean"]) == [p["alpha3_mean"] for p in js["pareto"]]
        des = read(d / "design.csv", "csv")
        assert list(des["alpha3"]) == [js["design"]["alpha3"]]


def test_out_is_a_file(tmp_path):
    """A file given as DIR: exit 2 with one line, before any computation."""
    f = tmp_path / "f.txt"
    f.write_text("x")
    for cmd in RUNS:
        r = run(*RUNS[cmd], "--out", str(f))
        assert r.returncode == 2, (cmd, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1 and "is a file" in r.stderr
        assert f.read_text() == "x"


def test_out_without_json(tmp_path):
    """--out works without --json; the human line is still printed; a second run
    replaces the files."""
    for _ in range(2):
        r = run(*RUNS["track"], "--out", str(tmp_path / "o"), "--format", "csv")
        assert r.returncode == 0, r.stderr
        assert "eps_w" in r.stdout
    assert json.loads((tmp_path / "o" / "result.json").read_text())["command"] == "track"


def test_write_tables_validates(tmp_path):
    """Unequal lengths, infinities, 2-D columns, bad names are refused."""
    from mbopt.errors import ConfigError
    from mbopt.io.tables import check_columns, write_table

    for cols in ({"t": [0.0, 1.0], "x": [1.0]}, {"t": [0.0, np.inf]}, {"t": [[0.0]]},
                 {"a b": [0.0]}, {}):
        with pytest.raises(ConfigError):
            check_columns("t", cols)
    p = write_table(tmp_path / "a.csv", {"t": [0.1, np.nan], "s": ["x", "y"]}, fmt="csv")
    assert p.read_text() == "t,s\n0.1,x\nnan,y\n"
    with pytest.raises(ConfigError):
        write_table(tmp_path / "a.txt", {"t": [0.0]}, fmt="txt")


# ---------------------------------------------------------------------------- repr


def _short(obj):
    text = repr(obj)
    assert len(text.splitlines()) < 15 and len(text) < 1500, text
    assert "status=" in text.splitlines()[0] and type(obj).__name__ in text
    return text


def test_repr_of_every_registered_result():
    """Every registered result type uses the shared short repr."""
    from mbopt.jobs.registry import JOBS
    from mbopt.jobs.report import ShortRepr

    for name, job in JOBS.items():
        cls = job.result_type
        assert issubclass(cls, ShortRepr) and cls.__repr__ is ShortRepr.__repr__, name


def test_repr_of_results_is_short():
    """Real results: a few lines, the status named, arrays summarised."""
    import mbopt
    from mbopt.jobs.modes.scenario import ModesScenario
    from mbopt.jobs.registry import job

    res = mbopt.run(mbopt.load(P / "mpc" / "tutorial_constrained.toml", {"mpc.steps": 5}))
    assert "closed_loop_cost=" in _short(res)
    assert "eps_w=" in _short(mbopt.run(mbopt.load(P / "shape_tracking" / "valley.toml")))
    assert "<array shape" in _short(job("modes").run(ModesScenario(n=30)))


def test_model_b_codesign_tables():
    """Model B's co-design result: its scans, thesis designs and front as tables."""
    from mbopt.jobs.codesign_locomotion.run import LocomotionCodesignResult

    stage = {"design": {"alpha3": 2.0, "Lambda": [1.0, 1.0, 1.0], "L": [4.0, 10.0, 20.0]},
             "tracking_cost": 1.0, "effort_cost": 0.5, "stiffness_cost": 0.1, "cost": 1.6,
             "thesis_designs": [{"design": {"alpha3": 0.5}, "cost": 2.0},
                                {"design": {"alpha3": 20.0}, "cost": 3.0}],
             "solver_status": "Solve_Succeeded", "iterations": 12,
             "scan": [{"alpha3": a, "cost": a + 1.0} for a in (1.0, 2.0, 3.0)],
             "front": [{"weight_effort": 0.1, "design": {"alpha3": 2.0, "L": [1.0, 2.0, 3.0]},
                        "tracking_cost": 1.0, "effort": 0.2, "solver_status": "ok"}]}
    r = LocomotionCodesignResult(name="b", t_end=10.0, head_force=None, gains=stage)
    t = r.tables()
    assert sorted(t) == ["gains_front", "gains_scan", "gains_thesis"]
    assert list(t["gains_scan"]["cost"]) == [2.0, 3.0, 4.0]
    assert list(t["gains_front"]) == ["weight_effort", "alpha3", "L1", "L2", "L3",
                                      "tracking_cost", "effort", "solver_status"]
    _short(r)
