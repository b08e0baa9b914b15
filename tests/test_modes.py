"""The free-free Timoshenko modal basis against the thesis, limits and closed forms."""

import numpy as np
import pytest
import scipy.linalg as sla
from conftest import ALPHA1, ALPHA2, truncated_match

from mbopt.beam import ModalBasis, axial_modes, gauss_legendre, natural_frequencies
from mbopt.beam.transfer import expm_batch, system_matrices, transfer_matrix
from mbopt.errors import ConfigError

# Table 4.1 (alpha1 = 0.1, alpha2 = 1000), printed to 3 significant digits.
TABLE_4_1 = [2.07, 4.96, 8.32, 11.8, 15.3, 18.7, 22.0]
# Table 5.2 (same beam on springs alpha3 = 0.5), printed to 4 significant digits.
TABLE_5_2 = [2.184, 5.004, 8.351, 11.81, 15.28]
# REFERENCE.md, 4 decimals, from the BVP itself.
REF_FREE = [2.0705, 4.9567, 8.3227, 11.7953, 15.2617, 18.6689, 22.0103]
REF_SPRING = [2.1836, 5.0041, 8.3508, 11.8152, 15.2771]


def _sig_round(v: float, digits: int) -> float:
    return float(f"{v:.{digits}g}")


def test_table_4_1_all_printed_digits():
    """Table 4.1 to its 3 printed significant digits: every entry is the rounded value."""
    om = natural_frequencies(ALPHA1, ALPHA2, n=7)
    assert [_sig_round(w, 3) for w in om] == TABLE_4_1


def test_table_5_2_all_printed_digits():
    """Table 5.2 (alpha3 = 0.5) to its 4 printed significant digits.

    Four entries are the rounded values; 11.81 is 11.8152 truncated (rounding gives 11.82),
    so each entry is checked to lie in the last-digit interval of rounding or truncation.
    """
    om = natural_frequencies(ALPHA1, ALPHA2, 0.5, n=5)
    decimals = [3, 3, 3, 2, 2]
    for w, p, d in zip(om, TABLE_5_2, decimals, strict=True):
        assert truncated_match(w, p, d), (w, p)
    assert [_sig_round(w, 4) for w in om] == [2.184, 5.004, 8.351, 11.82, 15.28]


def test_reference_four_decimals():
    """REFERENCE.md's BVP values, to half a unit in the 4th decimal."""
    np.testing.assert_allclose(natural_frequencies(ALPHA1, ALPHA2, n=7), REF_FREE, atol=5e-5)
    np.testing.assert_allclose(natural_frequencies(ALPHA1, ALPHA2, 0.5, n=5), REF_SPRING,
                               atol=5e-5)


def test_rigid_modes_on_springs():
    """Translation sits exactly at sqrt(alpha3) (W = 1 solves the BVP); rotation just below.

    The rotation mode couples to rotary inertia, so it is lower than sqrt(alpha3):
    REFERENCE.md quotes 'near sqrt(alpha3)'; the thesis gives no digits.
    """
    b = ModalBasis(alpha1=ALPHA1, alpha2=ALPHA2, alpha3=0.5, n=3, rigid=True)
    assert b.is_rigid.tolist() == [True, True, False, False, False]
    assert b.omega[1] == pytest.approx(np.sqrt(0.5), rel=1e-12)
    assert 0.69 < b.omega[0] < np.sqrt(0.5)
    # translation mode is W = 1, Psi = 0
    x = np.linspace(0, 1, 5)
    np.testing.assert_allclose(b.W(x)[1], 1.0, atol=1e-9)
    np.testing.assert_allclose(b.Psi(x)[1], 0.0, atol=1e-9)


def test_free_rigid_modes_exact():
    """On a free beam the rigid modes are omega = 0, W = 1 and W = x - 1/2, Psi = 1."""
    b = ModalBasis(alpha1=ALPHA1, alpha2=ALPHA2, n=2, rigid=True)
    x = np.linspace(0, 1, 7)
    assert b.omega[:2].tolist() == [0.0, 0.0]
    np.testing.assert_allclose(b.W(x)[0], 1.0, atol=1e-14)
    np.testing.assert_allclose(b.W(x)[1], 2 * x - 1, atol=1e-13)  # rule 'end': W(1) = 1
    np.testing.assert_allclose(b.Psi(x)[1], 2.0, atol=1e-13)
    # default basis is elastic only, for reproduction
    assert ModalBasis(alpha1=ALPHA1, alpha2=ALPHA2, n=2).omega[0] == pytest.approx(2.0705,
                                                                                  abs=5e-5)


