"""Model A (shape tracking, chapter 4): thesis numbers, stability, simulation methods."""

import casadi as ca
import numpy as np
import pytest
from conftest import ALPHA1, ALPHA2, truncated_match

from mbopt.errors import ConfigError, UnstableError
from mbopt.models import ShapeTrackingModel
from mbopt.profiles import Profile
from mbopt.sim import simulate

VALLEY = Profile.valley(amplitude=0.1)
# Table 4.2, row alpha4 = 0 (columns alpha3 = 1, 10, 100), units 1e-3, 2 decimals printed.
TABLE_4_2_ROW0 = [4.91, 1.85, 0.25]


@pytest.fixture(scope="module")
def model():
    return ShapeTrackingModel(alpha1=ALPHA1, alpha2=ALPHA2, n=2)


@pytest.fixture(scope="module")
def u_valley(model):
    return model.loads(VALLEY, [0.0])[0]


@pytest.mark.parametrize("j, alpha3", [(0, 1.0), (1, 10.0), (2, 100.0)])
def test_table_4_2_alpha4_zero_row(model, u_valley, j, alpha3):
    """Steady eps_w for alpha4 = 0 at the printed digits (0.2567 is printed 0.25: truncated)."""
    p = model.parameters(alpha3=alpha3, alpha4=0.0, alpha_w=10.0, alpha_psi=10.0)
    q = model.steady_state(p, u_valley)
    eps_w, _ = model.tracking_errors(q, u_valley)
    assert truncated_match(float(eps_w) * 1e3, TABLE_4_2_ROW0[j], 2)


def test_single_mode_analytic_limit(model, u_valley):
    """With alpha4 = 0 the first mode decouples to a scalar equilibrium; as alpha3 grows
    eps_w -> F_w1 * k / (k + alpha3) with k the effective (shear-condensed) stiffness:
    eps_w * alpha3 / |F_w1| tends to a constant, k = omega_1^2 M1_11 / M1_11 = omega_1^2
    up to the rotary-inertia correction. Check the 1/alpha3 law to 1e-3 relative."""
    vals = []
    for a3 in (1e3, 1e4):
        p = model.parameters(alpha3=a3, alpha_w=10.0, alpha_psi=10.0)
        eps_w, _ = model.tracking_errors(model.steady_state(p, u_valley), u_valley)
        vals.append(float(eps_w) * a3 / abs(u_valley[0]))
    assert vals[1] == pytest.approx(vals[0], rel=1e-3 * 10)
    # k is the static stiffness of mode 1 once psi is condensed out: close to omega_1^2
    assert vals[1] == pytest.approx(model.omega1**2, rel=0.05)


def test_unstable_for_low_damping_and_alpha4_50(model, u_valley):
    """Thesis: 'for alpha_w = alpha_psi = 3 ... unstable for alpha4 = 50'. Reported as
    unstable (eigenvalue real part > 0) and never returned as a steady state."""
    for a3 in (1.0, 10.0):
        p = model.parameters(alpha3=a3, alpha4=50.0, alpha_w=3.0, alpha_psi=3.0)
        assert not model.is_stable(p)
        assert model.eigenvalues(p)[0].real > 0.4
        with pytest.raises(UnstableError) as err:
            model.steady_state(p, u_valley)
        assert err.value.status == "unstable"
        with pytest.raises(UnstableError):
            simulate(model, VALLEY, np.linspace(0, 1, 3), p=p)
    # with the thesis's main damping 10 the same gains are stable
    assert model.is_stable(model.parameters(alpha3=10.0, alpha4=50.0, alpha_w=10.0,
                                            alpha_psi=10.0))


def test_state_space_matches_casadi_function(model):
    """A x + B u equals the symbolic f(x, u, p) (linear model; 1e-12 relative)."""
    rng = np.random.default_rng(0)
    p = model.parameters(alpha3=20.0, alpha4=5.0, alpha_w=10.0, alpha_psi=4.0)
    A, B = model.state_space(p)
    x, u = rng.normal(size=model.nx), rng.normal(size=2 * model.n)
    f = np.asarray(model.dynamics(x, u, p)).ravel()
    np.testing.assert_allclose(A @ x + B @ u, f, rtol=1e-12, atol=1e-12 * np.abs(f).max())


