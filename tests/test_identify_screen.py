"""The screened multistart (the default) keeps the best fit of the exhaustive one."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mbopt.identification import Experiment, identify, read_measurements, simulate_measurements
from mbopt.identification.multistart import (
    SCREEN_MIN_SOLVES,
    rank_points,
    screen_points,
    start_points,
)
from mbopt.identification.problem import SensorProblem
from mbopt.jobs.identify.scenario import load_experiment

SENSING = Path(__file__).resolve().parents[1] / "problems" / "sensing"
FORCE = Experiment()
TORQUE = Experiment(input_kind="distributed_torque", amplitude=5.0)
#: converged Ipopt objectives agree to this (tests/test_identification_global.py: KKT
#: error 1e-12, ~1e-8 from an active bound, ~1e-12 of the objective; margin 1000)
OBJ_RTOL = 1e-9


def _cases():
    yield "ph76_force_1pct", load_experiment(SENSING / "force.toml"), read_measurements(
        SENSING / "ph76_force_1pct.csv")
    # a single start stops 1.5 % above the best here (the default start in a wrong basin)
    yield "torque-4pct", TORQUE, simulate_measurements(
        TORQUE, beta1=0.1948, beta2=1.157, beta_mu=0.1100, noise=0.04, seed=5154)
    # two minima 2e-6 apart, each with a third of the box: the first two screened starts
    # reach the worse (hence SCREEN_MIN_SOLVES = 3)
    yield "force-2minima", FORCE, simulate_measurements(
        FORCE, beta1=0.3431, beta2=5.1082, beta_mu=0.02, noise=0.08, seed=5381)


@pytest.mark.timeout(240)
@pytest.mark.parametrize("label, ex, d", list(_cases()), ids=[c[0] for c in _cases()])
def test_screen_reaches_the_best_objective(label, ex, d):
    """The screened default reaches the best objective of the exhaustive 9-start and
    32-start searches (to OBJ_RTOL) with fewer solves, and records the screen."""
    prob = SensorProblem(ex, d)
    scr = identify(ex, d, problem=prob)
    ex9 = identify(replace(ex, screen=0), d, problem=prob)
    ex32 = identify(replace(ex, screen=0, multistart=32), d, problem=prob)
    best = min(scr.objective, ex9.objective, ex32.objective)
    assert scr.objective <= best * (1 + OBJ_RTOL)
    assert ex9.starts == 9 and ex9.screened == 0
    assert scr.screened == 1 + ex.screen == 65
    assert SCREEN_MIN_SOLVES <= scr.starts < 9
    out = scr.to_dict()
    assert out["screened"] == 65 and out["solved"] == scr.starts
    basin = out["basin"]
    assert basin["index"] == 0 and basin["objective"] == out["minima"][0]["objective"]
    assert basin["solves"] == out["minima"][0]["solves"] >= 2  # the stop: two reached it
    assert 1 <= basin["found_by_solve"] <= scr.starts
    assert sum(m["solves"] for m in out["minima"]) == out["converged_starts"]


def test_screen_points_extend_the_starts_and_rank_by_region():
    """The screen's first points are the exhaustive multistart's starts; the ranking puts
    the best point first and then the best of other regions (0.25 apart), NaN last."""
    lo, hi = np.array([0.01, 0.01, 0.01]), np.array([10.0, 10.0, 100.0])
    pts = screen_points(FORCE, FORCE.unknowns, lo, hi)
    assert pts.shape == (65, 3)
    np.testing.assert_array_equal(pts[:9], start_points(FORCE, FORCE.unknowns, lo, hi))
    f = np.array([3.0, 1.0, 2.0, np.nan, 0.5])
    p = np.exp(np.log(lo) + np.array([[0.5, 0.5, 0.5], [0.1, 0.1, 0.1], [0.15, 0.1, 0.1],
                                      [0.9, 0.9, 0.9], [0.9, 0.1, 0.5]])
               * (np.log(hi) - np.log(lo)))
    # 4 (best), 1, then 0 (2 is within 0.25 of 1 and waits), then the rest by rank
    assert rank_points(f, p, lo, hi).tolist() == [4, 1, 0, 2, 3]


@pytest.mark.timeout(120)
def test_screen_zero_and_multistart_zero_keep_the_old_searches():
    """screen = 0 solves from every start; multistart = 0 from the initial point only."""
    d = read_measurements(SENSING / "ph76_force.csv")
    prob = SensorProblem(FORCE, d)
    one = identify(replace(FORCE, multistart=0), d, problem=prob)
    assert one.starts == 1 and one.screened == 0 and one.to_dict()["basin"]["solves"] == 1
    objs = prob.objectives(np.vstack([one.theta, one.theta * 1.1]))
    assert objs[0] == pytest.approx(one.objective, rel=1e-12) and objs[1] > objs[0]
