"""The condensed MPC QP (mbopt.mpc.condensed) and the warm-started box-QP active-set method
(mbopt.mpc.box_qp): against the sparse QP on OSQP, against cvxpy, and the benchmark."""

import numpy as np
import pytest

from mbopt.errors import ConfigError
from mbopt.jobs.mpc.run import run_mpc
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.mpc import (
    Actuator,
    FieldCost,
    ModelAMpc,
    ModelAPlant,
    MpcSettings,
    Reference,
    point_outputs,
)
from mbopt.mpc.backends import OsqpBackend
from mbopt.mpc.box_qp import solve_box_qp
from mbopt.mpc.closed_loop import run_closed_loop
from mbopt.mpc.condensed import condense
from mbopt.mpc.formulation import parse_backend_name

GAINS = {"alpha3": 100.0, "alpha4": 1.0, "alpha_w": 10.0, "alpha_psi": 10.0}
FORCES = tuple(Actuator("force", position=x) for x in (0.0, 0.5, 1.0))


def _plant(n=2):
    m = ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=n)
    return ModelAPlant(m, m.parameters(**GAINS), FORCES, Reference())


def _mpc(pl, backend, **settings):
    c = FieldCost(pl, input_weight=1e-3)
    s = MpcSettings(**{"horizon": 20, "u_lower": -0.02, "u_upper": 0.02, **settings})
    qp = (dict(zip(("formulation", "solver"), parse_backend_name(backend), strict=True))
          if isinstance(backend, str) else {"solver": backend})
    return ModelAMpc(pl.discretise(0.1), c.Q, c.R, s, eps=1e-9, **qp), c


