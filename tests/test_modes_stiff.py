"""Modes on stiff springs: every root, its rigid-body share and its kind, against FE.

On springs ``alpha3`` the two rigid-body modes move to ``sqrt(alpha3)`` (translation,
exact) and just below it (rotation), and for stiff springs elastic roots lie below,
between or just above them, closer together than any fixed scan step.  The reference
is the independent FE oracle (``tests/oracles/fe_timoshenko.py``): its eigenvalues are
the complete spectrum of a symmetric pencil, so comparing *all* roots up to the n-th
elastic one counts missed or duplicated roots, and its eigenvectors give each root's
rigid share with no help from mbopt.

Tolerances:

* frequencies, 1e-7 relative: the FE mesh used (24 elements of degree 5) differs from
  a degree-5 mesh of 80 elements by at most 3.4e-9 on every case below, and from
  mbopt by at most 3.4e-9 as well (measured).  The closest pair of listed roots is
  9.9968 / 10.0 (3.2e-4 relative), far above the tolerance, so a missed, extra or
  swapped root cannot pass.
* rigid shares, 1e-6 absolute: measured FE-vs-mbopt difference <= 2e-10.  The
  closest share to the 1/2 threshold in these cases is 0.504 (alpha = (1, 50, 100)),
  so the classification is decided far outside the tolerance.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from oracles.fe_timoshenko import fe_modes, fe_rigid_shares

from mbopt.beam import ModalBasis, gauss_legendre, natural_frequencies
from mbopt.beam import roots as roots_module
from mbopt.beam.ranges import ALPHA123_MAX
from mbopt.beam.roots import family_roots
from mbopt.beam.spectrum import RIGID_SHARE_THRESHOLD, ModalSpectrum
from mbopt.errors import ConfigError

MESH = {"n_elem": 24, "degree": 5}
RTOL = 1e-7
SHARE_TOL = 1e-6

# The five cases a fixed-step scan got wrong (first five) and a grid over alpha3 = 0 ... 3000
# for four beams: the thesis beam, a stubbier one, a softer-in-shear one, a very stubby one.
CASES = [
    (0.1, 1000.0, 100.0), (0.1, 1000.0, 200.0), (0.3, 100.0, 50.0), (0.05, 400.0, 300.0),
    (0.1, 1000.0, 1000.0),
    (0.1, 1000.0, 0.0), (0.1, 1000.0, 20.0), (0.1, 1000.0, 3000.0),
    (0.3, 100.0, 100.0), (0.3, 100.0, 1000.0),
    (0.05, 400.0, 1000.0),
    (1.0, 50.0, 0.5), (1.0, 50.0, 100.0), (1.0, 50.0, 3000.0),
]


def _fe_parity(fe, x: np.ndarray) -> np.ndarray:
    """Whether each FE mode's w is even about 1/2 (from the FE vector alone)."""
    W, Wm = fe.W(x), fe.W(1.0 - x)
    return np.linalg.norm(W - Wm, axis=1) < np.linalg.norm(W + Wm, axis=1)


@pytest.mark.parametrize("alpha1, alpha2, alpha3", CASES)
def test_every_root_and_its_kind_match_fe(alpha1: float, alpha2: float,
                                          alpha3: float) -> None:
    """All roots up to the 10th elastic one: same number as FE, same values, same
    symmetry, same rigid share, same kind (rigid-like iff share > 1/2)."""
    b = ModalBasis(alpha1=alpha1, alpha2=alpha2, alpha3=alpha3, n=10)
    sp = b.spectrum()
    w_n = sp.elastic()[-1]
    listed = sp.omega <= w_n
    fe = fe_modes(alpha1, alpha2, alpha3, n_modes=int(listed.sum()) + 4, **MESH)
    share = fe_rigid_shares(fe, alpha2)
    below = fe.omega <= w_n * (1 + RTOL)
    assert below.sum() == listed.sum(), (fe.omega[below], sp.omega[listed])
    assert fe.omega[below.sum()] > w_n * (1 + RTOL)  # the next FE root is clearly above
    om, fom = sp.omega[listed], fe.omega[below]
    if alpha3 == 0.0:  # FE rigid modes are ~0 up to roundoff (<= 7e-5 observed)
        assert np.all(fom[:2] < 1e-3) and np.all(om[:2] == 0.0)
        om, fom = om[2:], fom[2:]
    np.testing.assert_allclose(om, fom, rtol=RTOL, atol=0)
    np.testing.assert_allclose(sp.rigid_share[listed], share[below], rtol=0, atol=SHARE_TOL)
    fe_kind = np.where(share[below] > RIGID_SHARE_THRESHOLD, "rigid", "elastic")
    assert list(np.array(sp.kind)[listed]) == list(fe_kind)
    if alpha3 > 0.0:  # (the FE zero eigenspace of the free beam has no parity)
        x = np.linspace(0.0, 0.45, 10)
        np.testing.assert_array_equal(sp.symmetric[listed], _fe_parity(fe, x)[below])
    # the basis is the 10 lowest FE roots with share <= 1/2
    fe_elastic = fe.omega[below][fe_kind == "elastic"]
    np.testing.assert_allclose(b.omega, fe_elastic, rtol=RTOL, atol=0)
    assert not b.is_rigid.any()
    # at most one rigid-like root per family; the translation always is one
    assert np.sum(sp.is_rigid & sp.symmetric) == 1
    assert np.sum(sp.is_rigid & ~sp.symmetric) <= 1


