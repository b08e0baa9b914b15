"""Model B (floating frame, chapter 5) and the passivity law against independent derivations.

The model builds its kinetic energy in CasADi and takes the mass matrix, the Christoffel
matrix and the potential forces by CasADi's automatic differentiation of that one
expression. None of that is used here. This file

* writes the placement of eqs 5.1, 5.5 and 5.7 in numpy,
  ``chi = d + R(theta) [(X1 - delta + u - X2 psi) E1 + (w + X2) E2]``, and gets its
  Jacobian by the complex step ``Im chi(z + i h e_j) / h``. That derivative is exact
  to rounding, because there is no subtraction. The mass matrix is then
  ``M = int J0^T J0 + alpha2 J1^T J1 dX1``, with ``chi = chi0 + X2 chi1`` and
  ``int X2 dA = 0``, ``int X2^2 dA = I`` (eq 5.21);
* takes the Christoffel symbols ``c_kij = (dM_kj/dz_i + dM_ki/dz_j - dM_ij/dz_k) / 2``
  by central differences of that mass matrix. It also checks Lagrange's form
  ``C v = d/dt(M) v - dT/dz`` with ``d/dt M`` and ``dT/dz`` by central differences;
* writes the strain energy of eqs 5.31-5.32,
  ``1/2 int alpha1 u'^2 + (w' - psi)^2 + alpha1 alpha2 psi'^2``, in numpy and takes
  its gradient by central differences. The energy is quadratic, so the central
  difference is exact up to rounding;
* checks that the equations of motion balance the generalised forces,
  ``M v' + C v + dV/dz = tau``;
* checks that the passivity law of eq 5.72 closes the loop to the error dynamics of
  eq 5.75, ``Mx beta' + (Cx + L) beta = 0`` with ``beta = gamma' + Lambda gamma`` and
  ``gamma = xi_d - xi``, at random states. The blocks ``Mx, Cx`` are the complex-step
  ones and the target is checked against a finite difference in time;
* checks the quasi-static deformation of eq 5.76 against a projection written here:
  my own stiffness, ``H`` and closest points on the closed form of eq 5.80.

The modal shapes are the one input shared with the model. They are rebuilt from
:class:`ModalBasis`, and the test checks that they equal the model's.
Quadrature: 64 Gauss-Legendre points on ``[0, 1]``. The model uses 4 panels of 12.
Both rules are exact to rounding for these smooth modes (n <= 2, omega < 10).

Tolerances (each one says where its size comes from):

* complex-step mass: rounding and the two quadratures only, ``1e-11 max|M|``
  (measured: 2e-13);
* central differences with ``h = 1e-5``: the truncation ``h^2 / 6 |M'''|`` is about
  2e-11, and the rounding ``eps |M| / h`` is about 2e-11. Bound: ``1e-8`` of the size
  of the terms (measured: 2e-11);
* closed-loop residual: the same finite differences, multiplied by the gains (|L| <= 21)
  and by the target's own central differences in ``s`` (``h = 1e-4``, truncation
  ``~1e-9``). Bound: ``1e-8`` of the size of the terms (measured: 3e-12);
* quasi-static deformation: the closest points are solved to ``|ds| < 1e-14`` here and to
  the library's Newton tolerance 1e-12 there; bound ``1e-8`` relative (measured: 2e-13).
"""

import numpy as np
import pytest
from scipy.interpolate import CubicHermiteSpline
from scipy.optimize import brentq

from mbopt.beam.groups import Groups
from mbopt.beam.modes import ModalBasis
from mbopt.control import PathFollowing
from mbopt.geometry import PlanarCurve
from mbopt.models.floating import FloatingFrameModel

H_CS = 1e-30  # complex step: no subtraction, so any tiny step is exact to rounding
H_FD = 1e-5  # central differences of the (rounding-exact) complex-step mass matrix
XQ, WQ = np.polynomial.legendre.leggauss(64)
XQ, WQ = 0.5 * (XQ + 1.0), 0.5 * WQ


