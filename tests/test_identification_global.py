"""Identification: global search, jittered time stamps, bounds, failed and interrupted solves."""

import os
import signal
import threading
import time
from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import differential_evolution, least_squares

from mbopt.errors import SolverError
from mbopt.identification import (
    Experiment,
    Measurements,
    identify,
    read_measurements,
    simulate_measurements,
)
from mbopt.identification.multistart import (
    MINIMUM_ATOL,
    MINIMUM_LOG_TOL,
    MINIMUM_RTOL,
    start_points,
)
from mbopt.identification.problem import SensorProblem
from mbopt.identification.uncertainty import ON_BOUND_RTOL
from mbopt.numerics.step_exponentials import StepExponentials

SENSING = Path(__file__).resolve().parents[1] / "problems" / "sensing"
FORCE = Experiment()
TORQUE = Experiment(input_kind="distributed_torque", amplitude=5.0)

#: Objectives of converged interior-point solutions agree to this relative tolerance:
#: Ipopt stops at a KKT error of 1e-12 and sits within ~1e-8 (relative) of an active
#: bound, which costs ~1e-12 of the objective (seen: 6e-13 against a polished
#: least-squares solution on the bound); 1e-9 leaves a margin of 1000.
OBJ_RTOL = 1e-9


@pytest.fixture(scope="module")
def models():
    return {"force": FORCE.model(), "torque": TORQUE.model()}


# ---------------------------------------------------------------------------- global search
#: Data sets simulated at random parameters inside the bounds (120 of them: 1-8 % noise,
#: both inputs) on which one start stops in another local minimum: the previous default
#: (multiple shooting in theta, from the geometric mean of the bounds) on 34, the
#: present single start (in log theta) on 28; 9 starts on none. The objective gaps of
#: the single start (previous, present) are: torque-4pct (0, 1.5 %), torque-8pct
#: (0.34 %, 0.34 %), force-2pct (0.90 %, 0; the previous default's fit is 0.2 % worse
#: than the truth's own).
HARD = [
    pytest.param("torque", (0.1948, 1.157, 0.1100), 0.04, 5154, True, id="torque-4pct"),
    pytest.param("torque", (0.5419, 0.1913, 0.4355), 0.08, 9439, True, id="torque-8pct"),
    pytest.param("force", (0.03180, 0.3379, 0.3419), 0.02, 4270, False, id="force-2pct"),
]


@pytest.mark.parametrize("kind, truth, noise, seed, single_fails", HARD)
def test_default_finds_the_best_fit(models, kind, truth, noise, seed, single_fails):
    """The default multistart reaches an objective no larger than the truth's own and than
    that of an independent global search (differential evolution in the log-space of
    the bounds, polished by scipy least squares with the exact Jacobian), to OBJ_RTOL,
    where a single start stops more than 0.1 % above it. It reports every start, the
    distinct minima, and the best objective."""
    ex = FORCE if kind == "force" else TORQUE
    d = simulate_measurements(ex, beta1=truth[0], beta2=truth[1], beta_mu=truth[2],
                              noise=noise, seed=seed, model=models[kind])
    prob = SensorProblem(ex, d, model=models[kind])
    single = identify(replace(ex, multistart=0), d, problem=prob)
    res = identify(ex, d, problem=prob)
    assert (single.objective > res.objective * (1 + 1e-3)) == single_fails
    r_true = prob.r(np.array(truth))
    assert res.objective <= 0.5 * float(r_true @ r_true) * (1 + OBJ_RTOL)

    lo, hi = np.log(prob.lower), np.log(prob.upper)
    de = differential_evolution(lambda u: 0.5 * float(np.sum(prob.r(np.exp(u)) ** 2)),
                                list(zip(lo, hi, strict=True)), seed=1, popsize=10,
                                maxiter=60, tol=1e-8, init="sobol", polish=False)
    pol = least_squares(prob.r, np.exp(de.x), jac=prob.J, bounds=(prob.lower, prob.upper),
                        method="trf", x_scale="jac", ftol=1e-15, xtol=1e-15, gtol=1e-15)
    f_ref = min(float(de.fun), 0.5 * float(pol.fun @ pol.fun))
    assert res.objective <= f_ref * (1 + OBJ_RTOL)

    # the default screens 65 points and stops after 3 to 9 solves; the exhaustive search
    # (screen = 0) solves from all 9 starts and must not do better
    assert res.screened == 65 and 3 <= res.starts <= 9
    full = identify(replace(ex, screen=0), d, problem=prob)
    assert res.objective <= full.objective * (1 + OBJ_RTOL)
    out = full.to_dict()
    assert out["screened"] == 0
    assert out["starts"] == out["solved"] == 1 + ex.multistart == 9
    assert out["converged_starts"] == 9
    assert out["distinct_minima"] >= 2 and len(out["minima"]) == out["distinct_minima"]
    assert out["objective"] == full.objective == out["minima"][0]["objective"]
    objs = [m["objective"] for m in out["minima"]]
    assert objs == sorted(objs) and sum(m["starts"] for m in out["minima"]) == 9
    assert out["minimum_tolerance"] == {"objective_rtol": MINIMUM_RTOL,
                                        "objective_atol_of_zero_model": MINIMUM_ATOL,
                                        "log_parameter": MINIMUM_LOG_TOL}
    # the single start's minimum is among those the multistart found (same objective
    # to the clustering tolerance)
    assert min(abs(o - single.objective) / single.objective for o in objs) <= MINIMUM_RTOL


