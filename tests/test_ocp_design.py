"""Design variables, parameters and several scenarios in one NLP, against closed forms.

The problems are chosen so that the transcription error is known:

* the double integrator with piecewise-constant controls on ``N`` equal intervals has
  the exact discrete optimum ``int a^2 dt = 12 d^2 N^2 / (N^2 - 1)`` for a rest-to-rest
  transfer over ``d`` in unit time, and both transcriptions are exact for its
  polynomial flow (RK4 on ``x'' = const``; Radau-3 on a quadratic state), so a design
  or a parameter scaling the gain gives closed-form optima that hold to Ipopt's
  tolerance (1e-8: we check 1e-6 on the design, 1e-7 relative on the cost);
* two such transfers sharing the gain, one whose cost falls and one whose cost rises
  with it, give closed-form weighted-sum and worst-case (epigraph) optima;
* ``x' = -p x + u`` with the quadratic cost is scalar LQR: its optimal cost over a
  finite horizon is the closed-form solution of the Riccati equation, and
  piecewise-constant controls converge to it at second order in the interval, which
  bounds the tolerance.
"""

import casadi as ca
import numpy as np
import pytest

from mbopt.errors import ConfigError
from mbopt.ocp import (
    Collocation,
    DesignVariables,
    MultipleShooting,
    MultiScenarioProblem,
    MultiScenarioSolver,
    OcpSolver,
    OptimalControlProblem,
    Parameters,
    solve_multi,
    solve_ocp,
)

METHODS = [MultipleShooting(), Collocation()]
IDS = [m.name for m in METHODS]


def _k(N):
    """Discrete-to-continuous ratio of the minimum-energy transfer."""
    return N**2 / (N**2 - 1)


def _transfer(N, *, gain, cost, d=1.0, design=None, parameters=None, integrals=None,
              integral_upper=None, name="transfer"):
    """Rest-to-rest transfer over ``d`` in unit time of ``x'' = gain(p) u``."""
    x, u, t = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("t")
    n_p = (design.size if design else 0) + (parameters.size if parameters else 0)
    p = ca.SX.sym("p", n_p)
    f = ca.Function("f", [x, u, t, p], [ca.vertcat(x[1], gain(p) * u)])
    lf = ca.Function("l", [x, u, t, p], [cost(u, p)])
    c = None if integrals is None else ca.Function("c", [x, u, t, p], [integrals(u, p)])
    return OptimalControlProblem(dynamics=f, running_cost=lf, mesh=np.linspace(0, 1, N + 1),
                                 x0=[0, 0], xf_lower=[d, 0], xf_upper=[d, 0],
                                 design=design, parameters=parameters, integrals=c,
                                 integral_upper=integral_upper, name=name)


def _quadratic_cost(w):
    b = ca.SX.sym("b")
    return ca.Function("Jd", [b], [w * b**2])


@pytest.mark.parametrize("method", METHODS, ids=IDS)
def test_designed_gain_of_a_double_integrator(method):
    """x'' = b u, min int u^2 + w b^2 over u and b in [0.5, 4]: int u^2 = 12 k / b^2
    (k = N^2/(N^2-1)), so b*^4 = 12 k / w and the optimum is 2 sqrt(12 k w)."""
    N, w = 12, 3.0
    design = DesignVariables(names=["b"], lower=[0.5], upper=[4.0], guess=[1.0],
                             cost=_quadratic_cost(w))
    ocp = _transfer(N, gain=lambda p: p[0], cost=lambda u, p: u**2, design=design)
    r = solve_ocp(ocp, method)
    b_star = (12 * _k(N) / w) ** 0.25
    assert r.status == "Solve_Succeeded"
    assert r.design["b"] == pytest.approx(b_star, abs=1e-6)
    assert r.cost == pytest.approx(2 * np.sqrt(12 * _k(N) * w), rel=1e-7)
    assert r.design_cost == pytest.approx(w * b_star**2, rel=1e-6)
    assert r.to_dict()["design"] == r.design


