"""Model C and the identification NLP (chapter 6)."""

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from mbopt.errors import ConfigError, SolverError
from mbopt.identification import (
    Experiment,
    Measurements,
    identify,
    read_measurements,
    simulate_measurements,
)
from mbopt.identification.discretize import simulate_states
from mbopt.identification.grid import TimeGrid
from mbopt.identification.problem import SensorProblem
from mbopt.jobs.identify.scenario import load_experiment
from mbopt.models.sensing import SensingModel

ROOT = Path(__file__).resolve().parents[1]
SENSING = ROOT / "problems" / "sensing"
PH76 = {"beta1": 0.80, "beta2": 0.19, "beta_mu": 3.76}
TRUTH = np.array([0.80, 0.19, 3.76])


@pytest.fixture(scope="module")
def exp_force():
    return Experiment()


@pytest.fixture(scope="module")
def model():
    return SensingModel(alpha1=0.1, alpha2=1000.0, n=2)


# ---------------------------------------------------------------------------- model C
def test_boundary_force_projection(model):
    """Eq 6.24: F_w = (-3.16233, 0) (5 printed decimals) for eq 6.22's Q = 1, i.e. end
    forces Q0 = Q1 = -Q = -1 in eq 6.18a's sign convention (the text's "Q0 = Q1 = 1" names
    Q; with Q0 = Q1 = +1 eq 6.18a gives +3.16233)."""
    u = model.boundary_load(Q0=-1.0, Q1=-1.0)
    assert u[0] == pytest.approx(-3.16233, abs=5e-6) and abs(u[1]) < 1e-12


def test_torque_projection_structure(model):
    """Eq 6.23 torque T = 5: only the first (odd-Psi) mode is loaded. mbopt gives -23.337;
    the thesis prints 14.04 (eq 6.25), not reproduced (docs/reproduction.md)."""
    u = model.distributed_load(p_c=lambda x: -5.0 * (1.0 - 2.0 * (x > 0.5)))
    assert u[2] == pytest.approx(-23.3374, abs=1e-3) and abs(u[3]) < 1e-10
    assert np.all(u[:2] == 0)


def test_interface_time_constant_when_legs_decouple(model):
    """With alpha3 = alpha4 = 0 the beam does not feel the substrate, and eq 6.17c alone
    gives the exact eigenvalue -beta1 (M3 + beta2 K3) / (beta_mu (M3 + (beta1+beta2) K3))
    (standard-linear-solid creep time constant; d = 1 so M3 = K3 = 1/30 exactly)."""
    assert pytest.approx(1 / 30, rel=1e-14) == model.M3
    assert pytest.approx(1 / 30, rel=1e-14) == model.K3
    p = model.parameters(**PH76, alpha3=0.0, alpha4=0.0, alpha_w=10.0, alpha_psi=10.0)
    ev = np.linalg.eigvals(model.state_space(p)[0])
    b1, b2, bm = TRUTH
    lam = -b1 * (1 + b2) / (bm * (1 + b1 + b2))
    assert np.min(np.abs(ev - lam)) < 1e-10


def test_depth_profile_enters_K3():
    """A depth profile d(x) changes only K3 = int eta_bar^2 / d (d = 2: K3 = 1/60)."""
    m2 = SensingModel(alpha1=0.1, alpha2=1000.0, n=2, depth=2.0)
    mx = SensingModel(alpha1=0.1, alpha2=1000.0, n=2, depth=lambda x: 2.0 + 0 * x)
    assert pytest.approx(1 / 60, rel=1e-13) == m2.K3 and pytest.approx(m2.K3) == mx.K3
    with pytest.raises(ConfigError, match="depth"):
        SensingModel(alpha1=0.1, alpha2=1000.0, n=2, depth=lambda x: x - 0.5)


