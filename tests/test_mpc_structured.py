"""The Riccati-structured solver of the linear MPC's QP (``solver = "riccati"``,
:mod:`mbopt.mpc.riccati`) and the automatic choice between it and ``condensed-pdas``."""

from __future__ import annotations

import numpy as np
import pytest

from mbopt.errors import ConfigError
from mbopt.jobs.mpc.build import build
from mbopt.jobs.mpc.run import run_mpc, with_overrides
from mbopt.mpc.formulation import (
    STRUCTURED_INPUTS,
    STRUCTURED_INPUTS_SMALL,
    choose_qp_reason,
)
from mbopt.mpc.riccati import RiccatiBoxQp, box_kkt_residual

BENCH = "problems/mpc/benchmark_n2.toml"

#: Closed-loop cost agreement of two exact solvers of the same QPs. Both end every step
#: at a settled active set, i.e. the exact minimiser, verified by their KKT checks to
#: 1e-7 of the gradient's scale; on this well-conditioned QP (R = 1e-3 I, N = 20) a
#: point that passes both checks differs from the minimiser by round-off (measured:
#: 1e-15 relative in J), so 1e-9 is round-off with six orders of margin and far below
#: the 1e-7 a single step accepted at the KKT tolerance could move J.
COST_RTOL = 1e-9


def _run(steps: int, **mpc: object):
    ov = {"mpc.steps": steps, **{f"mpc.{k}": v for k, v in mpc.items()}}
    return run_mpc(BENCH, overrides=ov)


@pytest.mark.timeout(180)
def test_riccati_closed_loop_equals_condensed_with_active_bounds() -> None:
    """On the shipped benchmark (N = 20, 80 steps) the structured path reproduces
    condensed-pdas's closed loop: the same J to COST_RTOL and the same inputs at every
    step, including the steps where an input is at its bound."""
    ric = _run(80, formulation="sparse", solver="riccati")
    pdas = _run(80, formulation="condensed", solver="pdas")
    dr, dp = ric.to_dict(), pdas.to_dict()
    assert dr["backend"] == "riccati" and dp["backend"] == "condensed-pdas"
    assert dr["failed_steps"] == 0 and dp["failed_steps"] == 0
    assert abs(dr["closed_loop_cost"] - dp["closed_loop_cost"]) <= \
        COST_RTOL * dp["closed_loop_cost"]
    umax = ric.scenario.input_bound()
    at_bound = np.any(np.abs(ric.loop.u) >= umax * (1 - 1e-9), axis=1)
    assert at_bound.sum() >= 10 and dr["input_bound_active_steps"] >= 10
    assert np.max(np.abs(ric.loop.u - pdas.loop.u)) <= 1e-9 * umax.max()
    assert np.max(np.abs(ric.loop.u[at_bound] - pdas.loop.u[at_bound])) <= 1e-9 * umax.max()
    # every step settled in the active set (no fallback) and passed the KKT check
    solver = ric.build.controller._qp["condensed"]
    assert solver.warm_solved == 80 and solver.fallbacks == 0


@pytest.mark.timeout(120)
def test_riccati_plan_is_a_kkt_point_with_bounds_active() -> None:
    """One plan with saturated inputs: the multipliers (the gradient of the cost in U,
    from an adjoint recursion independent of the Riccati factors) have the signs of the
    active bounds and vanish on the free inputs; the plan equals condensed-pdas's."""
    sc = with_overrides(BENCH, {"mpc.horizon": 40, "mpc.formulation": "sparse",
                                "mpc.solver": "riccati"})
    ctrl = build(sc).controller
    cond = build(with_overrides(BENCH, {"mpc.horizon": 40})).controller
    z0 = np.zeros(ctrl.plant.nz)
    z0[-1] = 1.0  # the reference at its phase of largest load: inputs saturate
    p, q = ctrl.plan(z0), cond.plan(z0)
    assert p.ok and q.ok
    umax = sc.input_bound()
    assert np.any(np.abs(p.u) >= umax * (1 - 1e-12))
    assert np.max(np.abs(p.u - q.u)) <= 1e-10 * umax.max()
    solver: RiccatiBoxQp = ctrl._qp["condensed"]
    mu = solver._MU
    lo, hi = solver._lo, solver._hi
    assert box_kkt_residual(mu, p.u, lo, hi) <= 1e-9
    # a wrong point fails the check: shift one free input
    u_bad = p.u.copy()
    free = np.flatnonzero((np.abs(p.u) < umax * 0.9).ravel())
    u_bad.ravel()[free[0]] += 1e-3 * umax.max()
    assert box_kkt_residual(mu + 1.0, u_bad, lo, hi) > 1e-3