@pytest.mark.parametrize("k, beta_l", [(0, 4.730041), (1, 7.853205), (2, 10.995608)])
def test_euler_bernoulli_limit(k, beta_l):
    """As alpha2 (slenderness^2) grows, beta l = (omega sqrt(alpha1 alpha2))^(1/2) -> EB roots.

    EB free-free roots of cos(bl) cosh(bl) = 1: 4.7300, 7.8532, 10.9956. The Timoshenko
    correction is O((beta l)^2 / alpha2); at alpha2 = 1e9 it is below 1e-6 relative, and the
    error must shrink monotonically along the sequence.
    """
    errs = []
    for a2 in (1e5, 1e7, 1e9):
        w = ModalBasis(alpha1=ALPHA1, alpha2=a2, n=3).omega[k]
        errs.append(abs(np.sqrt(w * np.sqrt(ALPHA1 * a2)) - beta_l) / beta_l)
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 2e-6


def _pinned_closed_form(k: int, a1: float, a2: float) -> tuple[float, float]:
    """Pinned-pinned Timoshenko: W = sin(k pi x), Psi = C cos(k pi x) gives a quadratic in
    omega^2: a1 w^4 - w^2 [a1 (kpi)^2 + (kpi)^2 + a1 a2] + (kpi)^4 = 0."""
    kp = k * np.pi
    A, B, C = a1, -(a1 * kp**2 + kp**2 + a1 * a2), kp**4
    disc = np.sqrt(B * B - 4 * A * C)
    return float(np.sqrt((-B - disc) / (2 * A))), float(np.sqrt((-B + disc) / (2 * A)))


@pytest.mark.parametrize("k", [1, 2, 5])
def test_transfer_matrix_pinned_closed_form(k):
    """The ODE solver (transfer matrix) against the pinned-pinned closed form.

    Pinned ends: W = 0, M = Psi' = 0. With y = (W, Psi, M, Q) the states (0, Psi0, 0, Q0)
    must map to W(1) = M(1) = 0, so det of that 2x2 block vanishes at both branches'
    frequencies. The determinant is O(1) away from roots, so |det| < 1e-8 is a root to
    double precision.
    """
    for w in _pinned_closed_form(k, ALPHA1, ALPHA2):
        T = transfer_matrix(w, 1.0, alpha1=ALPHA1, alpha2=ALPHA2)
        blk = T[np.ix_([0, 2], [1, 3])]
        scale = np.abs(blk).max(axis=0)
        d = np.linalg.det(blk / scale)
        assert abs(d) < 1e-8
        # and the determinant changes sign across it (a genuine simple root)
        dets = []
        for f in (1 - 1e-4, 1 + 1e-4):
            T2 = transfer_matrix(w * f, 1.0, alpha1=ALPHA1, alpha2=ALPHA2)
            blk2 = T2[np.ix_([0, 2], [1, 3])]
            dets.append(np.linalg.det(blk2 / scale))
        assert dets[0] * dets[1] < 0


def test_expm_batch_matches_scipy():
    """The vectorised matrix exponential against scipy.linalg.expm (1e-10 relative)."""
    A = system_matrices(np.linspace(0.0, 80.0, 41), ALPHA1, ALPHA2, 0.5)
    for Ai in A:
        ref = sla.expm(Ai)
        np.testing.assert_allclose(expm_batch(Ai), ref, rtol=0, atol=1e-10 * np.abs(ref).max())


def test_modes_solve_the_bvp():
    """Residuals of the ODE and free-end conditions, by finite differences of the shapes."""
    b = ModalBasis(alpha1=ALPHA1, alpha2=ALPHA2, n=6)
    h = 1e-3
    x = np.linspace(0.1, 0.9, 9)
    W, dW, P, dP = (b.state(x)[:, :, j] for j in range(4))

    def d(f):  # 4th-order central difference: error h^4 f^(5) / 30
        return (f(x - 2 * h) - 8 * f(x - h) + 8 * f(x + h) - f(x + 2 * h)) / (12 * h)

    d2W, d2P = d(b.dW), d(b.dPsi)
    om2 = b.omega[:, None] ** 2
    r1 = d2W + om2 * W - dP
    r2 = d2P + ALPHA1 * om2 * P + ALPHA1 * ALPHA2 * (dW - P)
    scale = np.abs(om2 * W).max() + np.abs(ALPHA1 * ALPHA2 * P).max()
    assert np.abs(r1).max() / scale < 1e-6  # difference error ~ h^4 theta^5 / 30 ~ 1e-7
    assert np.abs(r2).max() / scale < 1e-6
    ends = b.state([0.0, 1.0])
    np.testing.assert_allclose(ends[:, :, 1] - ends[:, :, 2], 0, atol=1e-9)  # shear free
    np.testing.assert_allclose(ends[:, :, 3], 0, atol=1e-8 * np.abs(ends).max())  # moment free


