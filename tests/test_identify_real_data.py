"""Identification on lab data: CSV layouts, measured loads, SI units, initial state, level."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import scipy.signal as ss
from scipy.stats import chi2
from scipy.stats import t as student_t

from mbopt.errors import ConfigError
from mbopt.identification import Experiment, identify, read_measurements, simulate_measurements
from mbopt.identification.inputs import Load
from mbopt.identification.problem import SensorProblem
from mbopt.identification.units import PhysicalProperties
from mbopt.jobs.identify.run import run_identify
from mbopt.jobs.identify.scenario import experiment_from_dict, load_experiment

ROOT = Path(__file__).resolve().parents[1]
SENSING = ROOT / "problems" / "sensing"
PH76 = {"beta1": 0.80, "beta2": 0.19, "beta_mu": 3.76}
TRUTH = np.array([0.80, 0.19, 3.76])
#: a beam whose groups are the thesis's (alpha1 = 0.1, alpha2 = 1000, alpha3 = alpha4 =
#: alpha_w = alpha_psi = 10, to rounding): l = 0.2 m, 20 mm x 21.9 mm, E = 5 MPa
_H = 0.2 / (1000 / 12) ** 0.5
_KAG = 5.0e5 * 0.02 * _H
_EI = 5.0e6 * 0.02 * _H**3 / 12
PHYS = {"E": 5.0e6, "G": 6.0e5, "shear_factor": 5 / 6, "rho": 1100.0, "area": 0.02 * _H,
        "inertia": 0.02 * _H**3 / 12, "length": 0.2,
        "leg_stiffness": 10 * _KAG / 0.04, "leg_rotational_stiffness": 10 * _EI / 0.2,
        "damping_w": 10 * np.pi * _KAG / 0.04, "damping_psi": 10 * np.pi * _EI / 0.04}


@pytest.fixture(scope="module")
def ex():
    return Experiment(multistart=0)


def _wide(d, path, *, sep=";", names=None, bom=True, comments=True):
    """Write measurements in the wide layout (w@x, psi@x per sensor)."""
    xs = d.sensors.tolist()
    ts = np.unique(d.t)
    cols = [f"w@{x:g}" for x in xs] + [f"psi@{x:g}" for x in xs]
    names = names or cols
    lines = (["# acquisition export", "  # channels: lasers, inclinometers"]
             if comments else [])
    lines.append(sep.join(["t", *names]))
    for t in ts:
        k = d.t == t
        vals = [d.w[k & (d.x == x)][0] for x in xs] + [d.psi[k & (d.x == x)][0] for x in xs]
        lines.append(sep.join([repr(float(t))] + [repr(float(v)) for v in vals]))
    path.write_text(("\ufeff" if bom else "") + "\n".join(lines) + "\n", encoding="utf-8")
    return path


# ---------------------------------------------------------------------------- layouts
def test_wide_semicolon_file_reads_as_the_long_one(tmp_path):
    """BOM, comments, ';' and the wide layout (also with column names from the experiment
    file) give exactly the rows of the shipped long file (exact: same decimal strings)."""
    long = read_measurements(SENSING / "ph76_force.csv")
    wide = read_measurements(_wide(long, tmp_path / "w.csv"))
    for a in ("t", "x", "w", "psi"):
        np.testing.assert_array_equal(getattr(wide, a), getattr(long, a))
    named = _wide(long, tmp_path / "n.csv", sep=",", names=["L1", "L2", "I1", "I2"],
                  bom=False)
    exn = experiment_from_dict({"data": {"columns": {"L1": "w@0.5", "L2": "w@0.75",
                                                     "I1": "psi@0.5", "I2": "psi@0.75"}}})
    d2 = read_measurements(named, experiment=exn)
    np.testing.assert_array_equal(d2.w, long.w)
    np.testing.assert_array_equal(d2.psi, long.psi)


@pytest.mark.parametrize("text, msg", [
    ("# c\nt,x,w,w@0.5\n1,0.5,0.1,0.2\n", "line 2: the header mixes the long layout"),
    ("t;w@0.5\n1;0.1\n2;0.2;0.3\n", r"line 3: 3 fields, expected 2"),
    ("t;w@0.5\n1,0.1\n", "line 2: 1 fields, expected 2 .*uses ','"),
    ("t;w@0.5\n1;0,1\n", "decimal comma"),
    ("t,w@0.5;psi@0.5\n1,2;3\n", "line 1: the header uses both ',' and ';'"),
    ("time,w@0.5\n1,0.1\n", "lacks the time column 't'"),
    ("t,w@0.5,q\n1,0.1,2\n", "unknown or repeated column"),
])
def test_layout_errors(tmp_path, text, msg):
    """Ambiguous or malformed files: one message with the line, expected and actual."""
    p = tmp_path / "d.csv"
    p.write_text(text)
    with pytest.raises(ConfigError, match=msg):
        read_measurements(p)


def test_wide_with_partial_rotation_identifies(ex, tmp_path):
    """``t, w@0.5, w@0.75, psi@0.5``: psi only at one sensor (a mask); noise-free data
    give back the truth to the solver's tolerance (Ipopt tol 1e-12 -> 1e-6 relative)."""
    full = simulate_measurements(ex, **PH76, noise=0.0)
    lines = ["t;w@0.5;w@0.75;psi@0.5"]
    for t in np.unique(full.t):
        k = full.t == t
        w5, w75 = full.w[k & (full.x == 0.5)][0], full.w[k & (full.x == 0.75)][0]
        p5 = full.psi[k & (full.x == 0.5)][0]
        lines.append(";".join(repr(float(v)) for v in (t, w5, w75, p5)))
    (tmp_path / "p.csv").write_text("\n".join(lines) + "\n")
    d = read_measurements(tmp_path / "p.csv")
    assert d.size == 300 and d.psi_measured.sum() == 100
    np.testing.assert_array_equal(d.psi_measured, d.x == 0.5)
    r = identify(ex, d)
    np.testing.assert_allclose(r.theta, TRUTH, rtol=1e-6)