def test_start_points_are_seeded_and_space_filling():
    """The starts: the initial point, then scrambled Sobol points in the log-space of the
    bounds; the same seed gives the same points, another seed others. Sobol balance: 8
    points put exactly 4 in each half of every log-range."""
    ex = FORCE
    lo, hi = np.array([0.01, 0.01, 0.01]), np.array([10.0, 10.0, 100.0])
    a = start_points(ex, ex.unknowns, lo, hi, seed=0)
    assert a.shape == (9, 3)
    np.testing.assert_array_equal(a, start_points(ex, ex.unknowns, lo, hi, seed=0))
    assert not np.allclose(a[1:], start_points(ex, ex.unknowns, lo, hi, seed=1)[1:])
    np.testing.assert_allclose(a[0], np.sqrt(lo * hi), rtol=1e-15)
    assert np.all((a >= lo) & (a <= hi))
    upper_half = np.log(a[1:]) > 0.5 * (np.log(lo) + np.log(hi))
    assert np.all(upper_half.sum(axis=0) == 4)
    assert start_points(replace(ex, multistart=0), ex.unknowns, lo, hi).shape == (1, 3)


# ---------------------------------------------------------------------------- jitter
def _jittered(d: Measurements, amount: float, seed: int = 0) -> Measurements:
    rng = np.random.default_rng(seed)
    ut = np.unique(d.t)
    shift = dict(zip(ut.tolist(), (ut + amount * rng.uniform(-1, 1, ut.size)).tolist(),
                     strict=True))
    return Measurements(t=np.array([shift[t] for t in d.t.tolist()]), x=d.x, w=d.w,
                        psi=d.psi)


def test_jittered_time_stamps(models):
    """1e-4 of jitter on the time stamps of ph76_force.csv makes all 101 steps distinct,
    but they share 3 exponentials (not 101). The estimate equals the unjittered one plus
    the first-order effect of the jitter, the Newton step -H^-1 g of the jittered
    objective at the unjittered estimate, to 1 % of that effect: the remainder is second
    order (seen: 5e-4 of it)."""
    d0 = read_measurements(SENSING / "ph76_force.csv")
    dj = _jittered(d0, 1e-4)
    p0 = SensorProblem(FORCE, d0, model=models["force"])
    pj = SensorProblem(FORCE, dj, model=models["force"])
    assert len(pj.grid.kinds()) == 101 and p0.n_exponentials == 1 and pj.n_exponentials <= 3
    # one start each: all 9 default starts reach the same minimum on these data
    single = replace(FORCE, multistart=0)
    r0 = identify(single, d0, problem=p0)
    rj = identify(single, dj, problem=pj)
    th0 = r0.theta

    def grad(th):
        return pj.J(th).T @ pj.r(th)

    H = np.column_stack([(grad(th0 + e) - grad(th0 - e)) / (2 * e[i])
                         for i, e in enumerate(np.diag(1e-5 * th0))])
    predicted = -np.linalg.solve(0.5 * (H + H.T), grad(th0))
    assert np.all(np.abs(predicted) > 1e-6 * th0)  # the jitter does move the estimate
    np.testing.assert_allclose(rj.theta - th0, predicted, rtol=1e-2)


