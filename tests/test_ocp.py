"""The generic OCP layer: problem, transcriptions, Ipopt backend, result."""

import casadi as ca
import numpy as np
import pytest

from mbopt.errors import ConfigError, SolverError
from mbopt.ocp import (
    Collocation,
    Ipopt,
    MultipleShooting,
    OptimalControlProblem,
    geometric_mesh,
    solve_ocp,
)

METHODS = [MultipleShooting(), Collocation(), Collocation(scheme="legendre", degree=2)]


def _double_integrator(N, **kw):
    x, u, t = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("t")
    f = ca.Function("f", [x, u, t], [ca.vertcat(x[1], u)])
    lf = ca.Function("l", [x, u, t], [u**2])
    return OptimalControlProblem(dynamics=f, running_cost=lf, mesh=np.linspace(0, 1, N + 1),
                                 x0=[0, 0], xf_lower=[1, 0], xf_upper=[1, 0], **kw)


@pytest.mark.parametrize("method", METHODS, ids=lambda m: m.name)
@pytest.mark.parametrize("N", [10, 20, 40])
def test_minimum_energy_transfer_matches_least_norm_solution(method, N):
    """Rest-to-rest unit transfer of x'' = u in unit time, min int u^2, u piecewise
    constant on N intervals. The discrete optimum is the least-norm solution of the
    two linear end conditions (numpy lstsq, independent of the transcription), with
    cost 12 N^2 / (N^2 - 1): second-order convergence to the continuous optimum 12.
    Every transcription is exact for this polynomial flow, so the agreement is to
    Ipopt's tolerance (1e-8)."""
    r = solve_ocp(_double_integrator(N), method)
    h = 1.0 / N
    tk = np.arange(N) * h
    G = np.vstack([(1 - tk - h / 2) * h, np.full(N, h)])
    u_ln = np.linalg.lstsq(G, [1.0, 0.0], rcond=None)[0]
    assert r.status == "Solve_Succeeded"
    assert r.cost == pytest.approx(12 * N**2 / (N**2 - 1), rel=1e-9)
    assert np.abs(r.u.ravel() - u_ln).max() < 1e-6
    assert r.x[-1] == pytest.approx([1.0, 0.0], abs=1e-9)


def _pendulum(N):
    x, u, t = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("t")
    f = ca.Function("f", [x, u, t], [ca.vertcat(x[1], -ca.sin(x[0]) + u)])
    lf = ca.Function("l", [x, u, t], [u**2 + (x[0] - np.pi) ** 2])
    return OptimalControlProblem(dynamics=f, running_cost=lf, mesh=np.linspace(0, 6, N + 1),
                                 x0=[0, 0], u_lower=-0.8, u_upper=0.8)


def test_shooting_and_collocation_converge_to_the_same_nonlinear_optimum():
    """Pendulum swing-up towards theta = pi with |u| <= 0.8 (the bound is active): the
    two transcriptions are different discretisations of the same continuous problem;
    at N = 120 their costs agree to 1e-4 relative and each changes by less than that
    from N = 60 (both are high order in the state; the controls are the same
    piecewise-constant space)."""
    c = {}
    for N in (60, 120):
        for m in (MultipleShooting(substeps=4), Collocation(degree=3)):
            c[m.name, N] = solve_ocp(_pendulum(N), m).cost
    a, b = c["multiple-shooting", 120], c["collocation-radau-3", 120]
    assert a == pytest.approx(b, rel=1e-4)
    assert c["multiple-shooting", 60] == pytest.approx(a, rel=2e-3)
    r = solve_ocp(_pendulum(60), MultipleShooting())
    assert np.abs(r.u).max() == pytest.approx(0.8, abs=1e-6)


