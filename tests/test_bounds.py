"""Inequality bounds are met relative to their size, or the solve fails
(``constraint_violated``): Ipopt's tolerances and bound relaxation are absolute."""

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


def test_a_tiny_budget_met_only_absolutely_fails() -> None:
    # Ipopt relaxes the bound by 1e-8 (absolute below 1) and reports success with the
    # effort at 1e-8: four orders over the budget
    with pytest.raises(SolverError, match=r"integral bounds constraint 0 is 1\.0\d*e-08, "
                                          r"above its upper bound 1e-12") as exc:
        solve_ocp(_budget_ocp(1e-12), Collocation())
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


def test_follow_optimal_with_a_tiny_effort_budget_is_exit_3() -> None:
    """The outside report: ``effort_budget = 1e-12`` ended "ok" with effort 1e-8 (here
    that budget ends at the iteration limit; 1e-6 on a shorter path converges to an
    effort 1e-8 over it, 1e-2 relative)."""
    r = subprocess.run([sys.executable, "-m", "mbopt", "follow",
                        "problems/locomotion/a3_20_v0.03.toml", "--controller", "optimal",
                        "--set", "path.s_end=3", "--set", "optimal.effort_budget=1e-6",
                        "--json"],
                       capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert r.returncode == 3, r.stderr
    d = json.loads(r.stdout)
    assert d["status"] == "failed" and d["solver_status"] == CONSTRAINT_VIOLATED
    line, = r.stderr.strip().splitlines()
    assert "constraint_violated" in line and "integral bounds" in line and "1e-06" in line