def test_exact_discretisation_vs_cvodes(exp_force, model):
    """The exact discretisation used everywhere agrees with CVODES integrating the
    symbolic dynamics (an independent method) to its tolerance (rtol 1e-10 -> 1e-7)."""
    p = model.parameters(**exp_force.parameter_dict(**PH76))
    A, B = model.state_space(p)
    u0 = exp_force.load_vector(model)
    times = np.arange(1, 41, dtype=float)
    grid = TimeGrid(times, 0.0, 20.0)
    X = simulate_states(A, B, u0, grid)
    x, ts = ca.SX.sym("x", model.nx), ca.SX.sym("t")
    on = ca.if_else(ts < 20.0, 1.0, 0.0)
    ode = model.dynamics(x, on * ca.DM(u0), ca.DM(p))
    F1 = ca.integrator("a", "cvodes", {"x": x, "t": ts, "ode": ode}, 0.0,
                       list(times[:20]), {"reltol": 1e-11, "abstol": 1e-13})
    X1 = np.asarray(F1(x0=np.zeros(model.nx))["xf"]).T
    F2 = ca.integrator("b", "cvodes", {"x": x, "t": ts, "ode": model.dynamics(x, 0, ca.DM(p))},
                       20.0, list(times[20:]), {"reltol": 1e-11, "abstol": 1e-13})
    X2 = np.asarray(F2(x0=X1[-1])["xf"]).T
    ref = np.vstack([X1, X2])
    np.testing.assert_allclose(X[1:], ref, atol=1e-7 * np.abs(ref).max())


def test_creep_and_recovery(exp_force, model):
    """Step load: the substrate creeps (|eta| grows after the jump) and recovers to 0."""
    p = model.parameters(**exp_force.parameter_dict(**PH76))
    A, B = model.state_space(p)
    grid = TimeGrid(np.arange(1, 201) * 0.5, 0.0, 20.0)
    X = simulate_states(A, B, exp_force.load_vector(model), grid)
    eta = X @ model.output_matrices([0.5])[2][0]
    i1, i20 = np.searchsorted(grid.nodes, [1.0, 19.5])
    assert abs(eta[i20]) > 1.1 * abs(eta[i1]) > 0
    assert abs(eta[-1]) < 1e-3 * abs(eta[i20])


# ---------------------------------------------------------------------------- identification
@pytest.mark.parametrize("method, transcription", [
    ("ipopt", "multiple_shooting"), ("ipopt", "single_shooting"),
    ("least-squares", "single_shooting"), ("nelder-mead", "single_shooting")])
def test_noise_free_recovery(exp_force, method, transcription):
    """On noise-free data from the same model every method returns the truth to 1e-6
    relative (the issue's criterion; solver tolerances are 1e-10 or tighter)."""
    ex = replace(exp_force, transcription=transcription)
    d = simulate_measurements(ex, **PH76, noise=0.0)
    r = identify(ex, d, method=method)
    np.testing.assert_allclose(r.theta, TRUTH, rtol=1e-6)
    assert r.residual_rms < 1e-9


def test_methods_agree_on_noisy_data(exp_force):
    """All three minimise the same residual: same minimiser (to 1e-4 relative, NM's simplex
    tolerance), and Ipopt's residual is no larger (to 1e-12)."""
    d = simulate_measurements(exp_force, **PH76, noise=0.01, seed=3)
    prob = SensorProblem(exp_force, d)
    res = {m: identify(exp_force, d, method=m, problem=prob)
           for m in ("ipopt", "least-squares", "nelder-mead")}
    for m in ("least-squares", "nelder-mead"):
        np.testing.assert_allclose(res[m].theta, res["ipopt"].theta, rtol=1e-4)
        assert res["ipopt"].residual_rms <= res[m].residual_rms + 1e-12
    assert res["ipopt"].identifiable