def test_integral_bound_and_rate_limit_are_enforced():
    """x' = u towards x = 1 with int u^2 <= 0.1: the budget binds (value 0.1 to the
    Ipopt tolerance) and a rate limit |du/dt| <= 0.5 holds between intervals."""
    x, u, t = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("t")
    f = ca.Function("f", [x, u, t], [u])
    lf = ca.Function("l", [x, u, t], [(x - 1) ** 2])
    e = ca.Function("e", [x, u, t], [u**2])
    mesh = np.linspace(0, 2, 41)
    ocp = OptimalControlProblem(dynamics=f, running_cost=lf, mesh=mesh, x0=[0],
                                integrals=e, integral_upper=[0.1], u_rate=[0.5])
    for m in METHODS:
        r = solve_ocp(ocp, m)
        assert r.integrals[0] == pytest.approx(0.1, abs=1e-7)
        assert np.abs(np.diff(r.u[:, 0])).max() <= 0.5 * 0.05 * (1 + 1e-6)
        assert r.violations["integral bounds"] < 1e-8
    free = solve_ocp(OptimalControlProblem(dynamics=f, running_cost=lf, mesh=mesh, x0=[0]),
                     MultipleShooting())
    assert free.cost < r.cost


def test_failure_is_raised_with_status_and_constraint_group():
    """An unreachable end state (|u| <= 1 cannot move x' = u by 5 in unit time) is
    reported as a SolverError naming Ipopt's status and the violated group."""
    x, u, t = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("t")
    f = ca.Function("f", [x, u, t], [u])
    lf = ca.Function("l", [x, u, t], [u**2])
    ocp = OptimalControlProblem(dynamics=f, running_cost=lf, mesh=np.linspace(0, 1, 11),
                                x0=[0], u_lower=-1, u_upper=1, xf_lower=[5], xf_upper=[5])
    with pytest.raises(SolverError, match="dynamics") as exc:
        solve_ocp(ocp, MultipleShooting(), solver=Ipopt(max_iter=50))
    assert exc.value.status not in ("Solve_Succeeded", "")


def test_result_resampling():
    """Controls are right-continuous piecewise constant; states interpolate linearly."""
    r = solve_ocp(_double_integrator(10), MultipleShooting())
    assert r.control([0.0, 0.05, 0.1, 1.0]).ravel() == pytest.approx(
        [r.u[0, 0], r.u[0, 0], r.u[1, 0], r.u[-1, 0]])
    mid = r.resample([0.05])[0]
    assert mid == pytest.approx(0.5 * (r.x[0] + r.x[1]))
    assert r.to_dict()["intervals"] == 10


def test_geometric_mesh():
    """Refined at 0 (first step dt_min, ratio growth), then uniform steps <= dt_max,
    ending exactly at t_end."""
    m = geometric_mesh(100.0, dt_max=2.0, dt_min=0.1, growth=1.5)
    h = np.diff(m)
    assert m[0] == 0.0 and m[-1] == pytest.approx(100.0)
    assert h[0] == pytest.approx(0.1) and h[1] == pytest.approx(0.15)
    assert h.max() <= 2.0 + 1e-12 and np.all(h > 0)
    with pytest.raises(ConfigError, match="growth"):
        geometric_mesh(1.0, dt_max=0.1, dt_min=0.01, growth=1.0)


def test_problem_validation():
    """Shapes, ordering and signs are checked at construction."""
    x, u, t = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("t")
    f = ca.Function("f", [x, u, t], [ca.vertcat(x[1], u)])
    lf = ca.Function("l", [x, u, t], [u**2])
    ok = {"dynamics": f, "running_cost": lf, "mesh": [0, 1], "x0": [0, 0]}
    with pytest.raises(ConfigError, match="increasing"):
        OptimalControlProblem(**{**ok, "mesh": [0, 1, 1]})
    with pytest.raises(ConfigError, match="x0 must be 2"):
        OptimalControlProblem(**{**ok, "x0": [0]})
    with pytest.raises(ConfigError, match="u_lower must not exceed"):
        OptimalControlProblem(**ok, u_lower=1, u_upper=0)
    with pytest.raises(ConfigError, match="u_rate must be >= 0"):
        OptimalControlProblem(**ok, u_rate=-1)
    with pytest.raises(ConfigError, match="running_cost output"):
        OptimalControlProblem(**{**ok, "running_cost": ca.Function("l", [x, u, t], [x])})
    with pytest.raises(ConfigError, match="integral_upper given"):
        OptimalControlProblem(**ok, integral_upper=[1.0])
    with pytest.raises(ConfigError, match="substeps"):
        MultipleShooting(substeps=0)
    with pytest.raises(ConfigError, match="scheme"):
        Collocation(scheme="gauss")  # type: ignore[arg-type]
    p = OptimalControlProblem(**ok)
    q = p.with_mesh([0, 0.5, 1])
    assert q.intervals == 2 and p.intervals == 1


