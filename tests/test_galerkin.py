"""Galerkin matrices and load projections (eq 4.7)."""

import numpy as np
import pytest
from conftest import ALPHA1, ALPHA2, truncated_match

from mbopt.beam import ModalBasis, galerkin_matrices, project
from mbopt.errors import ConfigError, SolverError


@pytest.fixture(scope="module")
def basis2():
    return ModalBasis(alpha1=ALPHA1, alpha2=ALPHA2, n=2)


def test_chapter4_load_projection_F_w(basis2):
    """F_w = int W eta for eta = 0.1 (x^2 - x): thesis (-6.01e-3, 0).

    mbopt gives -6.0169e-3: the printed -6.01 is the truncation (rounding gives -6.02);
    accepted by the printed-digit rule of conftest.truncated_match. The second entry
    vanishes by symmetry (quadrature round-off 1e-15).
    """
    Fw = project(basis2, lambda x: 0.1 * (x**2 - x))
    assert truncated_match(Fw[0] * 1e3, -6.01, 2)
    assert Fw[0] == pytest.approx(-6.016912e-3, rel=1e-6)
    assert abs(Fw[1]) < 1e-14


def test_chapter6_boundary_force_projection(basis2):
    """Q0 = Q1 = 1 end forces project to W(0) Q0 + W(1) Q1: REFERENCE.md -3.16233.

    With W_1(1/2) = 1 the free ends of mode 1 sit at -1.58117 (tolerance: half a unit of
    the 5th printed decimal); mode 2 is antisymmetric, so its ends cancel.
    """
    Wends = basis2.W([0.0, 1.0])
    Fw = Wends[:, 0] + Wends[:, 1]
    assert Fw[0] == pytest.approx(-3.16233, abs=5e-6)
    assert abs(Fw[1]) < 1e-12


def test_F_psi_depends_on_antisymmetric_rule(basis2):
    """F_psi = int Psi eta_xx: first entry 0 by symmetry; the second scales with the rule.

    The thesis prints (0, 0.55); no stated rule gives 0.55 (docs/reproduction.md). We pin
    the values of each rule (independent of anything but the rule's definition):
    end: 0.2 int Psi_2 with W_2(1) = 1.
    """
    vals = {}
    for rule in ("end", "psi_mid", "max"):
        b = ModalBasis(alpha1=ALPHA1, alpha2=ALPHA2, n=2, antisymmetric=rule)
        Fp = project(b, lambda x: 0.2 + 0 * x, against="Psi")
        assert abs(Fp[0]) < 1e-12
        vals[rule] = Fp[1]
    # max |W_2| is attained at the free ends, so 'max' and 'end' coincide
    assert vals["max"] == pytest.approx(vals["end"], rel=1e-6)
    # end rule: int Psi_2 = W(1) - W(0) - int (W' - Psi) = 2 - (shear term); shear is small
    assert 0.4 < vals["end"] < 0.42
    assert vals["end"] / vals["psi_mid"] == pytest.approx(
        abs(ModalBasis(alpha1=ALPHA1, alpha2=ALPHA2, n=2).Psi([0.5])[1, 0]), rel=1e-10)


def test_sparsity_pattern_from_symmetry():
    """Thesis p. 'entries ij of M1, M2, K1, K2, Kc vanish for i+j odd, of K3 for i+j even'."""
    b = ModalBasis(alpha1=ALPHA1, alpha2=ALPHA2, n=6)
    g = galerkin_matrices(b)
    i, j = np.indices((6, 6))
    odd = (i + j) % 2 == 1
    for name in ("M1", "M2", "K1", "K2", "Kc"):
        m = getattr(g, name)
        assert np.abs(m[odd]).max() < 1e-10 * np.abs(m).max(), name
    assert np.abs(g.K3[~odd]).max() < 1e-10 * np.abs(g.K3).max()


def test_modal_identities():
    """Consistency of the matrices with the eigenproblem (an independent analytic identity).

    For each mode, multiplying the eigen-equations by the mode itself and integrating by
    parts (free ends) gives  K1 - Kc - Kc^T... precisely: the energy balance
    alpha1 alpha2 (K1 - 2 Kc_sym + M2) + K2 = omega^2 (alpha1 alpha2 M1 + alpha1 M2)
    on the diagonal (Rayleigh quotient), and the same matrix identity off the diagonal
    equals 0 (orthogonality). Quadrature: 1e-9 relative.
    """
    b = ModalBasis(alpha1=ALPHA1, alpha2=ALPHA2, n=8)
    g = galerkin_matrices(b)
    s = ALPHA1 * ALPHA2
    stiff = s * (g.K1 - g.Kc - g.Kc.T + g.M2) + g.K2
    mass = s * g.M1 + ALPHA1 * g.M2
    lhs = stiff - np.diag(b.omega**2) @ mass
    assert np.abs(lhs).max() < 1e-8 * np.abs(stiff).max()


def test_quadrature_convergence_reported():
    """The doubling check is measured and tiny for the default rule; a crude rule fails."""
    b = ModalBasis(alpha1=ALPHA1, alpha2=ALPHA2, n=20)
    g = galerkin_matrices(b)
    assert g.quadrature_error < 1e-10
    with pytest.raises(SolverError, match="not converged"):
        galerkin_matrices(b, panels=1, order=4)


def test_matrices_frozen():
    """Matrices are read-only."""
    g = galerkin_matrices(ModalBasis(alpha1=ALPHA1, alpha2=ALPHA2, n=2))
    with pytest.raises(ValueError):
        g.M1[0, 0] = 0.0


def test_project_rejects_bad_function(basis2):
    """A load that is not finite is a ConfigError."""
    with pytest.raises(ConfigError, match="finite"), np.errstate(invalid="ignore"):
        project(basis2, lambda x: np.log(x - 0.5))
    with pytest.raises(ConfigError, match="against"):
        project(basis2, lambda x: x, against="U")