def test_interval_coverage_small(exp_force):
    """Over 40 replicates (2 % noise, fixed seeds) the 95 % Gauss-Newton intervals cover
    the truth in at least 34 (85 %): Bin(40, 0.95) falls below 34 with probability 0.3 %,
    so this fails only if the intervals are too narrow. The study studies/ch6_coverage.py
    runs 400 replicates."""
    # one start per replicate: on these 40 data sets the default multistart (9 starts)
    # returns the same estimates to 5e-10 relative (checked once), at 9 times the cost
    ex = replace(exp_force, transcription="single_shooting", multistart=0)
    d0 = simulate_measurements(ex, **PH76, noise=0.02, seed=1000)
    prob = SensorProblem(ex, d0)
    hits = np.zeros(3)
    for k in range(40):
        d = simulate_measurements(ex, **PH76, noise=0.02, seed=1000 + k, model=prob.model)
        r = identify(ex, d, problem=prob.with_data(d))
        hits += (r.ci95[:, 0] <= TRUTH) & (r.ci95[:, 1] >= TRUTH)
    assert np.all(hits >= 34), hits


def test_weak_identifiability_is_reported(exp_force):
    """The thesis setting (4 % noise, 2 sensors) determines beta2, beta_mu only weakly:
    the result says so instead of printing three confident digits; with 0.5 % noise and the
    same design everything is determined (relative errors < 10 %)."""
    d = read_measurements(SENSING / "ph76_force.csv")
    r = identify(exp_force, d)
    assert not r.identifiable
    assert any("beta2 is weakly identified" in w for w in r.warnings)
    d2 = simulate_measurements(exp_force, **PH76, noise=0.005, seed=1)
    r2 = identify(exp_force, d2)
    assert r2.identifiable and np.all(r2.stderr / r2.theta < 0.1)


def test_profile_intervals(exp_force):
    """Profile-likelihood intervals contain the estimate and, for a well-determined case,
    agree with the Gauss-Newton ones (to 25 %: the model is mildly nonlinear in beta)."""
    d = simulate_measurements(exp_force, **PH76, noise=0.005, seed=2)
    r = identify(exp_force, d, profile=True)
    pci = r.profile_ci95
    assert pci is not None and np.all(np.isfinite(pci))
    assert np.all((pci[:, 0] < r.theta) & (r.theta < pci[:, 1]))
    np.testing.assert_allclose(pci[:, 1] - pci[:, 0], r.ci95[:, 1] - r.ci95[:, 0], rtol=0.25)


def test_multistart_and_extra_unknowns(exp_force):
    """alpha4 can be estimated too; multistart reports its starts."""
    ex = replace(exp_force, unknowns=("beta1", "beta2", "beta_mu", "alpha4"),
                 bounds={**exp_force.bounds, "alpha4": (0.1, 100.0)}, multistart=2)
    d = simulate_measurements(ex, **PH76, noise=0.0)
    r = identify(ex, d)
    np.testing.assert_allclose(r.theta, [*TRUTH, 10.0], rtol=1e-5)
    assert r.starts == 3


def test_solver_failure_raises(exp_force):
    """An iteration limit of 1 is a failure with Ipopt's status, not a result."""
    ex = replace(exp_force, max_iter=1)
    d = simulate_measurements(ex, **PH76, noise=0.01)
    with pytest.raises(SolverError) as e:
        identify(ex, d)
    assert "Maximum_Iterations_Exceeded" in e.value.status


# ---------------------------------------------------------------------------- data and config
def _write(tmp_path, text, name="d.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("text, msg", [
    ("t,x\n1,0.5\n", "lacks column"),
    ("t,x,w,q\n1,0.5,0.1,2\n", "unknown or repeated column"),
    ("t,x,w\n1,0.5,nan\n", "non-finite"),
    ("t,x,w\n1,0.5,inf\n", "non-finite"),
    ("t,x,w\n1,0.5,abc\n", "is not a number"),
    ("t,x,w\n2,0.5,0.1\n1,0.5,0.2\n", "not increasing"),
    ("t,x,w\n1,0.5,0.1\n1,0.5,0.2\n", "duplicate row"),
    ("t,x,w\n1,1.5,0.1\n", "sensor position must be in"),
    ("t,x,w\n-1,0.5,0.1\n", "times must be >= 0"),
])
def test_bad_data(tmp_path, text, msg):
    """Bad data files are refused with the row and the value."""
    with pytest.raises(ConfigError, match=msg):
        read_measurements(_write(tmp_path, text))


