"""mbopt's transfer-matrix modal solver against an independent finite-element model.

The oracle (``tests/oracles/fe_timoshenko.py``) discretises the weak form of the
same free-free Timoshenko equations with Lagrange elements and shares no code
with :mod:`mbopt.beam`.  Measured relative differences between mbopt and the
FE meshes used here are below 3e-9 (FE discretisation error plus roundoff in
the FE eigenvalues; mbopt matches a degree-5 FE to ~1e-11 on the free beam),
so the 1e-4 tolerance of the brief leaves over four orders of magnitude of
margin for the oracle.  A wrong root fails it; a missed or duplicated root
shifts every later mode by at least the gap to its neighbour, which is
>= 1.7e-4 relative for all spectra used (closest pairs: 33.1732/33.1788 on the
slender beam, and the stubby beam on alpha3 = 20), and duplicates are also
caught directly by requiring strictly increasing frequencies.
"""

from __future__ import annotations

import numpy as np
import pytest
from oracles.fe_timoshenko import fe_frequencies, fe_modes

from mbopt.beam import ModalBasis

RTOL = 1e-4
# Degree-3 elements on 200 elements: 1202 dofs, FE error <= 6e-10 for the
# lowest 12 modes of both beams below (checked against degree 5 on 80 elements).
MESH = {"n_elem": 200, "degree": 3}

SLENDER = (0.1, 1000.0)  # the thesis beam: omega^2 < alpha2 for the first 10 modes
STUBBY = (0.3, 50.0)  # omega^2 > alpha2 from the 3rd elastic mode on


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a / b - 1.0)))


@pytest.mark.parametrize("alpha1, alpha2", [SLENDER, STUBBY], ids=["slender", "stubby"])
def test_free_beam_first_ten_elastic_frequencies(alpha1: float, alpha2: float) -> None:
    """First 10 elastic frequencies of the free beam (alpha3 = 0) match FE.

    Tolerance: 1e-4 relative (see module docstring); measured mbopt-vs-FE
    difference <= 5.3e-10, mbopt's bisection is to ~1 ulp.  The FE model's two
    rigid-body modes are skipped; they must be ~0 (roundoff in a zero
    eigenvalue of the ill-scaled pencil gives omega <= 7e-5 observed, so the
    bound is 1e-3).
    """
    fe = fe_frequencies(alpha1, alpha2, 0.0, n_modes=12, **MESH)
    omega = ModalBasis(alpha1=alpha1, alpha2=alpha2, n=10).omega
    assert np.all(fe[:2] < 1e-3)
    assert np.all(np.diff(omega) > 0)
    assert _rel(omega, fe[2:]) < RTOL
    if (alpha1, alpha2) == STUBBY:  # the regime the brief asks to exercise
        assert np.sum(omega**2 > alpha2) >= 5


@pytest.mark.parametrize("alpha1, alpha2", [SLENDER, STUBBY], ids=["slender", "stubby"])
@pytest.mark.parametrize("alpha3", [0.5, 20.0])
def test_beam_on_springs_with_rigid_modes(alpha1: float, alpha2: float, alpha3: float) -> None:
    """With springs, mbopt's 2 rigid-body + 10 elastic frequencies match FE's lowest 12.

    Tolerance: 1e-4 relative, as above (measured difference <= 2.5e-9 on this
    mesh, dominated by FE roundoff in the rigid modes' small eigenvalues).
    The rigid translation is exactly sqrt(alpha3) in both models (constant w,
    psi = 0 is in the FE space), the rigid rotation lies just below it.
    """
    fe = fe_frequencies(alpha1, alpha2, alpha3, n_modes=12, **MESH)
    b = ModalBasis(alpha1=alpha1, alpha2=alpha2, alpha3=alpha3, n=10, rigid=True)
    assert b.omega.shape == (12,)
    assert list(b.is_rigid) == [True, True] + [False] * 10
    assert np.all(np.diff(b.omega) > 0)
    assert _rel(b.omega, fe) < RTOL
    assert b.omega[1] == pytest.approx(np.sqrt(alpha3), rel=1e-9)
    assert b.omega[0] < np.sqrt(alpha3)