def test_orthogonality_in_kinetic_inner_product():
    """Distinct modes are orthogonal in int W_i W_j + Psi_i Psi_j / alpha2 (also on springs);
    with normalization='mass' the Gram matrix is the identity (quadrature: 1e-12)."""
    x, wq = gauss_legendre(panels=32, order=16)
    for a3 in (0.0, 20.0):
        b = ModalBasis(alpha1=ALPHA1, alpha2=ALPHA2, alpha3=a3, n=12, normalization="mass",
                       rigid=a3 > 0)
        st = b.state(x)
        G = (st[:, :, 0] * wq) @ st[:, :, 0].T + (st[:, :, 2] * wq) @ st[:, :, 2].T / ALPHA2
        np.testing.assert_allclose(G, np.eye(b.size), atol=1e-9)


def test_symmetry_and_sign_conventions():
    """Odd-numbered modes are symmetric about x = 1/2, with W(1/2) > 0; others W(1) > 0."""
    b = ModalBasis(alpha1=ALPHA1, alpha2=ALPHA2, n=8)
    assert b.symmetric.tolist() == [True, False] * 4
    x = np.linspace(0, 1, 11)
    W = b.W(x)
    np.testing.assert_allclose(W[b.symmetric], W[b.symmetric][:, ::-1], atol=1e-10)
    np.testing.assert_allclose(W[~b.symmetric], -W[~b.symmetric][:, ::-1], atol=1e-10)
    np.testing.assert_allclose(W[b.symmetric, 5], 1.0, atol=1e-12)  # midpoint rule
    np.testing.assert_allclose(W[~b.symmetric, -1], 1.0, atol=1e-12)  # 'end' rule


@pytest.mark.parametrize("normalization, antisym", [("max", "end"), ("midpoint", "psi_mid"),
                                                    ("midpoint", "max")])
def test_normalization_options(normalization, antisym):
    """Each rule does what it says (max over a 2001-point grid: 1e-6)."""
    b = ModalBasis(alpha1=ALPHA1, alpha2=ALPHA2, n=4, normalization=normalization,
                   antisymmetric=antisym)
    xs = np.linspace(0, 1, 2001)
    W = b.W(xs)
    if normalization == "max":
        np.testing.assert_allclose(np.abs(W).max(axis=1), 1.0, atol=1e-6)
    elif antisym == "psi_mid":
        np.testing.assert_allclose(np.abs(b.Psi([0.5])[~b.symmetric, 0]), 1.0, atol=1e-12)
    else:
        np.testing.assert_allclose(np.abs(W[~b.symmetric]).max(axis=1), 1.0, atol=1e-6)
    # frequencies never depend on the normalisation
    np.testing.assert_allclose(b.omega, REF_FREE[:4], atol=5e-5)


def test_thirty_modes_high_frequency_regime():
    """30 modes, strictly increasing, crossing omega^2 = alpha2 (omega = 31.6)."""
    b = ModalBasis(alpha1=ALPHA1, alpha2=ALPHA2, n=30)
    assert b.size == 30
    assert np.all(np.diff(b.omega) > 1e-6)
    assert b.omega[-1] ** 2 > ALPHA2
    # the near-degenerate pair 33.1732 / 33.1788 belongs to different symmetry families
    i = int(np.argmin(np.diff(b.omega)))
    assert b.symmetric[i] != b.symmetric[i + 1]


def test_axial_modes():
    """Axial modes cos(i pi x) (eq 3.21) satisfy U'(0) = U'(1) = 0."""
    U = axial_modes([0.0, 0.5, 1.0], 3)
    np.testing.assert_allclose(U, [[1, 0, -1], [1, -1, 1], [1, 0, -1]], atol=1e-15)


@pytest.mark.parametrize("kwargs, msg", [
    ({"alpha1": float("nan")}, "alpha1 must be finite"),
    ({"alpha1": -0.1}, "alpha1 must be > 0"),
    ({"alpha2": 0.0}, "alpha2 must be > 0"),
    ({"alpha3": -1.0}, "alpha3 must be >= 0"),
    ({"n": 0}, "n must be in"),
    ({"n": 2.5}, "n must be an integer"),
    ({"normalization": "unit"}, "normalization must be one of"),
    ({"antisymmetric": "foo"}, "antisymmetric must be one of"),
])
def test_validation(kwargs, msg):
    """Bad input is refused at construction, with expected and actual values."""
    base = {"alpha1": ALPHA1, "alpha2": ALPHA2, "n": 2}
    with pytest.raises(ConfigError, match=msg):
        ModalBasis(**{**base, **kwargs})


def test_positions_outside_beam_rejected():
    """Evaluating a mode outside [0, 1] is an error, not an extrapolation."""
    b = ModalBasis(alpha1=ALPHA1, alpha2=ALPHA2, n=2)
    with pytest.raises(ConfigError, match=r"in \[0, 1\]"):
        b.W([0.5, 1.5])


def test_basis_is_immutable():
    """Frequencies cannot be changed in place."""
    b = ModalBasis(alpha1=ALPHA1, alpha2=ALPHA2, n=2)
    with pytest.raises(ValueError):
        b.omega[0] = 1.0
