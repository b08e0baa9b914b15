"""Bad input to ``mbopt study run`` / ``mbopt study report`` is one line on stderr and
exit 2, before anything runs; Ctrl-C on a pool leaves no worker behind; progress lines
reach a log; the report prints numbers that tell the rows apart and draws booleans as
categories."""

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

from mbopt.errors import ConfigError
from mbopt.jobs.study import load_study, run_study
from mbopt.jobs.study.scenario import study_from_dict

ROOT = Path(__file__).resolve().parents[1]
VALLEY = str(ROOT / "problems/shape_tracking/valley.toml")
FORCE = str(ROOT / "problems/sensing/force.toml")

pytestmark = pytest.mark.timeout(120)


def _cli(*args: str, timeout: float = 90, env: dict | None = None
         ) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mbopt", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT), **(env or {})})


def _track(tmp_path: Path, body: str, *, record: str = '["eps_w", "stable"]',
           name: str = "s") -> Path:
    p = tmp_path / f"{name}.toml"
    p.write_text(f'[study]\nproblem = {json.dumps(VALLEY)}\njob = "track"\n'
                 f"record = {record}\n{body}\n")
    return p


def _identify(tmp_path: Path, simulate: str, extra: str = "") -> Path:
    p = tmp_path / "rep.toml"
    p.write_text(f'[study]\nproblem = {json.dumps(FORCE)}\njob = "identify"\n'
                 'record = ["estimates"]\noptions = { multistart = 0 }\n'
                 f"[replicates]\nn = 2\n[simulate]\n{simulate}\n{extra}\n")
    return p


def _exit_2(r: subprocess.CompletedProcess, *words: str) -> None:
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith("mbopt: error: ") and r.stderr.count("\n") == 1, r.stderr
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr
    for w in words:
        assert w in r.stderr, r.stderr


@pytest.mark.parametrize("body, key", [
    ('[vary]\n"gains.alpha3" = [nan]', "gains.alpha3"),
    ('[vary]\n"gains.alpha3" = [1.0, inf]', "gains.alpha3"),
    ('[[case]]\n"gains.alpha3" = -inf', "gains.alpha3"),
    ('[sample]\nranges = { "gains.alpha3" = [1.0, inf] }', "gains.alpha3"),
])
def test_non_finite_numbers_are_refused_naming_the_key(tmp_path: Path, body: str,
                                                      key: str) -> None:
    with pytest.raises(ConfigError, match=rf"{re.escape(key)}.*finite"):
        load_study(_track(tmp_path, body))


def test_non_finite_numbers_are_exit_2_on_the_command_line(tmp_path: Path) -> None:
    path = _track(tmp_path, '[vary]\n"gains.alpha3" = [nan]')
    _exit_2(_cli("study", "run", str(path), "--out", str(tmp_path / "o")),
            "gains.alpha3", "finite", "nan")
    assert not (tmp_path / "o").exists()


def test_non_finite_in_simulate_and_options_are_refused(tmp_path: Path) -> None:
    base = "beta1 = 0.8\nbeta2 = 0.19\nbeta_mu = 3.76"
    with pytest.raises(ConfigError, match="noise"):
        load_study(_identify(tmp_path, base + "\nnoise = nan"))
    with pytest.raises(ConfigError, match=r"simulate\.beta1"):
        load_study(_identify(tmp_path, base, '[vary]\n"simulate.beta1" = [inf]'))


@pytest.mark.parametrize("simulate, words", [
    ("beta1 = 0.8\nbeta2 = 0.19", ("beta_mu",)),
    ("beta1 = 0.8\nbeta2 = 0.19\nbeta_mu = 3.76\nwith_psi = \"no\"", ("with_psi", "'no'")),
    ("beta1 = 0.8\nbeta2 = 0.19\nbeta_mu = 3.76\nwith_psi = 1", ("with_psi",)),
    ("beta1 = \"0.8\"\nbeta2 = 0.19\nbeta_mu = 3.76", ("beta1",)),
    ("beta1 = -1.0\nbeta2 = 0.19\nbeta_mu = 3.76", ("beta1",)),
    ("beta1 = 0.8\nbeta2 = 0.19\nbeta_mu = 3.76\nsensors = \"x\"", ("sensors",)),
    ("beta1 = 0.8\nbeta2 = 0.19\nbeta_mu = 3.76\nnoise = 2.0", ("noise",)),
    ("beta1 = 0.8\nbeta2 = 0.19\nbeta_mu = 3.76\nseed = 3", ("seed",)),
])
def test_simulate_is_validated_before_running(tmp_path: Path, simulate: str,
                                             words: tuple[str, ...]) -> None:
    with pytest.raises(ConfigError) as info:
        load_study(_identify(tmp_path, simulate))
    assert all(w in str(info.value) for w in words), info.value