class Lagrangian:
    """Kinetic and strain energy of model B in numpy, from the placement map."""

    def __init__(self, model: FloatingFrameModel):
        self.m = model
        n = model.n
        g4 = Groups.from_chapter5(model.alpha1, model.alpha2)
        basis = ModalBasis(alpha1=g4.alpha1, alpha2=g4.alpha2, alpha3=model.alpha3, n=n,
                           normalization="max")
        # the one shared input: the modal shapes. Check that they are the model's.
        U_m, W_m, P_m = model.shapes
        np.testing.assert_allclose(basis.W(model.nodes), W_m, atol=1e-13)
        np.testing.assert_allclose(basis.Psi(model.nodes), P_m, atol=1e-13)
        self.basis = basis
        st = basis.state(XQ)
        i = np.arange(1, n + 1)[:, None]
        self.U, self.dU = np.cos(i * np.pi * XQ), -i * np.pi * np.sin(i * np.pi * XQ)
        self.W, self.dW, self.P, self.dP = (st[:, :, k] for k in range(4))
        np.testing.assert_allclose(np.cos(i * np.pi * model.nodes), U_m, atol=1e-13)

    def split(self, z):
        n = self.m.n
        return z[0], z[1], z[2], z[3:3 + n], z[3 + n:3 + 2 * n], z[3 + 2 * n:]

    def placement(self, z):
        """``chi0`` and ``chi1`` (``chi = chi0 + X2 chi1``) at the nodes, shape (nodes, 2).
        Works for complex ``z`` (complex step)."""
        d1, d2, th, qu, qw, qp = self.split(z)
        e1 = np.array([np.cos(th), np.sin(th)])
        e2 = np.array([-np.sin(th), np.cos(th)])
        d = d1 * e1 + d2 * e2 if self.m.frame == "body" else np.array([d1, d2])
        u, w, p = qu @ self.U, qw @ self.W, qp @ self.P
        chi0 = d[None, :] + (XQ - self.m.delta + u)[:, None] * e1 + w[:, None] * e2
        chi1 = -p[:, None] * e1 + e2[None, :]
        return chi0, chi1

    def jacobians(self, z):
        """Complex-step Jacobians of ``chi0`` and ``chi1``, shape (nodes, 2, nz)."""
        z = np.asarray(z, dtype=float)
        cols0, cols1 = [], []
        for j in range(z.size):
            zc = z.astype(complex)
            zc[j] += 1j * H_CS
            c0, c1 = self.placement(zc)
            cols0.append(c0.imag / H_CS)
            cols1.append(c1.imag / H_CS)
        return np.stack(cols0, axis=-1), np.stack(cols1, axis=-1)

    def mass(self, z):
        J0, J1 = self.jacobians(z)
        return (np.einsum("q,qai,qaj->ij", WQ, J0, J0)
                + self.m.alpha2 * np.einsum("q,qai,qaj->ij", WQ, J1, J1))

    def kinetic(self, z, v):
        return 0.5 * v @ self.mass(z) @ v

    def strain(self, z):
        m = self.m
        _, _, _, qu, qw, qp = self.split(z)
        up, shear, curv = qu @ self.dU, qw @ self.dW - qp @ self.P, qp @ self.dP
        return 0.5 * WQ @ (m.alpha1 * up**2 + shear**2 + m.alpha1 * m.alpha2 * curv**2)

    def dmass(self, z):
        """``dM/dz_i`` by central differences, shape (nz, nz, nz), last axis ``i``."""
        out = []
        for i in range(z.size):
            e = np.zeros(z.size)
            e[i] = H_FD
            out.append((self.mass(z + e) - self.mass(z - e)) / (2 * H_FD))
        return np.stack(out, axis=-1)

    def christoffel(self, z, v, rows=None):
        """``C_kj = sum_i c_kij v_i`` from finite differences of the mass matrix. With
        ``rows`` only those coordinates (the rigid block at frozen deformation)."""
        idx = np.arange(z.size) if rows is None else np.asarray(rows)
        dM = self.dmass(z)[np.ix_(idx, idx, idx)]  # dM[k, j, i] = dM_kj / dz_i
        c = 0.5 * (dM + dM.transpose(0, 2, 1) - dM.transpose(2, 1, 0))
        return c @ v[idx]

    def coriolis_force(self, z, v):
        """Lagrange's form ``C v = (d/dt M) v - dT/dz`` by central differences."""
        Mdot = (self.mass(z + H_FD * v) - self.mass(z - H_FD * v)) / (2 * H_FD)
        dT = np.array([(self.kinetic(z + H_FD * e, v) - self.kinetic(z - H_FD * e, v))
                       / (2 * H_FD) for e in np.eye(z.size)])
        return Mdot @ v - dT

    def strain_gradient(self, z):
        h = 1e-3  # quadratic energy: the central difference is exact up to rounding
        return np.array([(self.strain(z + h * e) - self.strain(z - h * e)) / (2 * h)
                         for e in np.eye(z.size)])