def _cvxpy_first_input(mpc, z0, u_prev):
    """The MPC over states and inputs (not condensed), stated in cvxpy, Clarabel at 1e-12."""
    import cvxpy as cp

    q, pl = mpc.qp_data(), mpc.plant
    N, nz, nu, nc = q["N"], q["nz"], q["nu"], q["nc"]
    Z, U = cp.Variable((nz, N + 1)), cp.Variable((nu, N))
    Lq = np.linalg.cholesky(mpc.Q + 1e-14 * np.eye(nz))  # Q is semidefinite (exosystem)
    Lr = np.linalg.cholesky(mpc.R)
    obj = cp.sum_squares(Lq.T @ Z) + cp.sum_squares(Lr.T @ U)  # terminal = stage weight
    cons = [Z[:, 0] == z0, Z[:, 1:] == pl.A @ Z[:, :N] + pl.B @ U,
            cp.abs(U) <= 0.02]
    if q["du"] is not None:
        D = cp.hstack([cp.reshape(U[:, 0] - u_prev, (nu, 1), order="F"),
                       U[:, 1:] - U[:, :N - 1]])
        cons.append(cp.abs(D) <= q["du"][:, None])
    if nc:
        E = cp.Variable((nc, N), nonneg=True)
        Y = q["C"] @ Z[:, 1:]
        cons += [q["yhi"][:, None] + E >= Y, q["ylo"][:, None] - E <= Y]
        obj = obj + mpc.settings.soft_penalty * cp.sum(E)
    prob = cp.Problem(cp.Minimize(obj), cons)
    prob.solve(solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    assert prob.status == "optimal"
    return U.value[:, 0], prob.value


def test_condensation_reproduces_the_predicted_cost():
    """The condensed objective 1/2 U'HU + (F z0)'U + z0'c z0 equals the cost of the
    simulated prediction z_{k+1} = A z_k + B u_k for random U and z0 (an identity:
    round-off, 1e-12 relative)."""
    pl = _plant().discretise(0.1)
    rng = np.random.default_rng(3)
    nz, nu, N = pl.nz, pl.nu, 7
    Q = np.diag(rng.uniform(0.5, 2.0, nz))
    R = np.diag(rng.uniform(0.5, 2.0, nu))
    P = 3.0 * Q
    cd = condense(np.asarray(pl.A), np.asarray(pl.B), Q, R, P, horizon=N)
    z0, U = rng.normal(size=nz), rng.normal(size=(N, nu))
    z, J = z0, 0.0
    for k in range(N):
        J += z @ Q @ z + U[k] @ R @ U[k]
        z = pl.A @ z + pl.B @ U[k]
    J += z @ P @ z
    u = U.ravel()
    Jc = 0.5 * u @ cd.H @ u + (cd.F @ z0) @ u + z0 @ cd.c @ z0
    assert Jc == pytest.approx(J, rel=1e-12)
    assert np.allclose(cd.Phi[-nz:] @ z0 + cd.Gamma[-nz:] @ u, z, rtol=1e-12, atol=1e-14)


@pytest.mark.timeout(120)
def test_condensed_active_set_backends_match_cvxpy_with_rate_and_soft_output_bounds():
    """DAQP and qpOASES on the condensed QP, with an active input bound, an active rate
    bound and a softened deflection bound at x = 0.5, give the first input and the optimal
    value of the non-condensed problem stated in cvxpy (Clarabel at 1e-12): 1e-7 on
    inputs of size 2e-2 and 1e-7 relative on the value (active-set solutions are exact;
    the margin is Clarabel's tolerance)."""
    pl = _plant()
    bench, c = _mpc(pl, OsqpBackend(eps=1e-9))
    res = run_closed_loop(bench, pl, cost=c, steps=15)
    z, u_prev = res.z[-1], res.u[-1]
    C = point_outputs(pl, [0.5])
    kw = {"du_max": 0.004, "output_C": C, "y_lower": -0.004, "y_upper": 0.004,
          "soft_penalty": 10.0}
    u_ref, val = _cvxpy_first_input(_mpc(pl, "osqp", **kw)[0], z, u_prev)
    for name in ("condensed-daqp", "condensed-qpoases"):
        mpc, _ = _mpc(pl, name, **kw)
        p = mpc.plan(z, u_prev)
        assert p.ok, (name, p.status)
        assert np.abs(p.u[0] - u_ref).max() < 1e-7, name
        assert p.objective == pytest.approx(val, rel=1e-7), name
        # input bound active (held to the solvers' round-off on the bound, 1e-10)
        assert np.abs(p.u).max() == pytest.approx(0.02, abs=1e-10)
        assert p.slack.max() > 1e-6  # the soft bound is binding somewhere
        # the predicted states are the dynamics' (condensation, round-off)
        assert np.allclose(p.z[1:], p.z[:-1] @ mpc.plant.A.T + p.u @ mpc.plant.B.T,
                           rtol=1e-10, atol=1e-13)


@pytest.mark.timeout(240)
def test_warm_started_active_set_equals_the_sparse_qp_closed_loop():
    """The benchmark (problems/mpc/benchmark_n{2,8}.toml, whose backend is the condensed
    QP with the warm-started primal-dual active-set method; its J is checked against the
    independent implementation in test_mpc_model_a.py) gives the same closed loop as the
    sparse QP on OSQP at 1e-9 (1e-8 relative on J: both exact to their tolerance), and
    the shifted previous active set is right in most steps (median one linear solve)."""
    for name in ("benchmark_n2", "benchmark_n8"):
        ref = run_mpc(f"problems/mpc/{name}.toml", overrides={
            "mpc.steps": 40, "mpc.formulation": "sparse", "mpc.solver": "osqp"}).to_dict()
        r = run_mpc(f"problems/mpc/{name}.toml", overrides={"mpc.steps": 40})
        assert r.to_dict()["backend"] == "condensed-pdas"
        assert r.to_dict()["closed_loop_cost"] == pytest.approx(ref["closed_loop_cost"],
                                                                 rel=1e-8)
        assert np.median(r.loop.iterations) == 1
        cond = r.build.controller._qp["condensed"]
        assert cond.warm_solved + cond.fallbacks == 40 and cond.warm_solved >= 36


def test_fallback_to_daqp_when_the_active_set_does_not_settle(monkeypatch):
    """When the warm-started method gives up, DAQP solves the step: the plan is the same
    (exact active-set solutions; 1e-10) and the fallback is counted."""
    import mbopt.mpc.condensed as cmod

    pl = _plant()
    z = pl.initial_state(0.7)
    z[1] = 0.01
    ref, _ = _mpc(pl, "condensed-daqp")
    u_ref = ref.plan(z).u
    mpc, _ = _mpc(pl, "condensed-pdas")
    real = cmod.solve_box_qp
    monkeypatch.setattr(cmod, "solve_box_qp",
                        lambda *a, **k: real(*a, **{**k, "max_iter": 0}))
    p = mpc.plan(z)
    cond = mpc._qp["condensed"]
    assert p.ok and cond.fallbacks == 1 and cond.warm_solved == 0
    assert np.abs(p.u - u_ref).max() < 1e-10
    monkeypatch.setattr(cmod, "solve_box_qp", real)
    p2 = mpc.plan(z)
    assert p2.ok and cond.warm_solved == 1 and np.abs(p2.u - u_ref).max() < 1e-10


def test_box_qp_against_cvxpy_from_cold_and_from_a_wrong_guess():
    """Random strictly convex box QPs (n = 30, about half the bounds active, one-sided
    and infinite bounds included): the active-set solution equals Clarabel's at 1e-12 to
    1e-7, from no guess and from the opposite guess; with one iteration allowed from a
    wrong guess it reports non-convergence rather than a wrong answer."""
    import cvxpy as cp

    rng = np.random.default_rng(11)
    for trial in range(5):
        n = 30
        M = rng.normal(size=(n, n))
        H = M @ M.T + 0.5 * np.eye(n)
        g = rng.normal(size=n) * 30
        lo, hi = -np.ones(n), np.ones(n)
        lo[:3], hi[3:5] = -np.inf, np.inf
        x = cp.Variable(n)
        cons = [x[i] >= lo[i] for i in range(n) if np.isfinite(lo[i])]
        cons += [x[i] <= hi[i] for i in range(n) if np.isfinite(hi[i])]
        cp.Problem(cp.Minimize(0.5 * cp.quad_form(x, cp.psd_wrap(H)) + g @ x),
                   cons).solve(solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12,
                               tol_feas=1e-12)
        r = solve_box_qp(H, g, lo, hi, max_iter=50)
        assert r.converged, trial
        assert np.abs(r.x - x.value).max() < 1e-7
        assert r.lower.sum() + r.upper.sum() > 5  # bounds are active
        r2 = solve_box_qp(H, g, lo, hi, lower=r.upper, upper=r.lower, max_iter=50)
        assert r2.converged and np.abs(r2.x - x.value).max() < 1e-7
        r3 = solve_box_qp(H, g, lo, hi, lower=r.upper, upper=r.lower, max_iter=1)
        assert not r3.converged


def test_warm_started_backend_refuses_constraint_rows():
    """The pdas solver handles input bounds only: a rate bound is a clear error naming the
    solver to use instead."""
    pl = _plant()
    with pytest.raises(ConfigError, match=r"input bounds only.*solver = \"daqp\""):
        _mpc(pl, "condensed-pdas", du_max=0.004)


@pytest.mark.timeout(180)
def test_deflection_bound_scenario_solves_every_step_and_holds_the_bound():
    """problems/mpc/deflection_bound.toml (active soft bound |w(0.5)| <= 0.009 and an
    active rate bound): condensed qpOASES and DAQP solve every step, agree on J to 1e-8
    relative (exact active-set solutions, KKT-checked) and hold the bound on the plant to
    1e-9 (the exact penalty is above the multipliers, so the slack is zero)."""
    J = {}
    for be in ("condensed-qpoases", "condensed-daqp"):
        form, solver = parse_backend_name(be)
        r = run_mpc("problems/mpc/deflection_bound.toml", overrides={
            "mpc.steps": 60, "mpc.formulation": form, "mpc.solver": solver})
        d = r.to_dict()
        assert d["failed_steps"] == 0, be
        assert np.abs(r.loop.outputs).max() <= 0.009 + 1e-9
        assert np.abs(r.loop.outputs).max() > 0.009 - 1e-6  # the bound is active
        du = np.abs(np.diff(np.vstack([np.zeros(3), r.loop.u]), axis=0)).max()
        assert du == pytest.approx(0.004, abs=1e-9)  # the rate bound is active
        J[be] = d["closed_loop_cost"]
    assert J["condensed-daqp"] == pytest.approx(J["condensed-qpoases"], rel=1e-8)


@pytest.mark.timeout(120)
def test_one_input_bound_per_actuator():
    """mpc.u_max may give one bound per actuator: the middle force limited to 0.005 is
    held to round-off (1e-12) while the others reach 0.02, the condensed and the sparse
    QP give the same closed loop (1e-8 relative), and a list of the wrong length is a
    ConfigError naming the expected count."""
    from mbopt.jobs.mpc.scenario import load_mpc_scenario, mpc_scenario_from_dict

    raw = load_mpc_scenario("problems/mpc/benchmark_n2.toml").document()
    raw["mpc"]["u_max"] = [0.02, 0.005, 0.02]
    sc = mpc_scenario_from_dict(raw, name="per_input")
    assert sc.input_bound().tolist() == [0.02, 0.005, 0.02]
    r = run_mpc(sc, overrides={"mpc.steps": 30})
    u = np.abs(r.loop.u).max(axis=0)
    assert u[1] == pytest.approx(0.005, abs=1e-12)
    assert u[0] == pytest.approx(0.02, abs=1e-12)
    ref = run_mpc(sc, overrides={"mpc.steps": 30, "mpc.formulation": "sparse",
                              "mpc.solver": "osqp"}).to_dict()["closed_loop_cost"]
    assert r.to_dict()["closed_loop_cost"] == pytest.approx(ref, rel=1e-8)
    raw["mpc"]["u_max"] = [0.02, 0.01]
    with pytest.raises(ConfigError, match=r"mpc\.u_max must be one number or 3 numbers"):
        mpc_scenario_from_dict(raw)


def test_auto_picks_the_measured_fastest_combination():
    """formulation = solver = "auto" (what a file naming neither gets) is the benchmark's
    fast path: with input bounds only the condensed QP on pdas up to N nu = 600 (small
    models; 1500 on larger ones) and the Riccati-structured sparse path beyond (the
    crossing of
    docs/reports/mpc_horizon.csv); with rate or output bounds the condensed QP on daqp, or
    the sparse QP on OSQP for long horizons on small models; a named solver takes the
    formulation it has. An NMPC/RTI scenario refuses the linear MPC's QP keys."""
    from mbopt.jobs.mpc.build import build
    from mbopt.jobs.mpc.scenario import mpc_scenario_from_dict

    def label(**mpc):
        return build(mpc_scenario_from_dict({"mpc": mpc})).controller.name

    assert label() == "condensed-pdas"
    assert label(du_max=0.004) == "condensed-daqp"
    assert label(horizon=200) == "condensed-pdas"  # N nu = 600 <= 600 (10 states)
    assert label(horizon=201) == "riccati"  # N nu > 600: the step linear in N wins
    assert label(horizon=120, du_max=0.004) == "osqp"  # rate bound: sparse QP on OSQP
    assert label(solver="qpoases") == "condensed-qpoases"
    assert label(solver="proxqp") == "casadi-proxqp"
    assert label(formulation="sparse") == "riccati"
    assert label(formulation="sparse", du_max=0.004) == "osqp"
    assert build(mpc_scenario_from_dict({"beam": {"modes": 8}, "mpc": {"horizon": 201}})
                 ).controller.name == "condensed-pdas"  # 34 states: condensed up to N nu 1500
    with pytest.raises(ConfigError, match=r"mpc\.solver is the linear MPC's QP"):
        mpc_scenario_from_dict({"controller": {"kind": "nmpc"}, "mpc": {"solver": "osqp"}})


def test_box_qp_failures_are_named():
    from mbopt.mpc.backends import conic_status
    from mbopt.mpc.box_qp import solve_box_qp

    H = np.array([[1.0, 0.0], [0.0, 0.0]])  # singular free block
    r = solve_box_qp(H, np.ones(2), np.full(2, -1.0), np.full(2, 1.0))
    assert not r.converged and r.status == "singular"
    H = np.array([[1.0, 0.9], [0.9, 1.0]])
    r = solve_box_qp(H, np.array([5.0, -5.0]), np.full(2, -1.0), np.full(2, 1.0), max_iter=1)
    assert not r.converged and r.status == "max_iterations"
    assert solve_box_qp(H, np.zeros(2), np.full(2, -1.0), np.full(2, 1.0)).status == "solved"
    assert conic_status("daqp", {"return_status": 0}) == "setup_failed"
    assert conic_status("daqp", {"return_status": 7}) == "exit_7"