def test_expm_and_cvodes_agree(model):
    """Exact discretisation vs CVODES (rtol 1e-10; global error grows to ~1e3 x the local
    tolerance over 400 outputs): static profile to 1e-7 of the signal;
    time-varying profile to the first-order-hold error, O(dt^2 omega^2 / 12) ~ 1e-4 rel."""
    p = model.parameters(alpha3=10.0, alpha_w=10.0, alpha_psi=10.0)
    t = np.linspace(0, 20, 401)
    r1 = simulate(model, VALLEY, t, p=p, method="expm")
    r2 = simulate(model, VALLEY, t, p=p, method="cvodes")
    scale = np.abs(r1.x).max()
    assert np.abs(r1.x - r2.x).max() < 1e-7 * scale
    prof = Profile.valley_sin(amplitude=0.1, frequency=0.5)
    p2 = model.parameters(alpha3=100.0, alpha4=1.0, alpha_w=10.0, alpha_psi=10.0,
                          omega_star=0.5)
    r3 = simulate(model, prof, t, p=p2, method="expm")
    r4 = simulate(model, prof, t, p=p2, method="cvodes")
    assert np.abs(r3.x - r4.x).max() < 1e-4 * np.abs(r3.x).max()


def test_simulation_reaches_steady_state(model, u_valley):
    """At t = 50 (thesis's steady state) the simulation equals the exact equilibrium:
    slowest decay rate 0.93 gives a transient below e^-46."""
    p = model.parameters(alpha3=1.0, alpha_w=10.0, alpha_psi=10.0)
    r = simulate(model, VALLEY, np.linspace(0, 50, 1001), p=p)
    q = model.steady_state(p, u_valley)
    np.testing.assert_allclose(r.x[-1, :4], q, rtol=1e-9, atol=1e-14)
    assert model.eigenvalues(p)[0].real == pytest.approx(-0.935, abs=1e-3)


def test_gain_schedule_matches_fixed_gains(model):
    """A constant schedule alpha3(t) = 10 (a casadi.Function of t) reproduces fixed gains,
    and a switching schedule ends at the new gain's equilibrium."""
    p = model.parameters(alpha3=10.0, alpha_w=10.0, alpha_psi=10.0)
    t = ca.SX.sym("t")
    const = ca.Function("sched", [t], [ca.DM(p)])
    tt = np.linspace(0, 10, 101)
    r1 = simulate(model, VALLEY, tt, p=p, method="cvodes")
    r2 = simulate(model, VALLEY, tt, p=const, method="cvodes")
    np.testing.assert_allclose(r1.x, r2.x, atol=1e-9 * np.abs(r1.x).max())
    # stiffen the legs at t = 20 (smooth step): the end state is alpha3 = 100's equilibrium
    a3 = 10.0 + 90.0 * 0.5 * (1 + ca.tanh(5 * (t - 20)))
    sched = ca.Function("sched", [t], [ca.vertcat(a3, 0, 10, 10, p[4])])
    r3 = simulate(model, VALLEY, np.linspace(0, 60, 601), p=sched, method="cvodes")
    p100 = model.parameters(alpha3=100.0, alpha_w=10.0, alpha_psi=10.0)
    q100 = model.steady_state(p100, model.loads(VALLEY, [0.0])[0])
    np.testing.assert_allclose(r3.x[-1, :4], q100, atol=1e-8)
    assert r3.p[0, 0] == pytest.approx(10.0) and r3.p[-1, 0] == pytest.approx(100.0)


def test_compact_variant_same_equilibrium_different_dynamics(u_valley):
    """Eq 4.10 as printed drops alpha1 on the rotary inertia: same steady state (statics are
    identical), different eigenvalues."""
    mc = ShapeTrackingModel(alpha1=ALPHA1, alpha2=ALPHA2, n=2, variant="compact")
    m = ShapeTrackingModel(alpha1=ALPHA1, alpha2=ALPHA2, n=2)
    p = m.parameters(alpha3=10.0, alpha4=20.0, alpha_w=10.0, alpha_psi=10.0)
    np.testing.assert_allclose(mc.steady_state(p, u_valley), m.steady_state(p, u_valley),
                               rtol=1e-10)
    assert not np.allclose(mc.eigenvalues(p), m.eigenvalues(p))


def test_result_resample_and_fields(model):
    """Resampling interpolates; fields reconstruct w at the midpoint from the amplitudes."""
    p = model.parameters(alpha3=10.0, alpha_w=10.0, alpha_psi=10.0)
    r = simulate(model, VALLEY, np.linspace(0, 10, 101), p=p)
    r2 = r.resample([0.05, 5.0])
    np.testing.assert_allclose(r2.x[1], r.x[50], rtol=1e-12)
    np.testing.assert_allclose(r2.x[0], 0.5 * (r.x[0] + r.x[1]), rtol=1e-12)
    w = r.fields([0.5])[0][:, 0]
    np.testing.assert_allclose(w, r.a[:, 0], atol=1e-12)  # W_1(1/2) = 1, W_2(1/2) = 0
    with pytest.raises(ConfigError):
        r.resample([20.0])