def test_step_exponentials_are_exact(models):
    """The grouped exponentials (a base exponential and an exact Taylor shift for every
    nearby step) agree with scipy's expm for jittered, merely close and far-apart steps,
    to 1e-12 relative (the same accuracy as the base exponentials)."""
    prob = SensorProblem(FORCE, read_measurements(SENSING / "ph76_force_1pct.csv"),
                         model=models["force"])
    nx = prob.model.nx
    theta = np.array([0.8, 0.19, 3.76])
    A, B = prob.model.state_space(prob.full_parameters(theta))
    Zn = np.zeros((nx + 1, nx + 1))
    Zn[:nx, :nx], Zn[:nx, nx] = A, B @ prob.u0
    norm = 2.0 * np.abs(Zn).sum(axis=0).max()
    steps = [1.0, 1.0 + 7e-5, 1.0 - 1.2e-4, 1.0, 0.5, 0.5 + 3e-5, 0.5, 2.0]
    Zs = ca.MX.sym("Z", nx + 1, nx + 1)
    maps = StepExponentials(Zs, steps, norm)
    assert [base for base, _ in maps.groups] == [0.5, 1.0, 2.0]  # the frequent steps
    X = ca.MX.sym("X", nx + 1, len(steps))
    offsets = np.array([1.5e-4, -1e-4, 3e-6, 0.0, -1.6e-4, 5e-5, 1e-5, -2e-5])
    C = np.random.default_rng(1).standard_normal((3, nx))
    F = ca.Function("f", [Zs, X], [maps.advance(X, steps), maps.shift(X, offsets),
                                   maps.shifted_outputs(C, X, offsets)]
                    + [maps.matrix(h) for h in steps])
    x0 = np.random.default_rng(0).standard_normal((nx + 1, len(steps)))
    out = F(Zn, x0)
    scale = np.abs(x0).max()
    for k, h in enumerate(steps):
        E = sla.expm(Zn * h)
        np.testing.assert_allclose(np.asarray(out[3 + k]), E, atol=1e-12 * np.abs(E).max())
        np.testing.assert_allclose(np.asarray(out[0])[:, k], E @ x0[:, k],
                                   atol=1e-12 * np.abs(E).max() * scale)
        Ed = sla.expm(Zn * offsets[k])
        np.testing.assert_allclose(np.asarray(out[1])[:, k], Ed @ x0[:, k],
                                   atol=1e-12 * np.abs(Ed).max() * scale)
        np.testing.assert_allclose(np.asarray(out[2])[:, k], C @ (Ed @ x0[:, k])[:nx],
                                   atol=1e-12 * np.abs(C).max() * np.abs(Ed).max() * scale)


def _numeric_residual(prob: SensorProblem, theta: np.ndarray) -> np.ndarray:
    """The residual from scipy's expm on every measurement time as a node."""
    X = prob.states(theta)[prob.grid.index_of(prob.data.t)]
    s = np.searchsorted(prob.data.sensors, prob.data.x)
    d = prob.data
    res = [(d.w - np.einsum("ij,ij->i", X, prob.Cw[s])) / prob.scale[0]]
    if d.psi is not None:
        res.append((d.psi - np.einsum("ij,ij->i", X, prob.Cp[s])) / prob.scale[1])
    return np.concatenate(res)


