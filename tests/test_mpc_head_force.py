"""Receding-horizon head-force control of model B against the open-loop optimum and the
passivity law (chapter-5 scenario, short horizons)."""

import numpy as np
import pytest

from mbopt.control import PathFollowing
from mbopt.control.optimal import HeadForceOCP, passivity_guess
from mbopt.errors import ConfigError
from mbopt.geometry import PlanarCurve
from mbopt.models.floating import FloatingFrameModel
from mbopt.mpc.head_force import HeadForceMpc, passivity_under_disturbance

OFFSET = np.array([0.1, -0.2, 0.1])  # problems/locomotion/*.toml [initial]
T_END = 6.0


def scenario(alpha3: float = 20.0) -> PathFollowing:
    m = FloatingFrameModel(n=1, frame="fixed", alpha3=alpha3)
    return PathFollowing(model=m, curve=PlanarCurve.thesis_path(), speed=0.03, alpha3=alpha3)


@pytest.fixture(scope="module")
def follow():
    return scenario()


def head_ocp(follow, dt_max, **kw):
    return HeadForceOCP(follow=follow, t_end=T_END, dt_max=dt_max, dt_min=0.1, growth=1.5,
                        force_rate=[2.0, 2.0, 2.0], execution="open-loop", **kw)


@pytest.fixture(scope="module")
def limits(follow):
    xi0 = follow.target(0.0)[0] + OFFSET
    return xi0, HeadForceMpc.limits(head_ocp(follow, 1.0), xi0, samples=61)


@pytest.mark.timeout(120)
def test_shrinking_horizon_reproduces_the_open_loop_optimum(follow, limits):
    """With the whole remaining time as horizon and the controller's own plant, the
    closed loop is the open-loop optimum re-solved along its trajectory: the same forces
    and scores as HeadForceOCP.solve (the second method: mbopt.ocp's transcription and
    solve_ocp) to the transcription accuracy."""
    xi0, (bound, budget) = limits
    ocp = head_ocp(follow, 1.0)
    open_loop = head_ocp(follow, 1.0, force_bound=bound, effort_budget=budget).solve(
        xi0, samples=61)
    mpc = HeadForceMpc(ocp, horizon=float("inf"), force_bound=bound, effort_budget=budget)
    assert len(ocp.mesh) - 1 == mpc.nlp.N
    res = mpc.run(follow, xi0, samples=61)
    d = res.to_dict()
    assert d["status"] == "ok" and d["failed_steps"] == 0 and d["horizon"] is None
    # step 0 is the open-loop NLP with x0 as a parameter: equal optimum to Ipopt's tol
    assert res.steps[0].objective == pytest.approx(open_loop.ocp.cost, rel=1e-6)
    # later steps start from the CVODES plant state, which differs from the collocation
    # nodes by the transcription error (replay_defect ~1e-6 on this mesh)
    assert res.forces == pytest.approx(open_loop.ocp.u, abs=1e-4)
    ref = open_loop.replay
    assert d["head_error_cost"] == pytest.approx(ref.integrated_head_error, rel=1e-4)
    assert d["effort"] == pytest.approx(ref.effort, rel=1e-4)
    assert d["effort"] <= budget * (1 + 1e-6)  # the budget holds (Ipopt's tolerance)
    assert d["max_head_error"] == pytest.approx(ref.head_error.max(), rel=1e-6)
    assert d["per_step_max_s"] >= d["per_step_median_s"] > 0
    # step-by-step plant states = the scored replay: the same CVODES plant, restarted at
    # other output times (rtol 1e-9, atol 1e-12; measured 6e-11)
    assert d["replay_defect"] < 1e-9
    # a scored run that is not the controlled one is not "ok"
    from dataclasses import replace

    assert replace(res, replay_defect=1e-3).to_dict()["status"] == "failed"


@pytest.mark.timeout(120)
def test_receding_horizon_rejects_a_disturbance(follow, limits):
    """An unknown constant lateral force on the plant: the open-loop optimum applied
    blindly drifts off the path; the MPC (2-unit horizon on a 0.25 mesh, effort bounded
    by the passivity law's on the disturbed plant, pro-rata per window) keeps the head
    error below both, with less effort than the law."""
    xi0, (bound, budget) = limits
    dist = np.array([0.0, 0.05, 0.0])
    plan = head_ocp(follow, 0.25, force_bound=bound, effort_budget=budget).solve(
        xi0, samples=61).ocp
    blind = follow.replay(plan.t, plan.u + dist, xi0=xi0, samples=61)
    law = passivity_under_disturbance(follow, xi0, T_END, dist, samples=61)
    mpc = HeadForceMpc(head_ocp(follow, 0.25), horizon=2.0, force_bound=bound,
                       effort_budget=law.effort)
    res = mpc.run(follow, xi0, samples=61, disturbance=dist)
    d = res.to_dict()
    assert d["status"] == "ok" and d["steps"] == len(mpc.mesh) - 1
    # measured (int |e_head|^2 dt): MPC 0.0193, passivity 0.0279, blind 4.86; the
    # margins are far above the integrators' 1e-7 tolerance
    assert d["head_error_cost"] < 0.8 * law.integrated_head_error
    assert d["head_error_cost"] < 0.01 * blind.integrated_head_error
    # each window's bound is at most the budget left, so the run's (exact) effort is
    # within it (Ipopt's tolerance); measured 0.254 against 0.355
    assert d["effort"] <= law.effort * (1 + 1e-6)
    assert d["effort"] == pytest.approx(
        float(np.sum(np.sum(res.forces**2, axis=1) * np.diff(res.mesh))), rel=1e-12)
    # the undisturbed replay of the same plan is the open-loop optimum (no drift)
    assert blind.integrated_head_error > 100 * plan.cost


