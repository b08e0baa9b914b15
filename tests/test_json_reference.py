"""The JSON output reference (``docs/json-output.md``) is what its generator makes of the
current schemas, every schema property is described, every schema is closed (an
undeclared key is an error), and failure objects validate."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import jsonschema
import pytest

from mbopt.jobs.report import failure

ROOT = Path(__file__).resolve().parents[1]
SCHEMAS = ROOT / "docs" / "schemas"
NAMES = sorted(p.name.removesuffix(".schema.json") for p in SCHEMAS.glob("*.schema.json"))


def _generator() -> ModuleType:
    spec = importlib.util.spec_from_file_location("gen_json_reference",
                                                  ROOT / "docs" / "gen_json_reference.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _schema(name: str) -> dict[str, Any]:
    return json.loads((SCHEMAS / f"{name}.schema.json").read_text(encoding="utf-8"))


#: Where a schema declares keys (``if``/``then``/``else`` only constrain declared ones).
DECLARING = ("items", "oneOf", "anyOf", "additionalProperties")


def _undescribed(node: Any, path: str = "") -> list[str]:
    """Paths of declared properties without a description."""
    out: list[str] = []
    if isinstance(node, dict):
        for key, sub in node.get("properties", {}).items():
            if not isinstance(sub, dict) or not str(sub.get("description", "")).strip():
                out.append(f"{path}{key}")
        for key, sub in node.items():
            if key == "properties":
                for k, v in sub.items():
                    out += _undescribed(v, f"{path}{k}.")
            elif key in DECLARING and isinstance(sub, (dict, list)):
                out += _undescribed(sub, path)
    elif isinstance(node, list):
        for sub in node:
            out += _undescribed(sub, path)
    return out


def test_the_page_is_generated_from_the_current_schemas() -> None:
    gen = _generator()
    page = (ROOT / "docs" / "json-output.md").read_text(encoding="utf-8")
    assert page == gen.render(SCHEMAS), \
        "docs/json-output.md is out of date: run python docs/gen_json_reference.py"
    for name in NAMES:
        assert f"`docs/schemas/{name}.schema.json`" in page


def test_the_page_lists_every_top_level_key() -> None:
    gen = _generator()
    for name in NAMES:
        keys = {k for k, _, _ in gen.rows(_schema(name))}
        assert set(_schema(name)["properties"]) <= keys


@pytest.mark.parametrize("name", NAMES)
def test_every_property_is_described(name: str) -> None:
    assert _undescribed(_schema(name)) == []


@pytest.mark.parametrize("name", NAMES)
def test_every_schema_is_closed_and_failures_validate(name: str) -> None:
    schema = _schema(name)
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema.get("additionalProperties") is False
    command = schema["properties"]["command"]["const"]
    for doc in (failure(command, "solver failed: Maximum_Iterations_Exceeded",
                        solver_status="Maximum_Iterations_Exceeded"),
                failure(command, "interrupted", status="interrupted")):
        jsonschema.validate(doc, schema, cls=jsonschema.Draft202012Validator)
    bad = failure(command, "x")
    bad["undeclared_key"] = 1.0
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema, cls=jsonschema.Draft202012Validator)
    no_error = failure(command, "x")
    del no_error["error"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(no_error, schema, cls=jsonschema.Draft202012Validator)


def test_the_page_is_in_the_navigation() -> None:
    assert "json-output.md" in (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    assert "(json-output.md)" in (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")


def _run(*args: str) -> dict[str, Any]:
    r = subprocess.run([sys.executable, "-m", "mbopt", *args, "--json"], capture_output=True,
                       text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, (args, r.stderr[-2000:])
    doc: dict[str, Any] = json.loads(r.stdout)
    return doc


def test_variants_of_options_and_files_match_the_closed_schemas(tmp_path: Path) -> None:
    """Keys emitted only by some options or files are declared (the schemas are closed)."""
    follow = tmp_path / "follow.toml"
    follow.write_text((ROOT / "problems/locomotion/a3_20_v0.03.toml").read_text()
                      .replace("samples = 301", "samples = 21\nt_end = 10.0"))
    study = tmp_path / "tiny.toml"
    study.write_text("[study]\nproblem = " + json.dumps(str(ROOT / "problems/shape_tracking/"
                                                              "valley.toml"))
                     + '\njob = "track"\nrecord = ["eps_w", "stable"]\n[vary]\n'
                       '"gains.alpha3" = [1.0, 10.0]\n')
    out = tmp_path / "study_out"
    runs = [("modes", "-n", "3", "--all"),
            ("identify", str(ROOT / "problems/sensing/lab_si/lab.csv"), "--experiment",
             str(ROOT / "problems/sensing/lab_si/lab.toml")),
            ("mpc", str(ROOT / "problems/mpc/nmpc_stiffness.toml"), "--steps", "2"),
            ("mpc", str(ROOT / "problems/mpc/output_feedback.toml"), "--steps", "3"),
            ("follow", str(follow), "--controller", "optimal"),
            ("study", "run", str(study), "--out", str(out)),
            ("study", "report", str(out))]
    for args in runs:
        doc = _run(*args)
        schema = _schema(doc["command"])
        jsonschema.validate(doc, schema, cls=jsonschema.Draft202012Validator)
