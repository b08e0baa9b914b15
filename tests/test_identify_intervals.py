"""Gauss-Newton intervals of model C's identification: in log theta for the positive
parameters (the default), one-sided for an estimate on a bound."""

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import t as student_t

from mbopt.errors import ConfigError
from mbopt.identification import identify, read_measurements, simulate_measurements
from mbopt.identification.problem import SensorProblem
from mbopt.jobs.identify.scenario import load_experiment

ROOT = Path(__file__).resolve().parents[1]
SENSING = ROOT / "problems" / "sensing"
PH76 = {"beta1": 0.80, "beta2": 0.19, "beta_mu": 3.76}


@pytest.fixture(scope="module")
def shipped():
    ex = load_experiment(SENSING / "force.toml")
    d = read_measurements(SENSING / "ph76_force.csv", experiment=ex)
    prob = SensorProblem(ex, d)
    return ex, d, prob, identify(ex, d, problem=prob)


@pytest.mark.timeout(120)
def test_log_intervals_on_the_shipped_data(shipped):
    """PH76: every log interval is positive and contains the estimate (the linear one
    of beta2 is [-0.086, 0.34]); its half-width in log theta is t * se / theta, the
    delta method, to rounding; the linear interval is still reported, theta +- t se."""
    ex, d, prob, r = shipped
    assert r.interval_kind == ("log", "log", "log")
    assert not r.at_bound
    lo, hi = r.ci95[:, 0], r.ci95[:, 1]
    assert np.all(lo > 0) and np.all((lo < r.theta) & (r.theta < hi))
    q = student_t.ppf(0.975, d.size - 3)
    np.testing.assert_allclose(np.log(hi / r.theta), q * r.stderr / r.theta, rtol=1e-12)
    np.testing.assert_allclose(np.log(r.theta / lo), q * r.stderr / r.theta, rtol=1e-12)
    np.testing.assert_allclose(r.ci95_linear, np.column_stack(
        [r.theta - q * r.stderr, r.theta + q * r.stderr]), rtol=1e-12)
    assert r.ci95_linear[1, 0] < 0  # beta2's symmetric interval goes negative
    out = r.to_dict()
    assert out["interval"] == {"beta1": "log", "beta2": "log", "beta_mu": "log"}
    assert out["at_bound"] == {} and out["covariance"] == {"kind": "full", "fixed": []}
    # the option: linear intervals are the symmetric ones
    lin = identify(replace(ex, interval="linear"), d, problem=prob)
    assert lin.interval_kind == ("linear",) * 3
    np.testing.assert_allclose(lin.ci95, r.ci95_linear, rtol=1e-9)
    with pytest.raises(ConfigError, match=r"identify\.interval"):
        replace(ex, interval="sqrt")


@pytest.mark.timeout(120)
def test_estimate_on_a_bound_gets_a_one_sided_interval(shipped):
    """beta1's upper bound narrowed to 0.3 (the free estimate is 0.47): the estimate
    sits on it, at_bound says so, its interval ends at the bound and does not cross it
    (linear or log), and the others' errors are those with beta1 fixed at 0.3 (the
    reduced Fisher information: J's columns of beta2 and beta_mu only)."""
    ex, d, _, _ = shipped
    nb = replace(ex, bounds={**ex.bounds, "beta1": (0.01, 0.3)})
    r = identify(nb, d)
    assert r.at_bound == {"beta1": "upper"}
    assert r.theta[0] == pytest.approx(0.3, rel=1e-5)
    for ci in (r.ci95, r.ci95_linear, r.interval):
        assert ci[0, 1] == 0.3 and 0.01 <= ci[0, 0] < r.theta[0]
    assert any("beta1 sits on its upper bound 0.3" in w for w in r.warnings)
    out = r.to_dict()
    assert out["at_bound"] == {"beta1": "upper"}
    assert out["covariance"] == {"kind": "reduced", "fixed": ["beta1"]}
    assert out["correlation"][0][1] is None
    # the reduced covariance: beta1 fixed at its bound, the two others estimated
    pr = SensorProblem(nb, d)
    J = pr.J(r.theta)[:, 1:]
    res = pr.r(r.theta)
    cov = float(res @ res) / (d.size - 2) * np.linalg.inv(J.T @ J)
    np.testing.assert_allclose(r.stderr[1:], np.sqrt(np.diag(cov)), rtol=1e-10)


@pytest.mark.timeout(120)
def test_cli_reports_the_bound(tmp_path):
    """The CLI prints one warning line for the bound and the JSON carries at_bound."""
    cmd = [sys.executable, "-m", "mbopt", "identify", str(SENSING / "ph76_force.csv"),
           "--experiment", str(SENSING / "force.toml"), "--set",
           "identify.bounds={beta1=[0.01,0.3],beta2=[0.01,10.0],beta_mu=[0.01,100.0]}"]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, check=False)
    assert p.returncode == 0, p.stderr
    assert ("warning: beta1 sits on its upper bound 0.3: its interval is one-sided"
            in p.stdout)
    assert "CI (Gauss-Newton, log)" in p.stdout
    p = subprocess.run([*cmd, "--json"], capture_output=True, text=True, cwd=ROOT,
                       check=False)
    out = json.loads(p.stdout)
    assert out["at_bound"] == {"beta1": "upper"} and out["ci95"]["beta1"][1] == 0.3


@pytest.mark.timeout(300)
def test_log_coverage_not_worse_than_linear(shipped):
    """40 replicates (4 % noise as in the shipped data, 40 samples, seeds 500-539, one
    start each) of the 95 % intervals of beta2 (relative error about 60 %): the log
    interval covers the truth in 38, the linear one in 40 (measured), but the linear
    one reaches below 0, where beta2 cannot be, in 16 of them.  Over 400 replicates
    (seeds 500-899, measured once): log 380 (95.0 %), linear 391 (97.8 %); with 100
    samples log 379 (94.8 %), linear 375 (93.8 %); with 2 % noise and 40 samples log
    385, linear 387.  Asserted: the log coverage is no farther from 95 % than the linear
    one's (give or take one replicate), at least 34 of 40 (Bin(40, 0.95) falls below 34
    with probability 0.3 %), and no log interval reaches below 0."""
    ex, _, _, _ = shipped
    ex = replace(ex, multistart=0)
    kw = {"noise": 0.04, "t_end": 40.0}
    d0 = simulate_measurements(ex, **PH76, seed=500, **kw)
    prob = SensorProblem(ex, d0)
    n = 40
    hit_log = hit_lin = negative_lin = 0
    for k in range(n):
        d = simulate_measurements(ex, **PH76, seed=500 + k, model=prob.model, **kw)
        r = identify(ex, d, problem=prob.with_data(d))
        assert np.all(r.ci95[:, 0] > 0)
        hit_log += int(r.ci95[1, 0] <= PH76["beta2"] <= r.ci95[1, 1])
        hit_lin += int(r.ci95_linear[1, 0] <= PH76["beta2"] <= r.ci95_linear[1, 1])
        negative_lin += int(r.ci95_linear[1, 0] < 0)
    assert hit_log >= 34, (hit_log, hit_lin)
    assert abs(hit_log - 0.95 * n) <= abs(hit_lin - 0.95 * n) + 1, (hit_log, hit_lin)
    assert negative_lin >= 8, negative_lin  # measured: 16
