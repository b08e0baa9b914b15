"""``mbopt follow --controller mpc``: JSON against the schema, the push scenario beaten by the
MPC, and bad [mpc] keys as input errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "mbopt", "follow", *args], capture_output=True,
                          text=True, timeout=280, cwd=ROOT)


@pytest.mark.timeout(300)
def test_follow_mpc_json_and_bad_keys(tmp_path):
    r = _run("problems/locomotion/mpc_push.toml", "--controller", "mpc", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    schema = json.loads((ROOT / "docs/schemas/follow.schema.json").read_text())
    jsonschema.validate(d, schema, cls=jsonschema.Draft202012Validator)
    assert d["controller"] == "mpc" and d["failed_steps"] == 0
    # measured 0.0232 against the law's 0.0279 under the same push (docs/mpc-model-b.md):
    # the MPC must beat the passivity law on head error at lower effort
    assert d["head_error_cost"] < 0.95 * d["passivity"]["integrated_head_error"]
    assert d["effort"] < d["passivity"]["effort"]
    bad = tmp_path / "bad.toml"
    bad.write_text((ROOT / "problems/locomotion/mpc_push.toml").read_text()
                   .replace("horizon = 2.0", "horizon = -1.0"))
    r = _run(str(bad), "--controller", "mpc")
    assert r.returncode == 2 and "mpc.horizon" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.timeout(60)
@pytest.mark.parametrize("controller", ["mpc", "passivity"])
def test_a_transcription_the_controller_would_ignore_is_refused(controller):
    r = _run("problems/locomotion/mpc_push.toml", "--controller", controller,
             "--transcription", "multiple-shooting")
    assert r.returncode == 2, r.stderr
    assert "--transcription applies to --controller optimal only" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
