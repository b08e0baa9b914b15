"""The co-design study script (``python -m studies.codesign``): outputs, optimum, resume."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mbopt.jobs.codesign.grid import grid_costs
from mbopt.jobs.codesign.run import simulated_cost
from studies import codesign

#: Relative tolerance between the co-designed optimum and a design evaluated by
#: simulation: the NLP minimises the collocation transcription of the cost, the
#: reported costs are re-simulated; on the quick settings (t = 10, 20 intervals) the
#: two agree to 4e-8 (valley) and 2.5e-6 (valley_sin) relative (measured:
#: ``nlp_tracking_cost`` against ``tracking_cost``), so 1e-3 as in tests/test_codesign.py.
TRANSCRIPTION_RTOL = 1e-3


@pytest.mark.timeout(200)
def test_quick_study_writes_table_and_figure_beats_grid_and_resumes(tmp_path, monkeypatch):
    r = codesign.main([str(tmp_path), "--quick"])
    table = tmp_path / "codesign_table.md"
    fig = tmp_path / "codesign_pareto.png"
    assert r["table"] == table and r["figure"] == fig
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and fig.stat().st_size > 10_000
    text = table.read_text(encoding="utf-8")
    assert "co-designed" in text and "(4.91)" in text  # thesis Table 4.2, (1, 0)
    assert set(r["results"]) == {"valley", "valley_sin"}
    for name, res in r["results"].items():
        pb = codesign.load(name, quick=True)
        cd = res["codesign"]
        assert cd["solver_status"] == "Solve_Succeeded"
        assert len(cd["pareto"]) == codesign.QUICK["pareto"]
        # the NLP's cost and the re-simulated one agree (the tolerance's origin)
        assert cd["nlp_tracking_cost"] == pytest.approx(cd["tracking_cost"],
                                                        rel=TRANSCRIPTION_RTOL)
        # the logged cost is the simulated one: recomputed independently here
        a3, a4 = cd["design"]["alpha3"], cd["design"]["alpha4"]
        again = simulated_cost(pb, a3, a4) + pb.stiffness(a3, a4)
        assert cd["cost"] == pytest.approx(again, rel=1e-12)  # same deterministic code
        assert len(res["grid"]) == 9
        feasible = [g for g in res["grid"] if g["feasible"]]
        assert len(feasible) == 8  # (1, 0) misses the margin 0.5 (abscissa -0.195)
        for g in feasible:
            total = g["tracking_cost"] + pb.weight_stiffness * g["stiffness"]
            assert cd["cost"] <= total * (1 + TRANSCRIPTION_RTOL), g["design"]
        # errors at t = 50 as in studies/ch4_tables.py: (10, 0) of Table 4.2
        e10 = next(e for e in res["errors"]["grid"] if e["design"] == {"alpha3": 10.0,
                                                                        "alpha4": 0.0})
        if name == "valley":
            assert e10["eps_w"] == pytest.approx(1.85e-3, abs=0.005e-3)  # thesis digits
            # omega* (the damping alpha_w / omega*) hardly matters once the transient
            # has decayed at t = 50: measured 1.3e-5 relative; bound 1e-3
            assert res["errors"]["omega1_max_rel"] < 1e-3
        assert np.isfinite(res["errors"]["codesign"]["eps_w"])

    # a brute-force 9 x 9 grid over the same box (second method) finds nothing cheaper
    pb = codesign.load("valley", quick=True)
    J = grid_costs(pb, np.linspace(*pb.alpha3_bounds, 9), np.linspace(*pb.alpha4_bounds, 9))
    assert r["results"]["valley"]["codesign"]["cost"] <= J.min() * (1 + TRANSCRIPTION_RTOL)

    # second run: everything comes from the log, nothing is solved or simulated again
    log_lines = (tmp_path / "codesign.jsonl").read_text(encoding="utf-8").splitlines()
    assert len(log_lines) == 6 and all(json.loads(s)["key"] for s in log_lines)

    def boom(*args, **kwargs):
        raise AssertionError("the resumed run computed a finished piece again")

    for fn in ("solve_codesign", "grid_designs", "errors_at"):
        monkeypatch.setattr(codesign, fn, boom)
    r2 = codesign.main([str(tmp_path), "--quick"])
    assert r2["computed"] == []
    assert (tmp_path / "codesign.jsonl").read_text(encoding="utf-8").splitlines() == log_lines
    assert table.read_text(encoding="utf-8") == text