# ---------------------------------------------------------------------------- loads
@pytest.mark.parametrize("interp", ["linear", "zoh"])
def test_series_load_matches_lsim(ex, interp):
    """A measured point-force series: the exact augmented discretisation against scipy's
    lsim (first-order hold for linear, zero-order hold) on the same uniform series
    (both exact for that input: agreement to 1e-9 of the signal, rounding of expm)."""
    t = np.arange(0.0, 60.5, 0.5)
    v = np.sin(np.pi * np.clip(t / 15, 0, 1)) ** 2 + 0.3 * np.cos(0.7 * t)
    exs = replace(ex, loads=(Load(kind="point_force", position=0.3, signal="series",
                                  column="F", interpolation=interp, amplitude=2.0),))
    d = simulate_measurements(exs, **PH76, noise=0.0, times=t[1:], series={"F": (t, v)},
                              sensors=(0.5,))
    m = exs.model()
    A, B = m.state_space(m.parameters(**exs.parameter_dict(**PH76)))
    b = 2.0 * np.concatenate([m.modes.state([0.3])[:, 0, 0], np.zeros(m.npsi)])
    Cw, _, _ = m.output_matrices([0.5])
    sys = ss.StateSpace(A, (B @ b)[:, None], Cw, np.zeros((1, 1)))
    _, y, _ = ss.lsim(sys, v, t, interp=interp == "linear")
    np.testing.assert_allclose(d.w, y[1:], atol=1e-9 * np.abs(y).max())
    if interp == "linear":  # and the parameters come back from noise-free data
        r = identify(exs, d)
        np.testing.assert_allclose(r.theta, TRUTH, rtol=1e-6)