def test_a_bad_simulate_is_exit_2_on_the_command_line(tmp_path: Path) -> None:
    for simulate, word in (("beta1 = 0.8\nbeta2 = 0.19", "beta_mu"),
                           ("beta1 = 0.8\nbeta2 = 0.19\nbeta_mu = 3.76\nwith_psi = \"no\"",
                            "with_psi")):
        _exit_2(_cli("study", "run", str(_identify(tmp_path, simulate)), "--out",
                     str(tmp_path / "o")), word)


def test_varied_simulate_keys_take_their_own_types(tmp_path: Path) -> None:
    base = "beta1 = 0.8\nbeta2 = 0.19\nbeta_mu = 3.76"
    with pytest.raises(ConfigError, match="with_psi must be true or false"):
        load_study(_identify(tmp_path, base, '[vary]\n"simulate.with_psi" = ["no"]'))
    st = load_study(_identify(tmp_path, base, '[vary]\n"simulate.with_psi" = [true, false]'))
    assert [p.overrides["simulate.with_psi"] for p in st.points[::2]] == [True, False]


def test_restart_is_a_strict_boolean(tmp_path: Path) -> None:
    st = study_from_dict({"study": {"problem": VALLEY, "job": "track", "record": ["eps_w"]},
                          "vary": {"gains.alpha3": [1.0]}})
    with pytest.raises(ConfigError, match="restart must be true or false"):
        run_study(st, tmp_path / "o", restart="no")  # type: ignore[arg-type]


def test_runner_options_are_strict_booleans(tmp_path: Path) -> None:
    p = tmp_path / "o.toml"
    p.write_text(f'[study]\nproblem = {json.dumps(FORCE)}\njob = "identify"\n'
                 'record = ["estimates"]\noptions = { profile = "no" }\n'
                 "[replicates]\nn = 1\n[simulate]\nbeta1 = 0.8\nbeta2 = 0.19\n"
                 "beta_mu = 3.76\n")
    with pytest.raises(ConfigError, match="true or false"):
        load_study(p)


@pytest.mark.parametrize("record, words", [
    ('["eps_wx"]', ("'eps_wx'", "eps_w", "stable")),
    ('["eps_w", "gains.alpha9"]', ("gains.alpha9", "alpha3")),
    ('["eps_w.x"]', ("eps_w.x", "not a table")),
    ('["status"]', ("'status'",)),
])
def test_unknown_record_fields_are_refused_listing_the_jobs_fields(
        tmp_path: Path, record: str, words: tuple[str, ...]) -> None:
    path = _track(tmp_path, '[vary]\n"gains.alpha3" = [1.0]', record=record)
    with pytest.raises(ConfigError) as info:
        load_study(path)
    assert all(w in str(info.value) for w in words), info.value


def test_an_unknown_record_field_is_exit_2_before_running(tmp_path: Path) -> None:
    path = _track(tmp_path, '[vary]\n"gains.alpha3" = [1.0]', record='["eps_wx"]')
    _exit_2(_cli("study", "run", str(path), "--out", str(tmp_path / "o")),
            "'eps_wx'", "it produces", "eps_w", "stable")
    assert not (tmp_path / "o").exists()


