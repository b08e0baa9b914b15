"""Leg-stiffness schedules for model A (issue 4's model-A part)."""

import json
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from mbopt.errors import ConfigError
from mbopt.jobs.schedule import ScheduleProblem, solve_schedule
from mbopt.jobs.schedule.exact import interval_function, rollout
from mbopt.models import ShapeTrackingModel

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def model():
    return ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=2)


def _small(model, **kw):
    return ScheduleProblem(model=model, t_end=4 * np.pi, intervals=12, substeps=4, **kw)


def test_discretisation_converges_to_cvodes(model):
    """The exact sub-step maps with FOH loads and Simpson's rule against a CVODES
    integration of the same dynamics and running cost (constant gains alpha3 = 100,
    alpha4 = 20): the error is the load interpolation's, second order in the sub-step
    (h^2/8 |u''|/|u| = 2e-3 at 4 sub-steps of 0.26), so doubling the sub-steps divides it by
    4 (accepted: 3 to 5) and 16 sub-steps are within 2e-4 of CVODES."""
    x, ts = ca.SX.sym("x", model.nx), ca.SX.sym("t")
    pb0 = _small(model)
    u = model.input_function(pb0.profile)(ts)
    p = model.parameters(alpha3=100.0, alpha4=20.0, alpha_w=10.0, alpha_psi=10.0,
                         omega_star=0.5)
    nw, nq = model.nw, model.nq
    q = (ca.sumsqr(u[:nw] - ca.DM(model.matrices.M1) @ x[:nw])
         + ca.sumsqr(u[nw:] - ca.DM(model.matrices.K3) @ x[nw:nq]))
    F = ca.integrator("ref", "cvodes", {"x": x, "t": ts, "ode": model.dynamics(x, u, p),
                                        "quad": q}, 0.0, pb0.t_end,
                      {"reltol": 1e-11, "abstol": 1e-14})
    ref = F(x0=np.zeros(model.nx))
    xref, qref = np.asarray(ref["xf"]).ravel(), float(ref["qf"])
    errs = []
    for sub in (4, 8, 16):
        pb = ScheduleProblem(model=model, t_end=4 * np.pi, intervals=12, substeps=sub)
        step = interval_function(model, h=pb.h, substeps=sub, damping=(10.0, 10.0),
                                 omega_star=0.5, weight_psi=1.0, max_gain=100.0)
        t0 = pb.h * np.arange(pb.intervals)
        tt = (t0[:, None] + (pb.h / sub) * np.arange(sub + 1)).ravel()
        loads = model.loads(pb.profile, tt).reshape(pb.intervals, sub + 1,
                                                    model.nq).transpose(0, 2, 1)
        X, cost = rollout(step, np.zeros(model.nx),
                          np.tile([100.0, 20.0], (pb.intervals, 1)), loads)
        errs.append((np.abs(X[-1] - xref).max() / np.abs(xref).max(),
                     abs(cost - qref) / qref))
    for k in range(2):
        assert 3.0 < errs[0][k] / errs[1][k] < 5.0
        assert 3.0 < errs[1][k] / errs[2][k] < 5.0
    assert errs[2][0] < 2e-4 and errs[2][1] < 2e-4


def test_schedule_beats_best_constant_gains(model):
    """On the eq 4.14 profile the schedule's tracking cost is below the best constant pair
    of the chapter-4 grid (alpha3 = 100, alpha4 = 0), within the same bounds, and it
    respects the bounds (the controls are projected back after Ipopt's 1e-8 relative
    bound relaxation) and the rate limits (to that same 1e-8 relative relaxation)."""
    pb = _small(model, alpha3_rate=50.0, alpha4_rate=20.0)
    r = solve_schedule(pb)
    assert r.status == "Solve_Succeeded"
    assert r.baseline_gains == (100.0, 0.0)
    assert r.tracking_cost < 0.95 * r.baseline_tracking_cost
    assert np.all((r.alpha3 >= 1.0 - 1e-8) & (r.alpha3 <= 100.0 + 1e-8))
    assert np.all((r.alpha4 >= -1e-8) & (r.alpha4 <= 50.0 + 1e-8))
    assert np.all(np.abs(np.diff(r.alpha4)) <= 20.0 * pb.h * (1 + 2e-8))
    d = r.to_dict()
    assert d["improvement"] > 0.05 and len(d["alpha3"]) == 12


def test_collocation_reaches_the_same_optimum(model):
    """A second method: the same OCP declared generically (model A's casadi dynamics,
    the profile's load as a function of time) and transcribed by Radau collocation
    reaches the exact-discretisation shooting's optimum. Both costs are re-simulated
    with the exact discretisation; they agree to 1e-3 relative (the two transcriptions
    integrate the running cost differently: Simpson on 8 sub-steps against Radau
    quadrature, O(h^4) apart) and both beat the baseline."""
    from mbopt.ocp import Collocation

    pb = _small(model, alpha3_rate=50.0, alpha4_rate=20.0)
    a = solve_schedule(pb, method="exact")
    b = solve_schedule(pb, method=Collocation())
    assert b.status == "Solve_Succeeded"
    assert b.tracking_cost == pytest.approx(a.tracking_cost, rel=1e-3)
    assert b.tracking_cost < 0.95 * b.baseline_tracking_cost
    assert np.all(np.abs(np.diff(b.alpha4)) <= 20.0 * pb.h * (1 + 1e-6))


def test_schedule_validation(model):
    """Inverted bounds and odd sub-step counts are refused."""
    with pytest.raises(ConfigError, match="inverted"):
        ScheduleProblem(model=model, alpha3_bounds=(10.0, 1.0))
    with pytest.raises(ConfigError, match="even"):
        ScheduleProblem(model=model, substeps=3)


def test_cli_schedule(tmp_path):
    """mbopt schedule --json: the contract keys; bad key -> exit 2, one line."""
    sc = tmp_path / "s.toml"
    sc.write_text((ROOT / "problems/shape_tracking/schedule.toml").read_text()
                  .replace("intervals = 40", "intervals = 10").replace("substeps = 8",
                                                                       "substeps = 4")
                  .replace("t_end = 25.132741228718345", "t_end = 12.566370614359172"))
    r = subprocess.run([sys.executable, "-m", "mbopt", "schedule", str(sc), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert {"tracking_cost", "baseline_tracking_cost", "status"} <= set(d)
    assert d["tracking_cost"] <= d["baseline_tracking_cost"]
    bad = tmp_path / "b.toml"
    bad.write_text("[schedule]\nhorizon = 3\n")
    r = subprocess.run([sys.executable, "-m", "mbopt", "schedule", str(bad)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "unknown key" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