@pytest.mark.parametrize("method", METHODS, ids=IDS)
def test_design_on_its_bound_is_projected(method):
    """With b <= 1.2 < b*, the bound is active: the reported design is 1.2 exactly
    (projected after Ipopt's bound relaxation) and the cost 12 k / 1.44 + w 1.44."""
    N, w = 10, 3.0
    design = DesignVariables(names=["b"], lower=0.5, upper=1.2, cost=_quadratic_cost(w))
    r = solve_ocp(_transfer(N, gain=lambda p: p[0], cost=lambda u, p: u**2,
                            design=design), method)
    assert r.design["b"] <= 1.2 and r.design["b"] == pytest.approx(1.2, abs=1e-9)
    assert r.cost == pytest.approx(12 * _k(N) / 1.44 + w * 1.44, rel=1e-7)


@pytest.mark.parametrize("method", METHODS, ids=IDS)
def test_design_in_a_bounded_integral(method):
    """x'' = u with the energy budget int (u^2 - e) dt <= 0 and the design cost e:
    the smallest budget that allows the transfer is e* = 12 k."""
    N = 8
    e = ca.SX.sym("e")
    design = DesignVariables(names=["e"], lower=0.0, upper=100.0, guess=50.0,
                             cost=ca.Function("Jd", [e], [e]))
    ocp = _transfer(N, gain=lambda p: 1.0, cost=lambda u, p: 0 * u, design=design,
                    integrals=lambda u, p: u**2 - p[0], integral_upper=[0.0])
    r = solve_ocp(ocp, method)
    assert r.design["e"] == pytest.approx(12 * _k(N), abs=1e-6)
    assert r.integrals[0] == pytest.approx(0.0, abs=1e-6)


def _lqr_cost(p, q=1.0, r=1.0, T=2.0, x0=1.0):
    """Optimal cost of x' = -p x + u, int_0^T q x^2 + r u^2, x(0) = x0, free end: the
    closed-form solution of the scalar Riccati equation."""
    lam = np.sqrt(p**2 + q / r)
    E = np.exp(-2 * lam * T)
    return q * (1 - E) / ((lam + p) + (lam - p) * E) * x0**2


def _lqr_design(N, c):
    x, u, t, p = (ca.SX.sym(n) for n in "xutp")
    ocp = OptimalControlProblem(
        dynamics=ca.Function("f", [x, u, t, p], [-p * x + u]),
        running_cost=ca.Function("l", [x, u, t], [x**2 + u**2]),
        mesh=np.linspace(0, 2.0, N + 1), x0=[1.0],
        design=DesignVariables(names=["p"], lower=0.0, upper=5.0, guess=0.5,
                               cost=ca.Function("Jd", [p], [0.5 * c * p**2])))
    return ocp


@pytest.mark.parametrize("method", METHODS, ids=IDS)
def test_designed_decay_rate_of_a_scalar_lqr(method):
    """x' = -p x + u, min V(p) + c p^2 / 2 with V the Riccati cost. c is set so that
    p* = 1.5 (c = -V'(p*) / p*, V' by complex step of the closed form, exact to
    rounding). Piecewise-constant controls converge at second order: the error in p*
    falls by 4 per halving of the interval (bounds [3, 5]); it is 1.7e-4 at N = 20 and
    4.2e-5 at N = 40 (h = 0.05) for both transcriptions (their own integration errors,
    O(h^4) and beyond, are far smaller), checked against 1e-4; the cost's relative
    error, 1.6e-4 at N = 20, against 4e-4."""
    p_star = 1.5
    c = -np.imag(_lqr_cost(p_star + 1e-30j)) / 1e-30 / p_star
    errs = []
    for N in (20, 40):
        r = solve_ocp(_lqr_design(N, c), method)
        errs.append(abs(r.design["p"] - p_star))
        J_star = _lqr_cost(p_star) + 0.5 * c * p_star**2
        assert r.cost == pytest.approx(J_star, rel=4e-4)
    assert errs[1] < 1e-4
    assert 3 < errs[0] / errs[1] < 5, errs


def _parametrised(N):
    """x'' = b s u with design b, parameters s (scale of the gain) and w (weight of the
    design cost): int u^2 = 12 k / (b s)^2, so b*^4 = 12 k / (s^2 w) and the optimum
    is 2 sqrt(12 k w) / s."""
    bw = ca.SX.sym("b"), ca.SX.sym("w", 2)
    design = DesignVariables(names=["b"], lower=0.1, upper=10.0, guess=1.0,
                             cost=ca.Function("Jd", list(bw), [bw[1][1] * bw[0] ** 2]))
    return _transfer(N, gain=lambda p: p[0] * p[1], cost=lambda u, p: u**2, design=design,
                     parameters=Parameters(names=["s", "w"], values={"s": 1.0, "w": 3.0}))


