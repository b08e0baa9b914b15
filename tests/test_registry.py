"""The jobs registry: every job reachable the same ways (the command's ``--json``, a
one-point study, ``mbopt.run(mbopt.load(...))``) with the same results, overrides given
by ``--set``, ``overrides=`` and a study's ``[vary]`` alike, and bad keys refused."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

import mbopt
from mbopt.cli import cli
from mbopt.errors import ConfigError
from mbopt.jobs.overrides import apply_overrides, parse_set
from mbopt.jobs.registry import JOBS, STUDY_JOBS, infer_job

ROOT = Path(__file__).resolve().parents[1]
ENVELOPE = ("mbopt_version", "command", "status", "solver_status")

#: The cheapest shipped problem of each study job, shrunk by overrides.
CASES: dict[str, tuple[str, dict[str, Any], dict[str, Any]]] = {
    "track": ("problems/shape_tracking/valley.toml",
              {"gains.alpha3": 10.0, "simulation.t_end": 5.0}, {}),
    "schedule": ("problems/shape_tracking/schedule.toml",
                 {"schedule.intervals": 4, "schedule.t_end": 4.0}, {}),
    "codesign": ("problems/design/valley.toml",
                 {"codesign.intervals": 6, "codesign.t_end": 4.0}, {}),
    "follow": ("problems/locomotion/a3_20_v0.03.toml",
               {"simulation.samples": 11, "simulation.t_end": 4.0}, {}),
    "mpc": ("problems/mpc/benchmark_n2.toml", {"mpc.steps": 4, "mpc.horizon": 5}, {}),
    "identify": ("problems/sensing/force.toml", {"identify.level": 0.9},
                 {"method": "least-squares", "profile": False, "multistart": 0}),
}
DATA = {"identify": "problems/sensing/ph76_force.csv"}
#: The command-line flags of those runner options.
FLAGS = {"identify": ["--method", "least-squares", "--no-profile", "--multistart", "0"]}
#: What a one-point study records of each job.
RECORD = {"track": ["eps_w", "eps_psi", "stable"], "schedule": ["tracking_cost"],
          "codesign": ["cost", "design"], "follow": ["max_head_error", "effort"],
          "mpc": ["closed_loop_cost"], "identify": ["estimates", "residual_rms"]}


def _timeless(obj: Any) -> Any:
    """A result without its timings (they differ from run to run)."""
    if isinstance(obj, dict):
        return {k: _timeless(v) for k, v in obj.items()
                if not (k.endswith("_s") or "time" in k)}
    if isinstance(obj, list):
        return [_timeless(v) for v in obj]
    return obj


def _api(job: str, overrides: dict[str, Any]) -> dict[str, Any]:
    path, _, options = CASES[job]
    extra = {"data": str(ROOT / DATA[job])} if job in DATA else {}
    sc = mbopt.load(ROOT / path, overrides)
    res = mbopt.run(sc, **options, **extra)
    d = json.loads(json.dumps(res.to_dict(), default=lambda x: x.tolist()))
    return _timeless({k: v for k, v in d.items() if k not in ENVELOPE})


def _cli(job: str, overrides: dict[str, Any]) -> dict[str, Any]:
    path, _, _ = CASES[job]
    sets = [a for k, v in overrides.items() for a in ("--set", f"{k}={json.dumps(v)}")]
    if job in DATA:
        args = [job, str(ROOT / DATA[job]), "--experiment", str(ROOT / path)]
    else:
        args = [job, str(ROOT / path)]
    r = CliRunner().invoke(cli, [*args, *FLAGS.get(job, []), *sets, "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout.strip().splitlines()[-1])
    assert d["status"] == "ok" and d["command"] == job
    return _timeless({k: v for k, v in d.items() if k not in ENVELOPE})


def _strict(d: dict[str, Any]) -> dict[str, Any]:
    from mbopt.jobs.report import to_json

    out: dict[str, Any] = json.loads(to_json(d))
    return out


def _study(job: str, overrides: dict[str, Any], tmp_path: Path) -> dict[str, Any]:
    path, _, options = CASES[job]
    lines = ["[study]", f'name = "one_{job}"', f"problem = {json.dumps(str(ROOT / path))}",
             f'job = "{job}"', f"record = {json.dumps(RECORD[job])}"]
    if job in DATA:
        lines.append(f"data = {json.dumps(str(ROOT / DATA[job]))}")
    if options:
        lines.append("options = { " + ", ".join(f"{k} = {json.dumps(v)}"
                                               for k, v in options.items()) + " }")
    lines.append("[vary]")
    lines += [f'"{k}" = [{json.dumps(v)}]' for k, v in overrides.items()]
    f = tmp_path / f"one_{job}.toml"
    f.write_text("\n".join(lines) + "\n")
    st = mbopt.load(f)
    assert type(st).__name__ == "Study" and len(st.points) == 1
    out = mbopt.run(st, out=tmp_path / "out")
    (row,) = out.rows
    assert row["status"] == "ok", row["error"]
    return row


def _same(a: Any, b: Any) -> None:
    if isinstance(a, float) or isinstance(b, float):
        assert (a is None and b is None) or math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-15)
    elif isinstance(a, dict):
        assert set(a) == set(b)
        for k in a:
            _same(a[k], b[k])
    elif isinstance(a, list):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _same(x, y)
    else:
        assert a == b


@pytest.mark.timeout(300)
@pytest.mark.parametrize("job", list(CASES))
def test_every_study_job_is_reachable_three_ways(job: str, tmp_path: Path) -> None:
    """--set on the command line, overrides= in Python and a study's [vary]: one result."""
    overrides = CASES[job][1]
    api = _strict(_api(job, overrides))
    _same(_cli(job, overrides), api)
    row = _study(job, overrides, tmp_path)
    for name in RECORD[job]:
        _same(_strict({"v": row[name]})["v"], api[name])