@pytest.mark.timeout(240)
def test_auto_picks_pdas_for_short_and_riccati_for_long_horizons() -> None:
    """The default (formulation = solver = "auto") is condensed-pdas at N = 20 and the
    structured path at N = 500, and the result says which and why."""
    short = _run(3, horizon=20, formulation="auto", solver="auto").to_dict()
    long = _run(3, horizon=500, formulation="auto", solver="auto").to_dict()
    assert short["backend"] == "condensed-pdas"
    assert long["backend"] == "riccati"
    assert "auto" in short["backend_reason"] and "condensed-pdas" in short["backend_reason"]
    assert "riccati" in long["backend_reason"] and "1500" in long["backend_reason"]
    named = _run(2, formulation="condensed", solver="pdas").to_dict()
    assert named["backend_reason"] == "named in the scenario"
    # the rule itself, at its thresholds (small and large models)
    for cap, states in ((STRUCTURED_INPUTS_SMALL, 10), (STRUCTURED_INPUTS, 34)):
        n_at = cap // 3
        assert choose_qp_reason("auto", "auto", horizon=n_at, states=states,
                                box_only=True, inputs=3)[:2] == ("condensed", "pdas")
        assert choose_qp_reason("auto", "auto", horizon=n_at + 1, states=states,
                                box_only=True, inputs=3)[:2] == ("sparse", "riccati")
    # rate or output bounds never go to riccati
    assert choose_qp_reason("auto", "auto", horizon=500, states=10, box_only=False)[1] \
        == "osqp"


@pytest.mark.timeout(60)
def test_riccati_refuses_rate_and_output_bounds() -> None:
    with pytest.raises(ConfigError, match="riccati"):
        with_overrides(BENCH, {"mpc.formulation": "sparse", "mpc.solver": "riccati",
                               "mpc.du_max": 0.004})
    with pytest.raises(ConfigError, match="input bounds only"):
        choose_qp_reason("sparse", "riccati", horizon=20, states=10, box_only=False)


@pytest.mark.timeout(180)
def test_steps_that_do_not_settle_go_to_the_checked_osqp_fallback() -> None:
    """With one recursion allowed, the steps whose active set changes go to OSQP on the
    sparse QP (polished at 1e-9, then KKT-checked); the closed loop is the same to
    OSQP's tolerance, and the fallbacks are counted and named in the status."""
    from mbopt.mpc.backends import StructuredBackend
    from mbopt.mpc.closed_loop import run_closed_loop
    from mbopt.mpc.qp import ModelAMpc

    b = build(with_overrides(BENCH, {"mpc.formulation": "sparse", "mpc.solver": "riccati"}))
    c = b.controller
    one = ModelAMpc(c.plant, c.Q, c.R, c.settings, solver=StructuredBackend(max_iter=1))
    assert one.name == "riccati" and one.backend_reason == "solver object given"
    ref = run_closed_loop(c, b.model, cost=b.cost, steps=40)
    lp = run_closed_loop(one, b.model, cost=b.cost, steps=40)
    solver = one._qp["condensed"]
    assert solver.fallbacks > 0 and solver.warm_solved > 0
    assert solver.fallbacks + solver.warm_solved == 40
    assert lp.failed_steps == 0
    assert any("osqp_fallback: solved" in s for s in lp.status)
    assert abs(lp.closed_loop_cost - ref.closed_loop_cost) <= 1e-6 * ref.closed_loop_cost
