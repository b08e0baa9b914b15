"""Model A (shape tracking, chapter 4) against the FE oracle and an analytic damping limit.

Two checks need no mbopt code on the reference side. They cover the terms that the
thesis-number tests cannot pin down: the leg couple ``alpha4 K3``, the shear coupling
``Kc`` and its transpose, the rotary inertia ``alpha1``, the springs ``alpha3`` and both
damping terms.

* **Spectrum.** The oracle ``tests/oracles/fe_timoshenko.fe_frequencies`` solves
  ``w_tt = (w_x - psi)_x - alpha3 w``, ``alpha1 psi_tt = psi_xx + alpha1 alpha2 (w_x - psi)``
  by finite elements. With ``alpha_psi = alpha1 alpha_w`` the damping of eq 4.8 is
  ``alpha_w / omega*`` times the mass matrix (proportional damping). So every
  undamped mode ``omega`` becomes the pair ``-zeta +- i sqrt(omega^2 - zeta^2)`` with
  ``zeta = alpha_w / (2 omega*)``, and in particular ``|lambda| = omega`` and
  ``Re lambda = -zeta``. This is an analytic limit. The free modes plus the two rigid
  modes (``rigid=True``) contain the exact modes for ``alpha3 = 0``. For
  ``alpha3 > 0`` the model is a Rayleigh-Ritz approximation from above.
* **Static shape with rotational legs.** ``fe_static`` solves eqs 4.4b,c without time
  derivatives, including ``-alpha4 psi'`` and ``-alpha4 eta''``, on 32 cubic elements.
  The model's steady state with ``rigid=True``, 12 modes, must match it.

Tolerances, and where they come from:

* FE mesh: 40 cubic elements give relative frequency errors of ``O(h^6)``. For
  ``alpha3 = 0`` the model is exact, so the measured difference, 1.4e-7 at the sixth
  elastic mode, is the FE error. Bound 1e-6.
* Rayleigh-Ritz truncation for ``alpha3 = 10`` with 8 modes: measured 2.4e-6. Bound 1e-5.
* ``Re lambda = -zeta`` is exact for proportional damping. The only error is the
  rounding of the eigen-solve, measured 1e-14 relative. Bound 1e-10. Dropping the psi
  damping moves ``Re lambda`` by 6 % of ``zeta``.
* The static FE solution on 32 cubic elements is within ~3e-6 relative of the limit:
  ``O(h^4)`` from the 2e-7 of the 64-element mesh, see ``test_model_a_fe``. The ROM
  truncation at N = 12 (measured: w 2.5e-4 / 5.3e-4, psi 1.4e-3 / 3.3e-3 for the two
  cases) dominates. The bounds are about 3x the measured values. A sign error in
  ``alpha4 K3`` gives errors of 2.7e-2 to 0.36, and a one-sided sign error in ``Kc``
  gives 0.16 to 0.85.
"""

import numpy as np
import pytest
from conftest import ALPHA1, ALPHA2
from oracles.fe_timoshenko import element_gauss, fe_frequencies, fe_static

from mbopt.models import ShapeTrackingModel
from mbopt.profiles import Profile

AMP = 0.1  # valley eta = AMP (x^2 - x), so eta'' = 2 AMP


@pytest.mark.parametrize("alpha3, bound", [(0.0, 1e-6), (10.0, 1e-5)])
def test_damped_spectrum_is_the_fe_spectrum_with_proportional_damping(alpha3, bound):
    """Eigenvalues of the model's ``A`` with ``alpha_psi = alpha1 alpha_w``: the moduli of
    the six lowest oscillatory pairs are the FE frequencies (bound: FE mesh or
    Rayleigh-Ritz, see the module docstring), and every real part is ``-zeta`` (1e-10)."""
    m = ShapeTrackingModel(alpha1=ALPHA1, alpha2=ALPHA2, n=8, rigid=True)
    aw, ws = 1.0, m.omega1
    zeta = aw / (2.0 * ws)
    p = m.parameters(alpha3=alpha3, alpha_w=aw, alpha_psi=ALPHA1 * aw, omega_star=ws)
    lam = m.eigenvalues(p)
    osc = lam[lam.imag > 1e-9]
    osc = osc[np.argsort(np.abs(osc))][:6]
    om = fe_frequencies(ALPHA1, ALPHA2, alpha3, n_elem=40, degree=3, n_modes=8)
    expected = om[2:8] if alpha3 == 0.0 else om[:6]  # free beam: two rigid modes at 0
    np.testing.assert_allclose(np.abs(osc), expected, rtol=bound)
    np.testing.assert_allclose(osc.real, -zeta, rtol=1e-10)
    if alpha3 == 0.0:  # rigid modes: lambda = 0 and -2 zeta, one pair each (eig rounding)
        real = np.sort(lam[np.abs(lam.imag) <= 1e-9].real)
        np.testing.assert_allclose(real[:2], -2 * zeta, rtol=1e-9)
        np.testing.assert_allclose(real[2:], 0.0, atol=1e-9)


def _l2(f, w):
    return float(np.sqrt(w @ f**2))


@pytest.mark.parametrize("alpha3, alpha4, bw, bp", [(10.0, 2.0, 8e-4, 4e-3),
                                                    (100.0, 5.0, 1.6e-3, 1e-2)])
def test_static_shape_with_rotational_legs_matches_fe(alpha3, alpha4, bw, bp):
    """Steady state of eq 4.8 (``rigid=True``, N = 12, loads of the valley projected by the
    model) vs the FE solution of the static eqs 4.4b,c. Relative L2 errors of ``w`` and
    ``psi`` below ``bw, bp``: about 3x the ROM truncation (module docstring)."""
    m = ShapeTrackingModel(alpha1=ALPHA1, alpha2=ALPHA2, n=12, rigid=True)
    u = m.loads(Profile.valley(amplitude=AMP), [0.0])[0]
    A, B = m.state_space(m.parameters(alpha3=alpha3, alpha4=alpha4, alpha_w=10.0,
                                      alpha_psi=10.0))
    q = np.linalg.solve(A, -B @ u)[:m.nq]  # the equilibrium does not depend on damping
    fe = fe_static(ALPHA1, ALPHA2, alpha3, alpha4, lambda x: AMP * (x**2 - x),
                   lambda x: 2 * AMP + 0 * x, n_elem=32, degree=3)
    x, w = element_gauss(64, 8)
    w_rom, _, psi_rom, _ = m.fields(q, x)
    w_fe, psi_fe = fe.W(x), fe.Psi(x)
    assert _l2(w_rom - w_fe, w) < bw * _l2(w_fe, w)
    assert _l2(psi_rom - psi_fe, w) < bp * _l2(psi_fe, w)