def test_failed_steps_apply_the_shifted_plan(follow, limits):
    """One Ipopt iteration per step never converges: each step applies the previous plan
    shifted, i.e. the initial guess (the passivity run's interval forces) in turn."""
    xi0, (bound, budget) = limits
    ocp = head_ocp(follow, 1.0)
    mesh = ocp.mesh
    base = follow.simulate(T_END, xi0=xi0, t_eval=np.union1d(mesh, np.linspace(0, T_END, 11)))
    guess = passivity_guess(base, mesh)
    mpc = HeadForceMpc(ocp, horizon=float("inf"), force_bound=bound, effort_budget=budget,
                       max_iter=1)
    res = mpc.run(follow, xi0, samples=11, guess=guess)
    d = res.to_dict()
    assert d["status"] == "failed" and d["failed_steps"] == len(mesh) - 1
    # exact copies of the clipped guess (no arithmetic on them)
    assert res.forces == pytest.approx(np.clip(guess[1], -bound, bound), abs=0)


def test_validation(follow, limits):
    _, (bound, budget) = limits
    ocp = head_ocp(follow, 2.0)
    with pytest.raises(ConfigError, match="horizon"):
        HeadForceMpc(ocp, horizon=0.0, force_bound=bound, effort_budget=budget)
    with pytest.raises(ConfigError, match="budget_rule"):
        HeadForceMpc(ocp, horizon=1.0, force_bound=bound, effort_budget=budget,
                     budget_rule="greedy")
    with pytest.raises(ConfigError, match="force_bound"):
        HeadForceMpc(ocp, horizon=1.0, force_bound=[1.0, -1.0, 1.0], effort_budget=budget)
    mpc = HeadForceMpc(ocp, horizon=1.0, force_bound=bound, effort_budget=budget)
    with pytest.raises(ConfigError, match="disturbance"):
        mpc.run(follow, np.zeros(3), disturbance=[1.0, 2.0])
    with pytest.raises(ConfigError, match="guess"):
        mpc.run(follow, np.zeros(3), guess=(np.zeros((2, 6)), np.zeros((1, 3))))
    with pytest.raises(ConfigError, match="xi0"):
        mpc.run(follow, [0.0, np.nan, 0.0])


def test_follow_scenario_job(tmp_path):
    """The job body on the shipped scenario (shortened to 6 units, 1.0 mesh): a mismatched
    plant (alpha3 = 0.5 against the controller's 20) with a lateral push; the MPC beats
    the passivity law run on the same plant at an effort within the law's, and bad
    [mpc] keys are input errors."""
    from mbopt.jobs.follow.mpc import run_follow_mpc
    from mbopt.jobs.follow.scenario import load_follow

    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    text = ((root / "problems/locomotion/a3_20_v0.03.toml").read_text()
            .replace("samples = 301", "samples = 31\nt_end = 6.0")
            .replace("dt_max = 2.5", "dt_max = 0.5"))
    path = tmp_path / "f.toml"
    path.write_text(text)
    sc = load_follow(path)
    out = run_follow_mpc(sc, {"horizon": 2.0, "plant_alpha3": 0.5,
                              "disturbance": [0.0, 0.05, 0.0], "effort_budget": 0.4})
    d = out.to_dict()
    assert d["scenario"] == "f" and d["controller"] == "mpc" and d["status"] == "ok"
    # measured: MPC 0.0196 at effort 0.279, passivity 0.0279 at 0.622 (int |e_head|^2 dt)
    assert d["head_error_cost"] < 0.9 * d["passivity"]["integrated_head_error"]
    assert d["effort"] <= 0.4 * (1 + 1e-6)  # Ipopt's constraint tolerance
    for bad, needle in (({"horizon": -1.0}, "horizon"), ({"budget_rule": "x"}, "budget_rule"),
                        ({"disturbance": [1.0]}, "disturbance"), ({"speed": 1.0}, "speed")):
        with pytest.raises(ConfigError, match=needle):
            run_follow_mpc(sc, bad)


def test_leaving_the_path_is_a_solver_error(follow, limits):
    """A push far beyond the force bound (3 against F_max,2 = 1.34) drives the body off the
    path, where the symbolic closest points leave the closest branch: the run stops with
    a SolverError (status projection_failed) instead of scoring a wrong plant."""
    from mbopt.errors import SolverError

    xi0, (bound, budget) = limits
    mpc = HeadForceMpc(head_ocp(follow, 1.0), horizon=2.0, force_bound=bound,
                       effort_budget=budget)
    with pytest.raises(SolverError, match="closest branch") as err:
        mpc.run(follow, xi0, samples=11, disturbance=[0.0, 3.0, 0.0])
    assert err.value.status == "projection_failed"