def test_roots_lost_by_a_fixed_step_scan_at_alpha3_100() -> None:
    """The two elastic roots the old scan lost (9.9968 between the rotation 9.9279 and
    the translation 10.0, and 12.7627) are back; REFERENCE.md's values to 4 decimals."""
    sp = ModalBasis(alpha1=0.1, alpha2=1000.0, alpha3=100.0, n=8).spectrum()
    assert [round(float(w), 4) for w in sp.omega[:5]] == [9.9279, 9.9968, 10.0, 10.8841,
                                                          12.7627]
    assert sp.kind[:5] == ("rigid", "elastic", "rigid", "elastic", "elastic")
    el = natural_frequencies(0.1, 1000.0, 100.0, n=8)
    assert [round(float(w), 4) for w in el[:4]] == [9.9968, 10.8841, 12.7627, 15.2582]


def test_translation_is_exact_and_not_elastic() -> None:
    """W = 1, Psi = 0 solves the BVP at omega = sqrt(alpha3) exactly: it is found at that
    value to the last bit, its shape is W = 1 (1e-9: the shape is T(omega, x) applied
    to (1, 0, 0, 0), where omega^2 - alpha3 is one rounding error), its share is 1, and
    it is never returned as elastic (at alpha3 = 200 it used to be)."""
    for a1, a2, a3 in [(0.1, 1000.0, 200.0), (0.3, 100.0, 50.0), (0.05, 400.0, 300.0),
                       (0.1, 1000.0, 1000.0)]:
        b = ModalBasis(alpha1=a1, alpha2=a2, alpha3=a3, n=10, rigid=True)
        t = np.sqrt(a3)
        assert np.sum(b.omega == t) == 1
        i = int(np.nonzero(b.omega == t)[0][0])
        assert b.is_rigid[i] and b.symmetric[i] and b.rigid_share[i] == 1.0
        x = np.linspace(0.0, 1.0, 11)
        np.testing.assert_allclose(b.W(x)[i], 1.0, atol=1e-9)
        np.testing.assert_allclose(b.Psi(x)[i], 0.0, atol=1e-9)
        assert not np.any(np.abs(b.elastic() - t) < 1e-9 * t)


@pytest.mark.parametrize("alpha3", [1e-8, 0.5, 20.0, 100.0])
def test_rotation_within_temple_bounds(alpha3: float) -> None:
    """The rotation-like root against analytic bounds (no FE).

    The rigid rotation r = (x - 1/2, 1) has Rayleigh quotient R = alpha3 alpha2 /
    (alpha2 + 12) and residual variance sigma^2 = R (alpha3 - R) (its operator image is
    (alpha3 (x - 1/2), 0)).  If it is the lowest antisymmetric eigenvalue lam_1 and
    lam_2 the next, Temple's inequality gives R - sigma^2/(lam_2 - R) <= lam_1 <= R.
    At alpha3 = 1e-8 the bracket is 4.8e-12 R wide: the soft-spring rigid roots are
    resolved to full precision.  1e-14 relative slack for rounding.
    """
    a1, a2 = 0.1, 1000.0
    b = ModalBasis(alpha1=a1, alpha2=a2, alpha3=alpha3, n=2, rigid=True)
    anti = b.omega[~b.symmetric] ** 2
    assert b.is_rigid[~b.symmetric].tolist() == [True, False]
    R = alpha3 * a2 / (a2 + 12.0)
    lower = R - R * (alpha3 - R) / (anti[1] - R)
    assert lower * (1 - 1e-14) <= anti[0] <= R * (1 + 1e-14)


