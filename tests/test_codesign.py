"""Co-design of model A (``mbopt codesign``): the certificate, the grid, the CLI."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import jsonschema
import numpy as np
import pytest
import scipy.linalg

from mbopt.errors import ConfigError, SolverError
from mbopt.jobs.codesign.grid import grid_costs, grid_designs, spectral_abscissa
from mbopt.jobs.codesign.run import (
    CERTIFICATE_SLACK,
    lyapunov_residual,
    simulated_cost,
    solve_codesign,
)
from mbopt.jobs.codesign.scenario import CodesignProblem, load_codesign
from mbopt.models.shape_tracking import ShapeTrackingModel

ROOT = Path(__file__).resolve().parents[1]
DESIGN = ROOT / "problems" / "design"


@pytest.fixture(scope="module")
def model() -> ShapeTrackingModel:
    return ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=2)


def _light(model: ShapeTrackingModel, margin: float | None) -> CodesignProblem:
    """Light damping (alpha_w = alpha_psi = 3, where alpha4 = 50 is unstable in the
    thesis), legs at least alpha4 = 50 stiff, costly alpha3: the cheapest designs are
    unstable."""
    return CodesignProblem(model=model, omega_star=model.omega1, t_end=3.0, intervals=30,
                           weight_stiffness=1e-6, alpha_w=3.0, alpha_psi=3.0,
                           alpha3_bounds=(1.0, 300.0), alpha4_bounds=(50.0, 100.0),
                           margin=margin)


def test_without_the_certificate_the_optimum_is_unstable_with_it_it_is_not(model):
    free = solve_codesign(_light(model, None))
    assert free.spectral_abscissa > 0.1  # the optimiser picks an unstable design
    assert free.to_dict()["stable"] is False
    cert = solve_codesign(_light(model, 0.1))
    # checked independently with numpy
    ev = model.eigenvalues([cert.alpha3, cert.alpha4, 3.0, 3.0, model.omega1])
    assert cert.spectral_abscissa == pytest.approx(float(ev[0].real))
    assert cert.spectral_abscissa <= -0.1 - CERTIFICATE_SLACK
    assert cert.to_dict()["eigenvalues_checked"] is True
    # the certified design costs more than the unstable one, and the margin is active
    assert cert.cost > free.cost
    assert cert.spectral_abscissa > -0.15


def test_the_certificate_residual_vanishes_for_a_stable_design_only(model):
    pb = _light(model, 0.1)
    from mbopt.jobs.codesign.run import _system_matrix

    A = np.asarray(_system_matrix(pb)([300.0, 50.0]))
    P = scipy.linalg.solve_continuous_lyapunov((A + 0.1 * np.eye(8)).T, -np.eye(8))
    L = np.linalg.cholesky(P)
    # a backward-stable Lyapunov solve (Bartels-Stewart) leaves a residual of order
    # n eps |A| |P| (here 8 x 5e-9; measured 2.8e-8 on one BLAS, < 1e-8 on another):
    # 10 n eps |A| |P| allows the constant
    bound = 10 * 8 * np.finfo(float).eps * np.linalg.norm(A, 2) * np.linalg.norm(P, 2)
    assert np.abs(lyapunov_residual(A, L, 0.1)).max() < bound
    # alpha3 = 10, alpha4 = 50 (unstable): the Lyapunov solution is not positive definite
    A = np.asarray(_system_matrix(pb)([10.0, 50.0]))
    assert spectral_abscissa(pb, 10.0, 50.0) > 0
    P = scipy.linalg.solve_continuous_lyapunov(A.T, -np.eye(8))
    assert np.linalg.eigvalsh(0.5 * (P + P.T)).min() < 0


def test_codesign_beats_the_grid_and_a_dense_grid_agrees(model):
    pb = CodesignProblem(model=model, omega_star=0.5, t_end=10.0, intervals=20,
                         weight_stiffness=1e-9, margin=0.5)
    r = solve_codesign(pb)
    gb = r.grid_best
    assert gb is not None and gb["design"] == {"alpha3": 100.0, "alpha4": 0.0}
    assert r.cost <= gb["cost"]
    # the NLP's tracking cost against the re-simulated one
    assert r.nlp_tracking_cost == pytest.approx(r.tracking_cost, rel=1e-3)
    assert r.tracking_cost == pytest.approx(simulated_cost(pb, r.alpha3, r.alpha4))
    # a dense 21 x 21 grid simulated with mbopt's simulator
    a3, a4 = np.linspace(1.0, 100.0, 21), np.linspace(0.0, 50.0, 21)
    J = grid_costs(pb, a3, a4, steps=400)
    i, j = np.unravel_index(np.argmin(J), J.shape)
    assert J.min() >= r.cost * (1 - 1e-4)
    assert abs(a3[i] - r.alpha3) <= a3[1] - a3[0]
    assert abs(a4[j] - r.alpha4) <= a4[1] - a4[0]


def test_problem_files_load():
    pb = load_codesign(DESIGN / "valley.toml")
    assert pb.t_end == 50.0 and pb.margin == 0.5 and not pb.profile.time_varying
    pb = load_codesign(DESIGN / "valley_sin.toml")
    assert pb.profile.time_varying


def test_bad_input(tmp_path, model):
    p = tmp_path / "bad.toml"
    p.write_text("[codesign]\nmargn = 1.0\n")
    with pytest.raises(ConfigError):
        load_codesign(p)
    with pytest.raises(ConfigError):
        CodesignProblem(model=model, alpha3_bounds=(10.0, 1.0))
    with pytest.raises(SolverError, match="stability certificate"):
        solve_codesign(replace(_light(model, 50.0), intervals=2))


def _small(tmp_path: Path, extra: str = "") -> Path:
    text = (DESIGN / "valley.toml").read_text()
    p = tmp_path / "small.toml"
    p.write_text(text.replace("t_end = 50.0", "t_end = 5.0")
                 .replace("intervals = 100", "intervals = 10").replace("margin = 0.5",
                                                                       extra or "margin = 0.5"))
    return p


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "mbopt", "codesign", *args],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)


def test_cli_json_schema_and_exit_codes(tmp_path):
    schema = json.loads((ROOT / "docs/schemas/codesign.schema.json").read_text())
    r = _cli(str(_small(tmp_path)), "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    jsonschema.validate(d, schema, cls=jsonschema.Draft202012Validator)
    assert d["status"] == "ok" and d["eigenvalues_checked"] is True
    assert d["spectral_abscissa"] <= -0.5
    r = _cli(str(_small(tmp_path, "margin = 100.0")), "--json")  # no design meets it
    assert r.returncode == 3
    d = json.loads(r.stdout)
    assert d["status"] == "failed" and "meets the stability margin 100" in d["error"]
    jsonschema.validate(d, schema, cls=jsonschema.Draft202012Validator)
    bad = tmp_path / "bad.toml"
    bad.write_text("[codesign]\nintervals = 0\n")
    r = _cli(str(bad))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def short_valley(model: ShapeTrackingModel) -> CodesignProblem:
    return CodesignProblem(model=model, omega_star=0.5, t_end=10.0, intervals=20,
                           weight_stiffness=1e-9, margin=0.5)


def test_the_pareto_front_is_monotone_and_no_grid_design_dominates_it(short_valley):
    pb = short_valley
    r = solve_codesign(pb, pareto=4)
    front = r.to_dict()["pareto"]
    assert len(front) == 4
    s = [p["stiffness"] for p in front]
    t = [p["nlp_tracking_cost"] for p in front]
    assert s == sorted(s)
    # each point meets its bound (the bound is active) and the margin
    for p in front:
        assert p["stiffness"] <= p["bound"] * (1 + 1e-6)
        assert p["spectral_abscissa"] <= -pb.margin
    # more stiffness allowed, never worse tracking (to Ipopt's relative tol 1e-10)
    assert all(b <= a * (1 + 1e-8) for a, b in itertools.pairwise(t))
    # a grid design g meeting the margin is feasible for every bound S_k >= S(g): its
    # simulated tracking cost is at least the front's there (the NLP and the simulation
    # agree to ~1e-4 relative on this mesh, hence the 1e-3 tolerance)
    grid = [g for g in grid_designs(pb) if g["feasible"]]
    assert len(grid) >= 6
    for g in grid:
        k = next((i for i, p in enumerate(front) if p["stiffness"] >= g["stiffness"]), 3)
        assert g["tracking_cost"] >= front[k]["tracking_cost"] * (1 - 1e-3)


def test_the_damping_sensitivity_matches_a_finite_difference_of_optima(short_valley):
    pb = short_valley
    r = solve_codesign(pb)
    sens = r.to_dict()["sensitivity"]
    assert set(sens) >= {"bounds", "alpha_w", "alpha_psi", "weight_stiffness"}
    # the stiffness weight: d f*/d rho_s = S at the optimum (envelope theorem)
    assert sens["weight_stiffness"] == pytest.approx(r.alpha3**2 + r.alpha4**2, rel=1e-6)
    # central difference of re-solved NLP optima, step h = 0.1 on alpha_w = 10: the
    # truncation error is O(h^2) ~ 1e-4 relative of the curvature scale, the solver's
    # (relative tol 1e-10 of f ~ 1e-5) contributes ~1e-14 / (2 h); 1e-4 covers both
    h = 0.1
    f = [(q.nlp_tracking_cost + q.stiffness_cost)
         for q in (solve_codesign(replace(pb, alpha_w=pb.alpha_w + e)) for e in (h, -h))]
    assert sens["alpha_w"] == pytest.approx((f[0] - f[1]) / (2 * h), rel=1e-4)


def test_memory_estimate_grows_with_every_size():
    from mbopt.jobs.codesign.memory import estimate_gb

    base = {"intervals": 100, "degree": 3, "states": 8, "scenarios": 1}
    e0 = estimate_gb(**base)
    for key in base:
        assert estimate_gb(**{**base, key: base[key] + 1}) > e0, key
    # the calibration's envelope: above every measured peak (module docstring), e.g.
    # 1468 MB at 200 x 9 and 3104 MB at 400 x 9 (first iterations)
    assert estimate_gb(intervals=200, degree=9, states=8) * 1024 >= 1468
    assert estimate_gb(intervals=400, degree=9, states=8) > 3.0
    assert estimate_gb(intervals=100, degree=3, states=8) < 0.5  # the shipped files
    exact = estimate_gb(**base, transcription="exact")
    assert exact < e0 and estimate_gb(**{**base, "degree": 9}, transcription="exact") == exact


def test_memory_refusal_is_one_line_and_exit_2(tmp_path, monkeypatch):
    import os

    env = {**os.environ, "MBOPT_MEMORY_LIMIT_GB": "0.08"}
    r = subprocess.run([sys.executable, "-m", "mbopt", "codesign", str(_small(tmp_path)),
                        "--set", 'codesign.formulation="trajectory"'],  # the collocated NLP
                       capture_output=True, text=True, cwd=ROOT, timeout=120, env=env)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert "GB of memory" in lines[0] and "0.08 GB available" in lines[0]
    assert "reduce codesign.intervals or codesign.degree" in lines[0]
    monkeypatch.setenv("MBOPT_MEMORY_LIMIT_GB", "-1")
    from mbopt.jobs.codesign.memory import available_gb

    with pytest.raises(ConfigError, match="MBOPT_MEMORY_LIMIT_GB must be a positive"):
        available_gb()
    monkeypatch.delenv("MBOPT_MEMORY_LIMIT_GB")
    assert available_gb()[0] > 0