@pytest.mark.timeout(120)
def test_overrides_change_the_result_and_equal_an_edited_file(tmp_path: Path) -> None:
    src = (ROOT / "problems/shape_tracking/valley.toml").read_text()
    assert "alpha3 = 10.0" in src
    edited = tmp_path / "valley.toml"
    edited.write_text(src.replace("alpha3 = 10.0", "alpha3 = 40.0"))
    a = mbopt.run(mbopt.load(edited)).to_dict()
    b = mbopt.run(mbopt.track.load(ROOT / "problems/shape_tracking/valley.toml",
                                   {"gains.alpha3": 40.0})).to_dict()
    c = mbopt.run(mbopt.load(ROOT / "problems/shape_tracking/valley.toml")).to_dict()
    assert _timeless(a) == _timeless(b) != _timeless(c)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("job, args", [
    ("modes", []), ("reconstruct", ["problems/reconstruct/static.csv", "--scenario",
                                    "problems/reconstruct/static.toml"]),
    ("simulate-sensor", ["--beta1", "1", "--beta2", "1", "--beta-mu", "1", "--t-end", "5"]),
])
def test_the_other_jobs_match_their_command(job: str, args: list[str],
                                            tmp_path: Path) -> None:
    args = [str(ROOT / a) if a.startswith("problems/") else a for a in args]
    if job == "simulate-sensor":
        args += ["-o", str(tmp_path / "d.csv")]
    r = CliRunner().invoke(cli, [job, *args, "--json"])
    assert r.exit_code == 0, r.output
    d = _timeless({k: v for k, v in json.loads(r.stdout).items() if k not in ENVELOPE})
    if job == "modes":
        res = mbopt.run(mbopt.modes.from_dict({}))
    elif job == "reconstruct":
        res = mbopt.run(mbopt.load(ROOT / "problems/reconstruct/static.toml"),
                        data=ROOT / "problems/reconstruct/static.csv")
    else:
        from mbopt.jobs.simulate_sensor.scenario import SensorSimulation

        res = mbopt.run(SensorSimulation(beta1=1.0, beta2=1.0, beta_mu=1.0, t_end=5.0),
                        output=tmp_path / "e.csv")
    api = _strict(_timeless(res.to_dict()))
    if job == "simulate-sensor":  # the file written is the one difference
        d.pop("path")
        api.pop("path")
    _same(d, {k: v for k, v in api.items() if k not in ENVELOPE})


