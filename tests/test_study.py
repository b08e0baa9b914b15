"""The study runner: points, validation before any run, the results table's resume and
recovery guarantees, failures recorded, and the same rows in-process, on a process pool
and on a Dask cluster."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mbopt.errors import ConfigError, SolverError
from mbopt.jobs.study import expand_points, load_study, read_results, run_study
from mbopt.jobs.study.run import to_toml
from mbopt.jobs.study.scenario import study_from_dict

ROOT = Path(__file__).resolve().parents[1]
VALLEY = str(ROOT / "problems/shape_tracking/valley.toml")
METRICS = ("eps_w", "eps_psi", "stable")


def _study(tmp_path: Path, vary: dict, *, record=("eps_w", "eps_psi", "stable"),
           name: str = "s", extra: str = "") -> Path:
    lines = ["[study]", f"problem = {json.dumps(VALLEY)}", 'job = "track"',
             f"record = {json.dumps(list(record))}", extra, "[vary]"]
    lines += [f"{json.dumps(k)} = {json.dumps(v)}" for k, v in vary.items()]
    p = tmp_path / f"{name}.toml"
    p.write_text("\n".join(lines) + "\n")
    return p


def _cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mbopt", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


def _values(rows: list[dict]) -> dict[str, tuple]:
    return {r["point"]: (*(r[m] for m in METRICS), r["status"]) for r in rows}


def test_grid_expansion_and_the_shipped_study() -> None:
    pts = expand_points({"a.x": [1, 2, 3], "a.y": [0.0, 5.0]})
    assert len(pts) == 6 and len({p.key for p in pts}) == 6
    assert [(p.overrides["a.x"], p.overrides["a.y"]) for p in pts][:3] == \
        [(1, 0.0), (1, 5.0), (2, 0.0)]
    st = load_study(ROOT / "studies/ch4_grid.toml")
    assert st.job == "track" and len(st.points) == 9 and st.record == METRICS
    grid = {(p.overrides["gains.alpha3"], p.overrides["gains.alpha4"]) for p in st.points}
    assert grid == {(a3, a4) for a3 in (1.0, 10.0, 100.0) for a4 in (0.0, 20.0, 50.0)}
    assert all(p.overrides["gains.alpha_w"] == 10.0 for p in st.points)


@pytest.mark.parametrize("kind", ["random", "lhs"])
def test_sampling_is_seeded_and_in_range(kind: str) -> None:
    s = {"kind": kind, "n": 8, "seed": 3, "ranges": {"g.a": (1.0, 100.0), "g.b": (0.0, 2.0)},
         "log": ("g.a",)}
    a, b = expand_points({}, s), expand_points({}, s)
    assert [p.overrides for p in a] == [p.overrides for p in b]
    assert [p.key for p in a] == [p.key for p in b]
    c = expand_points({}, {**s, "seed": 4})
    assert [p.overrides for p in a] != [p.overrides for p in c]
    xa = [p.overrides["g.a"] for p in a]
    xb = [p.overrides["g.b"] for p in a]
    assert all(1.0 <= x <= 100.0 for x in xa) and all(0.0 <= x <= 2.0 for x in xb)
    if kind == "lhs":  # one sample per stratum in each dimension
        assert sorted(int(x / 2.0 * 8) for x in xb) == list(range(8))
    assert all(p.seed == 3 for p in a)
    # combined with a grid: every grid value with every sample
    assert len(expand_points({"g.c": [1, 2]}, s)) == 16


def test_bad_overrides_are_exit_2_before_running(tmp_path: Path) -> None:
    r = _cli("study", "run", str(_study(tmp_path, {"gains.alpha5": [1.0]})),
             "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "gains.alpha5" in r.stderr and r.stderr.count("\n") == 1
    assert not (tmp_path / "o").exists()
    with pytest.raises(ConfigError, match=r"gains\.alpha3 must be in"):
        load_study(_study(tmp_path, {"gains.alpha3": [1.0, -1.0]}))
    with pytest.raises(ConfigError, match=r"unknown key 'gains\.alpha3' for job 'schedule'"):
        study_from_dict({"study": {"problem": str(ROOT / "problems/shape_tracking/"
                                                  "schedule.toml"),
                                   "job": "schedule", "record": ["tracking_cost"]},
                         "vary": {"gains.alpha3": [1.0]}})
    with pytest.raises(ConfigError, match="unknown option"):
        load_study(_study(tmp_path, {"gains.alpha3": [1.0]},
                          extra='options = { controller = "optimal" }'))


def test_schedule_documents_round_trip_as_toml() -> None:
    import tomllib

    doc = tomllib.loads((ROOT / "problems/shape_tracking/schedule.toml").read_text())
    doc["schedule"]["alpha3_bounds"] = [1.0, 50.0]
    doc["gains"] = {"omega_star": 0.5, "alpha_w": 10}
    assert tomllib.loads(to_toml(doc)) == doc


def test_resume_after_killing_the_whole_process(tmp_path: Path) -> None:
    # 20 points (about 0.5 s each in-process on a loaded machine): the kill after three
    # rows is mid-run, and the reference and the resume stay short
    vary = {"gains.alpha3": [1.0 + 6.0 * i for i in range(10)], "gains.alpha4": [0.0, 20.0]}
    path = _study(tmp_path, vary)
    n = 20
    ref = run_study(load_study(path), tmp_path / "ref")
    assert ref.ran == n and ref.counts == {"ok": n}
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "mbopt", "study", "run", str(path), "--out",
                             str(out)], cwd=ROOT, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    results = out / "results.csv"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if results.exists() and results.read_bytes().count(b"\n") >= 4:
                break
            time.sleep(0.005)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    before = len(read_results(out))
    assert 3 <= before < n, before  # killed mid-run
    again = run_study(load_study(path), out)
    assert again.skipped == before and again.ran == n - before
    rows = read_results(out)
    assert len(rows) == n and len({r["point"] for r in rows}) == n
    assert results.read_text().count("\n") == n + 1
    assert _values(rows) == _values(ref.rows)


def test_a_torn_last_row_is_recovered(tmp_path: Path) -> None:
    path = _study(tmp_path, {"gains.alpha3": [1.0, 10.0, 100.0]})
    ref = run_study(load_study(path), tmp_path / "o")
    results = tmp_path / "o" / "results.csv"
    raw = results.read_bytes()
    results.write_bytes(raw[:-25])  # the process died while writing the last row
    again = run_study(load_study(path), tmp_path / "o")
    assert again.recovered == 1 and again.ran == 1 and again.skipped == 2
    rows = read_results(tmp_path / "o")
    assert len(rows) == 3 and _values(rows) == _values(ref.rows)
    assert results.read_bytes().count(b"\n") == 4


def test_a_changed_definition_is_refused_without_restart(tmp_path: Path) -> None:
    out = tmp_path / "o"
    run_study(load_study(_study(tmp_path, {"gains.alpha3": [1.0, 10.0]})), out)
    changed = _study(tmp_path, {"gains.alpha3": [1.0, 10.0]}, record=("eps_w",), name="s2")
    r = _cli("study", "run", str(changed), "--out", str(out), "--json")
    assert r.returncode == 2 and "--restart" in r.stderr and r.stdout == ""
    assert len(read_results(out)) == 2
    r = _cli("study", "run", str(changed), "--out", str(out), "--restart", "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    _check_schema(doc)
    assert doc["command"] == "study" and doc["status"] == "ok"
    assert (doc["points"], doc["ran"], doc["ok"], doc["failed"]) == (2, 2, 2, 0)
    rows = read_results(out)
    assert len(rows) == 2 and "eps_psi" not in rows[0]


def _check_schema(doc: dict) -> None:
    import jsonschema

    schema = json.loads((ROOT / "docs/schemas/study.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.validate(doc, schema, cls=jsonschema.Draft202012Validator)


def test_a_failing_point_is_recorded_and_the_study_goes_on(tmp_path: Path,
                                                           monkeypatch) -> None:
    from mbopt.jobs.track import run as track_run

    real = track_run.run_tracking

    def flaky(sc):
        if sc.groups.alpha3 == 10.0:
            raise SolverError("integrator gave up", status="integrator_failed")
        return real(sc)

    monkeypatch.setattr(track_run, "run_tracking", flaky)
    res = run_study(load_study(_study(tmp_path, {"gains.alpha3": [1.0, 10.0, 100.0]})),
                    tmp_path / "o")
    assert res.counts == {"ok": 2, "failed": 1}
    bad = next(r for r in read_results(tmp_path / "o") if r["status"] == "failed")
    assert bad["gains.alpha3"] == 10.0 and bad["eps_w"] is None
    assert "integrator_failed" in bad["error"] and bad["wall_s"] >= 0
    # finished (failed) points are not rerun
    assert run_study(load_study(_study(tmp_path, {"gains.alpha3": [1.0, 10.0, 100.0]})),
                     tmp_path / "o").ran == 0


def test_pool_and_dask_cluster_give_the_rows_of_an_in_process_run(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    st = load_study(ROOT / "studies/ch4_grid.toml")
    here = run_study(st, tmp_path / "here")
    pool = run_study(st, tmp_path / "pool", workers=2)
    assert pool.executor == "pool" and pool.workers == 2
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster:
        dask = run_study(st, tmp_path / "dask", scheduler=cluster)
    assert dask.executor == "dask" and dask.workers == 2
    assert _values(pool.rows) == _values(here.rows) == _values(dask.rows)
    assert len(_values(dask.rows)) == 9


def test_the_shipped_grid_matches_mbopt_track(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from mbopt.cli import cli

    res = run_study(load_study(ROOT / "studies/ch4_grid.toml"), tmp_path / "o")
    assert res.counts == {"ok": 9}
    runner = CliRunner()
    for row in read_results(tmp_path / "o"):
        out = runner.invoke(cli, ["track", VALLEY, "--alpha3", str(row["gains.alpha3"]),
                                  "--alpha4", str(row["gains.alpha4"]), "--damping", "10",
                                  "--json"])
        assert out.exit_code == 0, out.output
        d = json.loads(out.output)
        assert (d["eps_w"], d["eps_psi"], d["stable"]) == \
            (row["eps_w"], row["eps_psi"], row["stable"])
    a = {(r["gains.alpha3"], r["gains.alpha4"]): r["eps_w"] for r in res.rows}
    assert a[(10.0, 0.0)] == pytest.approx(1.85e-3, rel=3e-3)  # Table 4.2


def test_identify_replicates_simulate_their_own_data(tmp_path: Path) -> None:
    p = tmp_path / "rep.toml"
    p.write_text(f"""[study]