@pytest.fixture(scope="module", params=["fixed", "body"])
def pair(request):
    m = FloatingFrameModel(n=2, frame=request.param, alpha3=0.5)
    return m, Lagrangian(m)


def _states(nz, k, seed):
    rng = np.random.default_rng(seed)
    for _ in range(k):
        z = rng.normal(scale=0.3, size=nz)
        z[2] = rng.uniform(-np.pi, np.pi)
        yield z, rng.normal(scale=0.5, size=nz)


def test_mass_matrix_equals_the_complex_step_kinetic_energy(pair):
    """Model mass matrix vs ``int J0^T J0 + alpha2 J1^T J1`` (complex-step Jacobians of the
    placement): equal to rounding, 1e-11 max|M| (measured: 2e-13). The kinetic energy
    of :attr:`energy` is ``v^T M v / 2`` of the same matrix (rounding: 1e-12)."""
    m, lag = pair
    for z, v in _states(m.nz, 4, 0):
        M = lag.mass(z)
        np.testing.assert_allclose(np.asarray(m.mass(z)), M, rtol=0, atol=1e-11 * abs(M).max())
        assert float(m.energy(z, v)[0]) == pytest.approx(0.5 * v @ M @ v, rel=1e-12)


def test_christoffel_matrix_from_finite_differences_of_the_mass(pair):
    """The whole Christoffel matrix (the passivity law applies it to vectors other than
    ``v``, so ``C v`` is not enough) against ``c_kij v_i`` from central differences of the
    complex-step mass matrix. Bound 1e-8 of max|C| + |v|. Central differences with
    h = 1e-5 have truncation and rounding errors of about 2e-11; measured: 2e-11.
    A transposed C is off by 0.17-0.9 of that scale (the skew test cannot see it)."""
    m, lag = pair
    for z, v in _states(m.nz, 3, 1):
        C = np.asarray(m.coriolis(z, v))
        Cfd = lag.christoffel(z, v)
        scale = abs(Cfd).max() + abs(v).max()
        np.testing.assert_allclose(C, Cfd, rtol=0, atol=1e-8 * scale)
        assert abs(C - C.T).max() > 1e-3 * scale  # not symmetric, so a transpose is visible


def test_coriolis_force_is_lagrange_d_dt_of_momentum_minus_dT_dz(pair):
    """``C(z, v) v = (d/dt M) v - dT/dz``, Lagrange's equations with ``v'`` = 0. Both
    derivatives on the right are central differences (h = 1e-5) of the complex-step
    energy. Bound 1e-8 of the size of the terms (measured: 2e-11)."""
    m, lag = pair
    for z, v in _states(m.nz, 3, 2):
        lhs = np.asarray(m.coriolis(z, v)) @ v
        rhs = lag.coriolis_force(z, v)
        np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-8 * (abs(rhs).max() + v @ v))


def test_equations_of_motion_balance_the_generalised_forces(pair):
    """``x' = dynamics(x, tau)`` satisfies ``M v' + C v + dV/dz = tau`` with every term
    computed here: M by the complex step, ``C v`` by Lagrange's form, ``dV/dz`` by
    central differences of eqs 5.31-5.32 (exact for a quadratic energy). Random
    ``tau`` of size 1. Bound 1e-8 of the size of the terms (finite differences;
    measured: 3e-12). The strain energy equals the model's to rounding (1e-12)."""
    m, lag = pair
    rng = np.random.default_rng(3)
    for z, v in _states(m.nz, 3, 4):
        z[3:] *= 0.3  # deformation amplitudes (the strain is stiff: alpha1 = 10)
        tau = rng.normal(size=m.nz)
        xdot = np.asarray(m.dynamics(np.r_[z, v], tau)).ravel()
        np.testing.assert_array_equal(xdot[:m.nz], v)
        res = lag.mass(z) @ xdot[m.nz:] + lag.coriolis_force(z, v) + lag.strain_gradient(z)
        scale = abs(tau).max() + abs(lag.strain_gradient(z)).max() + v @ v
        np.testing.assert_allclose(res, tau, rtol=0, atol=1e-8 * scale)
        assert float(m.energy(z, v)[1]) == pytest.approx(lag.strain(z), rel=1e-12)