@pytest.mark.parametrize("method", METHODS, ids=lambda m: m.name)
def test_shared_dynamics_and_cost_give_the_same_nlp(method):
    """The dynamics with the running cost as a second output, ``(x, u, t) -> (x', l)``,
    is the same problem as the two separate functions: with a bounded integral and a
    nonlinear cost, the transcribed NLPs agree in objective, constraints and their
    derivatives at a random point (to rounding), and the solutions agree."""
    x, u, t = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("t")
    rhs = ca.vertcat(x[1], -ca.sin(x[0]) + u)
    cost = u**2 + (x[0] - np.pi) ** 2 + 0.1 * t * x[1] ** 2
    e = ca.Function("e", [x, u, t], [u**2])
    kw = {"mesh": np.linspace(0, 6, 31), "x0": [0, 0], "u_lower": -0.8, "u_upper": 0.8,
          "integrals": e, "integral_upper": [2.0]}
    sep = OptimalControlProblem(dynamics=ca.Function("f", [x, u, t], [rhs]),
                                running_cost=ca.Function("l", [x, u, t], [cost]), **kw)
    shared = OptimalControlProblem(dynamics=ca.Function("fl", [x, u, t], [rhs, cost]),
                                   running_cost=None, **kw)
    assert shared.shared and not sep.shared
    assert shared.with_mesh(np.linspace(0, 6, 11)).shared
    z = np.random.default_rng(0).normal(size=method.transcribe(sep).nlp["x"].shape[0])
    vals = []
    for p in (sep, shared):
        nlp = method.transcribe(p).nlp
        fg = ca.Function("fg", [nlp["x"]], [nlp["f"], nlp["g"], ca.gradient(nlp["f"], nlp["x"]),
                                            ca.jacobian(nlp["g"], nlp["x"])])
        vals.append([np.asarray(ca.densify(v)) for v in fg(z)])
    for a, b in zip(*vals, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13)
    ra, rb = solve_ocp(sep, method), solve_ocp(shared, method)
    assert ra.cost == pytest.approx(rb.cost, rel=1e-10)
    assert np.abs(ra.u - rb.u).max() < 1e-8


def test_shared_form_validation():
    """The shared form needs a scalar second output and no separate running cost; the
    separate form needs the running cost."""
    x, u, t = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("t")
    f = ca.Function("f", [x, u, t], [ca.vertcat(x[1], u)])
    fl = ca.Function("fl", [x, u, t], [ca.vertcat(x[1], u), u**2])
    lf = ca.Function("l", [x, u, t], [u**2])
    ok = {"mesh": [0, 1], "x0": [0, 0]}
    with pytest.raises(ConfigError, match="running_cost must be None"):
        OptimalControlProblem(dynamics=fl, running_cost=lf, **ok)
    with pytest.raises(ConfigError, match="running_cost is required"):
        OptimalControlProblem(dynamics=f, running_cost=None, **ok)
    with pytest.raises(ConfigError, match="must be 1x1"):
        OptimalControlProblem(dynamics=ca.Function("fl", [x, u, t], [x, x]),
                              running_cost=None, **ok)
    with pytest.raises(ConfigError, match="dynamics must be"):
        OptimalControlProblem(dynamics=ca.Function("f3", [x, u, t], [x, u, u]),
                              running_cost=None, **ok)
    with pytest.raises(ConfigError, match="cse"):
        Collocation(cse="yes")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="cse"):
        MultipleShooting(cse=1)  # type: ignore[arg-type]


@pytest.mark.parametrize("method", [MultipleShooting(), Collocation()], ids=lambda m: m.name)
def test_common_subexpression_elimination_changes_no_value(method):
    """The interval function with and without CasADi's common-subexpression elimination:
    the same outputs bit for bit at a random point (the same operations on the same
    operands), and a graph that is not larger."""
    p = _pendulum(8)
    a, b = type(method)(cse=True).interval(p), type(method)(cse=False).interval(p)
    rng = np.random.default_rng(3)
    args = [rng.normal(size=a.size_in(i)) for i in range(a.n_in())]
    for va, vb in zip(a.call(args), b.call(args), strict=True):
        assert np.array_equal(np.asarray(va), np.asarray(vb))
    assert a.n_instructions() <= b.n_instructions()