problem = {json.dumps(str(ROOT / "problems/sensing/force.toml"))}
job = "identify"
record = ["estimates", "residual_rms"]
options = {{ multistart = 0 }}
[replicates]
n = 2
seed = 5
[simulate]
beta1 = 0.8
beta2 = 0.19
beta_mu = 3.76
""")
    res = run_study(load_study(p), tmp_path / "o")
    assert res.counts == {"ok": 2}
    rows = read_results(tmp_path / "o")
    assert [(r["seed"], r["replicate"]) for r in rows] == [(5, 0), (6, 1)]
    assert rows[0]["estimates"] != rows[1]["estimates"]
    assert set(rows[0]["estimates"]) == {"beta1", "beta2", "beta_mu"}


def test_ctrl_c_is_exit_130_and_keeps_the_rows(tmp_path: Path) -> None:
    # 20 points: the signal after two rows is mid-run, and the resume stays short
    n = 20
    path = _study(tmp_path, {"gains.alpha3": [1.0 + 8.0 * i for i in range(10)],
                             "gains.alpha4": [0.0, 20.0]})
    out = tmp_path / "o"
    proc = subprocess.Popen([sys.executable, "-m", "mbopt", "study", "run", str(path), "--out",
                             str(out), "--json"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    results = out / "results.csv"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if results.exists() and results.read_bytes().count(b"\n") >= 3:
            break
        time.sleep(0.005)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert json.loads(stdout)["status"] == "interrupted"
    kept = read_results(out)
    assert 2 <= len(kept) < n
    again = run_study(load_study(path), out)
    assert again.skipped == len(kept) and len(read_results(out)) == n


def test_schedule_and_follow_points_match_their_jobs(tmp_path: Path) -> None:
    from mbopt.jobs.follow import load_follow, run_follow
    from mbopt.jobs.schedule import load_schedule, solve_schedule

    sched = tmp_path / "sched.toml"
    sched.write_text((ROOT / "problems/shape_tracking/schedule.toml").read_text()
                     .replace("intervals = 40", "intervals = 6")
                     .replace("t_end = 25.132741228718345", "t_end = 6.0"))
    follow = tmp_path / "follow.toml"
    follow.write_text((ROOT / "problems/locomotion/a3_20_v0.03.toml").read_text()
                      .replace("samples = 301", "samples = 21\nt_end = 10.0"))
    for job, problem, key, value, field in (
            ("schedule", sched, "schedule.weight_psi", 0.5, "tracking_cost"),
            ("follow", follow, "legs.alpha3", 5.0, "max_head_error")):
        st = study_from_dict({"study": {"problem": str(problem), "job": job,
                                        "record": [field]}, "vary": {key: [value]}})
        row = run_study(st, tmp_path / job).rows[0]
        assert row["status"] == "ok", row["error"]
        edited = tmp_path / f"{job}_edited.toml"
        name = key.split(".")[1]
        text, n = re.subn(rf"^{name} = .*$", f"{name} = {value}", problem.read_text(),
                          count=1, flags=re.MULTILINE)
        assert n == 1
        edited.write_text(text)
        if job == "schedule":
            direct = solve_schedule(load_schedule(edited)).to_dict()[field]
        else:
            direct = run_follow(load_follow(edited)).to_dict()[field]
        assert row[field] == direct