@pytest.mark.parametrize("method", METHODS, ids=IDS)
def test_parameters_change_between_solves_without_rebuilding(method, monkeypatch):
    """Three parameter sets on one built solver give the three closed-form optima, and
    casadi.nlpsol is constructed once."""
    built = []
    real = ca.nlpsol

    def counting(*args, **kw):
        built.append(args[0])
        return real(*args, **kw)

    monkeypatch.setattr(ca, "nlpsol", counting)
    N = 10
    solver = OcpSolver(_parametrised(N), method)
    previous = None
    for s, w in ((1.0, 3.0), (2.0, 3.0), (1.0, 10.0)):
        r = solver.solve(previous, parameter_values={"s": s, "w": w})
        assert r.parameters == {"s": s, "w": w}
        assert r.design["b"] == pytest.approx((12 * _k(N) / (s**2 * w)) ** 0.25, abs=1e-6)
        assert r.cost == pytest.approx(2 * np.sqrt(12 * _k(N) * w) / s, rel=1e-7)
        previous = r  # warm start from the last solution
    assert len(built) == 1
    # defaults, and the one-shot form with values
    assert solver.solve().design["b"] == pytest.approx((4 * _k(N)) ** 0.25, abs=1e-6)
    r = solve_ocp(_parametrised(N), method, parameter_values=[2.0, 3.0])
    assert r.cost == pytest.approx(np.sqrt(12 * _k(N) * 3.0), rel=1e-7)


def test_declarations_are_checked():
    x, u, t = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("t")
    p = ca.SX.sym("p", 2)
    f4 = ca.Function("f", [x, u, t, p], [u + p[0]])
    lf = ca.Function("l", [x, u, t], [u**2])
    ok = dict(running_cost=lf, mesh=[0, 1], x0=[0])
    with pytest.raises(ConfigError, match="no design variables or parameters"):
        OptimalControlProblem(dynamics=f4, **ok)
    with pytest.raises(ConfigError, match="must be 1x1"):
        OptimalControlProblem(dynamics=f4, design=DesignVariables(["a"]), **ok)
    pr = OptimalControlProblem(dynamics=f4, design=DesignVariables(["a"]),
                               parameters=Parameters(["w"], [1.0]), **ok)
    assert (pr.n_design, pr.n_parameters, pr.n_p) == (1, 1, 2)
    assert pr.with_mesh([0, 0.5, 1]).design is pr.design
    a, w2 = ca.SX.sym("a"), ca.SX.sym("w", 2)
    with pytest.raises(ConfigError, match="second input"):
        OptimalControlProblem(dynamics=f4, parameters=Parameters(["w"], [1.0]),
                              design=DesignVariables(["a"], cost=ca.Function(
                                  "J", [a, w2], [a * w2[0]])), **ok)
    with pytest.raises(ConfigError, match="distinct"):
        DesignVariables(["a", "a"])
    with pytest.raises(ConfigError, match="must not exceed"):
        DesignVariables(["a"], lower=2, upper=1)
    with pytest.raises(ConfigError, match="scalar"):
        DesignVariables(["a", "b"], cost=ca.Function("J", [p], [p]))
    with pytest.raises(ConfigError, match="every parameter"):
        Parameters(["w", "v"], {"w": 1.0})
    with pytest.raises(ConfigError, match="unknown"):
        Parameters(["w"], [1.0]).resolve({"v": 2.0})
    f3 = ca.Function("f", [x, u, t], [u])
    with pytest.raises(ConfigError, match="no parameters"):
        solve_ocp(OptimalControlProblem(dynamics=f3, **ok), MultipleShooting(),
                  parameter_values=[1.0])


def _two_scenarios(objective, weights, w=0.5):
    """Scenario 1: x'' = b u over 1 (N = 10), J_1 = A / b^2 with A = 12 k_10; scenario 2:
    x'' = u / b over 0.5 (N = 15), J_2 = B b^2 with B = 3 k_15; design cost w b^2."""
    design = DesignVariables(names=["b"], lower=0.2, upper=5.0, guess=1.0,
                             cost=_quadratic_cost(w))
    s1 = _transfer(10, gain=lambda p: p[0], cost=lambda u, p: u**2, design=design,
                   name="gain")
    s2 = _transfer(15, gain=lambda p: 1 / p[0], cost=lambda u, p: u**2, d=0.5,
                   design=design, name="inverse gain")
    return MultiScenarioProblem([s1, s2], weights=weights, objective=objective)


