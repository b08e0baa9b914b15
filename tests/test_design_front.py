"""What a designer reads: the front, the figure, and an independent check of the
sensitivities (finite differences of the optimal objective)."""

import itertools
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mbopt.design import load
from mbopt.design.front import front_prices, pareto_front
from mbopt.design.plot import plot_design
from mbopt.design.run import run_design
from mbopt.errors import ConfigError
from mbopt.ocp.ipopt import IPOPT_SUCCESS

ROOT = Path(__file__).resolve().parents[1]
VALLEY = "problems/design/valley.toml"
K32 = "problems/design/segments_K32.toml"


def _objective_error(problem, res) -> float:
    """A bound on how far a solve's optimal objective is from the exact one.

    Ipopt stops when the complementarity of each of the ``m`` bound and constraint
    pairs is below ``tol`` in the scaled objective (objective / scale, scale the
    objective at the start, below ``2 res.objective`` on a warm start); the primal-dual
    gap of an interior point is their sum, so ``|J_solve - J*| <= m tol scale``. The
    clip onto the bounds and the margin's back-off shift both neighbours of a
    difference alike (1e-8 relative) and cancel to first order.
    """
    tol = problem.tol if res.status == "Solve_Succeeded" else 1e-8  # acceptable_tol
    m = 2 * problem.design.size + (problem.eigenvalues if problem.margin is not None else 0)
    scale = max(res.start_objective if math.isfinite(res.start_objective) else 0.0,
                2 * res.objective)
    return m * tol * scale


# ------------------------------------------------------------------ the front
def test_front_prices_are_log_uniform_around_the_problem_price():
    pb = load(VALLEY)
    res = pb.solve()
    p = front_prices(pb, res, 5)
    assert p == pytest.approx(1e-9 * np.array([1e-3, 10 ** -1.5, 1.0, 10 ** 1.5, 1e3]))
    assert front_prices(pb, res, 1) == pytest.approx([1e-9])
    # without a price the reference is where both terms are equal at the design
    free = pb.with_price(0.0)
    r0 = free.solve()
    ref = r0.tracking_cost / free.price_measure(r0.x)
    assert front_prices(free, r0, 3) == pytest.approx(ref * np.array([1e-3, 1.0, 1e3]))
    with pytest.raises(ConfigError, match="integer number of points"):
        front_prices(pb, res, 0)
    with pytest.raises(ConfigError, match=r"design\.price must be >= 0"):
        pb.with_price(-1.0)


def test_with_price_shares_the_solver_and_matches_a_rebuilt_problem():
    pb = load(VALLEY, {"design.segments": 2})
    pb.solve()
    other = pb.with_price(3e-8)
    assert other._cache is pb._cache and other.design.price == 3e-8
    assert pb.design.price == 1e-9  # the original is untouched
    rebuilt = load(VALLEY, {"design.segments": 2, "codesign.weight_stiffness": 3e-8})
    a, b = other.solve(), rebuilt.solve()
    assert a.certified and b.certified
    assert a.objective == pytest.approx(b.objective, rel=1e-8)
    assert np.allclose(a.x, b.x, rtol=1e-5, atol=1e-4)


def _monotone(front, problem, what):
    """Along increasing price: S non-increasing, ``what`` non-decreasing.

    With rho_1 < rho_2 and every other term R of the objective (tracking, smoothness):
    R_1 + rho_1 S_1 <= R_2 + rho_1 S_2 and R_2 + rho_2 S_2 <= R_1 + rho_2 S_1 for the
    exact optima; adding them gives (rho_2 - rho_1)(S_1 - S_2) >= 0, and the first
    gives R_1 - R_2 <= rho_1 (S_2 - S_1) <= 0. With each optimal value known to
    eps_i (:func:`_objective_error`), S_1 - S_2 >= -(eps_1 + eps_2) / (rho_2 - rho_1)
    and R_1 - R_2 <= eps_1 + eps_2 + rho_1 max(0, S_2 - S_1). A row does not carry its
    start's objective (the scale), so eps uses 10x the larger objective: a warm start
    from the neighbour, at a price 10^1.5 apart, costs at most that much more.
    """
    for a, b in itertools.pairwise(front):
        assert a["price_weight"] < b["price_weight"]
        eps = 2 * 10 * problem.tol * max(a["objective"], b["objective"]) * (
            2 * problem.design.size + problem.eigenvalues)
        ds = a["stiffness_measure"] - b["stiffness_measure"]
        assert ds >= -eps / (b["price_weight"] - a["price_weight"]), (a, b)
        ra, rb = what(a), what(b)
        assert ra - rb <= eps + a["price_weight"] * max(0.0, -ds), (a, b)