def test_record_fields_of_every_study_job_come_from_its_schema() -> None:
    from mbopt.jobs.registry import STUDY_JOBS
    from mbopt.jobs.study._checks import check_record, result_fields

    for job in STUDY_JOBS:
        fields = result_fields(job)
        assert fields and "status" not in fields and "mbopt_version" not in fields
        assert "error" not in fields
        check_record(job, fields)  # every field the schema names is accepted
    check_record("identify", ["estimates.beta1", "ci95.beta_mu"])  # open tables
    check_record("track", ["gains.alpha3"])
    for shipped in sorted((ROOT / "studies").glob("*.toml")):
        load_study(shipped)  # the shipped studies record known fields


def _run_ok(tmp_path: Path) -> tuple[Path, Path]:
    path = _track(tmp_path, '[vary]\n"gains.alpha3" = [1.0, 10.0]')
    out = tmp_path / "o"
    run_study(load_study(path), out)
    return path, out


@pytest.mark.parametrize("edit, words", [
    (lambda d: [1, 2], ("JSON list",)),
    (lambda d: {**d, "columns": 5}, ("columns",)),
    (lambda d: {**d, "definition_hash": 3}, ("definition_hash",)),
    (lambda d: {**d, "definition": {**d["definition"], "vary": ["x"]}}, ("definition.vary",)),
    (lambda d: {**d, "definition": {**d["definition"], "record": "eps_w"}},
     ("definition.record",)),
    (lambda d: {**d, "definition": {**d["definition"], "sample": {"ranges": 3}}},
     ("definition.sample",)),
    (lambda d: {**d, "definition": {**d["definition"], "replicates": {"n": "2"}}},
     ("definition.replicates",)),
    (lambda d: {**d, "definition": {**d["definition"], "cases": [1]}},
     ("definition.cases",)),
    (lambda d: {**d, "definition": []}, ("definition must be an object",)),
    (lambda d: {**d, "report": {"pareto": "a"}}, ("report",)),
    (lambda d: "x", ("JSON str",)),
])
def test_a_foreign_study_json_is_refused_by_resume_and_report(tmp_path: Path, edit,
                                                              words) -> None:
    from mbopt.jobs.study.report import write_report

    path, out = _run_ok(tmp_path)
    manifest = out / "study.json"
    manifest.write_text(json.dumps(edit(json.loads(manifest.read_text()))))
    pattern = "not a study's manifest.*" + ".*".join(re.escape(w) for w in words)
    with pytest.raises(ConfigError, match=pattern):
        run_study(load_study(path), out)
    with pytest.raises(ConfigError, match=pattern):
        write_report(out)
    again = run_study(load_study(path), out, restart=True)  # discards and rewrites
    assert again.ran == 2 and write_report(out).rows == 2


def test_a_foreign_study_json_is_exit_2_on_the_command_line(tmp_path: Path) -> None:
    path, out = _run_ok(tmp_path)
    (out / "study.json").write_text("[1, 2]")
    for args in (("run", str(path), "--out", str(out)), ("report", str(out))):
        _exit_2(_cli("study", *args), "study.json", "not a study's manifest", "JSON list")


def _children(pid: int) -> set[int]:
    out: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out |= {int(c) for c in (task / "children").read_text().split()}
        except OSError:
            continue
    for c in list(out):
        out |= _children(c)
    return out


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs /proc")
def test_ctrl_c_on_a_pool_leaves_no_worker_running(tmp_path: Path) -> None:
    path = _track(tmp_path, '[vary]\n"gains.alpha3" = '
                  + json.dumps([1.0 + i for i in range(60)]))
    out = tmp_path / "o"
    proc = subprocess.Popen([sys.executable, "-m", "mbopt", "study", "run", str(path),
                             "--workers", "2", "--out", str(out)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(ROOT),
                                 "MBOPT_PROGRESS": "off"})
    results = out / "results.csv"
    seen: set[int] = set()
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and proc.poll() is None:
        seen |= _children(proc.pid)
        if results.exists() and results.read_bytes().count(b"\n") >= 2:
            break
        time.sleep(0.01)
    seen |= _children(proc.pid)
    assert proc.poll() is None, "the study ended before the interrupt"
    assert len(seen) >= 2, seen  # the pool's workers
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert stderr.strip().splitlines()[-1] == "mbopt: error: interrupted"
    time.sleep(5.0)
    assert not [p for p in seen if _alive(p)], "worker processes outlived the run"