def test_thirty_modes_no_missed_or_duplicated_roots() -> None:
    """mbopt's first 30 elastic frequencies equal FE's 30 lowest elastic ones.

    The FE eigenvalues are the complete spectrum of a symmetric pencil, so a
    root missed (or found twice) by mbopt's sign-change scan shifts the whole
    tail and fails by far more than the tolerance.  This range includes the
    onset of the second (shear) spectrum at omega^2 = alpha2 and the close pair
    33.1732 / 33.1788 (relative gap 1.7e-4).  Tolerance 1e-4 relative; degree-4
    elements on 100 elements give an FE error <= 2e-9 up to mode 30 (measured
    against degree 5 on 120 elements); the mbopt-vs-FE difference is 1.8e-9.
    """
    alpha1, alpha2 = SLENDER
    fe = fe_frequencies(alpha1, alpha2, 0.0, n_elem=100, degree=4, n_modes=32)
    omega = ModalBasis(alpha1=alpha1, alpha2=alpha2, n=30).omega
    assert omega.shape == (30,)
    assert np.all(np.diff(omega) > 0)
    assert np.sum(omega**2 > alpha2) >= 10
    assert _rel(omega, fe[2:]) < RTOL


@pytest.mark.parametrize("degree", [1, 2])
@pytest.mark.parametrize("alpha1, alpha2", [SLENDER, STUBBY], ids=["slender", "stubby"])
def test_fe_oracle_converges_at_expected_rate(alpha1: float, alpha2: float,
                                              degree: int) -> None:
    """The FE fundamental frequency converges to mbopt's at rate ~2p.

    For a conforming Galerkin discretisation of a smooth eigenfunction with
    degree-p elements the eigenvalue error is O(h^(2p)) (and so is the relative
    frequency error), and by the min-max principle it is positive.  Rates
    observed on n_elem = 4, 8, 16 are 1.92-1.99 (p = 1) and 3.84-3.98 (p = 2),
    so the bounds 2p - 0.5 <= rate <= 2p + 0.5 accept the pre-asymptotic first
    step.  The reference (mbopt) is accurate to ~1e-11, far below the smallest
    error here (~1e-5).
    """
    ref = ModalBasis(alpha1=alpha1, alpha2=alpha2, n=1).omega[0]
    n_elems = np.array([4, 8, 16])
    err = np.array([fe_frequencies(alpha1, alpha2, 0.0, n_elem=ne, degree=degree,
                                   n_modes=3)[2] / ref - 1.0 for ne in n_elems])
    assert np.all(err > 0), err  # Rayleigh-Ritz: FE frequencies are upper bounds
    rates = np.log(err[:-1] / err[1:]) / np.log(n_elems[1:] / n_elems[:-1])
    assert np.all(rates >= 2 * degree - 0.5), rates
    assert np.all(rates <= 2 * degree + 0.5), rates


def test_mode_shapes_match_fe_eigenvectors() -> None:
    """W (and Psi) of the first 4 elastic modes match the FE eigenvectors.

    The FE eigenvectors are scaled as mbopt's default ('midpoint'/'end'):
    W(1/2) = 1 for symmetric modes, W(1) = 1 for antisymmetric ones; the
    symmetry is detected on the FE side (W(1/2) = 0 for antisymmetric modes)
    and must agree with ``ModalBasis.symmetric``.  The points are FE nodes,
    where the measured error is ~3e-10 for W and ~6e-10 for Psi (|Psi| <= 10),
    so 1e-5 absolute for W (1e-4 for Psi) is loose but would catch a wrong
    shape, sign or normalisation.
    """
    alpha1, alpha2 = SLENDER
    x = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    b = ModalBasis(alpha1=alpha1, alpha2=alpha2, n=4)
    fe = fe_modes(alpha1, alpha2, 0.0, n_modes=6, **MESH)
    W, Psi = fe.W(x)[2:], fe.Psi(x)[2:]
    sym = np.abs(W[:, 2]) > 1e-6 * np.abs(W).max(axis=1)
    np.testing.assert_array_equal(sym, b.symmetric)
    scale = np.where(sym, W[:, 2], W[:, 4])
    np.testing.assert_allclose(W / scale[:, None], b.W(x), rtol=0, atol=1e-5)
    np.testing.assert_allclose(Psi / scale[:, None], b.Psi(x), rtol=0, atol=1e-4)