def test_front_monotone_and_certified_k4():
    """No smoothness penalty: the tracking cost itself is monotone."""
    pb = load(VALLEY, {"design.segments": 4})
    res = pb.solve()
    front = pareto_front(pb, res, 5)
    assert len(front) == 5
    assert all(p["certified"] and p["status"] in IPOPT_SUCCESS for p in front)
    assert all(p["spectral_abscissa"] <= -0.5 for p in front)
    _monotone(front, pb, lambda p: p["tracking_cost"])
    # the stiffness goes from the box's top to the margin's floor over the six decades
    assert front[0]["stiffness_measure"] > 10 * front[-1]["stiffness_measure"]
    assert front[-1]["tracking_cost"] > 2 * front[0]["tracking_cost"]
    mid = front[2]
    assert mid["price_weight"] == pytest.approx(pb.design.price)
    assert mid["objective"] == pytest.approx(res.objective, rel=1e-7)
    for p in front:
        assert all(isinstance(v, (int, float, str, bool)) for v in p.values())
        assert p["stiffness_cost"] == pytest.approx(p["price_weight"] * p["stiffness_measure"])


def test_front_k32_monotone_with_the_smoothness_term():
    """With the smoothness penalty the theorem is on tracking + smoothness (the tracking
    cost alone may fall by a hair as the legs soften: 5.5564e-6 -> 5.5562e-6 on the
    front's first two points)."""
    pb = load(K32)
    res = pb.solve()
    front = pareto_front(pb, res, 5)
    assert all(p["certified"] for p in front)
    _monotone(front, pb, lambda p: p["tracking_cost"] + p["smoothness_cost"])


# ------------------------------------------------------------------ sensitivities
def _central(f, value, delta):
    """Central differences at ``delta`` and ``2 delta``, and the truncation bound.

    ``D(h) = f' + f''' h^2 / 6 + O(h^4)``, so ``D(2h) - D(h) = 3 f''' h^2 / 6`` and the
    truncation error of ``D(h)`` is ``|D(2h) - D(h)| / 3`` (taken twice, since it is an
    estimate). Each ``f`` carries an optimisation error ``eps`` (:func:`_objective_error`),
    which adds ``eps / h`` to ``D(h)`` (``2 eps / (2 h)``).
    """
    vals = {s: f(value + s * delta) for s in (1, -1, 2, -2)}
    d1 = (vals[1][0] - vals[-1][0]) / (2 * delta)
    d2 = (vals[2][0] - vals[-2][0]) / (4 * delta)
    eps = max(v[1] for v in vals.values())
    return d1, 2 * abs(d2 - d1) / 3 + eps / delta


def _solver(path, overrides, start):
    def f(ov):
        pb = load(path, {**overrides, **ov})
        r = pb.solve(start=np.clip(start, pb.lower, pb.upper))
        assert r.certified and r.status in IPOPT_SUCCESS
        return r.objective, _objective_error(pb, r)
    return f


BOXED = {"codesign.alpha3_bounds": [1.0, 50.0], "codesign.alpha4_bounds": [5.0, 50.0]}


def test_bound_multipliers_equal_finite_differences_k1():
    """Box (50, 5): alpha3 stops at its upper bound (the free optimum is 85.28) and
    alpha4 at its lower one; perturb each bound by 1e-3 relative and re-solve."""
    pb = load(VALLEY, BOXED)
    res = pb.solve()
    rows = {(r["name"], r["side"]): r["derivative"] for r in res.sensitivity()["bounds"]}
    assert set(rows) == {("alpha3", "upper"), ("alpha4", "lower")}
    assert rows["alpha3", "upper"] < 0 < rows["alpha4", "lower"]
    f = _solver(VALLEY, BOXED, res.x)
    # the multiplier's own error: Ipopt's dual infeasibility <= tol in the scaled problem
    lam_err = pb.tol * res.start_objective
    d, tol = _central(lambda b: f({"codesign.alpha3_bounds": [1.0, b]}), 50.0, 0.05)
    assert abs(d - rows["alpha3", "upper"]) <= tol + lam_err, (d, rows, tol)
    d, tol = _central(lambda b: f({"codesign.alpha4_bounds": [b, 50.0]}), 5.0, 0.005)
    assert abs(d - rows["alpha4", "lower"]) <= tol + lam_err, (d, rows, tol)