def test_progress_lines_reach_a_log(tmp_path: Path, monkeypatch) -> None:
    from mbopt import _progress

    monkeypatch.setattr(_progress, "LINE_FIRST_S", 0.0)
    monkeypatch.setattr(_progress, "LINE_EVERY_S", 0.0)
    monkeypatch.setenv(_progress.PROGRESS_ENV, "lines")
    st = study_from_dict({"study": {"problem": VALLEY, "job": "track",
                                    "record": ["eps_w"]},
                          "vary": {"gains.alpha3": [1.0, 10.0]}})
    lines: list[str] = []
    monkeypatch.setattr(sys, "stderr", type("E", (), {
        "write": lambda self, s: lines.append(s), "flush": lambda self: None})())
    with _progress.progress("study s", total=float(len(st.points))) as update:
        run_study(st, tmp_path / "o", progress=update)
    text = "".join(lines)
    assert "study s: 2/2, 2 ok, 0 failed" in text, text
    assert "study s: 1/2, 1 ok, 0 failed" in text and "left" in text, text


def test_a_plain_callback_still_gets_the_count(tmp_path: Path) -> None:
    st = study_from_dict({"study": {"problem": VALLEY, "job": "track", "record": ["eps_w"]},
                          "vary": {"gains.alpha3": [1.0, 10.0]}})
    seen: list[float] = []
    run_study(st, tmp_path / "o", progress=seen.append)
    assert seen == [0.0, 1.0, 2.0]


def test_digits_tell_the_rows_apart() -> None:
    from mbopt.jobs.study._sections import column_digits, fmt, table

    vals = [0.00977301, 0.00977312, 0.00977345]
    assert column_digits(vals) == 5  # 0.0097730, 0.0097731, 0.0097734
    assert len({fmt(v, column_digits(vals)) for v in vals}) == 3
    assert column_digits([1.0, 2.5]) == 4 and column_digits([1 / 3, 1 / 3]) == 4
    assert column_digits([1.0, 1.0 + 1e-15]) == 12  # at most 12
    md = "\n".join(table(["a", "b"], [[v, 1.0] for v in vals]))
    assert "| 0.009773 |" in md and "| 0.0097731 |" in md and "| 0.0097734 |" in md
    assert "| 1 |" in md


def test_report_of_close_values_and_a_boolean_grid(tmp_path: Path) -> None:
    from mbopt.jobs.study.report import write_report
    from mbopt.jobs.study.run import META_COLUMNS
    from mbopt.jobs.study.table import ResultsTable

    cols = ("point", "g.a", "g.b", "cost", "effort_cost", "stable", *META_COLUMNS)
    definition = {"job": "codesign", "record": ["cost", "effort_cost", "stable"],
                  "vary": {"g.a": [1.0, 2.0, 3.0], "g.b": [0.0, 1.0]}}
    with ResultsTable(tmp_path / "w", cols, "h",
                      meta={"name": "w", "job": "codesign", "definition": definition,
                            "report": {"pareto": [["cost", "effort_cost"]]}}) as t:
        k = 0
        for a in (1.0, 2.0, 3.0):
            for b in (0.0, 1.0):
                t.append({"point": f"p{k}", "g.a": a, "g.b": b,
                          "cost": 0.0097730 + 1e-7 * k, "effort_cost": 1.0 - 0.01 * k,
                          "stable": bool(k % 2), "status": "ok", "wall_s": 0.1})
                k += 1
    rep = write_report(tmp_path / "w")
    md = rep.path.read_text()
    front = md.split("## Pareto fronts")[1]
    shown = {line.split("|")[-3].strip() for line in front.splitlines()
             if line.startswith("| ") and "cost" not in line}
    assert len(shown) == 6, front  # six distinct costs, six distinct cells
    assert "true" in md.split("### stable")[1].split("###")[0]
    names = {f.name for f in rep.figures}
    assert "report_categories_stable.png" in names
    assert "report_heatmap_stable.png" not in names and "report_heatmap_cost.png" in names
