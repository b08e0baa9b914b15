"""Substrate reconstruction (model A): forward maps against simulation, exact recovery in
the noise-free limit, the Bayesian band's calibration, bounds, and the CLI contract."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from mbopt.errors import ConfigError
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.profiles import Profile
from mbopt.reconstruct.basis import ProfileBasis
from mbopt.reconstruct.moving import moving_forward_map, reconstruct_moving
from mbopt.reconstruct.problem import band_halfwidth, solve_gaussian
from mbopt.reconstruct.static import Prior, forward_map, reconstruct_static
from mbopt.sim import simulate

pytestmark = pytest.mark.timeout(240)

GAINS = {"alpha3": 100.0, "alpha4": 1.0, "alpha_w": 10.0, "alpha_psi": 10.0}
XS = np.linspace(0.0, 1.0, 6)


@pytest.fixture(scope="module")
def rigid():
    return ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=6, rigid=True)


def test_basis_against_legendre_norms_and_profiles():
    b = ProfileBasis(terms=6)
    # int_0^1 P_j(2x-1)^2 dx = 1 / (2 j + 1) (Legendre orthogonality), to rounding
    np.testing.assert_allclose(b.gram(), np.diag(1.0 / (2 * np.arange(6) + 1)), atol=1e-14)
    x = np.linspace(0, 1, 9)
    for j, pr in enumerate(b.profiles()):
        eta, _, eta_xx = pr.evaluate(x, 0.0)
        np.testing.assert_allclose(eta, b.values(x)[:, j], atol=1e-12)
        np.testing.assert_allclose(eta_xx, b.values(x, derivative=2)[:, j], atol=1e-9)


def test_noise_free_profile_in_the_basis_is_recovered(rigid):
    b = ProfileBasis(terms=6)
    g = rigid.parameters(**GAINS)
    c_true = np.array([-0.02, 0.01, 0.03, -0.01, 0.005, 0.002])
    G = forward_map(rigid, g, b, XS)
    y = G @ c_true
    # six unknowns, twelve independent readings: with a vague prior (scale 1e3) the
    # estimate is the exact solution up to the prior's pull, ~ (s / scale)^2 = 1e-14
    r = reconstruct_static(rigid, g, sensors=XS, w=y[:6], psi=y[6:], noise_w=1e-8,
                           noise_psi=1e-8, basis=b, prior=Prior(scale=1e3, length=0.0))
    np.testing.assert_allclose(r.coefficients[0], c_true, rtol=1e-6, atol=1e-9)
    assert r.observable_rank == 6
    # cvxpy (Clarabel, default tolerance ~1e-8) and the closed form agree
    assert r.closed_form_gap is not None and r.closed_form_gap < 1e-5


def test_static_forward_map_matches_a_long_simulation(rigid):
    """The equilibrium map against the time integrator (CVODES) run to steady state."""
    b = ProfileBasis(terms=4)
    g = rigid.parameters(**GAINS)
    c = np.array([0.01, -0.02, 0.015, 0.005])
    prof = Profile(sum(float(c[j]) * p.expression for j, p in enumerate(b.profiles())))
    sim = simulate(rigid, prof, np.linspace(0.0, 60.0, 7), p=g, method="cvodes")
    w, _, psi, _ = rigid.fields(sim.x[-1, :rigid.nq], XS)
    y = forward_map(rigid, g, b, XS) @ c
    # slowest decay rate ~ -2.7 (damping 10): e^{-2.7 * 60} is far below the
    # integrator's tolerance 1e-10
    np.testing.assert_allclose(np.concatenate([w, psi]), y, atol=1e-8)


def test_moving_forward_map_matches_cvodes(rigid):
    """FOH in time is exact for coefficients linear in t; CVODES integrates independently."""
    b = ProfileBasis(terms=3)
    g = rigid.parameters(**GAINS)
    t = np.linspace(0.0, 4.0, 9)
    c0, c1 = np.array([0.01, -0.02, 0.01]), np.array([-0.01, 0.01, 0.02])
    x = Profile.x
    T = Profile.t
    expr = sum((float(c0[j]) + float(c1[j] - c0[j]) * T / 4.0) * p.expression
               for j, p in enumerate(b.profiles()))
    prof = Profile(expr)
    del x
    C = np.array([c0 + (c1 - c0) * tk / 4.0 for tk in t])
    G = moving_forward_map(rigid, g, b, XS, samples=t.size, dt=0.5, initial="equilibrium")
    y = (G @ C.ravel()).reshape(t.size, -1)
    q0 = rigid.steady_state(g, rigid.loads(prof, [0.0])[0])
    sim = simulate(rigid, prof, t, p=g, x0=np.concatenate([q0, 0 * q0]), method="cvodes")
    w, _, psi, _ = rigid.fields(sim.x[:, :rigid.nq], XS)
    # CVODES rtol 1e-10 on states of size ~1e-2
    np.testing.assert_allclose(y, np.hstack([w, psi]), atol=1e-9)


def test_a_static_profile_reconstructed_as_moving_equals_the_static_estimate(rigid):
    b = ProfileBasis(terms=5)
    g = rigid.parameters(**GAINS)
    c_true = np.array([-0.03, 0.01, 0.02, -0.005, 0.004])
    y = forward_map(rigid, g, b, XS) @ c_true
    rng = np.random.default_rng(3)
    K = 6
    W = y[:6] + 1e-4 * rng.standard_normal((K, 6))
    P = y[6:] + 1e-4 * rng.standard_normal((K, 6))
    prior = Prior(scale=0.05, length=0.2)
    s = reconstruct_static(rigid, g, sensors=XS, w=W, psi=P, noise_w=1e-4, noise_psi=1e-4,
                           basis=b, prior=prior, verify=False)
    # a very long time scale forces one profile for all samples; the equilibrium start
    # makes every reading a reading of the same equilibrium, so the two problems agree
    # up to the prior weight (K priors vs one): compare with the static prior scaled
    m = reconstruct_moving(rigid, g, sensors=XS, t=np.arange(K) * 1.0, w=W, psi=P,
                           noise_w=1e-4, noise_psi=1e-4, basis=b,
                           prior=Prior(scale=0.05 * np.sqrt(K), length=0.2), time_scale=1e6)
    np.testing.assert_allclose(m.coefficients, np.repeat(s.coefficients, K, axis=0),
                               atol=1e-6 * np.abs(c_true).max() + 1e-9)
    assert s.error_against(b.values(s.x) @ c_true) < 0.01  # noise 1e-4 on readings ~1e-2


def test_the_band_is_calibrated_when_the_truth_is_drawn_from_the_prior(rigid):
    """Posterior credible bands have frequentist coverage under the prior (Bayes)."""
    b = ProfileBasis(terms=10)
    g = rigid.parameters(**GAINS)
    prior = Prior(scale=0.05, length=0.2)
    P = prior.precision(b)
    G = forward_map(rigid, g, b, XS)
    s = np.full(G.shape[0], 1e-3)
    V = b.values(np.linspace(0, 1, 21))
    rng = np.random.default_rng(0)
    L = np.linalg.cholesky(np.linalg.inv(P))
    hits = []
    for _ in range(300):
        c = L @ rng.standard_normal(b.terms)
        y = G @ c + s * rng.standard_normal(s.size)
        est, cov, *_ = solve_gaussian(G, y, s, P)
        hw = band_halfwidth(V, cov, 0.9)
        hits.append(np.abs(V @ (est - c)) <= hw)
    cover = float(np.mean(hits))
    # 300 x 21 correlated indicators: a binomial error on 300 independent draws is
    # sqrt(0.09 / 300) = 0.017; allow three of them around 0.9
    assert abs(cover - 0.9) < 0.05, cover


def test_the_elastic_basis_cannot_see_the_mean_depth():
    """Without rigid-body modes a uniform substrate leaves the body undeformed."""
    el = ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=6, rigid=False)
    b = ProfileBasis(terms=4)
    G = forward_map(el, el.parameters(**GAINS), b, XS)
    # P_0 = 1: the elastic modes are orthogonal to the constant (they are free-free)
    assert np.abs(G[:, 0]).max() < 1e-9 * np.abs(G).max()
    r = reconstruct_static(el, el.parameters(**GAINS), sensors=XS, w=G[:6, 0] * 0,
                           psi=G[6:, 0] * 0, noise_w=1e-4, noise_psi=1e-4, basis=b,
                           prior=Prior(scale=0.05, length=0.2), level=0.95)
    assert r.observable_rank < b.terms
    # at the prior: the constant's prior sd is 0.05 (c' R0 c with R0[0, 0] = 1), z = 1.96
    assert r.band[0].max() > 0.5 * 1.96 * 0.05


def test_bounds_are_respected(rigid):
    b = ProfileBasis(terms=6)
    g = rigid.parameters(**GAINS)
    c_true = np.array([-0.02, 0.0, 0.03, 0.0, 0.0, 0.0])  # dips below -0.02 somewhere
    y = forward_map(rigid, g, b, XS) @ c_true
    r = reconstruct_static(rigid, g, sensors=XS, w=y[:6], psi=y[6:], noise_w=1e-3,
                           noise_psi=1e-3, basis=b, prior=Prior(scale=0.05),
                           bounds=(-0.03, 0.0))
    # Clarabel's feasibility tolerance is ~1e-8
    assert r.eta.max() <= 1e-7 and r.eta.min() >= -0.03 - 1e-7
    assert r.status == "optimal" and r.closed_form_gap is None


def test_bad_input(rigid, tmp_path):
    g = rigid.parameters(**GAINS)
    with pytest.raises(ConfigError, match="one column per sensor"):
        reconstruct_static(rigid, g, sensors=XS, w=np.zeros(5), noise_w=1e-3)
    with pytest.raises(ConfigError, match="noise_psi"):
        reconstruct_static(rigid, g, sensors=XS, w=np.zeros(6), psi=np.zeros(6),
                           noise_w=1e-3)
    with pytest.raises(ConfigError, match="level"):
        reconstruct_static(rigid, g, sensors=XS, w=np.zeros(6), noise_w=1e-3, level=1.0)
    with pytest.raises(ConfigError, match="equally spaced"):
        reconstruct_moving(rigid, g, sensors=XS, t=[0, 1, 3], w=np.zeros((3, 6)),
                           noise_w=1e-3)
    with pytest.raises(ConfigError, match="terms"):
        ProfileBasis(terms=40)


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "mbopt", *args], capture_output=True,
                          text=True, timeout=200)


def test_cli_on_the_shipped_example(tmp_path):
    r = _cli("reconstruct", "problems/reconstruct/static.csv", "--scenario",
             "problems/reconstruct/static.toml", "--json", "--plot", str(tmp_path / "f.png"))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["status"] == "ok" and d["command"] == "reconstruct" and d["mode"] == "static"
    from mbopt.reconstruct.synthetic import random_profile

    truth = random_profile(7).eta(np.asarray(d["x"]), 0.0)
    err = np.sqrt(np.mean((np.asarray(d["eta"]) - truth) ** 2) / np.mean(truth**2))
    # measured 1.1 %: the model has 10 modes, the data were simulated with 12
    assert err < 0.03
    assert (tmp_path / "f.png").stat().st_size > 0
    bad = tmp_path / "bad.toml"
    bad.write_text("[reconstruct]\nterms = 99\n")
    r = _cli("reconstruct", "problems/reconstruct/static.csv", "--scenario", str(bad))
    assert r.returncode == 2 and "reconstruct.terms" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
