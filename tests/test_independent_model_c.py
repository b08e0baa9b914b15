"""Model C (substrate sensor, chapter 6): energy balance and substrate law, computed here.

The model assembles eq 6.17 from Galerkin matrices. This file uses none of them. It
evaluates the fields ``w = W^T a``, ``psi = Psi^T b``, ``eta = eta_bar c`` of eq 6.14 on
its own Gauss rule and checks two things.

* **Energy balance of the beam on its legs.** Multiply eq 6.10a by ``w_t`` and eq 6.10b
  by ``psi_t / (alpha1 alpha2)``, integrate, and integrate the free-end terms by parts.
  For the energy

      E = 1/2 int w_t^2 + (alpha1/s) psi_t^2 + (w_x - psi)^2 + psi_x^2 / s
                  + alpha3 (w - eta)^2 + (alpha4/s) (psi - eta_x)^2 dx,   s = alpha1 alpha2,

  this gives

      dE/dt = - (alpha_w/omega*) int w_t^2 - (alpha_psi/(omega* s)) int psi_t^2
              + F_w . a' + F_psi . b' / s
              - int [alpha3 (w - eta) eta_bar + (alpha4/s) (psi - eta_x) eta_bar'] dx c'.

  The first line is the dissipation of the damping operator. The second is the power
  of the loads and of the legs on the moving interface. A Galerkin projection keeps
  this balance exactly, so it must hold for the model to rounding. ``dE/dt`` is taken
  along the model's ``x'`` by a central difference of ``E``. ``E`` is quadratic, so
  that difference is exact up to rounding: ``eps E / h`` with ``h = 1e-3``, about 1e-12.
  The check is made at random states (bound 1e-9 of the largest power term; measured
  3e-12) and along a simulated free trajectory: ``E(T) - E(0)`` against the integral
  of the dissipation, by Simpson's rule on 8001 samples. The dissipation oscillates
  at twice the fastest frequency (omega = 29), so that rule's error is about
  ``(2 omega h)^4 / 180``, or 1e-8 with h = 6.25e-4. The bound is 1e-6 relative
  (measured: 3e-8).
* **Substrate law.** The model's ``c'`` is the one that makes the projection of eq 6.10c
  on ``eta_bar`` vanish. The projection is computed here by quadrature, with a depth
  ``d(x) = 1 + x/2`` that is not constant. Rounding only: bound 1e-11 relative
  (measured: 2e-14).

Quadrature: 64 Gauss-Legendre points on each half of ``[0, 1]``. That is exact to
rounding for two to four smooth modes.
"""

import numpy as np
import pytest
from conftest import ALPHA1, ALPHA2

from mbopt.models.sensing import SensingModel, eta_bar

_X, _W = np.polynomial.legendre.leggauss(64)
XQ = np.r_[0.25 * (_X + 1.0), 0.5 + 0.25 * (_X + 1.0)]
WQ = np.r_[0.25 * _W, 0.25 * _W]
S = ALPHA1 * ALPHA2


def depth(x):
    return 1.0 + 0.5 * np.asarray(x)


class Fields:
    """Fields and energy of model C from its modes (eq 6.14), not its matrices."""

    def __init__(self, model):
        st = model.modes.state(XQ)
        # the rotation basis: every mode whose Psi does not vanish (the rigid translation's does)
        keep = np.abs(st[:, :, 2]).max(axis=1) > 1e-12
        self.W, self.dW = st[:, :, 0], st[:, :, 1]
        self.P, self.dP = st[keep, :, 2], st[keep, :, 3]
        self.nw, self.np = self.W.shape[0], self.P.shape[0]
        assert (self.nw, self.np) == (model.nw, model.npsi)
        self.eb, self.deb = eta_bar(XQ), 2.0 * XQ - 1.0

    def split(self, x):
        """``(a, b, c, a', b')`` of one state or of a stack of states (last axis)."""
        nw, nq = self.nw, self.nw + self.np
        return (x[..., :nw], x[..., nw:nq], x[..., nq], x[..., nq + 1:nq + 1 + nw],
                x[..., nq + 1 + nw:])

    def fields(self, x):
        a, b, c, ad, bd = self.split(x)
        c = np.asarray(c)[..., None]
        return {"w": a @ self.W, "wx": a @ self.dW, "psi": b @ self.P, "psix": b @ self.dP,
                "wt": ad @ self.W, "psit": bd @ self.P, "eta": c * self.eb,
                "etax": c * self.deb}

    def energy(self, x, p):
        a3, a4 = p[3], p[4]
        f = self.fields(x)
        dens = (f["wt"] ** 2 + ALPHA1 / S * f["psit"] ** 2 + (f["wx"] - f["psi"]) ** 2
                + f["psix"] ** 2 / S + a3 * (f["w"] - f["eta"]) ** 2
                + a4 / S * (f["psi"] - f["etax"]) ** 2)
        return 0.5 * dens @ WQ

    def dissipation(self, x, p):
        aw, ap, ws = p[5], p[6], p[7]
        f = self.fields(x)
        return (aw / ws * f["wt"] ** 2 + ap / (ws * S) * f["psit"] ** 2) @ WQ

    def supplied(self, x, u, cdot, p):
        """Power of the loads and of the legs on the moving interface."""
        a3, a4 = p[3], p[4]
        _, _, _, ad, bd = self.split(x)
        f = self.fields(x)
        legs = WQ @ (a3 * (f["w"] - f["eta"]) * self.eb
                     + a4 / S * (f["psi"] - f["etax"]) * self.deb)
        return u[:self.nw] @ ad + u[self.nw:] @ bd / S - legs * cdot

    def substrate_residual(self, x, cdot, p, d):
        """Projection of eq 6.10c on eta_bar."""
        b1, b2, bm = p[0], p[1], p[2]
        f = self.fields(x)
        eta_t = cdot * self.eb
        r = (b1 * (f["w"] - f["eta"]) + bm * (f["wt"] - eta_t) - b1 * b2 * f["eta"] / d
             - bm * (b1 + b2) * eta_t / d)
        return WQ @ (self.eb * r)


