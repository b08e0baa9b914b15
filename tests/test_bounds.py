"""Inequality bounds are met relative to their size, or the solve fails
(``constraint_violated``): Ipopt's tolerances and bound relaxation are absolute, so the
transcription divides each integral bound's row by the bound's size, and the solution's
bounds are checked relative to their size (mbopt.ocp.bounds)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from mbopt.errors import SolverError
from mbopt.ocp import Collocation, OptimalControlProblem
from mbopt.ocp.bounds import CONSTRAINT_VIOLATED, bound_tolerance, check_bounds
from mbopt.ocp.ipopt import solve_ocp

ROOT = Path(__file__).resolve().parents[1]


def _budget_ocp(budget: float) -> OptimalControlProblem:
    """x' = u from 0, pulled towards 1, with int u^2 dt <= budget (always active)."""
    x, u, t = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("t")
    return OptimalControlProblem(
        dynamics=ca.Function("f", [x, u, t], [u]),
        running_cost=ca.Function("l", [x, u, t], [(x - 1) ** 2]),
        integrals=ca.Function("e", [x, u, t], [u**2]), integral_upper=[budget],
        mesh=np.linspace(0, 1, 21), x0=[0], name="budget")


@pytest.mark.timeout(60)
@pytest.mark.parametrize("budget", [1e-12, 1e-6, 1e-3, 1.0])
def test_a_budget_is_met_relative_to_its_size(budget: float) -> None:
    """The outside report: a budget of 1e-12 ended 'ok' with the effort at 1e-8 (Ipopt
    relaxes and meets bounds absolutely). The scaled row is met to Ipopt's tolerance
    relative to the budget, whatever its size (measured: the effort 0.4 % below 1e-12,
    4e-6 below 1e-6)."""
    r = solve_ocp(_budget_ocp(budget), Collocation())
    rtol, _ = bound_tolerance(1e-8)
    assert r.integrals[0] <= budget * (1 + rtol)
    assert r.integrals[0] >= 0.9 * budget  # the budget is active: the pull needs effort


def test_a_bound_met_only_absolutely_is_refused() -> None:
    # what Ipopt's absolute tolerance alone would accept: 1e-8 against a bound of 1e-12
    with pytest.raises(SolverError, match=r"integral bounds constraint 0 is 1e-08, above "
                                          r"its upper bound 1e-12") as exc:
        check_bounds([1e-8], [-np.inf], [1e-12], tol=1e-8, what="budget",
                     groups={"integral bounds": slice(0, 1)})
    assert exc.value.status == CONSTRAINT_VIOLATED


def test_a_unit_budget_is_met() -> None:
    r = solve_ocp(_budget_ocp(1.0), Collocation())
    rtol, atol = bound_tolerance(1e-8)
    assert r.integrals[0] <= 1.0 * (1 + rtol) + atol


def test_check_bounds_is_relative_and_skips_equalities() -> None:
    rtol, atol = bound_tolerance(1e-8)
    assert (rtol, atol) == (1e-6, 1e-12)
    check_bounds([1e6 * (1 + 0.5e-6), 5.0, -1e-7], [-np.inf, 1.0, 0.0], [1e6, 1.0, 0.0],
                 tol=1e-8, what="p")  # within 1e-6 relative; an equality off by 4
    check_bounds([1e-7], [-np.inf], [0.0], tol=1e-8, what="p")  # zero bound: 1e-6 abs.
    with pytest.raises(SolverError, match=r"rate constraint 1 is -2\.1, below its lower "
                                          r"bound -2") as exc:
        check_bounds([0.0, 0.0, -2.1], [-1.0, -1.0, -2.0], [1.0, 1.0, 2.0], tol=1e-8,
                     what="p", groups={"dynamics": slice(0, 1), "rate": slice(1, 3)})
    assert exc.value.status == CONSTRAINT_VIOLATED


@pytest.mark.timeout(900)
def test_follow_optimal_meets_a_small_effort_budget() -> None:
    """The outside report's case on a shorter path: ``effort_budget = 1e-6`` (before the
    rows were scaled it converged to an effort 1e-8 over it, 1e-2 relative, reported
    'ok'); now the effort is within the budget relative to its size."""
    r = subprocess.run([sys.executable, "-m", "mbopt", "follow",
                        "problems/locomotion/a3_20_v0.03.toml", "--controller", "optimal",
                        "--set", "path.s_end=3", "--set", "optimal.effort_budget=1e-6",
                        "--json"],
                       capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert r.returncode in (0, 3), r.stderr
    d = json.loads(r.stdout)
    rtol, _ = bound_tolerance(1e-8)
    if r.returncode == 0:
        assert d["status"] == "ok" and d["effort"] <= 1e-6 * (1 + rtol)
    else:  # a solver failure is reported as one, never as a met budget
        assert d["status"] == "failed"
        assert len(r.stderr.strip().splitlines()) == 1