def test_compact_rigid_blocks_against_the_complex_step_lagrangian():
    """The 3x3 blocks the path-following plant uses (:meth:`rigid_blocks`, deformation
    rates zero) against the complex-step mass (1e-11) and the Christoffel matrix over the
    rigid coordinates (central differences, 1e-8)."""
    m = FloatingFrameModel(n=2, frame="fixed", alpha3=20.0)
    lag = Lagrangian(m)
    f = m.rigid_blocks()
    for z, v in _states(m.nz, 3, 5):
        dxi = v[:3]
        Mx, Cx = (np.asarray(a) for a in f(z, dxi))
        M = lag.mass(z)[:3, :3]
        np.testing.assert_allclose(Mx, M, rtol=0, atol=1e-11 * abs(M).max())
        Cfd = lag.christoffel(z, v, rows=[0, 1, 2])
        np.testing.assert_allclose(Cx, Cfd, rtol=0, atol=1e-8 * (abs(Cfd).max() + 1.0))


# ---------------------------------------------------------------------- the passivity law

LAMBDA = np.array([[1.2, 0.3, 0.1], [0.3, 0.9, -0.2], [0.1, -0.2, 1.5]])
GAIN_L = np.array([[4.0, 0.5, 0.0], [0.5, 10.0, 1.0], [0.0, 1.0, 20.0]])


def _thesis_point(s):
    """Eq 5.80 in closed form: ``eta(s) = (s, 0.1 (s - 10)^2)`` for ``s < 10``."""
    s = np.asarray(s, dtype=float)
    return np.stack([s, np.where(s < 10.0, 0.1 * (s - 10.0) ** 2, 0.0)], axis=-1)


@pytest.fixture(scope="module", params=["consistent", "thesis"])
def loop(request):
    frame = "fixed" if request.param == "consistent" else "body"
    m = FloatingFrameModel(n=1, frame=frame, alpha3=20.0)
    pf = PathFollowing(model=m, curve=PlanarCurve.thesis_path(), speed=0.03, alpha3=20.0,
                       Lambda=LAMBDA, L=GAIN_L, variant=request.param)
    return pf, Lagrangian(m)


def _fused(pf, t, xi, dxi, row):
    """The fused CasADi plant (the CVODES path) at one state: ``(y', F, q)``."""
    y = np.r_[xi, dxi, 0.0, 0.0]
    ydot, F = (np.asarray(a).ravel() for a in pf._plant()(t, y, row)[:2])
    q = np.asarray(pf.quasi_static()(xi, pf.s0 + pf.speed * t)[0]).ravel()
    return ydot, F, q


@pytest.mark.parametrize("plant", ["numerical", "fused"])
def test_closed_loop_error_obeys_eq_5_75(loop, plant):
    """At random states the plant under the law has ``Mx beta' + (Cx + L) beta = 0``
    (eq 5.75) with ``beta = gamma' + Lambda gamma``, ``gamma = xi_d - xi``. Both plants
    are checked: the numerical one (SciPy path) and the fused CasADi one (CVODES path,
    the default). Here ``Mx``
    and ``Cx`` are the complex-step blocks at the quasi-static deformation, ``xi''`` is
    the plant's and the target is :meth:`target`. The gains are non-diagonal, so a
    swapped product shows. Bound 1e-8 of the size of the terms (finite differences
    times gains; measured: 3e-12). A sign error in any one term leaves a residual of
    twice that term: for the ``Cx Lambda gamma`` term, the smallest, 3e-4 to 5e-2 of
    the scale at these states."""
    pf, lag = loop
    rng = np.random.default_rng(6)
    for _ in range(5):
        t = rng.uniform(50.0, 150.0)  # s* in [1.5, 4.5], on the parabola
        xd0 = pf.target(t)[0]
        xi = xd0 + rng.normal(scale=[0.1, 0.1, 0.1])
        dxi = rng.normal(scale=0.2, size=3)
        if plant == "numerical":
            ydot, F, q = pf._rhs(t, np.r_[xi, dxi, 0.0, 0.0])[:3]
        else:
            ydot, F, q = _fused(pf, t, xi, dxi, pf._law_params("passivity")[0])
        ddxi = ydot[3:6]
        xd, dxd, ddxd = pf.target(t, xi[2])
        z, v = np.r_[xi, q], np.r_[dxi, np.zeros(q.size)]
        Mx = lag.mass(z)[:3, :3]
        Cx = lag.christoffel(z, v, rows=[0, 1, 2])
        g, dg, ddg = xd - xi, dxd - dxi, ddxd - ddxi
        beta, dbeta = dg + LAMBDA @ g, ddg + LAMBDA @ dg
        terms = (Mx @ dbeta, Cx @ beta, GAIN_L @ beta)
        scale = max(abs(a).max() for a in terms) + abs(F).max()
        np.testing.assert_allclose(sum(terms), 0.0, atol=1e-8 * scale)
        assert min(abs(a).max() for a in terms) > 1e-3  # every term is visible