@pytest.fixture(scope="module", params=["elastic", "with_rigid"])
def case(request):
    m = SensingModel(alpha1=ALPHA1, alpha2=ALPHA2, n=2, basis=request.param, depth=depth)
    p = m.parameters(beta1=2.0, beta2=0.7, beta_mu=5.0, alpha3=10.0, alpha4=10.0,
                     alpha_w=10.0, alpha_psi=10.0)
    return m, Fields(m), p


def _ddt(fun, x, xdot, h=1e-3):
    """Central difference along ``x'``: exact (up to rounding) for a quadratic ``fun``."""
    return (fun(x + h * xdot) - fun(x - h * xdot)) / (2 * h)


def test_energy_rate_is_supplied_power_minus_damping(case):
    """At random states and loads, ``dE/dt = P_supplied - D`` (module docstring), with ``E``,
    ``D`` and ``P`` from the fields and ``x'`` from :attr:`dynamics`. Bound 1e-9 of the
    largest term. Measured: 3e-12. Dropping either damping term, or flipping a sign of
    ``Kc``, ``alpha3`` or ``alpha4``, leaves an O(1) mismatch: the psi damping alone is
    8 % to 94 % of the dissipation at these states."""
    m, fl, p = case
    rng = np.random.default_rng(0)
    for _ in range(4):
        x, u = rng.normal(size=m.nx), rng.normal(size=m.nu)
        xdot = np.asarray(m.dynamics(x, u, p)).ravel()
        rate = _ddt(lambda y: fl.energy(y, p), x, xdot)
        D = fl.dissipation(x, p)
        P = fl.supplied(x, u, xdot[m.nw + m.npsi], p)
        scale = max(abs(rate), D, abs(P))
        assert rate == pytest.approx(P - D, abs=1e-9 * scale)
        assert fl.dissipation(x, p * np.r_[np.ones(6), 0.0, 1.0]) < 0.99 * D  # psi damping counts


def test_free_beam_energy_decays_by_its_dissipation_along_a_trajectory(case):
    """Free motion (no loads, no legs: alpha3 = alpha4 = 0 decouples the substrate). Along
    the model's own simulation (exact for a linear ODE), ``E(T) - E(0) = -int D dt``,
    integrated by Simpson's rule. Bound 1e-6 relative (module docstring; measured:
    3e-8). The energy falls by more than half, so the damping is really tested."""
    m, fl, p = case
    p = p.copy()
    p[3] = p[4] = 0.0
    rng = np.random.default_rng(1)
    x0 = rng.normal(size=m.nx)
    t = np.linspace(0.0, 5.0, 8001)
    X = m.simulate(p, t, np.zeros((t.size, m.nu)), x0)
    E, D = fl.energy(X, p), fl.dissipation(X, p)
    h = t[1] - t[0]
    lost = h / 3 * (D[0] + D[-1] + 4 * D[1:-1:2].sum() + 2 * D[2:-1:2].sum())
    assert E[0] - E[-1] == pytest.approx(lost, rel=1e-6)
    assert E[-1] < 0.5 * E[0]


def test_interface_rate_solves_the_projected_substrate_law(case):
    """The model's ``c'`` zeroes ``int eta_bar (eq 6.10c) dx`` with the non-uniform depth
    ``d(x) = 1 + x/2`` (rounding only: 1e-11 of the largest term; measured: 2e-14).
    Replacing ``1/d`` by ``d``, or flipping the ``beta_mu w_t`` drive, breaks it."""
    m, fl, p = case
    rng = np.random.default_rng(2)
    d = depth(XQ)
    for _ in range(4):
        x = rng.normal(size=m.nx)
        cdot = float(np.asarray(m.dynamics(x, np.zeros(m.nu), p))[m.nw + m.npsi, 0])
        r = fl.substrate_residual(x, cdot, p, d)
        scale = abs(fl.substrate_residual(x, 0.0, p, d)) + abs(cdot)
        assert abs(r) < 1e-11 * scale
