"""The design's margin on tracked eigenvalue pairs (mbopt/design/margin.py), checked
against numpy's eigenvalues, central differences, a derivative-free search and a
brute-force grid."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize

from mbopt import codesign
from mbopt.design.certificate import abscissa
from mbopt.design.margin import PairedMargin, match, pair_spectrum

ROOT = Path(__file__).resolve().parents[1]
VALLEY = ROOT / "problems/design/valley.toml"
#: The setting whose optimum sits where the slow pair is critically damped at the margin.
HIGH_PRICE = {"codesign.weight_stiffness": 1e-6, "codesign.margin": 1.5}


@pytest.fixture(scope="module")
def high_price():
    return codesign.load(VALLEY, HIGH_PRICE)


@pytest.mark.timeout(60)
def test_pairs_meet_the_margin_exactly_when_numpy_says_so(high_price):
    """g <= 0 on every pair <=> max Re lambda <= -m, on 400 random designs in the box
    (designs within 1e-9 of the boundary are skipped: there the two sides differ by
    rounding)."""
    p = high_price
    con = PairedMargin(p.system, p.margin)
    rng = np.random.default_rng(3)
    seen = {True: 0, False: 0}
    for _ in range(400):
        x = p.lower + rng.random(2) * (p.upper - p.lower)
        con.reset(x)
        g, _ = con.evaluate(x)
        a = abscissa(p.system.A(x))
        if abs(a + p.margin) < 1e-9:
            continue
        assert bool(np.all(g <= 0.0)) == (a <= -p.margin), (x, g, a)
        seen[a <= -p.margin] += 1
    assert min(seen.values()) > 20  # both sides sampled


@pytest.mark.timeout(60)
def test_jacobian_and_curvature_match_central_differences(high_price):
    """The eigenvector Jacobian against central differences of the values (step h:
    relative truncation O(h^2) below 1e-5 here; rounding eps |g| / h, which matters
    for the fast pair's product, |g| ~ 1e4), and the curvature against second
    differences of the values along a direction (truncation O(h^2))."""
    p = high_price
    con = PairedMargin(p.system, p.margin)
    x = np.array([40.0, 6.0])  # two separate real eigenvalues near the margin
    con.reset(x)
    g, J = con.evaluate(x)
    h = 1e-4 * np.abs(x).max()
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        fd = (con.evaluate(x + e)[0] - con.evaluate(x - e)[0]) / (2 * h)
        con.evaluate(x)
        rounding = 10 * np.finfo(float).eps * np.abs(g) / h
        np.testing.assert_allclose(J[:, j], fd, rtol=1e-5, atol=float(rounding.max()))
    w = np.zeros(con.count)
    w[:2] = (1.0, 0.7)  # the rightmost pair's sum and product
    H = con.curvature(x, w)
    v = np.array([0.6, 0.8])
    hh = 1e-2
    second = (w @ con.evaluate(x + hh * v)[0] - 2 * w @ con.evaluate(x)[0]
              + w @ con.evaluate(x - hh * v)[0]) / hh ** 2
    assert v @ H @ v == pytest.approx(second, rel=1e-3, abs=1e-9)


@pytest.mark.timeout(60)
def test_the_pair_is_smooth_where_the_rightmost_real_part_is_not(high_price):
    """Along alpha4 through the critically damped slow pair (alpha3 = 32.5), the
    rightmost real part has a square-root corner (its slope grows without bound),
    while the pair's mean real part, the constraint, keeps a bounded slope."""
    p = high_price
    con = PairedMargin(p.system, p.margin)
    a4 = np.linspace(8.0, 11.0, 601)
    con.reset(np.array([32.5, a4[0]]))
    mean = np.array([con.evaluate(np.array([32.5, t]))[0][0] for t in a4])
    right = np.array([abscissa(p.system.A(np.array([32.5, t]))) for t in a4])
    slope_mean = np.abs(np.diff(mean) / np.diff(a4))
    slope_right = np.abs(np.diff(right) / np.diff(a4))
    assert slope_right.max() > 20 * slope_mean.max()
    assert np.abs(np.diff(slope_mean)).max() < 0.05 * slope_mean.max() + 1e-12


@pytest.mark.timeout(120)
def test_high_price_optimum_is_certified_and_no_search_beats_it(high_price):
    """The optimum at the critically damped pair: Ipopt converges and numpy certifies
    it. A 41 x 51 grid and Nelder-Mead on ``evaluate`` (started at the optimum,
    derivative free, the margin met exactly) find nothing lower than the optimum of a
    margin looser by 1e-6, less Ipopt's tolerance (tol = 1e-10 on the objective scaled
    by its start value, times 10 for Ipopt's own scaling): the constraint is met a
    back-off inside (2e-8 on the pair's mean real part and on its product), which
    costs at this corner (sum and product active at once) more than the first-order
    sensitivity times 2e-8, and the looser margin covers it."""
    p = high_price
    res = p.solve()
    assert res.status == "Solve_Succeeded" and res.certified
    assert res.spectral_abscissa == pytest.approx(-1.5, abs=1e-6)
    looser = codesign.load(VALLEY, {**HIGH_PRICE, "codesign.margin": 1.5 - 1e-6}).solve()
    floor = looser.objective - 10 * 1e-10 * p.evaluate(p.start)
    assert floor < res.objective
    grid = min(p.evaluate(np.array([a3, a4])) for a3 in np.linspace(20, 60, 41)
               for a4 in np.linspace(0, 50, 51))
    assert grid >= floor
    nm = minimize(p.evaluate, res.x, method="Nelder-Mead",
                  options={"xatol": 1e-9, "fatol": 1e-16, "maxfev": 2000})
    assert nm.fun >= floor
    # the margin is active: raising it costs, d objective*/d margin > 0
    assert res.margin_sensitivity > 0


@pytest.mark.timeout(120)
def test_margin_sensitivity_matches_a_difference_of_optima(high_price):
    """d objective*/d margin from the multipliers against a central difference of
    re-solved optima (step 1e-3: truncation ~1e-6 relative, the solves' error
    ~1e-9 relative)."""
    d = 1e-3
    lo = codesign.load(VALLEY, {**HIGH_PRICE, "codesign.margin": 1.5 - d}).solve()
    hi = codesign.load(VALLEY, {**HIGH_PRICE, "codesign.margin": 1.5 + d}).solve()
    fd = (hi.objective - lo.objective) / (2 * d)
    assert high_price.solve().margin_sensitivity == pytest.approx(fd, rel=2e-3)


def test_tracking_follows_each_eigenvalue():
    ref = np.array([-1.0 + 2j, -1.0 - 2j, -3.0, -5.0])
    now = np.array([-4.9, -1.1 - 2.05j, -3.2, -1.1 + 2.05j])
    order = match(now, ref)
    np.testing.assert_array_equal(now[order], [-1.1 + 2.05j, -1.1 - 2.05j, -3.2, -4.9])
    ordered, pairs, singles = pair_spectrum(np.array([-5.0, -1.0 + 2j, -3.0, -1.0 - 2j]))
    assert pairs == [(0, 1), (2, 3)] and singles == []
    assert ordered[0] == np.conj(ordered[1]) and {ordered[2].real, ordered[3].real} == {
        -3.0, -5.0}


@pytest.mark.timeout(60)
def test_each_entry_follows_its_eigenvalue_along_a_path(high_price):
    """Along a sweep of alpha4 from 0 to 50 at alpha3 = 32.5 (the slow pair splits
    into two reals and LAPACK reorders the spectrum twice on the way), every entry
    moves by at most twice its slope times the step (a mean-value bound with slack);
    entries taken in LAPACK's order would jump between eigenvalues there."""
    p = high_price
    con = PairedMargin(p.system, p.margin)
    path = np.linspace(0.0, 50.0, 300)
    con.reset(np.array([32.5, path[0]]))
    prev = None
    for a4 in path:
        g, J = con.evaluate(np.array([32.5, a4]))
        if prev is not None:
            bound = 2.0 * np.maximum(np.abs(J[:, 1]), np.abs(prev[1][:, 1])) * (
                path[1] - path[0]) + 1e-9 * (1 + np.abs(g))
            assert np.all(np.abs(g - prev[0]) <= bound), a4
        prev = (g, J)