def _check_tracking(ref, forces, plant, states):
    """``Mx beta' + (Cx + L) beta = Mx xi_r'' + Cx xi_r' - F_ff`` with ``beta = gamma' +
    Lambda gamma``, ``gamma = xi_r - xi``, at the given ``(k, t, xi, xi')``.
    ``plant(k, t, xi, xi') -> (xi'', Mx, Cx)``. Returns the largest residual relative
    to the size of the terms."""
    worst = 0.0
    for k, t, xi, dxi in states:
        ddxi, Mx, Cx = plant(k, t, xi, dxi)
        g, dg = ref(t) - xi, ref(t, 1) - dxi
        beta, dbeta = dg + LAMBDA @ g, ref(t, 2) - ddxi + LAMBDA @ dg
        lhs = Mx @ dbeta + (Cx + GAIN_L) @ beta
        rhs = Mx @ ref(t, 2) + Cx @ ref(t, 1) - forces[k]
        scale = abs(Mx @ dbeta).max() + abs((Cx + GAIN_L) @ beta).max() + abs(rhs).max()
        worst = max(worst, abs(lhs - rhs).max() / scale)
    return worst


def _plan(pf, rng):
    """A plan near the target: mesh, node states ``(xi, xi')`` and interval forces, and
    states to check it at."""
    mesh = np.array([0.0, 1.0, 2.5])
    centre = pf.target(0.0)[0]
    states = np.c_[centre + rng.normal(scale=0.05, size=(3, 3)),
                   rng.normal(scale=0.1, size=(3, 3))]
    forces = rng.normal(size=(2, 3))
    at = [(k, t, centre + rng.normal(scale=0.05, size=3), rng.normal(scale=0.2, size=3))
          for k, t in ((0, 0.4), (1, 1.7), (1, 2.2))]
    return mesh, states, forces, at


def test_tracking_feedback_leaves_the_reference_error_dynamics():
    """The feedback of :meth:`track` around a plan ``(xi_r, F_ff)``: with the plant
    ``Mx xi'' + Cx xi' = F`` it gives
    ``Mx beta' + (Cx + L) beta = Mx xi_r'' + Cx xi_r' - F_ff``: eq 5.75 driven by the
    plan's inversion error. The law is taken as :meth:`track` hands it to the
    integrator, the reference is a cubic Hermite spline through the plan's states and
    rates (built here), and ``Mx``, ``Cx`` are random: the law does not depend on them
    beyond its formula, so only rounding remains (1e-12 of the size of the terms)."""
    m = FloatingFrameModel(n=1, frame="fixed", alpha3=20.0)
    pf = PathFollowing(model=m, curve=PlanarCurve.thesis_path(), speed=0.03, alpha3=20.0,
                       Lambda=LAMBDA, L=GAIN_L, s0=3.0)
    rng = np.random.default_rng(7)
    mesh, states, forces, at = _plan(pf, rng)
    captured = {}

    def capture(tm, law, *args, **kwargs):
        captured["law"] = law

    object.__setattr__(pf, "_run_schedule", capture)  # run nothing, keep the law
    pf.track(mesh, states, forces)

    def plant(k, t, xi, dxi):
        A = rng.normal(size=(3, 3))
        Mx, Cx = A @ A.T + 3 * np.eye(3), rng.normal(size=(3, 3))
        F = np.asarray(captured["law"](k)(t, xi, dxi, Mx, Cx), dtype=float)
        return np.linalg.solve(Mx, F - Cx @ dxi), Mx, Cx

    ref = CubicHermiteSpline(mesh, states[:, :3], states[:, 3:])
    assert _check_tracking(ref, forces, plant, at) < 1e-12


