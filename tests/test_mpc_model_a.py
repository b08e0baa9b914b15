"""Linear MPC of model A (mbopt.mpc): the benchmark's closed-loop cost, the QP against
cvxpy, the plant against an ODE solver, the field cost against scipy quadrature."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from mbopt.beam.galerkin import project
from mbopt.errors import ConfigError
from mbopt.jobs.mpc.run import run_mpc
from mbopt.jobs.mpc.scenario import load_mpc_scenario, mpc_scenario_from_dict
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
from mbopt.mpc.backends import OsqpBackend, QpOutcome
from mbopt.mpc.closed_loop import plot_closed_loop, run_closed_loop
from mbopt.mpc.formulation import parse_backend_name
from mbopt.profiles.profile import Profile

GAINS = {"alpha3": 100.0, "alpha4": 1.0, "alpha_w": 10.0, "alpha_psi": 10.0}
FORCES = tuple(Actuator("force", position=x) for x in (0.0, 0.5, 1.0))


def _plant(n=2, **model_options):
    m = ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=n, **model_options)
    return ModelAPlant(m, m.parameters(**GAINS), FORCES, Reference())


def _mpc(pl, *, backend="osqp", eps=1e-9, **settings):
    c = FieldCost(pl, input_weight=1e-3)
    s = MpcSettings(**{"horizon": 20, "u_lower": -0.02, "u_upper": 0.02, **settings})
    qp = (dict(zip(("formulation", "solver"), parse_backend_name(backend), strict=True))
          if isinstance(backend, str) else {"solver": backend})
    return ModelAMpc(pl.discretise(0.1), c.Q, c.R, s, eps=eps, **qp), c


@pytest.mark.timeout(240)
def test_benchmark_closed_loop_cost_n2_n8():
    """The acceptance test: the closed-loop cost of the benchmark (problems/mpc/*.toml)
    equals an independent implementation's J = 0.039121 (n = 2) and 0.028471 (n = 8,
    elastic modes only, K3 of eq 4.7b), QPs at 1e-9 with polishing; 1e-4 relative as
    specified (the two agree to the 6 digits given). The input bounds are active in most
    steps, as the benchmark states."""
    for name, J in (("benchmark_n2", 0.039121), ("benchmark_n8", 0.028471)):
        d = run_mpc(f"problems/mpc/{name}.toml").to_dict()
        assert d["closed_loop_cost"] == pytest.approx(J, rel=1e-4)
        assert d["failed_steps"] == 0 and d["status"] == "ok"
        assert d["input_bound_active_steps"] > 100  # of 200
        assert d["max_constraint_violation"] == 0.0


def test_closed_loop_cost_does_not_depend_on_mode_normalisation():
    """The cost is stated on the fields, so rescaling the modes (midpoint vs max
    normalisation) leaves J unchanged up to the QP tolerance (1e-9; 1e-7 relative
    asserted over 40 steps)."""
    Js = []
    for norm in ("midpoint", "max"):
        pl = _plant(normalization=norm)
        mpc, c = _mpc(pl)
        Js.append(run_closed_loop(mpc, pl, cost=c, steps=40).closed_loop_cost)
    assert Js[0] == pytest.approx(Js[1], rel=1e-7)


def test_plant_step_is_exact_against_ode_solver_with_profile_loads():
    """One step of the augmented discretisation (exosystem for the reference's load)
    equals integrating model A's own ODE with the loads of Profile.valley_sin (the
    existing profile projection) and held inputs by an adaptive Runge-Kutta method
    (rtol 1e-11): agreement to 1e-9 absolute on states of size ~1e-2."""
    pl = _plant()
    m, p = pl.model, pl.p
    A, B = m.state_space(p)
    Bu = pl.Bc[:m.nx]
    prof = Profile.valley_sin(amplitude=0.1, frequency=0.5)
    f = m.input_function(prof)
    u = np.array([0.01, -0.02, 0.015])
    t0, dt = 1.3, 0.1
    x0 = np.linspace(-0.01, 0.01, m.nx)

    def rhs(t, x):
        return A @ x + B @ np.asarray(f(t)).ravel() + Bu @ u

    ref = solve_ivp(rhs, (t0, t0 + dt), x0, rtol=1e-11, atol=1e-13, method="DOP853").y[:, -1]
    d = pl.discretise(dt)
    z1 = d.A @ np.r_[x0, pl.reference.sigma0(t0)] + d.B @ u
    assert np.abs(z1[:m.nx] - ref).max() < 1e-9
    assert z1[m.nx:] == pytest.approx(pl.reference.sigma0(t0 + dt), abs=1e-13)


def test_field_cost_against_scipy_quadrature_of_the_fields():
    """z'Qz equals ||w - eta||^2 + ||psi - eta_x||^2 integrated by scipy's adaptive
    quad from the model's reconstructed fields (1e-10 relative: both are converged)."""
    pl = _plant(n=3)
    c = FieldCost(pl)
    m = pl.model
    rng = np.random.default_rng(1)
    z = np.r_[0.01 * rng.standard_normal(m.nx), pl.reference.sigma0(2.0)]
    s = z[m.nx]

    def sq(x, which):
        w, _, psi, _ = (np.asarray(v).ravel()[0] for v in m.fields(z[:m.nq], [x]))
        e, ex = 0.1 * (x * x - x) * s, 0.1 * (2 * x - 1) * s
        return (w - e) ** 2 if which == "w" else (psi - ex) ** 2

    ref = sum(quad(sq, 0, 1, args=(k,), epsabs=1e-16, epsrel=1e-12)[0] for k in ("w", "psi"))
    assert float(c.tracking(z)) == pytest.approx(ref, rel=1e-10)


def test_actuator_columns_against_galerkin_projection():
    """A uniform distributed force g = 1 and torque pattern g = x give the projections
    int W_i and int x Psi_i of mbopt.beam.galerkin.project (1e-12); a point force at x_j
    gives W_i(x_j) (the mode shapes themselves)."""
    from mbopt.mpc.actuators import generalized_forces, rotation_index

    m = ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=4)
    acts = (Actuator("force_pattern", pattern="1"), Actuator("torque_pattern", pattern="x"),
            Actuator("force", position=0.25), Actuator("torque", position=0.75))
    Fw, Fp = generalized_forces(m, acts)
    ip = rotation_index(m)
    assert Fw[:, 0] == pytest.approx(project(m.basis, np.ones_like), abs=1e-12)
    assert Fp[:, 1] == pytest.approx(project(m.basis, lambda x: x, against="Psi")[ip],
                                     abs=1e-12)
    st = m.basis.state(np.array([0.25, 0.75]))
    assert Fw[:, 2] == pytest.approx(st[:, 0, 0], abs=1e-14)
    assert Fp[:, 3] == pytest.approx(st[ip, 1, 2], abs=1e-14)
    assert not Fp[:, 0].any() and not Fw[:, 1].any()


def _cvxpy_plan(mpc, z0, u_prev):
    """The same MPC stated independently in cvxpy (Clarabel)."""
    import cvxpy as cp

    q, pl, s = mpc.qp_data(), mpc.plant, mpc.settings
    N, nz, nu, nc = q["N"], q["nz"], q["nu"], q["nc"]
    Z, U = cp.Variable((N + 1, nz)), cp.Variable((N, nu))

    def quadform(x, W):
        lam, V = np.linalg.eigh(W)
        return cp.sum_squares((V * np.sqrt(np.clip(lam, 0, None))).T @ x)

    obj = sum(quadform(Z[k], mpc.Q) + quadform(U[k], mpc.R) for k in range(N))
    obj += quadform(Z[N], q["P"])
    cons = [Z[0] == z0, Z[1:].T == pl.A @ Z[:N].T + pl.B @ U.T,
            q["ulo"][None, :] <= U, q["uhi"][None, :] >= U]
    if q["du"] is not None:
        D = cp.vstack([U[0] - u_prev, U[1:] - U[:N - 1]])
        cons += [q["du"][None, :] >= D, -q["du"][None, :] <= D]
    if nc:
        E = cp.Variable((N, nc), nonneg=True)
        Y = Z[1:] @ q["C"].T
        cons += [q["yhi"][None, :] + E >= Y, q["ylo"][None, :] - E <= Y]
        obj += s.soft_penalty * cp.sum(E)
    prob = cp.Problem(cp.Minimize(obj), cons)
    prob.solve(solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    assert prob.status == "optimal"
    return U.value, prob.value


def test_first_plan_matches_cvxpy_with_soft_output_and_rate_bounds():
    """The hand-built sparse QP (OSQP at 1e-9, polished) and the same problem stated in
    cvxpy and solved by Clarabel (interior point at 1e-12): same first-step plan to 1e-6
    and same optimal value to 1e-6 relative, with active input bounds, an active input-rate
    bound and a soft deflection bound at x = 0.5 (exact l1 penalty through slacks), at a
    state reached after 15 closed-loop steps of the benchmark controller."""
    pl = _plant()
    bench, c = _mpc(pl)
    res = run_closed_loop(bench, pl, cost=c, steps=15)
    z, u_prev = res.z[-1], res.u[-1]
    C = point_outputs(pl, [0.5])
    mpc, _ = _mpc(pl, backend=OsqpBackend(eps=1e-9, max_iter=200000), du_max=0.004,
                  output_C=C, y_lower=-0.004, y_upper=0.004, soft_penalty=10.0)
    plan = mpc.plan(z, u_prev)
    Ucv, val = _cvxpy_plan(mpc, z, u_prev)
    assert plan.ok, plan.status
    assert np.abs(plan.u[0] - Ucv[0]).max() < 1e-6
    assert plan.objective == pytest.approx(val, rel=1e-6)
    assert np.abs(plan.u).max() == pytest.approx(0.02, abs=1e-9)  # input bound active
    du = np.abs(np.diff(np.vstack([u_prev, plan.u]), axis=0)).max()
    assert du == pytest.approx(0.004, abs=1e-9)  # rate bound active
    assert plan.slack.max() > 1e-6  # the soft bound is binding (softened) somewhere


def test_soft_bound_keeps_qp_feasible_and_holds_when_it_can():
    """Starting outside an output bound the QP is still feasible (slacks). With the l1
    penalty above the multipliers (rho = 10) the bound |w(0.5)| <= 0.009, just below the
    unconstrained peak 0.00997 and reachable, holds in closed loop to OSQP's tolerance
    (eps 1e-6 on states ~1e-2: 2e-6 asserted), while the unconstrained MPC exceeds it."""
    pl = _plant()
    C = point_outputs(pl, [0.5])
    free, c = _mpc(pl, horizon=10)
    soft, _ = _mpc(pl, horizon=10, output_C=C, y_lower=-0.009, y_upper=0.009,
                   soft_penalty=10.0, backend=OsqpBackend(eps=1e-6, max_iter=100000))
    r0 = run_closed_loop(free, pl, cost=c, steps=30, output_positions=[0.5])
    r1 = run_closed_loop(soft, pl, cost=c, steps=30, output_positions=[0.5], y_lower=-0.009,
                         y_upper=0.009)
    assert np.abs(r0.outputs).max() > 0.0095
    assert np.abs(r1.outputs).max() <= 0.009 + 2e-6
    assert r1.violation.max() <= 2e-6
    z_bad = pl.initial_state()
    z_bad[0] = 0.05  # w(0.5) = 0.05 (midpoint normalisation) violates the bound
    p = soft.plan(z_bad)
    assert p.ok and p.slack.max() > 0.01


def test_dare_terminal_weight_makes_the_unconstrained_plan_horizon_independent():
    """With the infinite-horizon terminal weight (DARE plus the Stein equation for the
    exosystem's cross term) the first input of the unconstrained MPC is the LQ tracker's,
    so horizons 2 and 30 agree (analytic property; 1e-7 on inputs of size ~1e-1);
    with the stage weight as terminal weight they do not."""
    pl = _plant()
    z = pl.initial_state(1.0)
    z[0] = 0.01
    u = {}
    for term in ("dare", "stage"):
        for N in (2, 30):
            mpc, _ = _mpc(pl, horizon=N, u_lower=None, u_upper=None, terminal=term)
            u[term, N] = mpc.plan(z).u[0]
    assert np.abs(u["dare", 2] - u["dare", 30]).max() < 1e-7
    assert np.abs(u["stage", 2] - u["stage", 30]).max() > 1e-4


def test_casadi_backends_give_the_osqp_plan():
    """CasADi's qpOASES (active set) and ProxQP behind the same interface give the OSQP
    plan of the benchmark QP to 1e-6 (solver tolerances 1e-9)."""
    pl = _plant()
    ref, _ = _mpc(pl)
    z = pl.initial_state(0.7)
    z[1] = 0.01
    u0 = ref.plan(z).u
    for name in ("casadi-qpoases", "casadi-proxqp"):
        mpc, _ = _mpc(pl, backend=name)
        p = mpc.plan(z)
        assert p.ok, p.status
        assert np.abs(p.u - u0).max() < 1e-6


class _FailingBackend(OsqpBackend):
    """OSQP that reports failure on chosen calls."""

    def __init__(self, fail_at):
        super().__init__(eps=1e-9)
        self.fail_at, self.calls = set(fail_at), 0

    def solve(self, lb, ub):
        out = super().solve(lb, ub)
        self.calls += 1
        if self.calls - 1 in self.fail_at:
            return replace(out, ok=False, status="forced failure")
        return out


def test_failed_step_applies_the_previous_plan_shifted():
    """A failed QP applies the previous plan's next input (exactly), two failures in a row
    the one after it; failures are counted and their status recorded; with every step
    failing the input stays zero."""
    pl = _plant()
    c = FieldCost(pl)
    be = _FailingBackend({5, 6})
    mpc = ModelAMpc(pl.discretise(0.1), c.Q, c.R, MpcSettings(horizon=20, u_lower=-0.02,
                                                               u_upper=0.02), solver=be)
    seen = {}
    orig = mpc.plan

    def spy(z, u_prev=None):
        p = orig(z, u_prev)
        seen[len(seen)] = p
        return p

    object.__setattr__(mpc, "plan", spy)
    r = run_closed_loop(mpc, pl, cost=c, steps=10)
    assert r.failed_steps == 2 and r.status[5] == "forced failure"
    assert r.u[5] == pytest.approx(seen[4].u[1], abs=0)
    assert r.u[6] == pytest.approx(seen[4].u[2], abs=0)
    assert isinstance(be.solve(*mpc.bounds(r.z[0])), QpOutcome)
    # every step failing: no plan to fall back on, the input stays zero
    dead = ModelAMpc(pl.discretise(0.1), c.Q, c.R, MpcSettings(horizon=5),
                     solver=_FailingBackend(range(100)))
    r2 = run_closed_loop(dead, pl, cost=c, steps=3)
    assert r2.failed_steps == 3 and not r2.u.any()


def test_harness_with_mismatch_delay_noise_and_scenario_errors(tmp_path):
    """A plant with 4 modes and 10 % stiffer legs, one step of delay, noise and an input
    disturbance runs from the scenario file; the projection of a plant on itself is the
    identity (1e-12); scenario errors name the key; the plot is written."""
    pl = _plant()
    assert np.abs(pl.projection_to(pl) - np.eye(pl.nz)).max() < 1e-12
    sc = load_mpc_scenario("problems/mpc/benchmark_n2.toml")
    raw = sc.document()
    raw["plant"].update(modes=4, gain_scale=1.1, delay=1, noise_std=1e-5,
                        input_disturbance=[0.001, 0.0, 0.0])
    raw["constraints"].update(positions=[0.5], y_lower=-0.02, y_upper=0.02)
    # the file's pdas solver takes no rows: the sparse QP on OSQP
    raw["mpc"].update(eps=1e-6, formulation="sparse", solver="osqp")
    res = run_mpc(mpc_scenario_from_dict(raw, name="mismatch"), overrides={"mpc.steps": 20})
    d = res.to_dict()
    assert d["plant_modes"] == 4 and d["steps"] == 20 and d["failed_steps"] == 0
    assert np.isfinite(d["closed_loop_cost"]) and d["per_step_max_s"] >= d["per_step_median_s"]
    assert res.loop.u[0] == pytest.approx(np.zeros(3), abs=0)  # delayed by one step
    out = res.plot(tmp_path / "mpc.png")
    assert out.stat().st_size > 1000
    with pytest.raises(ConfigError, match=r"mpc\.horizon"):
        mpc_scenario_from_dict({"mpc": {"horizon": 0}})
    with pytest.raises(ConfigError, match=r"mpc\.solver"):
        mpc_scenario_from_dict({"mpc": {"solver": "nope"}})
    # the former one-name key: refused, with the two keys to write instead
    with pytest.raises(ConfigError, match=r'mpc\.backend.*formulation = "condensed" and '
                                          r'solver = "qpoases"'):
        mpc_scenario_from_dict({"mpc": {"backend": "condensed-qpoases"}})
    with pytest.raises(ConfigError, match=r"does not solve the sparse QP.*condensed: daqp, "
                                          r"qpoases, pdas"):
        mpc_scenario_from_dict({"mpc": {"formulation": "sparse", "solver": "pdas"}})
    with pytest.raises(ConfigError, match="unknown key"):
        mpc_scenario_from_dict({"mpc": {"horizont": 3}})
    with pytest.raises(ConfigError, match="input_disturbance"):
        mpc_scenario_from_dict({"plant": {"input_disturbance": [0.1]}})
    assert plot_closed_loop(res.loop, tmp_path / "b.svg").exists()