def test_the_table_covers_every_command() -> None:
    assert set(JOBS) == set(cli.commands)
    assert set(STUDY_JOBS) == set(CASES)
    for j in JOBS.values():
        assert j.json_schema.is_file(), j.name
        assert isinstance(j.scenario_type, type) and isinstance(j.result_type, type)


@pytest.mark.parametrize("path, job", [
    ("problems/shape_tracking/valley.toml", "track"),
    ("problems/shape_tracking/schedule.toml", "schedule"),
    ("problems/design/valley.toml", "codesign"),
    ("problems/design/locomotion.toml", "codesign"),
    ("problems/locomotion/a3_20_v0.03.toml", "follow"),
    ("problems/mpc/nmpc_stiffness.toml", "mpc"),
    ("problems/sensing/force.toml", "identify"),
    ("problems/reconstruct/static.toml", "reconstruct"),
    ("studies/ch4_grid.toml", "study"),
])
def test_the_job_is_inferred_from_the_tables(path: str, job: str) -> None:
    from mbopt.io.toml import read_toml

    assert infer_job(read_toml(ROOT / path, "scenario")) == job


def test_short_names_and_the_mpc_package() -> None:
    from mbopt import codesign, follow, identify, modes, mpc, reconstruct, schedule, study, track

    assert [j.name for j in (codesign, follow, identify, modes, schedule, study, track)] == \
        ["codesign", "follow", "identify", "modes", "schedule", "study", "track"]
    for pkg in (mpc, reconstruct):  # library packages that expose their job too
        assert pkg.__name__ in ("mbopt.mpc", "mbopt.reconstruct")
        assert callable(pkg.load) and callable(pkg.from_dict)
    assert callable(reconstruct.run) and mpc.job is JOBS["mpc"]
    assert type(reconstruct.load(ROOT / "problems/reconstruct/static.toml",
                                 {"reconstruct.terms": 6})).__name__ == "ReconstructScenario"
    sc = mpc.load(ROOT / "problems/mpc/benchmark_n2.toml", {"mpc.steps": 3})
    assert sc.mpc.steps == 3 and type(sc) is JOBS["mpc"].scenario_type


def test_import_mbopt_stays_cheap() -> None:
    code = ("import sys, mbopt; mbopt.load; mbopt.run; "
            "print(any(m.startswith(('casadi', 'numpy', 'mbopt.jobs')) for m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       cwd=ROOT, timeout=60)
    assert r.stdout.strip() == "False", r.stderr


def test_bad_keys_are_config_errors(tmp_path: Path) -> None:
    path = ROOT / "problems/shape_tracking/valley.toml"
    with pytest.raises(ConfigError, match=r"'gains\.alpha33'.*'gains\.alpha3'"):
        mbopt.load(path, {"gains.alpha33": 1.0})
    with pytest.raises(ConfigError, match=r"table\.key"):
        mbopt.load(path, {"alpha3": 1.0})
    with pytest.raises(ConfigError, match=r"gains\.alpha3"):
        mbopt.load(path, {"gains.alpha3": "stiff"})  # a bad value: the schema names it
    with pytest.raises(ConfigError, match="TOML value"):
        parse_set(["gains.alpha3=stiff"])
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        parse_set(["gains.alpha3"])
    with pytest.raises(ConfigError, match="unknown job"):
        mbopt.load(path, job="walk")
    with pytest.raises(ConfigError, match="no job runs"):
        mbopt.run(object())
    doc = {"gains": {"alpha3": 1.0}}
    assert apply_overrides(doc, {"gains.alpha3": 2.0}) == {"gains": {"alpha3": 2.0}}
    assert doc == {"gains": {"alpha3": 1.0}}  # the caller's document is untouched


@pytest.mark.timeout(60)
def test_an_unknown_set_key_exits_2_with_one_line() -> None:
    r = subprocess.run([sys.executable, "-m", "mbopt", "schedule",
                        str(ROOT / "problems/shape_tracking/schedule.toml"),
                        "--set", "schedule.intervalz=4", "--json"],
                       capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "'schedule.intervalz'" in lines[0] and \
        "'schedule.intervals'" in lines[0]