def test_bound_multipliers_equal_finite_differences_k4():
    """Four segments in the same box: one coefficient's own bound, and the shared lower
    bound of alpha4 (its derivative is the sum over the segments on it)."""
    over = {**BOXED, "design.segments": 4}
    pb = load(VALLEY, over)
    res = pb.solve()
    rows = res.sensitivity()["bounds"]
    up3 = [r for r in rows if r["name"].startswith("alpha3") and r["side"] == "upper"]
    lo4 = [r for r in rows if r["name"].startswith("alpha4") and r["side"] == "lower"]
    assert up3 and len(lo4) >= 2
    f = _solver(VALLEY, over, res.x)
    lam_err = pb.tol * res.start_objective * pb.design.size
    j = int(up3[0]["name"][7:-1])

    def one(b):
        ub = [50.0] * 4
        ub[j] = b
        return f({"design.alpha3_upper": ub})

    d, tol = _central(one, 50.0, 0.05)
    assert abs(d - up3[0]["derivative"]) <= tol + lam_err, (d, up3, tol)
    d, tol = _central(lambda b: f({"codesign.alpha4_bounds": [b, 50.0]}), 5.0, 0.005)
    total = sum(r["derivative"] for r in lo4)
    assert abs(d - total) <= tol + lam_err, (d, total, tol)


def test_margin_sensitivity_equals_finite_differences():
    """valley.toml with margin 3.0 (K = 1): the margin is active (abscissa -3.000,
    docs/design-at-scale.md), so d objective* / d margin > 0."""
    over = {"codesign.margin": 3.0}
    pb = load(VALLEY, over)
    res = pb.solve()
    assert res.spectral_abscissa == pytest.approx(-3.0, abs=1e-6)
    s = res.sensitivity()["margin"]
    assert s > 0
    f = _solver(VALLEY, {}, res.x)
    d, tol = _central(lambda m: f({"codesign.margin": m}), 3.0, 3e-3)
    assert abs(d - s) <= tol + pb.tol * res.start_objective, (d, s, tol)
    assert abs(d - s) <= 1e-4 * s  # measured 3e-6: the difference's truncation


# ------------------------------------------------------------------ figure and CLI
@pytest.mark.parametrize(("over", "segments", "points"),
                         [({"design.segments": 8, "design.smoothness": 1e-9}, 8, 3),
                          ({}, 1, 0)])
def test_plot_writes_a_png(tmp_path, over, segments, points):
    pb = load(VALLEY, over)
    res = run_design(pb, pareto=points)
    out = plot_design(pb, res, tmp_path / "d.png")
    assert out == tmp_path / "d.png"
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    assert not [p for p in tmp_path.iterdir() if p.name != "d.png"]  # no temp left
    assert pb.design.segments == segments
    with pytest.raises(ConfigError, match="must end in"):
        plot_design(pb, res, tmp_path / "d.txt")


@pytest.mark.parametrize("path", [K32, VALLEY])
def test_cli_pareto_and_plot_end_to_end(tmp_path, path):
    fig = tmp_path / "out.png"
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "mbopt", "codesign", path, "--pareto", "5",
                        "--plot", str(fig), "--json", "--out", str(out), "--format", "csv"],
                       capture_output=True, text=True,
                       cwd=ROOT, timeout=300, env={**os.environ, "MBOPT_PROGRESS": "off"})
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert fig.stat().st_size > 10_000
    assert len(d["pareto"]) == 5 and all(p["certified"] for p in d["pareto"])
    assert d["formulation"] == "design" and "on_bound" in d
    # the study/report hook: the front as a table beside result.json
    lines = (out / "pareto.csv").read_text().splitlines()
    assert len(lines) == 6 and lines[0].startswith("price_weight,tracking_cost")
    assert json.loads((out / "result.json").read_text())["pareto"] == d["pareto"]