def test_fused_plant_executes_a_plan_as_documented():
    """The fused plant (the CVODES path of :meth:`track` and :meth:`replay`): its tracking
    law obeys the identity above with the complex-step blocks at its quasi-static
    deformation (1e-8: the blocks' finite differences; measured 1e-13), and its replay
    law applies the planned force and nothing else (rounding)."""
    m = FloatingFrameModel(n=1, frame="fixed", alpha3=20.0)
    pf = PathFollowing(model=m, curve=PlanarCurve.thesis_path(), speed=0.03, alpha3=20.0,
                       Lambda=LAMBDA, L=GAIN_L, s0=3.0)
    lag = Lagrangian(m)
    mesh, states, forces, at = _plan(pf, np.random.default_rng(8))
    rows = pf._law_params("track", mesh, forces, states)

    def plant(k, t, xi, dxi):
        ydot, _, q = _fused(pf, t, xi, dxi, rows[k])
        z, v = np.r_[xi, q], np.r_[dxi, np.zeros(q.size)]
        return ydot[3:6], lag.mass(z)[:3, :3], lag.christoffel(z, v, rows=[0, 1, 2])

    ref = CubicHermiteSpline(mesh, states[:, :3], states[:, 3:])
    assert _check_tracking(ref, forces, plant, at) < 1e-8
    replay = pf._law_params("replay", mesh, forces)
    for k, t, xi, dxi in at:
        F = _fused(pf, t, xi, dxi, replay[k])[1]
        np.testing.assert_allclose(F, forces[k], rtol=0, atol=1e-14)


@pytest.mark.parametrize("plant", ["numerical", "fused"])
def test_closed_loop_sees_the_orientation_modulo_two_pi(loop, plant):
    """``theta`` is an angle: the plant and the law at ``theta + 2 pi`` give the same force
    and acceleration as at ``theta`` (rounding: 1e-9 relative, from the 2 pi shift in
    the trigonometric functions and the closest-point iterations; measured: 2e-13)."""
    pf, _ = loop
    t = 100.0
    xi = pf.target(t)[0] + np.array([0.05, -0.08, 0.1])
    dxi = np.array([0.1, -0.05, 0.2])

    def evaluate(x):
        if plant == "fused":
            return _fused(pf, t, x, dxi, pf._law_params("passivity")[0])[:2]
        pf._aux.pop("s_bar", None)  # no warm start from another state
        return pf._rhs(t, np.r_[x, dxi, 0.0, 0.0])[:2]

    ref, F_ref = evaluate(xi)
    for turn in (-1, 1):
        y, F = evaluate(xi + np.array([0.0, 0.0, 2 * np.pi * turn]))
        np.testing.assert_allclose(F, F_ref, rtol=1e-9, atol=1e-9 * abs(F_ref).max())
        np.testing.assert_allclose(y[3:6], ref[3:6], rtol=1e-9, atol=1e-9 * abs(ref).max())


def test_target_derivatives_are_time_derivatives():
    """The consistent target's rates (eqs 5.73-5.74 in the fixed frame) are the time
    derivatives of its position. The check uses central differences in t with h = 0.5.
    ``xi_d`` varies on the time scale 1 / (0.03 * 0.2), so the truncation is below 1e-7
    relative (measured: 2e-14 for the position). The angular acceleration comes from the
    target's own second difference in s (h = 1e-4), whose rounding
    ``eps |theta| v^2 / h^2 ~ 3e-11`` is 3e-6 of its size (measured). Bounds: 1e-5
    relative or 1e-9 absolute. The tangent angle wraps nowhere on [1.5, 4.5]. The target
    point is eq 5.80 in closed form (rounding: 1e-13)."""
    m = FloatingFrameModel(n=1, frame="fixed", alpha3=20.0)
    pf = PathFollowing(model=m, curve=PlanarCurve.thesis_path(), speed=0.03, alpha3=20.0)
    h = 0.5
    for t in (60.0, 100.0, 140.0):
        xm, x0, xp = (pf.target(t + k * h) for k in (-1, 0, 1))
        np.testing.assert_allclose(x0[1], (xp[0] - xm[0]) / (2 * h), rtol=1e-5, atol=1e-9)
        np.testing.assert_allclose(x0[2], (xp[1] - xm[1]) / (2 * h), rtol=1e-5, atol=1e-9)
        np.testing.assert_allclose(x0[0][:2], _thesis_point(0.03 * t), rtol=1e-13)


