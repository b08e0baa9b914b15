"""Segment matrices of a distributed leg design against model A's whole-body matrices."""

import numpy as np
import pytest

from mbopt.design.matrices import DesignSystem, resolved_rank, segment_matrices
from mbopt.design.segments import FieldDesign, SegmentDesign
from mbopt.errors import ConfigError
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.profiles.profile import Profile

DAMPING = (10.0, 10.0, 0.5)


@pytest.fixture(scope="module")
def model():
    return ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=2)


def _design(k, par="constant", **kw):
    return SegmentDesign(segments=k, alpha3=FieldDesign("alpha3", k, 1.0, 100.0),
                         alpha4=FieldDesign("alpha4", k, 0.0, 50.0), parametrisation=par,
                         **kw)


@pytest.mark.parametrize(("k", "par"), [(1, "constant"), (7, "constant"), (6, "bspline")])
def test_uniform_design_is_model_a(model, k, par):
    """A uniform design reproduces ShapeTrackingModel.state_space (a sign flip of a leg
    term would not): A to 1e-12 of its norm, the forcing to 1e-12 of its norm."""
    prof = Profile.valley(amplitude=0.1)
    system = DesignSystem(segment_matrices(model, _design(k, par)), DAMPING)
    x = _design(k, par).uniform(37.0, 12.0)
    Am, Bm = model.state_space([37.0, 12.0, *DAMPING])
    u = model.loads(prof, [0.0])[0]
    A = system.A(x)
    assert np.abs(A - Am).max() <= 1e-12 * np.abs(Am).max()
    f, fm = system.forcing_map(prof, 0.0) @ x, Bm @ u
    assert np.abs(f - fm).max() <= 1e-12 * np.abs(fm).max()
    assert np.allclose(system.reference(prof, 0.0), u, rtol=0, atol=1e-13)


@pytest.mark.parametrize(("k", "par"), [(1, "constant"), (5, "constant"), (64, "constant"),
                                        (9, "bspline")])
def test_segments_sum_to_whole_body(model, k, par):
    sm = segment_matrices(model, _design(k, par))
    # the quadrature's own doubling error bounds the difference to the model's matrices
    tol = 1e-13 + 10 * sm.quadrature_error
    for seg, whole in ((sm.M1, model.matrices.M1), (sm.K3, model.matrices.K3)):
        assert np.abs(seg.sum(axis=0) - whole).max() <= tol * max(1.0, np.abs(whole).max())


def test_nonuniform_legs_change_only_their_rows(model):
    k = 4
    d = _design(k)
    system = DesignSystem(segment_matrices(model, d), DAMPING)
    x = d.uniform(10.0, 5.0)
    x[0] = 60.0  # stiffer legs at the head
    dA = system.A(x) - system.A(d.uniform(10.0, 5.0))
    nq, nw = model.nq, model.nw
    rows = np.flatnonzero(np.abs(dA).sum(axis=1))
    assert set(rows) <= set(range(nq, nq + nw))
    # stiffer legs: the deflection stiffness block M1^-1 (sum c_k M1^(k)) grows (A's
    # block is its negative): positive-definite increase
    blk = -dA[nq:nq + nw, :nw]
    sym = model.matrices.M1 @ blk
    assert np.all(np.linalg.eigvalsh((sym + sym.T) / 2) > 0)


def test_resolved_rank_of_two_modes(model):
    """n = 2: the alpha3 map has 3 (M1) + 2 (F_w) entries, alpha4 4 (K3) + 2 (F_psi)."""
    sm = segment_matrices(model, _design(32))
    assert resolved_rank(sm, Profile.valley(amplitude=0.1)) == (5, 6)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"segments": 0}, "segments must be an integer"),
    ({"lower": 5.0, "upper": 1.0}, "lower <= upper"),
    ({"lower": float("nan")}, "finite"),
    ({"lower": -1.0}, ">= 0"),
    ({"start": 500.0}, "inside the bounds"),
])
def test_field_validation(kwargs, match):
    args = {"name": "alpha3", "segments": 3, "lower": 0.0, "upper": 10.0, **kwargs}
    with pytest.raises(ConfigError, match=match):
        FieldDesign(**args)


def test_design_validation():
    with pytest.raises(ConfigError, match="degree \\+ 1"):
        _design(2, "bspline")
    with pytest.raises(ConfigError, match="smoothness_order"):
        _design(3, smoothness_order=3)
    with pytest.raises(ConfigError, match="price must be >= 0"):
        _design(3, price=-1.0)