@pytest.mark.parametrize("method", METHODS, ids=IDS)
def test_two_scenarios_weighted_sum(method):
    """w_1 A / b^2 + (w_2 B + w) b^2: b*^4 = w_1 A / (w_2 B + w), optimum
    2 sqrt(w_1 A (w_2 B + w)); the design cost counted once."""
    A, B, w = 12 * _k(10), 3 * _k(15), 0.5
    r = solve_multi(_two_scenarios("sum", [1.0, 2.0], w), method)
    b = (A / (2 * B + w)) ** 0.25
    assert r.status == "Solve_Succeeded"
    assert r.design["b"] == pytest.approx(b, abs=1e-6)
    assert r.cost == pytest.approx(2 * np.sqrt(A * (2 * B + w)), rel=1e-7)
    assert r.design_cost == pytest.approx(w * b**2, rel=1e-6)
    assert r.scenario_costs == pytest.approx([A / b**2, B * b**2], rel=1e-6)
    assert [s.design for s in r.scenarios] == [r.design] * 2
    assert r.scenarios[1].x[-1] == pytest.approx([0.5, 0.0], abs=1e-9)


@pytest.mark.parametrize("method", METHODS, ids=IDS)
def test_two_scenarios_worst_case_epigraph(method):
    """max(w_1 A / b^2, w_2 B b^2) + w b^2: the first term falls and the second rises
    with b, so for w < w_2 B the optimum is the kink b0^4 = w_1 A / (w_2 B), where the
    weighted costs are equal, with cost sqrt(w_1 A w_2 B) + w b0^2. The NLP is smooth
    (epigraph variable), so Ipopt's tolerance holds."""
    A, B, w = 12 * _k(10), 3 * _k(15), 0.5
    r = solve_multi(_two_scenarios("worst", [1.0, 2.0], w), method)
    b0 = (A / (2 * B)) ** 0.25
    assert r.design["b"] == pytest.approx(b0, abs=1e-6)
    assert r.cost == pytest.approx(np.sqrt(2 * A * B) + w * b0**2, rel=1e-7)
    assert r.scenario_costs[0] == pytest.approx(2 * r.scenario_costs[1], rel=1e-6)
    assert r.to_dict()["scenario_costs"] == r.scenario_costs.tolist()


def test_scenarios_must_share_the_design():
    d1 = DesignVariables(names=["b"], lower=0.2, upper=5.0)
    d2 = DesignVariables(names=["b"], lower=0.1, upper=5.0)
    s1 = _transfer(4, gain=lambda p: p[0], cost=lambda u, p: u**2, design=d1)
    s2 = _transfer(4, gain=lambda p: p[0], cost=lambda u, p: u**2, design=d2)
    with pytest.raises(ConfigError, match="must declare the design"):
        MultiScenarioProblem([s1, s2])
    with pytest.raises(ConfigError, match="weights"):
        MultiScenarioProblem([s1, s1], weights=[1.0, -1.0])
    with pytest.raises(ConfigError, match="objective"):
        MultiScenarioProblem([s1], objective="max")


@pytest.mark.parametrize("method", METHODS, ids=IDS)
def test_scenarios_with_their_own_parameters(method):
    """Two gain-scaled transfers (scales s_1, s_2, the design-cost weight w from the
    first scenario's parameters): sum 12 k / (b s_i)^2 + w b^2, so
    b*^4 = 12 k (1/s_1^2 + 1/s_2^2) / w; re-solved with other scales on one solver."""
    N = 10
    solver = MultiScenarioSolver(MultiScenarioProblem([_parametrised(N), _parametrised(N)]),
                                 method)
    for s1, s2, w in ((1.0, 2.0, 3.0), (1.0, 1.0, 6.0)):
        r = solver.solve(parameter_values=[{"s": s1, "w": w}, {"s": s2}])
        S = 1 / s1**2 + 1 / s2**2
        assert r.design["b"] == pytest.approx((12 * _k(N) * S / w) ** 0.25, abs=1e-6)
        assert r.cost == pytest.approx(2 * np.sqrt(12 * _k(N) * S * w), rel=1e-7)
        assert r.scenarios[1].parameters == {"s": s2, "w": 3.0}
