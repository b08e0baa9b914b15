"""The reliability contract of every command, tried class by class from outside.

Bad input: exit 2, one line on stderr, no traceback, before any computation. Solver
failure: exit 3 (and a JSON object with ``--json``). Ctrl-C: exit 130. Outputs are
written atomically, and a command refuses to write over its own input.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SENSING = ROOT / "problems" / "sensing"
LOCO = ROOT / "problems" / "locomotion"
TRACK = ROOT / "problems" / "shape_tracking"


def run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "mbopt", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


def one_line(r: subprocess.CompletedProcess[str], code: int = 2) -> str:
    assert r.returncode == code, (r.returncode, r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    return lines[0]


# ---------------------------------------------------------------- file encodings
@pytest.fixture
def latin1_toml(tmp_path: Path) -> Path:
    p = tmp_path / "latin.toml"
    p.write_bytes("# d\xe9faut\n[beam]\nalpha1 = 0.1\n".encode("latin-1"))
    return p


@pytest.mark.parametrize("cmd", [("track",), ("schedule",), ("follow",)])
def test_non_utf8_scenario_is_exit_2(cmd: tuple[str, ...], latin1_toml: Path) -> None:
    line = one_line(run(*cmd, str(latin1_toml)))
    assert "not UTF-8" in line


def test_non_utf8_experiment_and_binary_data(tmp_path: Path, latin1_toml: Path) -> None:
    assert "not UTF-8" in one_line(run("identify", str(SENSING / "ph76_force.csv"),
                                       "--experiment", str(latin1_toml)))
    assert "binary" in one_line(run("identify", sys.executable))
    u16 = tmp_path / "u16.csv"
    u16.write_text((SENSING / "ph76_force.csv").read_text(), encoding="utf-16")
    assert "UTF-16" in one_line(run("identify", str(u16)))
    line = one_line(run("identify", str(tmp_path)))
    assert "folder" in line or "directory" in line


def test_csv_with_byte_order_mark_is_accepted(tmp_path: Path) -> None:
    from mbopt.identification.data import read_measurements

    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + (SENSING / "ph76_force.csv").read_bytes())
    a = read_measurements(bom)
    b = read_measurements(SENSING / "ph76_force.csv")
    assert a.size == b.size and (a.w == b.w).all()


# ---------------------------------------------------------------- outputs first
def _never_called(*args: object, **kwargs: object) -> None:
    raise AssertionError("the job ran although its input was invalid")


@pytest.mark.parametrize("plot,needle", [("out.xyz", "must end in"), ("out.csv", "must end in"),
                                         ("outfile", "must end in")])
def test_bad_plot_path_refused_before_computing(tmp_path: Path, plot: str, needle: str,
                                                monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """The runner is replaced by one that fails: exit 2 proves the path was refused
    before any computation."""
    from mbopt.cli import main
    from mbopt.jobs.follow import run as follow_run

    monkeypatch.setattr(follow_run, "run_follow", _never_called)
    with pytest.raises(SystemExit) as exc:
        main(["follow", str(LOCO / "a3_20_v0.03.toml"), "--plot", str(tmp_path / plot)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / plot).exists() and not (tmp_path / (plot + ".png")).exists()


def test_output_over_own_input_is_refused(tmp_path: Path) -> None:
    ex = tmp_path / "e.toml"
    ex.write_bytes((SENSING / "force.toml").read_bytes())
    before = ex.read_bytes()
    line = one_line(run("simulate-sensor", "--experiment", str(ex), "--beta1", "1",
                        "--beta2", "1", "--beta-mu", "1", "-o", str(ex)))
    assert "inputs" in line and ex.read_bytes() == before
    r = run("identify", str(SENSING / "ph76_force.csv"), "--plot",
            str(SENSING / "ph76_force.csv"))
    assert r.returncode == 2


# ---------------------------------------------------------------- types and ranges
@pytest.mark.parametrize("table", [
    '[motion]\ns0 = "abc"\n', "[motion]\ns0 = [1.0]\n", "[motion]\ns0 = nan\n",
    "[motion]\ns0 = true\n", '[optimal]\ngrowth = "x"\n', "[simulation]\nsamples = 1000000000\n",
    "[motion]\nspeed = 1e-300\n", "[optimal]\ndt_min = 1e-300\ngrowth = 1.0001\n",
    "[gains]\nLambda = [inf, 1, 1]\n", "[gains]\nL = [1, 2]\n", "[legs]\nalpha3 = 1e300\n",
    "[initial]\noffset = [0.1, true, 0]\n",
])
def test_follow_scenario_types_and_ranges(tmp_path: Path, table: str,
                                          monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """Refused with exit 2 and one line, and before any computation."""
    from mbopt.cli import main
    from mbopt.jobs.follow import run as follow_run

    p = tmp_path / "s.toml"
    p.write_text(table)
    monkeypatch.setattr(follow_run, "run_follow", _never_called)
    with pytest.raises(SystemExit) as exc:
        main(["follow", str(p)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


@pytest.mark.parametrize("table", [
    '[identify]\nunknowns = [["beta1"]]\n', "[identify]\nprofile = 1\n",
    "[identify]\nbounds = { beta1 = [1.0, \"x\"] }\n",
    "[identify]\nbounds = { beta1 = [0, true] }\n",
    "[input]\namplitude = 1e300\n", "[identify]\nmultistart = -1\n",
])
def test_experiment_types_and_ranges(tmp_path: Path, table: str) -> None:
    p = tmp_path / "e.toml"
    p.write_text(table)
    one_line(run("identify", str(SENSING / "ph76_force.csv"), "--experiment", str(p)))


@pytest.mark.parametrize("table", [
    "[profile]\nkind = 'expression'\nexpression = true\n",
    "[profile]\nkind = 'expression'\nexpression = 5\n",
    "[profile]\namplitude = 1e300\n", "[simulation]\nt_end = 1e300\ndt = 1e296\n",
    "[gains]\nalpha3 = -1\n", "[beam]\nmodes = 2.5\n",
])
def test_track_scenario_types_and_ranges(tmp_path: Path, table: str) -> None:
    p = tmp_path / "t.toml"
    p.write_text(table)
    one_line(run("track", str(p), "--json"))


@pytest.mark.parametrize("expr", ["+".join(["x"] * 2500), "-" * 3000 + "x", "9**9**9*x",
                                  "1" * 400 + "*x", "+".join(["x"] * 900)])
def test_expression_bombs(expr: str) -> None:
    line = one_line(run("track", "--profile", "expression", "--expression", expr))
    assert "expression" in line


@pytest.mark.parametrize("extra", [["--t-end", "1e300"], ["--rate", "1e300"],
                                   ["--t-end", "1e9"], ["--seed", "-1"],
                                   ["--noise", "2"], ["--sensors", "0.5,0.5"]])
def test_simulate_sensor_sizes_and_seeds(tmp_path: Path, extra: list[str]) -> None:
    one_line(run("simulate-sensor", "--beta1", "1", "--beta2", "1", "--beta-mu", "1",
                 "-o", str(tmp_path / "d.csv"), *extra))
    assert not (tmp_path / "d.csv").exists()


def test_csv_with_huge_time_is_exit_2(tmp_path: Path) -> None:
    p = tmp_path / "d.csv"
    p.write_text("t,x,w\n1e300,0.5,0.1\n")
    assert "times must be" in one_line(run("identify", str(p)))


@pytest.mark.parametrize("table", ["[schedule]\nalpha3_bounds = [1.0, 1e300]\n",
                                   "[schedule]\nalpha3_bounds = [1.0]\n",
                                   "[schedule]\nalpha4_bounds = [0, true]\n",
                                   "[gains]\nalpha3 = 5.0\n"])
def test_schedule_scenario_ranges(tmp_path: Path, table: str) -> None:
    p = tmp_path / "s.toml"
    p.write_text(table)
    one_line(run("schedule", str(p)))


# ---------------------------------------------------------------- answers
def test_schedule_with_narrow_bounds_never_loses_to_its_baseline() -> None:
    """With alpha3 in [0, 1] the baseline is the grid projected onto the bounds, a
    feasible schedule the solver starts from: the optimum is at least as good (to
    Ipopt's tolerance on the scaled objective, 1e-8 relative)."""
    from dataclasses import replace

    from mbopt.jobs.schedule import load_schedule, solve_schedule

    pb = replace(load_schedule(TRACK / "schedule.toml"), intervals=8,
                 alpha3_bounds=(0.0, 1.0), t_end=6.0)
    r = solve_schedule(pb)
    assert 0.0 <= r.baseline_gains[0] <= 1.0
    assert r.tracking_cost <= r.baseline_tracking_cost * (1 + 1e-8)
    assert r.to_dict()["improvement"] >= -1e-8


def test_json_is_strict_and_versioned() -> None:
    from mbopt import __version__

    r = run("track", str(TRACK / "unstable.toml"), "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout, parse_constant=lambda c: pytest.fail(f"non-JSON {c}"))
    assert d["mbopt_version"] == __version__ and d["status"] == "ok"
    assert d["stable"] is False and d["eps_w"] is None


def test_solver_failure_prints_json_and_exit_3(tmp_path: Path) -> None:
    p = tmp_path / "e.toml"
    p.write_text((SENSING / "force.toml").read_text() + "max_iter = 1\n")
    r = run("identify", str(SENSING / "ph76_force.csv"), "--experiment", str(p), "--json")
    assert r.returncode == 3, (r.stdout, r.stderr)
    d = json.loads(r.stdout)
    assert d["status"] == "failed" and d["command"] == "identify"
    assert d["solver_status"] == "Maximum_Iterations_Exceeded"
    assert len(r.stderr.strip().splitlines()) == 1


def _wait_for(proc: subprocess.Popen[str], needle: str, deadline_s: float = 240) -> None:
    """Read the child's stderr until a line holds ``needle`` (a hang guard, not a timing
    assertion)."""
    assert proc.stderr is not None
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        line = proc.stderr.readline()
        if needle in line:
            return
        if not line and proc.poll() is not None:
            break
    proc.kill()
    pytest.fail(f"the child never logged {needle!r}")


def test_ctrl_c_is_exit_130() -> None:
    """SIGINT while Ipopt solves the head-force OCP gives exit 130, one line, and the
    JSON object of an interrupted run."""
    proc = subprocess.Popen([sys.executable, "-m", "mbopt", "-v", "follow",
                             str(LOCO / "a3_20_v0.03.toml"), "--controller", "optimal",
                             "--json"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    _wait_for(proc, "head-force OCP")
    time.sleep(0.5)  # inside the solve
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, (proc.returncode, out, err)
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "mbopt: error: interrupted"
    assert json.loads(out)["status"] == "interrupted"


# ---------------------------------------------------------------- files
def test_atomic_write_keeps_old_file_on_failure(tmp_path: Path) -> None:
    from mbopt.io.atomic import atomic_open

    p = tmp_path / "data.csv"
    p.write_text("old\n")
    with pytest.raises(RuntimeError), atomic_open(p) as fh:
        fh.write("half")
        raise RuntimeError("disk full")
    assert p.read_text() == "old\n"
    assert [q.name for q in tmp_path.iterdir()] == ["data.csv"]  # no temporary left


def test_concurrent_writers_leave_one_whole_file(tmp_path: Path) -> None:
    out = tmp_path / "d.csv"
    args = ["simulate-sensor", "--beta1", "0.8", "--beta2", "0.19", "--beta-mu", "3.76",
            "--t-end", "2000", "-o", str(out)]
    procs = [subprocess.Popen([sys.executable, "-m", "mbopt", *args, "--seed", str(s)],
                              cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
             for s in (1, 2)]
    for p in procs:
        assert p.wait(timeout=120) == 0
    from mbopt.identification.data import read_measurements

    assert read_measurements(out).t.size == 4000  # one writer's whole file
    assert sorted(q.name for q in tmp_path.iterdir()) == ["d.csv"]


def test_checkpoint_survives_torn_lines_bad_bytes_and_concurrency(tmp_path: Path) -> None:
    from mbopt.errors import ConfigError
    from mbopt.io.checkpoint import Checkpoint

    p = tmp_path / "log.jsonl"
    with Checkpoint(p) as ck:
        ck.record("a", 1)
    with p.open("ab") as fh:
        fh.write(b'{"key": "b", "val')  # killed mid-write
    with Checkpoint(p) as ck:
        assert len(ck) == 1
        ck.record("c", {"v": float("nan")})
    lines = p.read_bytes().splitlines()
    assert [json.loads(x)["key"] for x in lines] == ["a", "c"]  # fragment cut, not glued
    with p.open("ab") as fh:
        fh.write(b'\xff\xfe\n{"key": "n", "value": null}\n')
    with Checkpoint(p) as ck:
        assert dict(ck.items()) == {"a": 1, "c": {"v": None}, "n": None}
        with pytest.raises(ConfigError, match="in use"):
            Checkpoint(p)
    with pytest.raises(ConfigError, match="folder"):
        Checkpoint(tmp_path)


def test_piped_text_is_not_hard_wrapped() -> None:
    r = run("identify", str(SENSING / "ph76_force.csv"))
    assert r.returncode == 0, r.stderr
    verdict = [x for x in r.stdout.splitlines() if x.startswith("verdict")]
    assert len(verdict) == 1 and len(verdict[0]) > 80


@pytest.mark.skipif(os.name != "posix", reason="signals")
def test_study_script_ctrl_c_is_exit_130(tmp_path: Path) -> None:
    proc = subprocess.Popen([sys.executable, "-m", "studies.ch6_tables", str(tmp_path)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # the result log's lock exists once main() runs under the contract (the log itself
    # only after the first row, 51 identifications later): the signal lands inside the
    # first row's computation
    lock = tmp_path / "rows.jsonl.lock"
    end = time.monotonic() + 240
    while not lock.exists() and time.monotonic() < end and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    # the whole study takes minutes, so it cannot have finished (exit 0) before the signal
    assert proc.returncode == 130, err
    assert "Traceback" not in err


def test_gain_from_a_solver_bound_relaxation_is_accepted() -> None:
    """Ipopt returns a gain bounded below by 0 up to its bound relaxation (1e-8) below
    it: model.parameters() takes that as the bound, and still refuses -1e-6."""
    from mbopt import ShapeTrackingModel
    from mbopt.errors import ConfigError

    m = ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=2)
    assert m.parameters(alpha3=-3.35e-09, alpha4=0.0)[0] == 0.0
    with pytest.raises(ConfigError, match="alpha3 must be >= 0"):
        m.parameters(alpha3=-1e-6)


@pytest.mark.parametrize("cmd", ["track", "schedule", "follow", "identify"])
@pytest.mark.parametrize("table", ["[beam]\nalpha1 = 1e-300\n", "[beam]\nalpha2 = 1e300\n"])
def test_meaningless_beam_groups_are_refused_everywhere(tmp_path: Path, cmd: str,
                                                        table: str) -> None:
    """These hung the mode scan for minutes: now exit 2 with the accepted range."""
    p = tmp_path / "x.toml"
    p.write_text(table)
    args = (["identify", str(SENSING / "ph76_force.csv"), "--experiment", str(p)]
            if cmd == "identify" else [cmd, str(p)])
    line = one_line(run(*args, timeout=60))
    assert "must be in" in line