def test_too_few_samples(exp_force):
    """Fewer samples than unknowns cannot be identified."""
    d = Measurements(t=np.array([1.0]), x=np.array([0.5]), w=np.array([0.1]),
                     psi=np.array([0.2]))
    with pytest.raises(ConfigError, match="cannot determine"):
        SensorProblem(exp_force, d)


@pytest.mark.parametrize("text, msg", [
    ("[identify]\nbounds = { beta1 = [1.0, 0.5] }\n", "must have lo < hi"),
    ("[identify]\nbounds = { beta1 = [0.0, 0.5] }\n", "lower bound must be > 0"),
    ("[identify]\nunknowns = ['beta9']\n", "must be one of 'beta1'"),
    ("[input]\nkind = 'push'\n", "input.kind must be one of"),
    ("[input]\nt_on = 5.0\nt_off = 1.0\n", "t_off must be > t_on"),
    ("[coupling]\nalpha5 = 1\n", "unknown key"),
    ("[sensor]\nx = 1\n", "unknown table"),
    ("[damping]\nomega_star = 'x'\n", "omega_star must be"),
])
def test_bad_experiment(tmp_path, text, msg):
    """Experiment files: unknown keys, inverted bounds and bad values are errors."""
    with pytest.raises(ConfigError, match=msg):
        load_experiment(_write(tmp_path, text, "e.toml"))


def test_shipped_datasets_regenerate(tmp_path):
    """The shipped CSV file is what simulate-sensor writes (documented command): the same
    rows, times and positions exactly, the values to 1e-11 relative to the largest
    |value| (the modes are found to machine precision, so a change of the root solver
    moves the simulated deflections by rounding, ~1e-13, not more)."""
    from mbopt.identification.data import read_measurements

    ex = load_experiment(SENSING / "force.toml")
    d = simulate_measurements(ex, **PH76, noise=0.04, seed=1)
    ref = read_measurements(d.write_csv(tmp_path / "x.csv"))
    shipped = read_measurements(SENSING / "ph76_force.csv")
    assert (ref.t == shipped.t).all() and (ref.x == shipped.x).all()
    for a, b in ((ref.w, shipped.w), (ref.psi, shipped.psi)):
        assert a is not None and b is not None
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-11 * np.abs(b).max())


# ---------------------------------------------------------------------------- CLI
def run(*args):
    return subprocess.run([sys.executable, "-m", "mbopt", *args], capture_output=True,
                          text=True, timeout=300)


def test_cli_identify_json(tmp_path):
    """The JSON contract, and the plot."""
    png = tmp_path / "fit.png"
    r = run("identify", str(SENSING / "ph76_force_1pct.csv"), "--experiment",
            str(SENSING / "force.toml"), "--json", "--plot", str(png))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert {"estimates", "stderr", "ci95", "residual_rms", "iterations", "status", "method",
            "wall_s"} <= set(d)
    assert set(d["estimates"]) == {"beta1", "beta2", "beta_mu"}
    assert d["method"] == "ipopt" and d["status"] == "ok"
    assert d["solver_status"] == "Solve_Succeeded" and d["command"] == "identify"
    for k, (lo, hi) in d["ci95"].items():
        assert lo < d["estimates"][k] < hi
    assert png.stat().st_size > 20_000


def test_cli_identify_table_and_methods():
    """Without --json: table and verdict; each method selectable."""
    r = run("identify", str(SENSING / "ph76_force.csv"), "--method", "least-squares")
    assert r.returncode == 0 and "verdict: weakly identified" in r.stdout


def test_cli_simulate_sensor_roundtrip(tmp_path):
    """simulate-sensor writes the documented format, identify reads it back."""
    out = tmp_path / "s.csv"
    r = run("simulate-sensor", "--beta1", "0.68", "--beta2", "0.39", "--beta-mu", "2.14",
            "--noise", "0", "--sensors", "0.25,0.5", "--t-end", "60", "-o", str(out))
    assert r.returncode == 0, r.stderr
    assert out.read_text().splitlines()[0] == "t,x,w,psi"
    r2 = run("identify", str(out), "--json")
    est = json.loads(r2.stdout)["estimates"]
    np.testing.assert_allclose([est["beta1"], est["beta2"], est["beta_mu"]], [0.68, 0.39, 2.14],
                               rtol=1e-6)


