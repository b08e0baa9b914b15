"""Path following with the passivity law (model B core, quasi-static morphing)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mbopt.control import PathFollowing
from mbopt.errors import ConfigError
from mbopt.geometry import PlanarCurve
from mbopt.models.floating import FloatingFrameModel

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def run():
    m = FloatingFrameModel(n=1, frame="fixed", alpha3=20.0)
    pf = PathFollowing(model=m, curve=PlanarCurve.thesis_path(), speed=0.03, alpha3=20.0)
    xi0 = pf.target(0.0)[0] + np.array([0.1, -0.2, 0.1])
    return pf, pf.simulate(30.0, samples=61, xi0=xi0)


def test_lyapunov_function_decreases(run):
    """Eq 5.77 is non-increasing along the closed loop (Proposition 1; BDF tolerance 1e-7)
    and the rigid-body error goes to zero: orientation error below 1e-5 after t = 10."""
    _, r = run
    assert np.all(np.diff(r.lyapunov) <= 1e-7 * r.lyapunov[0])
    assert r.lyapunov[-1] < 1e-8 * r.lyapunov[0]
    assert np.abs(r.orientation_error[r.t > 10]).max() < 1e-5


def test_head_error_is_the_static_deformation(run):
    """At t = 0 the head error is the initial offset |(0.1, -0.2)| (5 %: the deformation
    adds to it); once the rigid error has decayed what is left is the quasi-static
    deflection of the head, below 1e-2 on the parabola."""
    _, r = run
    late = r.t > 10
    assert r.head_error[late].max() < 1e-2
    assert r.head_error[0] == pytest.approx(np.hypot(0.1, 0.2), rel=0.05)


def test_json_contract(run):
    """The follow JSON keys, effort = int |F|^2 dt > 0."""
    _, r = run
    d = r.to_dict()
    assert {"max_head_error", "rms_head_error", "max_orientation_error", "effort",
            "t_end", "integrated_head_error"} <= set(d)
    assert d["effort"] > 0 and d["t_end"] == pytest.approx(30.0)
    assert d["controller"] == "passivity"


def test_integrals_match_dense_trapezoid(run):
    """Effort and integrated squared head error are integrated with the state; a second
    method (trapezoid on closed-loop samples of the same run, 2.5e-4 apart in the
    transient t < 0.5 where |F| decays at rates up to L3 / mu_M33 ~ 60, 0.015 after)
    agrees to 1e-4 (the trapezoid error h^2/12 |f''| at those spacings)."""
    pf, r = run
    xi0 = r.xi[0]
    tt = np.unique(np.r_[np.linspace(0, 0.5, 2001), np.linspace(0.5, 30, 2001)])
    dense = pf.simulate(30.0, t_eval=tt, xi0=xi0)
    E = np.trapezoid(np.sum(dense.force**2, axis=1), dense.t)
    ise = np.trapezoid(dense.head_error**2, dense.t)
    assert r.effort == pytest.approx(E, rel=1e-4)
    assert r.integrated_head_error == pytest.approx(ise, rel=1e-4)


def test_quasi_static_deformation_matches_substrate():
    """On a straight substrate at the body's height the desired deflection is zero, so the
    quasi-static deformation vanishes; 0.1 below it the body bends towards it."""
    m = FloatingFrameModel(n=1, frame="fixed", alpha3=20.0)
    pf = PathFollowing(model=m, curve=PlanarCurve.line(slope=0.0, s_max=5.0), speed=0.01)
    q0 = pf.deformation(np.array([2.0, 0.0, 0.0]))
    assert np.abs(q0).max() < 1e-12
    q1 = pf.deformation(np.array([2.0, 0.1, 0.0]))
    assert q1[1] != 0 and abs(q1[0]) < 1e-12


def test_validation():
    """Non-SPD gains and the body-frame variant are refused."""
    m = FloatingFrameModel(n=1, frame="fixed")
    with pytest.raises(ConfigError, match="positive definite"):
        PathFollowing(model=m, curve=PlanarCurve.line(), L=-np.eye(3))
    with pytest.raises(ConfigError, match="frame='fixed'"):
        PathFollowing(model=FloatingFrameModel(n=1, frame="body"), curve=PlanarCurve.line())


def test_cli_follow(tmp_path):
    """mbopt follow on a shortened thesis scenario: JSON contract; bad key exit 2."""
    sc = tmp_path / "f.toml"
    sc.write_text((ROOT / "problems/locomotion/a3_20_v0.03.toml").read_text()
                  .replace("samples = 301", "samples = 21\nt_end = 20.0"))
    r = subprocess.run([sys.executable, "-m", "mbopt", "follow", str(sc), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["status"] == "ok" and d["t_end"] == 20.0
    bad = tmp_path / "b.toml"
    bad.write_text("[legs]\nalpha9 = 1\n")
    r = subprocess.run([sys.executable, "-m", "mbopt", "follow", str(bad)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


def test_thesis_variant_loses_the_lyapunov_decrease():
    """The faithful variant (d in the body frame, target derivatives by eqs 5.73-5.74,
    which do not differentiate the rotating basis) against the consistent one on the
    parabola from s = 5, where |eta| ~ 5.5 and the dropped theta' e_perp terms are of
    size theta' |eta|: the consistent loop keeps eq 5.77 non-increasing (BDF tolerance)
    and leaves only the quasi-static head deflection (< 5e-3 after t = 15); the thesis
    loop's V increases somewhere and its late head error is more than 5x larger."""
    runs = {}
    for variant, frame in (("consistent", "fixed"), ("thesis", "body")):
        m = FloatingFrameModel(n=1, frame=frame, alpha3=20.0)
        pf = PathFollowing(model=m, curve=PlanarCurve.thesis_path(), speed=0.03,
                           alpha3=20.0, variant=variant, s0=5.0)
        runs[variant] = pf.simulate(30.0, samples=61,
                                    xi0=pf.target(0.0)[0] + np.array([0.1, -0.2, 0.1]))
    c, t = runs["consistent"], runs["thesis"]
    late = c.t > 15
    assert np.diff(c.lyapunov).max() <= 1e-7 * c.lyapunov[0]
    assert np.diff(t.lyapunov).max() > 1e-3
    assert c.head_error[late].max() < 5e-3
    assert t.head_error[late].max() > 5 * c.head_error[late].max()
