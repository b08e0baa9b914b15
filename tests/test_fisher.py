"""Fisher information of model C's substrate parameters (mbopt.identification.fisher)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from mbopt.errors import ConfigError
from mbopt.identification import Experiment, identify, read_measurements, simulate_measurements
from mbopt.identification.experiment_design import ExperimentDesign
from mbopt.identification.fisher import FisherModel, predicted_stderr, prior_points
from mbopt.identification.problem import SensorProblem

ROOT = Path(__file__).resolve().parents[1]
PH76 = np.array([0.80, 0.19, 3.76])


@pytest.fixture(scope="module")
def thesis() -> tuple[Experiment, ExperimentDesign, FisherModel]:
    ex = Experiment(name="force")
    d = ExperimentDesign.from_experiment(ex)
    return ex, d, FisherModel(ex, d)


def test_jacobian_matches_finite_differences_of_scipy_simulation(thesis) -> None:
    """The exact CasADi Jacobian against central differences of an independent simulator
    (simulate_measurements: scipy's expm on the exact grid)."""
    ex, d, fm = thesis
    J = fm.jacobians(d, PH76)
    fd_w, fd_p = np.zeros_like(J["w"]), np.zeros_like(J["psi"])
    for p in range(3):
        h = 1e-5 * PH76[p]
        up, dn = PH76.copy(), PH76.copy()
        up[p] += h
        dn[p] -= h
        mu = simulate_measurements(ex, beta1=up[0], beta2=up[1], beta_mu=up[2], noise=0.0)
        md = simulate_measurements(ex, beta1=dn[0], beta2=dn[1], beta_mu=dn[2], noise=0.0)
        fd_w[:, p] = (mu.w - md.w) / (2 * h)
        fd_p[:, p] = (mu.psi - md.psi) / (2 * h)
    # central differences with a 1e-5 relative step: truncation ~1e-10 and rounding
    # ~1e-11 relative to the largest entry; 1e-6 leaves a wide margin
    for J_, fd in ((J["w"], fd_w), (J["psi"], fd_p)):
        assert np.abs(J_ - fd).max() <= 1e-6 * np.abs(fd).max()
    # the predictions themselves: the same exact discretisation (roundoff)
    m0 = simulate_measurements(ex, beta1=0.80, beta2=0.19, beta_mu=3.76, noise=0.0)
    pred = fm.predictions(d, PH76)
    assert np.abs(pred["w"].ravel() - m0.w).max() <= 1e-10 * np.abs(m0.w).max()
    assert np.abs(pred["psi"].ravel() - m0.psi).max() <= 1e-10 * np.abs(m0.psi).max()


def test_fisher_equals_gauss_newton_covariance_of_identify(thesis) -> None:
    """With sigma_q = scale_q * sigma_hat at the estimate, F^-1 is identify's covariance."""
    ex, d, fm = thesis
    ex0 = replace(ex, multistart=0)
    data = read_measurements(ROOT / "problems/sensing/ph76_force.csv")
    prob = SensorProblem(ex0, data)
    res = identify(ex0, data, problem=prob)
    dd = replace(d, sigma=(("w", prob.scale[0] * res.sigma), ("psi", prob.scale[1] * res.sigma)))
    se = predicted_stderr(fm.information(dd, res.theta))
    # the same J by two graphs (Taylor exponentials on the data's grid vs on the sample
    # grid): agreement to rounding, 1e-8 relative
    np.testing.assert_allclose(se, res.stderr, rtol=1e-8)


def test_thesis_experiment_expected_relative_errors(thesis) -> None:
    """At the truth, the thesis's experiment expects relative errors of 48 %, 48 %, 40 %
    (docs/tutorial-identify.md, section 5: two digits)."""
    _, d, fm = thesis
    rel = predicted_stderr(fm.information(d, PH76)) / PH76
    np.testing.assert_allclose(rel, [0.48, 0.48, 0.40], atol=0.005)  # 2-digit rounding
    F = fm.information(d, PH76)
    assert np.allclose(F, F.T, rtol=1e-12)
    assert np.linalg.eigvalsh(F).min() > 0


def test_robust_information_is_the_prior_average(thesis) -> None:
    """The robust information is the mean over prior points (noise fixed at the first)."""
    _, d, fm = thesis
    pts = prior_points(PH76, spread=1.5, count=3, seed=1)
    assert np.allclose(pts[0], PH76)
    assert np.all((pts >= PH76 / 1.5 - 1e-12) & (pts <= PH76 * 1.5 + 1e-12))
    sig = fm.sigmas(d, PH76)
    da = replace(d, sigma=tuple(sig.items()))
    mean = np.mean([fm.information(da, t) for t in pts], axis=0)
    np.testing.assert_allclose(fm.robust_information(d, pts), mean, rtol=1e-12)  # rounding


def test_shape_fit_matches_the_mode_shapes(thesis) -> None:
    """Chebyshev rows (CasADi) against the exact mode shapes, at off-node positions."""
    _, _, fm = thesis
    x = ca.MX.sym("x")
    f = ca.Function("row", [x], [fm.shapes.symbolic(x)])
    xs = np.array([0.0, 0.137, 0.5, 0.8123, 1.0])
    exact = fm.shapes.rows(xs)
    fit = np.vstack([np.asarray(f(v)) for v in xs])
    assert np.abs(fit - exact).max() <= 1e-9 * np.abs(exact).max()  # SHAPE_TOL


@pytest.mark.parametrize(("kwargs", "key"), [
    ({"sensors": (0.5, 1.5)}, "design.sensors"),
    ({"sensors": (0.5, 0.5)}, "design.sensors"),
    ({"channels": ("w", "eta")}, "design.channels"),
    ({"levels": (1.0,) * 3}, "design.levels"),
    ({"levels": (2.0,) * 100}, "design.levels"),
    ({"input_step": 0.3}, "design.input_step"),
    ({"rate": -1.0}, "design.rate"),
    ({"sigma": (("w", 0.1),)}, "design.sigma"),
])
def test_bad_design_is_a_config_error_naming_the_key(kwargs, key) -> None:
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        ExperimentDesign(**kwargs)


def test_theta_outside_the_bounds_is_refused(thesis) -> None:
    _, d, fm = thesis
    with pytest.raises(ConfigError, match=r"identify\.bounds"):
        fm.information(d, [0.8, 0.19, 500.0])