@pytest.mark.parametrize("args, code, needle", [
    (("identify", "/no/such.csv"), 2, "cannot read data"),
    (("identify", str(SENSING / "force.toml")), 2, "lacks column"),
    (("simulate-sensor", "--beta1", "1", "--beta2", "1", "--beta-mu", "1", "--sensors",
      "0.5,2", "-o", "{out}"), 2, "sensors[1] must be in [0, 1]"),
    (("simulate-sensor", "--beta1", "-1", "--beta2", "1", "--beta-mu", "1", "-o",
      "{out}"), 2, "beta1 must be in (0, 1000]"),
    (("simulate-sensor", "--beta1", "1", "--beta2", "1", "--beta-mu", "1", "--sensors",
      "a,b", "-o", "{out}"), 2, "comma-separated"),
])
def test_cli_errors(args, code, needle, tmp_path):
    """Bad input: one line on stderr, exit 2."""
    # the output path is per test (no shared file between parallel test processes)
    r = run(*(a.replace("{out}", str(tmp_path / "x.csv")) for a in args))
    assert r.returncode == code, (r.stdout, r.stderr)
    assert len(r.stderr.strip().splitlines()) == 1 and needle in r.stderr


def test_cli_solver_failure_exit_3(tmp_path):
    """A solver that does not converge: exit 3 with its status on stderr."""
    e = tmp_path / "e.toml"
    e.write_text("[identify]\nmax_iter = 1\n")
    r = run("identify", str(SENSING / "ph76_force.csv"), "--experiment", str(e))
    assert r.returncode == 3
    assert "Maximum_Iterations_Exceeded" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_sampled_time_series_input(exp_force, model):
    """A sampled load series (a smooth ramp-and-release) through SensingModel.simulate
    agrees with CVODES on the same linear interpolant (rtol 1e-11 -> 1e-7 of the signal)."""
    p = model.parameters(**exp_force.parameter_dict(**PH76))
    u0 = exp_force.load_vector(model)
    t = np.linspace(0.0, 40.0, 801)
    sig = np.sin(np.pi * np.clip(t / 20.0, 0, 1)) ** 2
    X = model.simulate(p, t, sig[:, None] * u0[None, :])
    x, ts = ca.SX.sym("x", model.nx), ca.SX.sym("t")
    interp = ca.interpolant("sig", "linear", [t], sig)
    F = ca.integrator("c", "cvodes", {"x": x, "t": ts,
                                      "ode": model.dynamics(x, interp(ts) * ca.DM(u0), ca.DM(p))},
                      0.0, list(t[1:]), {"reltol": 1e-11, "abstol": 1e-13})
    ref = np.vstack([np.zeros(model.nx), np.asarray(F(x0=np.zeros(model.nx))["xf"]).T])
    np.testing.assert_allclose(X, ref, atol=1e-7 * np.abs(ref).max())
    with pytest.raises(ConfigError, match="inputs must be finite"):
        model.simulate(p, t, np.zeros((3, model.nu)))


@pytest.mark.timeout(120)
@pytest.mark.parametrize("method", ["least-squares", "nelder-mead"])
def test_max_iter_bounds_every_method(tmp_path, method):
    """identify.max_iter limits each start's iterations whatever the method (before:
    least squares took 40 x max_iter evaluations, and max_iter = 1 ran 187 iterations
    to exit 0); with max_iter = 1 no start converges: exit 3."""
    root = Path(__file__).resolve().parents[1]
    text = (root / "problems/sensing/force.toml").read_text()
    assert "max_iter" not in text
    exp = tmp_path / "mi1.toml"
    exp.write_text(text.replace("[identify]", "[identify]\nmax_iter = 1", 1))
    proc = subprocess.run([sys.executable, "-m", "mbopt", "identify",
                           str(root / "problems/sensing/ph76_force.csv"), "--experiment",
                           str(exp), "--method", method], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 3, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
