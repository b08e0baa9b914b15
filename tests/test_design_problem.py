"""The distributed design problem: load, evaluate, solve, certify."""

import math

import numpy as np
import pytest

from mbopt.design import load
from mbopt.design.certificate import rightmost
from mbopt.errors import ConfigError

VALLEY = "problems/design/valley.toml"


@pytest.fixture(scope="module")
def k2():
    return load(VALLEY, {"design.segments": 2})


def test_api(k2):
    assert k2.names == ("alpha3[0]", "alpha3[1]", "alpha4[0]", "alpha4[1]")
    assert k2.lower.shape == k2.upper.shape == k2.start.shape == (4,)
    # the grid start is the thesis grid's best uniform design, (100, 0)
    assert np.allclose(k2.start, [100.0, 100.0, 0.0, 0.0])
    assert math.isfinite(k2.evaluate(k2.start))
    assert k2.evaluate(k2.upper + 1.0) == math.inf  # outside the bounds
    assert k2.evaluate([1.0, 1.0, 0.0, 0.0]) == math.inf  # abscissa -0.195: misses 0.5


def test_k1_reproduces_the_codesign_optimum():
    """K = 1 is today's co-design: (85.28, 0) and 1.7966e-5 (docs/benchmarks-codesign.md,
    whose NLP and simulations agree on it to 1e-8)."""
    res = load(VALLEY, {"design.segments": 1}).solve()
    assert res.certified
    assert res.x[0] == pytest.approx(85.28, abs=0.01) and res.x[1] < 1e-3
    assert res.objective == pytest.approx(1.7966053e-5, rel=2e-5)


def test_solve_k2_certified_and_simulated(k2):
    res = k2.solve()
    assert res.certified and res.spectral_abscissa <= -0.5
    assert res.objective < k2.evaluate(k2.start)
    # the solver's optimum is a minimum of evaluate along the coordinates
    for j in range(4):
        for s in (-1e-3, 1e-3):
            x = res.x.copy()
            x[j] = np.clip(x[j] + s, k2.lower[j], k2.upper[j])
            assert k2.evaluate(x) >= res.objective * (1 - 1e-9)
    # an independent simulation (Radau, rtol 1e-11) gives the same objective
    assert k2.simulate_objective(res.x) == pytest.approx(res.objective, rel=1e-8)
    d = res.to_dict()
    assert d["certified"] is True and len(d["x"]) == 4


@pytest.mark.parametrize("margin", [1.0, 3.0, 3.19])
def test_margins_up_to_the_grid_best_are_certified(margin):
    res = load(VALLEY, {"design.segments": 4, "codesign.margin": margin}).solve()
    assert res.certified and res.spectral_abscissa <= -margin


def test_unresolved_segments_need_smoothness():
    with pytest.raises(ConfigError, match="more than the 2-mode basis resolves"):
        load(VALLEY, {"design.segments": 8})
    pr = load(VALLEY, {"design.segments": 8, "design.smoothness": 1e-9})
    assert pr.resolved == (5, 6)


def test_abscissa_derivative(k2):
    x = np.array([70.0, 40.0, 10.0, 3.0])
    _, jac = rightmost(k2.system, x, 3)
    h = 1e-5
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        fd = (rightmost(k2.system, x + e, 3)[0] - rightmost(k2.system, x - e, 3)[0]) / (2 * h)
        assert np.allclose(fd, jac[:, j], rtol=1e-5, atol=1e-8)
