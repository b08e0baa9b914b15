"""The optimal following on a transient window plus the steady tail (the head held on
the path, the OCP again at the turnpike's kinks) against the OCP on the whole horizon,
and the memory refusal of ``mbopt follow --controller optimal``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mbopt.control.optimal import HeadForceOCP
from mbopt.control.steady_follow import steady_tail, turnpike_function
from mbopt.errors import ConfigError
from mbopt.io.toml import read_toml
from mbopt.jobs.follow.memory import check_memory, estimate_gb, mesh_intervals
from mbopt.jobs.follow.scenario import scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "problems/locomotion/a3_20_v0.03.toml"


def _scenario(**optimal: float):
    # 100 time units from s = 8.5: the head passes the curvature jump of eq 5.80 at
    # s = 10 (t = 50), so the tail has a kink for the OCP to solve again
    data = read_toml(SCENARIO, "scenario")
    data["motion"]["s0"] = 8.5
    data["path"]["s_end"] = 11.5
    data["simulation"]["samples"] = 101
    data["optimal"].update(optimal)
    return scenario_from_dict(data)


def _solve(window: float):
    sc = _scenario()
    opt = {k: v for k, v in sc.optimal.items()
           if k not in ("transcription", "substeps", "degree", "max_iter")}
    opt["window"] = window
    return HeadForceOCP(follow=sc.controller, t_end=sc.t_end, **opt).solve(
        sc.xi0, samples=sc.samples)


@pytest.fixture(scope="module")
def both():
    return _solve(0.0), _solve(24.0)


def test_the_tail_has_a_kink_on_the_turnpike():
    sc = _scenario()
    fl = sc.controller
    mesh = HeadForceOCP(follow=fl, t_end=sc.t_end, dt_max=2.5).mesh
    tm = mesh[mesh >= 24.0]
    tail = steady_tail(turnpike_function(fl), tm, np.array([fl.target(t)[0] for t in tm]))
    assert tail.residual < 1e-10
    spans = tail.spans(pad=8.0)
    assert len(spans) == 1
    a, b = spans[0]
    assert tail.t[a] < 50.0 < tail.t[b]


def test_window_and_tail_give_the_whole_horizon_optimum(both):
    """The tolerance, from Ipopt's ``tol`` and the discretisation.

    Each Ipopt solve stops at a KKT point whose complementarity is at most ``tol`` =
    1e-8 per inequality, so its objective is within ``n_ineq tol`` of its NLP's
    optimum (``n_ineq`` the bounds on the forces, the rate limits and the budget:
    about 12 per interval). The decomposition changes the NLP only in the steady
    tail, where the whole-horizon optimum keeps the head on the path to 1e-7
    (``|e|^2 <= 1e-14`` against the turnpike's 0) and both spend the whole budget:
    ``T |e|^2 <= 1e-12``, far below the solver's term. The integrated head error is
    that of the executed runs: the objective's difference, plus ``rho`` times the
    effort's, plus CVODES's tolerance (1e-8 relative) on each.
    """
    full, win = both
    assert full.ocp.method == "collocation-radau-3"
    assert win.ocp.method == "collocation-radau-3+steady"
    n = len(full.ocp.u)
    tol_j = 2 * 12 * n * 1e-8 + 100.0 * 1e-14
    assert win.ocp.cost == pytest.approx(full.ocp.cost, abs=tol_j)
    assert win.budget == pytest.approx(full.budget, rel=1e-12)
    # both spend the budget: the windowed plan is not cheaper for want of effort
    assert win.ocp.integrals[0] == pytest.approx(full.ocp.integrals[0], rel=1e-6)
    assert win.ocp.integrals[0] <= win.budget * (1 + 1e-7)
    a, b = win.replay.to_dict(), full.replay.to_dict()
    tol_e = tol_j + 1e-3 * 1e-6 * b["effort"] + 2e-8 * b["integrated_head_error"]
    assert a["integrated_head_error"] == pytest.approx(b["integrated_head_error"], abs=tol_e)
    assert a["effort"] == pytest.approx(b["effort"], rel=1e-6)
    # the executed run leaves the plan where the whole-horizon one does (the kink)
    assert win.replay_defect < 2.0 * full.replay_defect + 1e-8
    # the same trajectory: the rigid coordinates agree to the discretisation
    assert np.abs(win.replay.xi - full.replay.xi).max() < 1e-4


def test_the_windowed_run_still_beats_the_passivity_law(both):
    _, win = both
    d = win.to_dict()
    assert d["effort"] <= d["passivity"]["effort"]
    assert d["integrated_head_error"] < 0.9 * d["passivity"]["integrated_head_error"]


def test_memory_estimate_grows_linearly():
    one = estimate_gb(intervals=1000, degree=3) - estimate_gb(intervals=0, degree=3)
    two = estimate_gb(intervals=2000, degree=3) - estimate_gb(intervals=0, degree=3)
    assert two == pytest.approx(2 * one)
    assert mesh_intervals(500.0, dt_max=2.5, dt_min=0.02, growth=1.2) >= 222


def test_a_mesh_that_does_not_fit_is_refused(monkeypatch):
    monkeypatch.setenv("MBOPT_MEMORY_LIMIT_GB", "0.1")
    sc = _scenario()
    with pytest.raises(ConfigError, match=r"needs about .* GB .* more than the 0\.1 GB"):
        check_memory(t_end=sc.t_end, optimal=sc.optimal, transcription="collocation")


def test_the_cli_refuses_before_building(tmp_path):
    env = {**os.environ, "MBOPT_MEMORY_LIMIT_GB": "0.2", "PYTHONPATH": str(ROOT),
           "MBOPT_PROGRESS": "off"}
    r = subprocess.run([sys.executable, "-m", "mbopt", "follow", str(SCENARIO),
                        "--controller", "optimal", "--json", "--set", "optimal.dt_max=0.01"],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert "GB of memory" in r.stderr and "optimal.dt_max" in r.stderr
    assert r.stdout.strip() == "" or "max_head_error" not in json.loads(r.stdout or "{}")


def test_a_turnpike_that_fails_falls_back_to_the_whole_horizon(monkeypatch, both):
    import mbopt.control.steady_follow as sf
    from mbopt.errors import SolverError

    def fail(*args, **kwargs):
        raise SolverError("the steady following did not converge", status="turnpike_failed")

    monkeypatch.setattr(sf, "steady_tail", fail)
    res = _solve(24.0)
    assert res.ocp.method == "collocation-radau-3"
    assert res.ocp.cost == pytest.approx(both[0].ocp.cost, rel=1e-12)
