"""The reconstruction study runs, writes its outputs, and resumes without recomputing."""

from __future__ import annotations

import json

import pytest

from studies import reconstruction


@pytest.mark.timeout(300)
def test_quick_study_and_resume(tmp_path, monkeypatch):
    out = tmp_path / "rec"
    summary = reconstruction.main([str(out), "--quick", "--profiles", "2"])
    assert {s["sensors"] for s in summary} == {2, 8}
    for name in ("summary.md", "summary.json", "reconstruction.png", "points.jsonl"):
        assert (out / name).stat().st_size > 0
    by = {(s["alpha3"], s["sensors"]): s["error_median"] for s in summary}
    # eight sensors carry 16 readings against 12 unknowns, two sensors only 4: the
    # error must drop by far more than the noise-level spread (measured ~20x)
    assert by[(100.0, 8)] < 0.2 * by[(100.0, 2)]

    def boom(*a, **k):
        raise AssertionError("a finished point was recomputed")

    monkeypatch.setattr(reconstruction, "_point", boom)
    again = reconstruction.main([str(out), "--quick", "--profiles", "2"])
    assert json.dumps(again) == json.dumps(summary)