def test_hybrid_rotation_classified_by_share() -> None:
    """alpha3 = 1000: the rotation is shared out; 30.9078 keeps 0.570 (> 1/2, rigid-like),
    27.5377 below it 0.094 (elastic).  Shares from REFERENCE.md / FE to 3 decimals."""
    sp = ModalBasis(alpha1=0.1, alpha2=1000.0, alpha3=1000.0, n=4).spectrum()
    i = int(np.argmin(np.abs(sp.omega - 30.9078)))
    assert sp.kind[i] == "rigid" and round(float(sp.rigid_share[i]), 3) == 0.570
    assert sp.kind[0] == "elastic" and round(float(sp.rigid_share[0]), 3) == 0.094
    assert not sp.symmetric[i] and not sp.symmetric[0]


def test_hybridisation_window_has_no_rotation_like_mode() -> None:
    """alpha3 = 1150 on the thesis beam: no antisymmetric mode keeps more than half of
    the rotation (FE: largest share 0.37), so the only rigid-like mode is the
    translation, and rigid=True prepends only that one."""
    a1, a2, a3 = 0.1, 1000.0, 1150.0
    b = ModalBasis(alpha1=a1, alpha2=a2, alpha3=a3, n=10, rigid=True)
    assert b.is_rigid.tolist() == [True] + [False] * 10
    assert b.omega[0] == np.sqrt(a3)
    sp = b.spectrum()
    assert sp.is_rigid.sum() == 1
    assert np.max(sp.rigid_share[~sp.symmetric]) < 0.45
    fe = fe_modes(a1, a2, a3, n_modes=40, **MESH)  # every root up to omega = 60
    assert np.max(fe_rigid_shares(fe, a2)[~_fe_parity(fe, np.linspace(0, 0.45, 10))]) < 0.45


def test_spectrum_is_a_frozen_read_only_record() -> None:
    """spectrum() returns a frozen ModalSpectrum with read-only arrays, ascending, and
    the rigid=True basis is its rigid-like modes followed by its first n elastic ones."""
    b = ModalBasis(alpha1=0.1, alpha2=1000.0, alpha3=200.0, n=5, rigid=True)
    sp = b.spectrum()
    assert isinstance(sp, ModalSpectrum) and len(sp) == sp.omega.size
    assert sp.threshold == RIGID_SHARE_THRESHOLD == 0.5
    assert np.all(np.diff(sp.omega) >= 0)
    with pytest.raises(ValueError):
        sp.omega[0] = 1.0
    with pytest.raises(AttributeError):
        sp.kind = ()  # type: ignore[misc]
    np.testing.assert_array_equal(b.omega[b.is_rigid], sp.omega[sp.is_rigid])
    np.testing.assert_array_equal(b.omega[~b.is_rigid], sp.elastic()[:5])
    np.testing.assert_array_equal(b.rigid_share[b.is_rigid], sp.rigid_share[sp.is_rigid])
    assert set(sp.kind) == {"rigid", "elastic"}


def test_rigid_like_modes_above_the_elastic_ones_are_found() -> None:
    """With stiff springs elastic modes lie below both rigid-like ones (alpha3 = 3000,
    n = 2: the translation 54.7723 and the rotation-like 54.9085, share 0.964, are above
    the elastic 30.6414 and 31.4604); spectrum() and rigid=True still return them (the
    rotation from its search window), and the four modes are orthonormal in the kinetic
    inner product (1e-9: roots and quadrature)."""
    b = ModalBasis(alpha1=0.1, alpha2=1000.0, alpha3=3000.0, n=2, rigid=True,
                   normalization="mass")
    assert b.is_rigid.tolist() == [True, True, False, False]
    assert b.omega[0] == np.sqrt(3000.0)
    assert [round(float(w), 4) for w in b.omega[1:]] == [54.9085, 30.6414, 31.4604]
    assert round(float(b.rigid_share[1]), 3) == 0.964
    sp = b.spectrum()
    assert sp.omega[-2:].tolist() == sorted(b.omega[:2].tolist())
    x, wq = gauss_legendre(panels=16, order=16)
    st = b.state(x)
    G = (st[:, :, 0] * wq) @ st[:, :, 0].T + (st[:, :, 2] * wq) @ st[:, :, 2].T / 1000.0
    np.testing.assert_allclose(G, np.eye(4), atol=1e-9)