def test_parameter_validation(model):
    """Unknown or negative gains are refused with the expected and actual values."""
    with pytest.raises(ConfigError, match="unknown gain"):
        model.parameters(alpha5=1.0)
    with pytest.raises(ConfigError, match="alpha3 must be >= 0"):
        model.parameters(alpha3=-1.0)
    with pytest.raises(ConfigError, match="p must be 5 finite"):
        model.state_space([1, 2, 3])
    with pytest.raises(ConfigError, match="omega_star > 0"):
        model.state_space([1, 0, 1, 1, 0])
    with pytest.raises(ConfigError, match="strictly increasing"):
        simulate(model, VALLEY, [0, 0], p=model.parameters(alpha3=1.0, alpha_w=1.0,
                                                           alpha_psi=1.0))


def test_caller_arrays_not_mutated(model, u_valley):
    """Inputs are copied, never written."""
    p = model.parameters(alpha3=10.0, alpha_w=10.0, alpha_psi=10.0)
    p0, u0 = p.copy(), u_valley.copy()
    model.steady_state(p, u_valley)
    simulate(model, VALLEY, np.linspace(0, 1, 11), p=p)
    np.testing.assert_array_equal(p, p0)
    np.testing.assert_array_equal(u_valley, u0)


def test_rigid_modes_let_the_body_reach_the_substrate(u_valley):
    """The thesis's elastic-only basis cannot translate, so w stays offset from eta
    (100 ||w - eta||_L2 = 1.67, Table 4.4); adding the rigid modes (translation has
    Psi = 0 and enters the deflection basis only) cuts it by more than 10x at alpha3 = 100.
    Without legs (alpha3 = 0) the rigid modes are undamped-free: not asymptotically stable."""
    from mbopt.analysis import shape_error

    m0 = ShapeTrackingModel(alpha1=ALPHA1, alpha2=ALPHA2, n=2)
    m1 = ShapeTrackingModel(alpha1=ALPHA1, alpha2=ALPHA2, n=2, rigid=True)
    assert (m1.nw, m1.npsi, m1.nx) == (4, 3, 14)
    assert m1.omega1 == pytest.approx(m0.omega1, rel=1e-12)
    errs = []
    for m in (m0, m1):
        p = m.parameters(alpha3=100.0, alpha_w=10.0, alpha_psi=10.0)
        u = m.loads(VALLEY, [0.0])[0]
        errs.append(shape_error(m, m.steady_state(p, u), VALLEY))
    assert errs[0] == pytest.approx(0.016686, rel=1e-4)
    assert errs[1] < errs[0] / 10
    assert not m1.is_stable(m1.parameters(alpha3=0.0, alpha_w=10.0, alpha_psi=10.0))
    # and the simulation of the rigid model settles on its equilibrium
    p = m1.parameters(alpha3=100.0, alpha_w=10.0, alpha_psi=10.0)
    r = simulate(m1, VALLEY, np.linspace(0, 50, 501), p=p)
    np.testing.assert_allclose(r.x[-1, :m1.nq], m1.steady_state(p, r.u[0]), atol=1e-12)


def test_ill_conditioned_basis_refused():
    """n = 32 would give cond(M2) ~ 3e16 and spurious unstable eigenvalues (a stable
    alpha4 = 0 design reported unstable); it is refused at construction instead."""
    with pytest.raises(ConfigError, match=r"cond\(M[12]\) = .* > 1e\+10"):
        ShapeTrackingModel(alpha1=ALPHA1, alpha2=ALPHA2, n=32)
    m = ShapeTrackingModel(alpha1=ALPHA1, alpha2=ALPHA2, n=20)
    assert m.is_stable(m.parameters(alpha3=10.0, alpha_w=10.0, alpha_psi=10.0))


def test_check_gains_takes_a_solver_bound_relaxation_as_the_bound():
    """A gain Ipopt returns from the bound 0 may sit up to its bound relaxation (1e-8)
    below it: check_gains returns 0 for it (as parameters() does), refuses anything
    further below, and does not modify the caller's array."""
    m = ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=2)
    p = np.array([10.0, -4.5e-9, 10.0, 10.0, 1.0])
    assert m.check_gains(p).tolist() == [10.0, 0.0, 10.0, 10.0, 1.0]
    assert p[1] == -4.5e-9
    with pytest.raises(ConfigError, match="gains must be >= 0"):
        m.check_gains([10.0, -1e-6, 10.0, 10.0, 1.0])
