"""The exact tracking cost against an independent time simulation and its own pieces."""

import numpy as np
import pytest

from mbopt.design.exact_cost import ExactCost
from mbopt.design.matrices import DesignSystem, segment_matrices
from mbopt.design.segments import FieldDesign, SegmentDesign
from mbopt.design.simulate import simulated_cost
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.profiles.profile import Profile

K = 4


@pytest.fixture(scope="module")
def system():
    m = ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=2)
    d = SegmentDesign(segments=K, alpha3=FieldDesign("alpha3", K, 1.0, 100.0),
                      alpha4=FieldDesign("alpha4", K, 0.0, 50.0))
    return DesignSystem(segment_matrices(m, d), (10.0, 10.0, 0.5)), d


def _x():
    return np.array([80.0, 30.0, 55.0, 95.0, 3.0, 12.0, 0.0, 7.0])


def test_exact_cost_equals_simulation(system):
    """Van Loan against Radau (rtol 1e-11 on the cost state): agreement to 1e-8."""
    sysm, d = system
    prof = Profile.valley(amplitude=0.1)
    ec = ExactCost(system=sysm, profile=prof, t_end=50.0, weight_psi=0.3,
                   weight_terminal=0.7, design_bound=d.upper)
    exact = ec.value(_x())
    sim = simulated_cost(sysm, prof, _x(), t_end=50.0, weight_psi=0.3, weight_terminal=0.7)
    assert abs(exact - sim) <= 1e-8 * sim
    # the CasADi graph computes the same number (both are exact to rounding)
    assert abs(float(ec.function()(_x())) - exact) <= 1e-11 * exact


def test_gradient_matches_central_differences(system):
    sysm, d = system
    ec = ExactCost(system=sysm, profile=Profile.valley(amplitude=0.1), t_end=50.0,
                   weight_psi=0.3, design_bound=d.upper)
    import casadi as ca
    f = ec.function()
    c = ca.MX.sym("c", 2 * K)
    grad = np.asarray(ca.Function("g", [c], [ca.gradient(f(c), c)])(_x())).ravel()
    h = 1e-4
    for j in (0, 5):
        e = np.zeros(2 * K)
        e[j] = h
        fd = (ec.value(_x() + e) - ec.value(_x() - e)) / (2 * h)
        # central differences: error O(h^2 f''') ~ 1e-8 relative here
        assert abs(fd - grad[j]) <= 1e-6 * max(abs(grad[j]), 1e-12) + 1e-14


def test_time_varying_profile_converges_as_h_squared(system):
    """FOH between profile samples: exact for the interpolated profile, O(h^2) off the
    true one (the simulation evaluates the true sine)."""
    sysm, d = system
    prof = Profile.valley_sin(amplitude=0.1, frequency=0.5)
    T = 4 * np.pi
    sim = simulated_cost(sysm, prof, _x(), t_end=T)
    errs = []
    for n in (50, 100, 200):
        ec = ExactCost(system=sysm, profile=prof, t_end=T, design_bound=d.upper, samples=n)
        errs.append(abs(ec.value(_x()) - sim) / sim)
    assert errs[2] < 1e-3
    assert 3.0 < errs[0] / errs[1] < 5.0 and 3.0 < errs[1] / errs[2] < 5.0