def test_stiff_modes_solve_the_bvp() -> None:
    """Shapes on stiff springs (alpha3 = 1000) satisfy the ODE and the free ends.

    4th-order central differences with h = 1e-3: error ~ h^4 f^(5)/30, with wave
    numbers up to ~20 that is ~1e-7 of the scale, hence the 1e-6 bound."""
    a1, a2, a3 = 0.1, 1000.0, 1000.0
    b = ModalBasis(alpha1=a1, alpha2=a2, alpha3=a3, n=8, rigid=True)
    h = 1e-3
    x = np.linspace(0.1, 0.9, 9)
    W, dW, P, dP = (b.state(x)[:, :, j] for j in range(4))

    def d(f):
        return (f(x - 2 * h) - 8 * f(x - h) + 8 * f(x + h) - f(x + 2 * h)) / (12 * h)

    om2 = b.omega[:, None] ** 2
    r1 = d(b.dW) + (om2 - a3) * W - dP
    r2 = d(b.dPsi) + a1 * om2 * P + a1 * a2 * (dW - P)
    scale = np.abs(om2 * W).max() + np.abs(a1 * a2 * P).max()
    assert np.abs(r1).max() / scale < 1e-6
    assert np.abs(r2).max() / scale < 1e-6
    ends = b.state([0.0, 1.0])
    np.testing.assert_allclose(ends[:, :, 1] - ends[:, :, 2], 0, atol=1e-9)
    np.testing.assert_allclose(ends[:, :, 3], 0, atol=1e-8 * np.abs(ends).max())


def test_determinant_and_count_refinements_agree(monkeypatch: pytest.MonkeyPatch) -> None:
    """The two refinements of an isolated root give the same root to ~1 ulp (measured
    1.3e-15): the half-beam determinant (used where it is well conditioned) and the
    signed dynamic-stiffness determinant (used elsewhere), forced here everywhere."""
    ks = np.arange(1, 12)
    ref = family_roots("anti", ks, 0.1, 1000.0, 100.0)
    ref_s = family_roots("sym", ks + 1, 0.1, 1000.0, 0.0)
    monkeypatch.setattr(roots_module, "_DET_LOG_GROWTH", -1.0)
    np.testing.assert_allclose(family_roots("anti", ks, 0.1, 1000.0, 100.0), ref,
                               rtol=1e-13, atol=0)
    np.testing.assert_allclose(family_roots("sym", ks + 1, 0.1, 1000.0, 0.0), ref_s,
                               rtol=1e-13, atol=0)


@pytest.mark.parametrize("kwargs, msg", [
    ({"alpha3": 1e300}, r"alpha3 must be in \[0, 1e6\], got 1e\+300"),
    ({"alpha1": 1e-300}, r"alpha1 must be in \[1e-3, 10\], got 1e-300"),
    ({"alpha1": 100.0}, r"alpha1 must be in \[1e-3, 10\], got 100"),
    ({"alpha2": 1e300}, r"alpha2 must be in \[10, 1e9\], got 1e\+300"),
    ({"alpha2": 5.0}, r"alpha2 must be in \[10, 1e9\], got 5"),
    ({"alpha2": -1.0}, r"alpha2 must be > 0 \(accepted range \[10, 1e9\]\), got -1"),
    ({"alpha3": -2.0}, r"alpha3 must be >= 0 \(accepted range \[0, 1e6\]\), got -2"),
    ({"alpha3": float("inf")}, "alpha3 must be finite"),
    ({"alpha2": 1e5, "alpha3": 1e4}, r"alpha1\*alpha2\*alpha3 .* must be <= 1e7, got 1e\+08"),
])
def test_out_of_range_groups_refused_at_once(kwargs: dict, msg: str) -> None:
    """Extreme groups are a ConfigError naming the accepted range and the value, raised
    before any search (these used to take minutes or hang); 0.5 s is generous for a
    check that takes microseconds."""
    t = time.perf_counter()
    with pytest.raises(ConfigError, match=msg):
        ModalBasis(**{"alpha1": 0.1, "alpha2": 1000.0, "n": 8, **kwargs})
    assert time.perf_counter() - t < 0.5


def test_accepted_range_corners_are_bounded() -> None:
    """Corners of the accepted box finish quickly with finite shapes: measured 0.1-0.3 s
    each for n = 10 (1.6 s at most for n = 200, rigid=True); 10 s for all four is a
    loose bound for a shared machine, the per-test timeout being the hard one."""
    t = time.perf_counter()
    for a1, a2, a3 in [(1e-3, 10.0, 1e6), (10.0, 1e9, ALPHA123_MAX / 1e10),
                       (10.0, 10.0, 1e-12), (1e-3, 1e9, 10.0)]:
        b = ModalBasis(alpha1=a1, alpha2=a2, alpha3=a3, n=10, rigid=True)
        assert b.size == 12 and np.all(np.isfinite(b.state(np.linspace(0, 1, 21))))
    assert time.perf_counter() - t < 10.0
