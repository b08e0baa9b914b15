"""Model A steady state (shape tracking, thesis ch. 4) against an independent FE solution.

The static problem on ``x in [0, 1]`` (eqs 4.4b,c without time derivatives)::

    -w'' + psi' + alpha3 w = alpha3 eta
    -psi'' - alpha4 psi' - alpha1 alpha2 (w' - psi) = -alpha4 eta''

is solved by ``tests/oracles/fe_timoshenko.fe_static`` (degree-3 Lagrange
elements on 64 elements, no mbopt code), in the weak form that mbopt projects:
for all ``(v, phi)``::

    int w' v' - psi v' + alpha3 w v                        = int alpha3 eta v
    int psi' phi' - alpha4 psi' phi + a1 a2 (psi - w') phi = -int alpha4 eta'' phi

**Natural boundary conditions.**  For a smooth solution, integrating the two
second-derivative terms back by parts leaves the strong equations plus the
boundary terms ``[(w' - psi) v]_0^1`` and ``[psi' phi]_0^1``.  Since ``v`` and
``phi`` are free at both ends, the weak form imposes ``w' - psi = 0`` and
``psi' = 0`` at ``x = 0`` and ``x = 1`` whatever ``alpha3, alpha4`` are.  The
``alpha4`` terms carry no derivative of the test function (``psi' phi`` and
``eta'' phi`` are not integrated by parts), so they contribute no boundary
term.  The free-beam modes satisfy exactly these conditions (``Psi' = 0``,
``W' = Psi``), so with ``alpha4 > 0`` the basis does not clash with the
natural BCs.  The FE solution, which imposes nothing, tends to them under
refinement (:func:`test_fe_solution_meets_free_end_conditions`).  The ROM
errors at ``N = 16`` are not concentrated at the ends either.  The largest
error within 0.05 of an end is 1.7-2.9 times the largest error on
``[0.2, 0.8]`` (1.0 for the unresolved thesis-basis ``(1, 20)`` case, whose
error is O(1) everywhere).  The one exception is ``w`` of the ``(100, 50)``
case on the rigid basis, at 7.1 times, where the solution has a layer of width ~0.02
(``psi ~ exp(-52 x)``).

**What the thesis basis can represent.**  Every elastic free-beam mode has
``int W = 0``: integrate ``W'' + omega^2 W - Psi' = 0`` and use ``W' = Psi`` at
the ends.  So the ROM deflection has zero mean for every ``N``.  Testing the
first equation with ``v = 1`` shows that the true ``w`` has mean
``int eta = -0.1/6`` exactly.  The ROM therefore converges to the FE solution
minus that mean: the rigid translation ``r = (1, 0)`` satisfies
``a(r, (v, phi)) = alpha3 int v``, which vanishes on the zero-mean test space,
so ``(w_FE - int w_FE, psi_FE)`` is the Galerkin solution on that space.  This
test checks that, and checks that ``ShapeTrackingModel(rigid=True)``, which
adds the translation (``w`` only) and the rotation (``w = x - 1/2``,
``psi = 1``), converges to the FE solution itself.

``alpha4 > 0`` breaks the symmetry about ``x = 1/2``, and the response then
contains a tilt ``w ~ c (x - 1/2)``.  The elastic ``W`` family picks up the tilt
only from the modes around and above the shear cut-off ``omega^2 = alpha2``.  The
best-approximation error of ``x - 1/2`` is 0.999 for n <= 9, 0.992 for n = 10, 11,
0.84 for n = 12, 13, 0.45 for n = 14 and 0.149 for n = 15, 16.  That is why
the large-``alpha4`` cases are unresolved by 16 elastic modes
(:func:`test_large_alpha4_response_is_a_tilt_the_elastic_basis_lacks`).

Errors are relative L2 norms on ``[0, 1]`` by 8-point Gauss quadrature on each
FE element.  The rule is exact for the FE fields and resolves the ``N = 16``
modes: going to 14 points changes every measured error by less than 3e-10 of
its value.  The degree-3 mesh is within 2e-7 relative of a
degree-4 mesh of 128 elements (checked below), so every ROM error asserted
here (>= 9e-6) is truncation error of the ROM, not oracle error.

Measured relative L2 errors (default basis vs the mean-free FE solution /
``rigid=True`` vs the FE solution):

========= === ========== ============ ========= ===========
case      N   w (thesis) psi (thesis) w (rigid) psi (rigid)
========= === ========== ============ ========= ===========
(10, 0)   2   1.50e-2    1.86e-2      4.41e-3   1.86e-2
(10, 0)   4   1.11e-3    9.43e-4      3.26e-4   9.43e-4
(10, 0)   8   1.10e-4    3.50e-4      3.23e-5   3.50e-4
(10, 0)   16  3.21e-5    1.93e-5      9.43e-6   1.93e-5
(100, 1)  2   5.66e-2    7.39e-2      2.22e-2   7.28e-2
(100, 1)  4   9.19e-3    1.47e-2      3.33e-3   1.03e-2
(100, 1)  8   3.70e-3    8.31e-3      3.41e-4   1.81e-3
(100, 1)  16  2.81e-3    1.81e-3      4.67e-5   7.98e-5
(1, 20)   2   9.99e-1    9.87e-1      4.08e-1   4.11e-1
(1, 20)   4   1.65       2.62         3.03e-1   3.05e-1
(1, 20)   8   1.00       1.02         2.14e-1   2.16e-1
(1, 20)   16  9.94e-1    9.13e-1      1.36e-3   1.36e-3
(100, 50) 2   9.15e-1    8.89e-1      4.11e-1   6.59e-1
(100, 50) 4   2.40       1.69         3.47e-1   5.68e-1
(100, 50) 8   1.29       1.15         2.75e-1   4.51e-1
(100, 50) 16  5.89e-1    1.94e-1      1.68e-2   2.56e-2
========= === ========== ============ ========= ===========

Against the FE ``w`` itself, the thesis basis is off by at least
``|int eta| / ||w_FE||`` = 0.956, 0.920, 0.035 and 0.819 for the four cases.

Stability: contrary to the premise that ``alpha_w = alpha_psi = 10`` is
stable for all four cases, mbopt reports the ROM unstable for
``(1, 20)`` at ``N = 8, 16`` and for ``(100, 50)`` at ``N = 4, 8, 16`` (both
bases).  An eigen-solve of the same Galerkin matrices that does not invert
``M1, M2`` gives the same eigenvalues, so the instability belongs to the
truncated model, not to mbopt's numerics.  For those gains this test takes
the equilibrium from ``state_space`` (``A x = -B u``, which is what
``steady_state`` solves after its stability check).
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from numpy.typing import NDArray
from oracles.fe_timoshenko import FEStatic, element_gauss, fe_static

from mbopt.errors import UnstableError
from mbopt.models import ShapeTrackingModel
from mbopt.profiles import Profile

ALPHA1, ALPHA2 = 0.1, 1000.0
AMP = 0.1  # Profile.valley(amplitude=0.1): eta = 0.1 (x^2 - x)
CASES = [(10.0, 0.0), (100.0, 1.0), (1.0, 20.0), (100.0, 50.0)]
IDS = ["a3=10,a4=0", "a3=100,a4=1", "a3=1,a4=20", "a3=100,a4=50"]
NS = (2, 4, 8, 16)
MESH = {"n_elem": 64, "degree": 3}
XQ, WQ = element_gauss(MESH["n_elem"], 8)
#: allowance for "non-increasing": the oracle's own relative error is <= 2e-7
NOISE = 1e-6


def eta(x: NDArray[np.float64]) -> NDArray[np.float64]:
    return AMP * (x**2 - x)


def eta_xx(x: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.full_like(x, 2.0 * AMP)


def _l2(f: NDArray[np.float64], w: NDArray[np.float64] = WQ) -> float:
    return float(np.sqrt(np.sum(w * f**2)))


@cache
def _fe(a3: float, a4: float, n_elem: int = 64, degree: int = 3) -> FEStatic:
    return fe_static(ALPHA1, ALPHA2, a3, a4, eta, eta_xx, n_elem=n_elem, degree=degree)


@cache
def _model(n: int, rigid: bool) -> tuple[ShapeTrackingModel, NDArray[np.float64]]:
    m = ShapeTrackingModel(alpha1=ALPHA1, alpha2=ALPHA2, n=n, rigid=rigid)
    return m, m.loads(Profile.valley(amplitude=AMP), [0.0])[0]


@cache
def _rom(a3: float, a4: float, n: int, rigid: bool) -> tuple[NDArray[np.float64],
                                                             NDArray[np.float64], bool]:
    """ROM ``w, psi`` on XQ and whether the gains are stable for this ROM."""
    m, u = _model(n, rigid)
    p = m.parameters(alpha3=a3, alpha4=a4, alpha_w=10.0, alpha_psi=10.0)
    try:
        q, stable = m.steady_state(p, u), True
    except UnstableError:
        A, B = m.state_space(p)
        q, stable = np.linalg.solve(A, -B @ u)[: m.nq], False
    w, _, psi, _ = m.fields(q, XQ)
    return w, psi, stable


@cache
def _errors(a3: float, a4: float, rigid: bool) -> tuple[NDArray[np.float64],
                                                        NDArray[np.float64]]:
    """Relative L2 errors of ROM ``w`` and ``psi`` over NS.  Reference: the FE
    solution (``rigid=True``) or the FE solution with the mean of ``w`` removed
    (thesis basis)."""
    fe = _fe(a3, a4)
    w_fe, psi_fe = fe.W(XQ), fe.Psi(XQ)
    if not rigid:
        w_fe = w_fe - np.sum(WQ * w_fe)
    ew, ep = [], []
    for n in NS:
        w, psi, _ = _rom(a3, a4, n, rigid)
        ew.append(_l2(w - w_fe) / _l2(w_fe))
        ep.append(_l2(psi - psi_fe) / _l2(psi_fe))
    return np.array(ew), np.array(ep)


def _non_increasing_from_n4(err: NDArray[np.float64]) -> bool:
    tail = err[1:]  # N = 4, 8, 16
    return bool(np.all(tail[1:] <= tail[:-1] + NOISE))


# ---------------------------------------------------------------------- the oracle


@pytest.mark.parametrize("a3, a4", CASES, ids=IDS)
def test_fe_oracle_converges_at_expected_rate(a3: float, a4: float) -> None:
    """h-refinement of the FE oracle: L2 rate ~p + 1 = 3 for degree 2.

    Errors of degree-2 meshes of 8, 16, 32 and 64 elements against degree 4 on
    128 elements (the meshes nest, so the 6-point rule per fine element is
    exact).  Observed rates: (10, 0) 2.96-3.00; (100, 1) 2.85-3.04;
    (1, 20) 3.90-3.99 (the solution is close to a rigid tilt, a low-degree
    polynomial, and the error sits one order higher in this range);
    (100, 50) 3.09-3.91 (boundary layers ``exp(-52 x)``, pre-asymptotic).
    Bounds: rate >= 2.75 for all cases, and <= 3.25 where the solution is
    plainly smooth (the first two cases).  The production mesh (degree 3, 64
    elements) is within 1.3e-7 (w) and 1.8e-7 (psi) relative of the reference;
    the bound 1e-6 leaves margin and stays 9x below the smallest ROM error
    asserted in this file.
    """
    xr, wr = element_gauss(128, 6)
    ref = _fe(a3, a4, 128, 4)
    w_ref, psi_ref = ref.W(xr), ref.Psi(xr)
    n_elems = np.array([8, 16, 32, 64])
    ew, ep = [], []
    for ne in n_elems:
        fe = _fe(a3, a4, int(ne), 2)
        ew.append(_l2(fe.W(xr) - w_ref, wr) / _l2(w_ref, wr))
        ep.append(_l2(fe.Psi(xr) - psi_ref, wr) / _l2(psi_ref, wr))
    for err in (np.array(ew), np.array(ep)):
        rates = np.log(err[:-1] / err[1:]) / np.log(n_elems[1:] / n_elems[:-1])
        assert np.all(rates >= 2.75), rates
        if a4 <= 1.0:
            assert np.all(rates <= 3.25), rates
    prod = _fe(a3, a4)
    assert _l2(prod.W(xr) - w_ref, wr) / _l2(w_ref, wr) < 1e-6
    assert _l2(prod.Psi(xr) - psi_ref, wr) / _l2(psi_ref, wr) < 1e-6


@pytest.mark.parametrize("a3, a4", CASES, ids=IDS)
def test_fe_solution_meets_free_end_conditions(a3: float, a4: float) -> None:
    """The natural BCs are ``psi' = 0`` and ``w' = psi`` at both ends, also for alpha4 > 0.

    The derivation is in the module docstring.  The FE space imposes nothing,
    so these conditions show up only in the limit.  With degree 2, the end
    values of ``psi'`` shrink by 2.2-4.5 per mesh doubling (16 -> 32 -> 64),
    so the bound is >= 2.  On the production mesh, ``|psi'|`` at the ends is at
    most 1.1e-3 of ``max |psi'|`` (the ``(100, 50)`` layer; 1.1e-5 to 1.1e-4
    for the others), bounded by 3e-3.  ``|w' - psi|`` at the ends is at most
    2.7e-5 of ``max |psi|``, bounded by 1e-4.  A boundary condition of
    another form, such as ``psi' + alpha4 (...) = 0``, would leave an O(1)
    residual here.
    """
    ends = np.array([0.0, 1.0])
    res = np.array([np.abs(_fe(a3, a4, ne, 2).dPsi(ends)) for ne in (16, 32, 64)])
    assert np.all(res[1:] <= res[:-1] / 2), res
    fe = _fe(a3, a4)
    assert np.all(np.abs(fe.dPsi(ends)) <= 3e-3 * np.abs(fe.dPsi(XQ)).max())
    assert np.all(np.abs(fe.dW(ends) - fe.Psi(ends)) <= 1e-4 * np.abs(fe.Psi(XQ)).max())


# ---------------------------------------------------------------------- ROM vs FE


@pytest.mark.parametrize("a3, a4", CASES, ids=IDS)
def test_thesis_basis_misses_the_mean_deflection(a3: float, a4: float) -> None:
    """The elastic-only ROM deflection has zero mean, and the true one has ``int eta``.

    ``|int w_ROM|`` is below 1e-10 ``||w_ROM||`` for every N (roundoff in the
    modes' zero means: measured <= 4e-13 relative).
    The FE mean equals ``int eta = -AMP/6`` to roundoff (constants lie in the
    FE space, and the load rule is exact).  So ``||w_ROM - w_FE|| >=
    |int eta|``, and the relative error of ``w`` against the physical solution
    can never drop below ``|int eta| / ||w_FE||`` (0.956, 0.920, 0.035 and
    0.819 for the four cases).  A target such as 1e-3 for ``w`` cannot be met
    by the thesis basis.  The ``rigid=True`` basis can (see below).
    """
    fe = _fe(a3, a4)
    w_fe = fe.W(XQ)
    mean = AMP * (1.0 / 3.0 - 1.0 / 2.0)
    assert np.sum(WQ * w_fe) == pytest.approx(mean, rel=1e-9)
    for n in NS:
        w, _, _ = _rom(a3, a4, n, False)
        assert abs(np.sum(WQ * w)) < 1e-10 * _l2(w)
        assert _l2(w - w_fe) >= abs(mean) * (1.0 - 1e-9)


# (w, psi) bounds at N = 16: about 3x the measured error (module table).  The oracle
# (<= 2e-7) and the ROM solve (condition <= 3e6, so <= 1e-9) cannot use up that margin;
# only a change of the ROM itself can.  None: not resolved by 16 modes.
THESIS_BOUND = {(10.0, 0.0): (1e-4, 6e-5), (100.0, 1.0): (8e-3, 5e-3),
                (1.0, 20.0): None, (100.0, 50.0): None}
RIGID_BOUND = {(10.0, 0.0): (3e-5, 6e-5), (100.0, 1.0): (1.5e-4, 2.5e-4),
               (1.0, 20.0): (4e-3, 4e-3), (100.0, 50.0): (5e-2, 8e-2)}


@pytest.mark.parametrize("a3, a4", CASES, ids=IDS)
def test_thesis_basis_converges_to_mean_free_fe(a3: float, a4: float) -> None:
    """The default (thesis) ROM converges to ``(w_FE - int w_FE, psi_FE)``.

    That is its exact Galerkin limit (module docstring).  The errors do not
    increase from N = 4 on (allowance NOISE = 1e-6, 5x the oracle error).  On
    the doubling sequence 4, 8, 16 this holds in all four cases, but it is not
    monotone in general: for (100, 1), ``w`` rises from 3.70e-3 at N = 8 to
    3.90e-3 at N = 12.  The N = 16 bounds (``THESIS_BOUND``) apply to the two
    small-``alpha4`` cases.  For ``(1, 20)`` and ``(100, 50)`` the error is
    still O(1) at N = 16 (0.99 / 0.91 and 0.59 / 0.19 for ``w / psi``).  The
    cause is approximation, not the Galerkin method: see the next test.
    """
    ew, ep = _errors(a3, a4, False)
    assert _non_increasing_from_n4(ew), ew
    assert _non_increasing_from_n4(ep), ep
    bound = THESIS_BOUND[(a3, a4)]
    if bound is None:
        assert ew[-1] > 0.1 and ep[-1] > 0.1, (ew, ep)
    else:
        assert ew[-1] < bound[0], ew
        assert ep[-1] < bound[1], ep


@pytest.mark.parametrize("a3, a4", CASES, ids=IDS)
def test_rigid_basis_converges_to_fe(a3: float, a4: float) -> None:
    """``rigid=True`` (elastic modes plus translation and rotation) converges to the FE solution.

    The errors do not increase from N = 4 on (allowance NOISE).  At N = 16 they
    are below ``RIGID_BOUND``, about 3x the measured values: 9.4e-6 / 1.9e-5,
    4.7e-5 / 8.0e-5, 1.4e-3 / 1.4e-3 and 1.7e-2 / 2.6e-2 (``w / psi``).  For the
    two small-``alpha4`` cases a ``w`` error of 1e-3 is reached by N = 8.  For
    ``(1, 20)`` it takes N = 16, and for ``(100, 50)`` even N = 24 gives only
    1.8e-3 (not tested: above N ~ 24 the ROM solve loses digits, see the
    report).  The oracle error (<= 2e-7) is negligible against all of these.
    """
    ew, ep = _errors(a3, a4, True)
    assert _non_increasing_from_n4(ew), ew
    assert _non_increasing_from_n4(ep), ep
    bw, bp = RIGID_BOUND[(a3, a4)]
    assert ew[-1] < bw, ew
    assert ep[-1] < bp, ep


@pytest.mark.parametrize("a3, a4", CASES, ids=IDS)
def test_large_alpha4_response_is_a_tilt_the_elastic_basis_lacks(a3: float, a4: float) -> None:
    """Why the thesis basis fails for large alpha4: the response is a tilt.

    With the mean removed, the share of the tilt ``c (x - 1/2)`` in the FE
    deflection is 0.000, 0.003, 0.999 and 0.802 for the four cases (for
    alpha4 = 0 it is zero by symmetry).  The best L2 approximation of
    ``x - 1/2`` from the elastic ``W_1..W_n`` has relative error >= 0.999 for
    n <= 8 and 0.149 for n = 16.  The tilt is carried by the modes around the
    shear cut-off, which enter from n = 10 (module docstring).  So for the two large-alpha4 cases no
    16-mode elastic expansion of ``w`` does better than 0.149 / 0.135
    (bound 0.1).  The Galerkin error must be at least that large, and the
    ``rigid=True`` basis, which contains the tilt, is accurate to 1.4e-3 /
    1.7e-2 (asserted: below a fifth of the floor).  The psi family has no
    such gap: a constant is approximated to 6.8e-4 at n = 16.
    """
    fe = _fe(a3, a4)
    w0 = fe.W(XQ) - np.sum(WQ * fe.W(XQ))
    c = 12.0 * np.sum(WQ * w0 * (XQ - 0.5))
    tilt_share = abs(c) * np.sqrt(1.0 / 12.0) / _l2(w0)

    def best_error(B: NDArray[np.float64], f: NDArray[np.float64]) -> float:
        coef = np.linalg.lstsq((B * WQ) @ B.T, (B * WQ) @ f, rcond=None)[0]
        return _l2(f - coef @ B) / _l2(f)

    W = {n: _model(n, False)[0].basis.W(XQ) for n in NS}
    if a4 <= 1.0:
        assert tilt_share < 0.01
        return
    assert tilt_share > 0.75
    assert all(best_error(W[n], XQ - 0.5) > 0.99 for n in (2, 4, 8))
    floor = best_error(W[16], w0)
    assert floor > 0.1
    ew, _ = _errors(a3, a4, False)
    assert ew[-1] >= floor * (1.0 - 1e-9)
    assert _errors(a3, a4, True)[0][-1] < floor / 5


@pytest.mark.parametrize("rigid", [False, True], ids=["thesis", "rigid"])
@pytest.mark.parametrize("a3, a4", CASES, ids=IDS)
def test_which_gains_are_stable(a3: float, a4: float, rigid: bool) -> None:
    """Which (case, N) mbopt accepts for ``steady_state`` (alpha_w = alpha_psi = 10).

    Stable for every N in the two small-alpha4 cases.  ``(1, 20)`` is stable
    only for N = 2, 4, and ``(100, 50)`` only for N = 2, for both bases.  The
    largest real parts have margins of at least 0.064 (stable: ``(1, 20)``, N = 4)
    and 0.50 (unstable: ``(1, 20)``, rigid, N = 8) from the threshold 1e-9,
    far beyond roundoff.  For the unstable ones ``steady_state`` raised
    :class:`UnstableError`, and the tests above used ``state_space``.
    """
    expected = {(10.0, 0.0): (1, 1, 1, 1), (100.0, 1.0): (1, 1, 1, 1),
                (1.0, 20.0): (1, 1, 0, 0), (100.0, 50.0): (1, 0, 0, 0)}[(a3, a4)]
    assert tuple(int(_rom(a3, a4, n, rigid)[2]) for n in NS) == expected