def test_expression_load_and_load_file(ex, tmp_path):
    """A time expression is linear between its nodes (lsim with first-order hold on the
    same nodes agrees to 1e-9); a load series from its own CSV file gives the residual
    of the same series in a data column (identical to rounding, 1e-12)."""
    exe = replace(ex, loads=(Load(kind="boundary_force", signal="expression",
                                  expression="1 - exp(-0.2*t)", sample_step=0.5),))
    d = simulate_measurements(exe, **PH76, noise=0.0, t_end=40.0, sensors=(0.75,))
    m = exe.model()
    A, B = m.state_space(m.parameters(**exe.parameter_dict(**PH76)))
    b = m.boundary_load(Q0=-1.0, Q1=-1.0)
    t = np.arange(0.0, 40.25, 0.5)
    sys = ss.StateSpace(A, (B @ b)[:, None], m.output_matrices([0.75])[0], np.zeros((1, 1)))
    _, y, _ = ss.lsim(sys, 1 - np.exp(-0.2 * t), t, interp=True)
    np.testing.assert_allclose(d.w, y[2::2], atol=1e-9 * np.abs(y).max())
    # a load file next to the experiment
    ts = np.arange(0.0, 101.0, 1.0)
    vs = np.where(ts < 20, 1.0, 0.0) * 0.5 * (1 + np.sin(ts))
    (tmp_path / "load.csv").write_text("# load cell\nt;F\n" + "\n".join(
        f"{float(a)!r};{float(b)!r}" for a, b in zip(ts, vs, strict=True)) + "\n")
    doc = {"input": {"kind": "point_force", "position": 0.4, "signal": "series",
                     "column": "F", "file": "load.csv"}, "identify": {"multistart": 0}}
    ex_file = experiment_from_dict(doc, base_dir=tmp_path)
    ex_col = replace(ex_file, loads=(replace(ex_file.loads[0], series_t=(), series_v=()),))
    data = simulate_measurements(ex_file, **PH76, noise=0.01)
    data_col = replace(data, series={"F": (ts, vs)})
    r_file = SensorProblem(ex_file, data).r(TRUTH)
    r_col = SensorProblem(ex_col, data_col).r(TRUTH)
    np.testing.assert_allclose(r_file, r_col, rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------- SI units
def test_si_round_trip(tmp_path):
    """Nondimensional data -> SI with known properties -> identify from SI: the same
    nondimensional estimates (solver tolerance, 1e-6 relative) and physical ones equal to
    eq 6.11c's conversion of them (1e-12, arithmetic)."""
    phys = PhysicalProperties(**PHYS)
    g = phys.overrides()
    np.testing.assert_allclose([g["alpha1"], g["alpha2"], g["alpha3"], g["alpha4"],
                                g["alpha_w"], g["alpha_psi"]], [0.1, 1000, 10, 10, 10, 10],
                               rtol=1e-12)  # the thesis's beam, to rounding
    ex_si = experiment_from_dict({
        "physical": PHYS, "data": {"units": "SI"},
        "input": {"kind": "boundary_force", "amplitude": _KAG, "t_on": 0.0,
                  "t_off": 20 * phys.tau},
        "identify": {"multistart": 0}})
    ex_nd = Experiment(**{k: g[k] for k in ("alpha1", "alpha2", "alpha3", "alpha4",
                                            "alpha_w", "alpha_psi")}, multistart=0)
    nd = simulate_measurements(ex_nd, **PH76, noise=0.01, seed=3)
    si = replace(nd, t=nd.t * phys.tau, x=nd.x * phys.length, w=nd.w * phys.length)
    lines = ["t,x,w,psi"] + [",".join(repr(float(v)) for v in row)
                             for row in zip(si.t, si.x, si.w, si.psi, strict=True)]
    (tmp_path / "si.csv").write_text("\n".join(lines) + "\n")
    r_nd = identify(ex_nd, nd)
    out = run_identify(ex_si, tmp_path / "si.csv")
    np.testing.assert_allclose(out.problem.data.t, nd.t, rtol=1e-13)
    np.testing.assert_allclose(out.result.theta, r_nd.theta, rtol=1e-6)
    ph = out.result.physical
    kw = phys.kappa_w(10.0)
    b1, b2, bm = out.result.theta
    np.testing.assert_allclose([ph["estimates"]["kappa1"], ph["estimates"]["kappa2"],
                                ph["estimates"]["mu"]],
                               [b1 * kw * 0.2, b2 * kw * 0.2, bm * kw * 0.2 * phys.tau],
                               rtol=1e-12)
    np.testing.assert_allclose(ph["stderr"]["kappa1"], out.result.stderr[0] * kw * 0.2,
                               rtol=1e-10)
    back = phys.betas(**{k: ph["estimates"][k] for k in ("kappa1", "kappa2", "mu")},
                      alpha3=10.0)
    np.testing.assert_allclose(list(back.values()), out.result.theta, rtol=1e-12)


def test_lab_example():
    """The shipped lab example (SI, wide ';' file, load-cell column): the known physical
    parameters lie inside the 95 % intervals, and the fit reaches the 2 % noise."""
    ex = load_experiment(SENSING / "lab_si" / "lab.toml")
    out = run_identify(ex, SENSING / "lab_si" / "lab.csv", multistart=2)
    ph = out.result.physical
    for k, true in (("kappa1", 8800.0), ("kappa2", 2100.0), ("mu", 390.0)):
        lo, hi = ph["ci"][k]
        assert lo < true < hi, (k, lo, hi)
    assert 0.01 < out.result.residual_rms < 0.03  # 2 % noise relative to the max
    assert out.problem.data.size == 300


@pytest.mark.parametrize("doc, msg", [
    ({"data": {"units": "SI"}}, "needs the beam's \\[physical\\] properties"),
    ({"physical": {**PHYS}, "beam": {"alpha1": 0.1}}, "alpha1 is given both"),
    ({"physical": {"E": 1.0}}, "\\[physical\\] needs"),
    ({"input": {"kind": "point_force"}}, "input.position is required"),
    ({"input": {"signal": "series"}}, "needs input.column"),
    ({"identify": {"level": 1.5}}, "identify.level must be in"),
])
def test_experiment_errors(doc, msg):
    """Physical, data and input tables: conflicts and omissions are refused."""
    with pytest.raises(ConfigError, match=msg):
        experiment_from_dict(doc)


# ---------------------------------------------------------------------------- x0, level
def test_initial_state_only_with_the_option(ex):
    """Data that start from a nonzero state: the parameters come back (to the solver's
    tolerance, 1e-5) only when the initial state is estimated too; from rest they are
    biased by more than 10 %."""
    rng = np.random.default_rng(3)
    x0 = 0.3 * rng.standard_normal(9)
    x0[5:] *= 0.1
    d = simulate_measurements(ex, **PH76, noise=0.0, x0=x0)
    biased = identify(ex, d)
    assert np.max(np.abs(biased.theta / TRUTH - 1)) > 0.1
    r = identify(ex, d, estimate_initial_state=True)
    assert r.names[3:] == tuple(f"x0.{n}" for n in ("a1", "a2", "b1", "b2", "c", "da1",
                                                      "da2", "db1", "db2"))
    np.testing.assert_allclose(r.theta[:3], TRUTH, rtol=1e-5)
    assert r.residual_rms < 1e-7 < biased.residual_rms  # noise-free: a perfect fit
    assert set(r.to_dict()["initial_state"]) == set(r.names[3:])


def test_level(ex):
    """Gauss-Newton: the 0.9 interval is the 0.95 one shrunk by t(0.95)/t(0.975) (exact
    arithmetic, 1e-12; in log theta, where the default intervals are formed); profile
    (one unknown, so the profile is R itself): the 0.9 ends
    solve 2 dR / s^2 = chi2_1(0.9) (brentq tolerance) and lie inside the 0.95 ones."""
    d = simulate_measurements(ex, **PH76, noise=0.02)
    r = identify(ex, d, level=0.9)
    dof = d.size - 3
    ratio = student_t.ppf(0.95, dof) / student_t.ppf(0.975, dof)
    assert r.interval_kind == ("log",) * 3
    half90 = 0.5 * np.log(r.ci[:, 1] / r.ci[:, 0])
    half95 = 0.5 * np.log(r.ci95[:, 1] / r.ci95[:, 0])
    np.testing.assert_allclose(half90 / half95, ratio, rtol=1e-12)
    assert r.to_dict()["level"] == 0.9
    # beta_mu alone (beta1 = beta2 = 1 fixed, as in the data)
    one = replace(ex, unknowns=("beta_mu",), bounds={"beta_mu": (0.05, 50.0)})
    d = simulate_measurements(one, beta1=1.0, beta2=1.0, beta_mu=3.76, noise=0.01)
    prob = SensorProblem(one, d)
    p90 = identify(one, d, problem=prob, level=0.9, profile=True)
    p95 = identify(one, d, problem=prob, profile=True)
    lo90, hi90 = p90.profile_ci[0]
    lo95, hi95 = p95.profile_ci95[0]
    assert lo95 < lo90 < p90.theta[0] < hi90 < hi95
    r_min = float(prob.r(p90.theta) @ prob.r(p90.theta))
    s2 = r_min / (d.size - 1)
    for v in (lo90, hi90):
        rv = prob.r(np.array([v]))
        assert (float(rv @ rv) - r_min) / s2 == pytest.approx(chi2.ppf(0.9, 1), rel=1e-4)


def test_simulate_sensor_writes_si_for_si_experiments(tmp_path):
    """For an SI experiment simulate-sensor samples in s and m and writes SI units (with
    the time origin), and identify with the same experiment reads them back: noise-free
    data give the truth to the solver's tolerance (1e-6)."""
    from mbopt.jobs.simulate_sensor.run import run_simulate_sensor
    from mbopt.jobs.simulate_sensor.scenario import SensorSimulation

    phys = PhysicalProperties(**PHYS)
    ex = experiment_from_dict({
        "physical": PHYS, "data": {"units": "SI", "time_origin": 3.0},
        "input": {"kind": "boundary_force", "amplitude": _KAG, "t_on": 0.0,
                  "t_off": 20 * phys.tau}, "identify": {"multistart": 0}})
    sim = SensorSimulation(**PH76, noise=0.0, t_end=100 * phys.tau, rate=1 / phys.tau,
                           sensors=(0.1, 0.15))
    out = run_simulate_sensor(ex, sim, output=tmp_path / "s.csv")
    first = (tmp_path / "s.csv").read_text().splitlines()[2].split(",")
    assert float(first[0]) == pytest.approx(3.0 + phys.tau, rel=1e-12)
    assert float(first[1]) == pytest.approx(0.1, rel=1e-12)
    r = run_identify(ex, out.path)
    np.testing.assert_allclose(r.result.theta, TRUTH, rtol=1e-6)