def _closest(p):
    """Closest point of eq 5.80 to ``p``, found here: a dense scan, then Brent's root
    finder on the stationarity condition ``(eta(s) - p) . eta'(s) = 0`` (to 1e-14 in s;
    minimising the distance itself would only locate s to sqrt(eps))."""
    s = np.linspace(0.0, 20.0, 20001)
    k = int(np.argmin(np.sum((_thesis_point(s) - p) ** 2, axis=1)))

    def stationarity(a):
        tangent = np.array([1.0, 0.2 * (a - 10.0) if a < 10.0 else 0.0])
        return float((_thesis_point(a) - p) @ tangent)

    return brentq(stationarity, s[max(k - 1, 0)], s[min(k + 1, s.size - 1)], xtol=1e-14)


def test_quasi_static_deformation_solves_eq_5_76():
    """The quasi-static deformation ``q`` (numerical, :meth:`deformation`, and symbolic,
    :meth:`quasi_static`, the one the fused plant uses) minimises
    ``V(q) + alpha3/2 int (w - w_d)^2``, so ``(K + alpha3 H) q = alpha3 int phi^T q_d``
    (eqs 5.70-5.76). Here ``K`` is the Hessian of the strain energy written here
    (central differences, exact for a quadratic), ``H`` is the Gram matrix on 64 Gauss
    points, and
    ``w_d = (eta(s_bar) - p) . e2`` uses closest points on the closed form of eq 5.80.
    The load integral uses the law's 8 nodes (:attr:`projection`), which are its
    discretisation. Bound 1e-8 relative, set by the closest points (measured: 2e-13)."""
    m = FloatingFrameModel(n=2, frame="fixed", alpha3=20.0)
    pf = PathFollowing(model=m, curve=PlanarCurve.thesis_path(), speed=0.03, alpha3=20.0)
    lag = Lagrangian(m)
    n, nz = m.n, m.nz
    h = 1e-3
    E = np.eye(nz)
    K = np.array([[(lag.strain(h * (E[i] + E[j])) - lag.strain(h * (E[i] - E[j]))
                    - lag.strain(h * (E[j] - E[i])) + lag.strain(-h * (E[i] + E[j])))
                   / (4 * h * h) for j in range(3, nz)] for i in range(3, nz)])
    Phi = (lag.U, lag.W, lag.P)
    H = np.zeros((3 * n, 3 * n))
    for b, S in enumerate(Phi):
        H[b * n:(b + 1) * n, b * n:(b + 1) * n] = (S * WQ) @ S.T
    proj = pf.projection
    Wn = lag.basis.W(proj["x"])
    for t, off in ((60.0, [0.05, -0.1, 0.05]), (140.0, [-0.1, 0.2, -0.1])):
        xi = pf.target(t)[0] + np.array(off)
        e1 = np.array([np.cos(xi[2]), np.sin(xi[2])])
        e2 = np.array([-np.sin(xi[2]), np.cos(xi[2])])
        P = xi[:2] + (proj["x"] - m.delta)[:, None] * e1
        wd = np.array([(_thesis_point(_closest(p)) - p) @ e2 for p in P])
        f = np.zeros(3 * n)
        f[n:2 * n] = Wn @ (proj["w"] * wd)
        q_mine = np.linalg.solve(K + pf.alpha3 * H, pf.alpha3 * f)
        q = pf.deformation(xi)
        np.testing.assert_allclose(q, q_mine, rtol=0, atol=1e-8 * abs(q_mine).max())
        q_sym = np.asarray(pf.quasi_static()(xi, pf.s0 + pf.speed * t)[0]).ravel()
        np.testing.assert_allclose(q_sym, q_mine, rtol=0, atol=1e-8 * abs(q_mine).max())
        assert abs(q_mine[n]) > 1e-4  # the body really bends (|q_w1| = 6e-4 and 1.1e-3)
