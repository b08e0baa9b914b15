"""Every command's ``--json`` output, successful or failed, against the JSON Schema
published for it in ``docs/schemas/`` (validated with the reference implementation,
``jsonschema``)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCHEMAS = ROOT / "docs" / "schemas"


def _run(*args: str) -> tuple[int, dict]:
    r = subprocess.run([sys.executable, "-m", "mbopt", *args, "--json"], capture_output=True,
                       text=True, timeout=300, cwd=ROOT)
    return r.returncode, json.loads(r.stdout)


def _check(command: str, doc: dict) -> None:
    schema = json.loads((SCHEMAS / f"{command}.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.validate(doc, schema, cls=jsonschema.Draft202012Validator)


def _small_schedule(tmp_path: Path) -> Path:
    text = (ROOT / "problems/shape_tracking/schedule.toml").read_text()
    p = tmp_path / "sched.toml"
    p.write_text(text.replace("intervals = 40", "intervals = 6")
                 .replace("t_end = 25.132741228718345", "t_end = 6.0"))
    return p


def _small_follow(tmp_path: Path) -> Path:
    text = (ROOT / "problems/locomotion/a3_20_v0.03.toml").read_text()
    p = tmp_path / "follow.toml"
    p.write_text(text.replace("samples = 301", "samples = 21\nt_end = 10.0"))
    return p


def _small_codesign(tmp_path: Path) -> Path:
    text = (ROOT / "problems/design/valley.toml").read_text()
    p = tmp_path / "codesign.toml"
    p.write_text(text.replace("t_end = 50.0", "t_end = 5.0")
                 .replace("intervals = 100", "intervals = 10"))
    return p


def test_every_command_matches_its_schema(tmp_path: Path) -> None:
    runs = {
        "modes": ("modes", "-n", "3"),
        "track": ("track", str(ROOT / "problems/shape_tracking/valley.toml")),
        "identify": ("identify", str(ROOT / "problems/sensing/ph76_force.csv")),
        "simulate-sensor": ("simulate-sensor", "--beta1", "1", "--beta2", "1", "--beta-mu",
                            "1", "--t-end", "5", "-o", str(tmp_path / "d.csv")),
        "schedule": ("schedule", str(_small_schedule(tmp_path))),
        "follow": ("follow", str(_small_follow(tmp_path))),
        "codesign": ("codesign", str(_small_codesign(tmp_path))),
        "mpc": ("mpc", str(ROOT / "problems/mpc/benchmark_n2.toml"), "--steps", "5"),
        "design-experiment": ("design-experiment",),
        "reconstruct": ("reconstruct", str(ROOT / "problems/reconstruct/static.csv"),
                        "--scenario", str(ROOT / "problems/reconstruct/static.toml")),
    }
    for command, args in runs.items():
        code, doc = _run(*args)
        assert code == 0, (command, doc)
        assert doc["command"] == command and doc["status"] == "ok"
        _check(command, doc)


def test_unstable_design_and_solver_failure_match(tmp_path: Path) -> None:
    code, doc = _run("track", str(ROOT / "problems/shape_tracking/unstable.toml"))
    assert code == 0 and doc["stable"] is False
    _check("track", doc)
    bad = tmp_path / "e.toml"
    bad.write_text((ROOT / "problems/sensing/force.toml").read_text() + "max_iter = 1\n")
    code, doc = _run("identify", str(ROOT / "problems/sensing/ph76_force.csv"),
                     "--experiment", str(bad))
    assert code == 3 and doc["status"] == "failed"
    _check("identify", doc)


def test_a_wrong_document_is_rejected() -> None:
    """The schemas can fail: a status outside the vocabulary, or a missing field."""
    doc = {"mbopt_version": "0.1.0", "command": "modes", "status": "solved",
           "solver_status": None, "omega": [1.0], "symmetric": [True], "alpha1": 0.1,
           "alpha2": 1000.0, "alpha3": 0.0}
    with pytest.raises(jsonschema.ValidationError):
        _check("modes", doc)
    doc["status"] = "ok"
    _check("modes", doc)
    del doc["omega"]
    with pytest.raises(jsonschema.ValidationError):
        _check("modes", doc)