@pytest.mark.parametrize("times", ["uniform", "jitter", "switch", "irregular"])
def test_residual_is_exact_for_any_time_stamps(models, times):
    """The NLP's residual equals one computed with scipy's expm from every measurement
    time as a node, to 1e-11 of the data scale, whichever grid the problem uses: the
    measurement times (uniform, irregular), or a nominal grid with shifts (jitter; jitter
    straddling the load switch at t = 20, so that the shift runs with the load on or
    off)."""
    rng = np.random.default_rng(3)
    t = np.arange(1.0, 41.0)
    if times == "jitter":
        t = t + 1e-4 * rng.uniform(-1, 1, t.size)
    elif times == "switch":
        t = t + 1e-4 * rng.uniform(-1, 1, t.size)
        t[18:21] = [19.00004, 19.99993, 20.00008]  # around t_off = 20
    elif times == "irregular":
        t = np.sort(rng.uniform(0.2, 40.0, t.size))
    x = np.repeat(t, 2)
    d = Measurements(t=x, x=np.tile([0.5, 0.75], t.size), w=rng.standard_normal(x.size),
                     psi=rng.standard_normal(x.size))
    prob = SensorProblem(FORCE, d, model=models["force"])
    b = prob.base
    np.testing.assert_allclose(b.nodes[b.node_of] + b.offset, b.times, rtol=0, atol=1e-12)
    assert np.all(np.abs(b.offset) <= 0.5 / prob._z_norm)
    assert (b.nominal is not None) == (times in ("jitter", "switch"))
    if b.nominal is not None:
        assert prob.n_exponentials <= 4 and 20.0 in b.nodes.tolist()
    for theta in ([0.8, 0.19, 3.76], [0.02, 5.0, 60.0]):
        th = np.array(theta)
        np.testing.assert_allclose(prob.r(th), _numeric_residual(prob, th), rtol=0,
                                   atol=1e-11)


# ---------------------------------------------------------------------------- bounds
@pytest.mark.parametrize("upper", [0.1, 2e-6])
def test_estimate_on_a_bound_respects_it(models, upper):
    """Noise-free data with beta2 = 0.19 and an upper bound below it: the estimate sits on
    the bound, within it (not 1e-8 outside, as after Ipopt's default bound relaxation),
    to ON_BOUND_RTOL = 1e-5 relative (the interior point stops about mu / |gradient|
    inside an active bound: 1e-8 for the bound 0.1, 1.5e-6 for 2e-6, where the model
    barely depends on beta2), and a warning says so."""
    ex = replace(FORCE, bounds={**FORCE.bounds, "beta2": (upper / 10, upper)},
                 multistart=2)
    d = simulate_measurements(ex, beta1=0.8, beta2=0.19, beta_mu=3.76, noise=0.0,
                              model=models["force"])
    res = identify(ex, d, problem=SensorProblem(ex, d, model=models["force"]))
    b2 = res.estimates["beta2"]
    assert upper * (1 - ON_BOUND_RTOL) <= b2 <= upper
    assert any("beta2" in w and "upper bound" in w for w in res.warnings)
    assert not res.identifiable


# ---------------------------------------------------------------------------- failures
class _Scripted:
    """An Ipopt solver whose status is replaced by ``status(kwargs)`` when that is not
    None (the solve itself still runs)."""

    def __init__(self, solver, status):
        self.solver, self.status, self.calls = solver, status, 0
        self._override = None

    def __call__(self, **kw):
        self.calls += 1
        self._override = self.status(kw, self.calls)
        return self.solver(**kw)

    def stats(self):
        st = dict(self.solver.stats())
        if self._override is not None:
            st["return_status"] = self._override
        return st


def _scripted(prob, status):
    solver, ns = prob.nlp_solver("single_shooting")
    wrapped = _Scripted(solver, status)
    prob._solvers["single_shooting"] = (wrapped, ns)
    return wrapped


@pytest.fixture()
def small(models):
    """Two unknowns (beta2 fixed at 1) and 160 measurements: profiles in ~1 s."""
    ex = replace(FORCE, multistart=0, unknowns=("beta1", "beta_mu"))
    d = simulate_measurements(ex, beta1=0.8, beta2=1.0, beta_mu=3.76, noise=0.005,
                              seed=2, t_end=40.0, model=models["force"])
    return ex, d, SensorProblem(ex, d, model=models["force"])


def _fixed(kw):
    return bool(np.any(np.asarray(kw["lbx"]) == np.asarray(kw["ubx"])))


def test_failed_profile_solve_raises(small):
    """A profile solve that fails, also when retried from the estimate, raises
    SolverError with Ipopt's status instead of giving an interval."""
    ex, d, prob = small
    _scripted(prob, lambda kw, n: "Maximum_Iterations_Exceeded" if _fixed(kw) else None)
    with pytest.raises(SolverError) as e:
        identify(ex, d, problem=prob, profile=True)
    assert e.value.status == "Maximum_Iterations_Exceeded" and "profile of beta1" in str(e.value)


def test_profile_solve_retried_once(small):
    """A profile solve that fails once is retried from the estimate; the intervals are the
    same as without the failure (to 1e-6 relative, brentq's xtol)."""
    ex, d, prob = small
    ref = identify(ex, d, problem=prob, profile=True).profile_ci95
    failed = []

    def status(kw, n):
        if _fixed(kw) and not failed:
            failed.append(n)
            return "Restoration_Failed"
        return None

    _scripted(prob, status)
    res = identify(ex, d, problem=prob, profile=True)
    assert failed
    np.testing.assert_allclose(res.profile_ci95, ref, rtol=1e-6)


@pytest.mark.parametrize("when", ["multistart", "profile"])
def test_user_requested_stop_is_keyboard_interrupt(small, when):
    """Ipopt's status after a Ctrl-C is a KeyboardInterrupt, not a dropped start or a
    missing interval."""
    ex, d, prob = small
    ex = replace(ex, multistart=3, screen=0)  # every start solved: the calls are counted

    def status(kw, n):
        if when == "multistart":
            return "User_Requested_Stop" if n == 2 else None
        return "User_Requested_Stop" if _fixed(kw) else None

    wrapped = _scripted(prob, status)
    with pytest.raises(KeyboardInterrupt):
        identify(ex, d, problem=prob, profile=when == "profile")
    assert wrapped.calls == (2 if when == "multistart" else 5)


def test_other_exception_status_is_a_failed_start(small):
    """NonIpopt_Exception_Thrown without a Ctrl-C (an exception inside an evaluation) is a
    failed start, reported with its status when no start converges."""
    ex, d, prob = small
    _scripted(prob, lambda kw, n: "NonIpopt_Exception_Thrown")
    with pytest.raises(SolverError) as e:
        identify(ex, d, problem=prob)
    assert e.value.status == "NonIpopt_Exception_Thrown"


@pytest.mark.skipif(os.name != "posix", reason="signals")
@pytest.mark.parametrize("profile", [False, True])
def test_ctrl_c_propagates(models, profile):
    """A real SIGINT during a multistart of 31 starts, or during the profile after a
    single start, ends identify() with KeyboardInterrupt well before the run would
    finish (either run takes several seconds on 3200 measurements; the signal comes
    0.3 s or 0.8 s in)."""
    d = simulate_measurements(FORCE, beta1=0.8, beta2=0.19, beta_mu=3.76, rate=8,
                              noise=0.04, model=models["force"])
    # screen = 0: all 31 starts are solved (the screened default stops after about 3
    # solves, which can end before the signal comes)
    ex = replace(FORCE, multistart=0 if profile else 30, screen=0)
    prob = SensorProblem(ex, d, model=models["force"])
    prob.nlp_solver(ex.transcription)
    timer = threading.Timer(0.8 if profile else 0.3, os.kill, (os.getpid(), signal.SIGINT))
    t0 = time.perf_counter()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            identify(ex, d, problem=prob, profile=profile)
    finally:
        timer.cancel()
    assert time.perf_counter() - t0 < 5.0
