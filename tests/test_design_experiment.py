"""Optimal experiment design (mbopt.identification.design, design_relaxation, the job)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from mbopt.errors import ConfigError
from mbopt.identification import Experiment
from mbopt.identification.design import criterion_value, optimise_design, relative_information
from mbopt.identification.design_relaxation import candidate_informations, relaxed_design
from mbopt.identification.experiment_design import ExperimentDesign
from mbopt.identification.fisher import FisherModel
from mbopt.jobs.design_experiment import (
    DesignSettings,
    designed_experiment,
    run_design_experiment,
    write_designed_experiment,
)
from mbopt.jobs.identify.scenario import load_experiment
from mbopt.jobs.simulate_sensor import SensorSimulation, run_simulate_sensor

ROOT = Path(__file__).resolve().parents[1]
PH76 = np.array([0.80, 0.19, 3.76])


class _Regression:
    """Quadratic regression y = t1 + t2 x + t3 x^2 on [0, 1], unit noise, shaped like a
    FisherModel (rows c(x) = (1, x, x^2), M[m, n, p, r] = delta_mp delta_nr), so the
    design code runs on a problem with a known answer: the D-optimal 3-point design is
    {0, 1/2, 1} (Kiefer & Wolfowitz; the Vandermonde determinant is largest there)."""

    nq = nw = 3
    n_levels = 100

    class shapes:  # noqa: N801 - mimics FisherModel.shapes
        @staticmethod
        def symbolic(x: ca.MX) -> ca.MX:
            return ca.horzcat(1.0, x, x**2)

    def moment_tensor(self, design, theta, *, with_input):
        return {"w": np.einsum("mp,nr->mnpr", np.eye(3), np.eye(3))}

    def information(self, design, theta):
        f = np.array([[1.0, x, x * x] for x in design.sensors])
        return f.T @ f


@pytest.fixture(scope="module")
def regression_design() -> ExperimentDesign:
    return ExperimentDesign(sensors=(0.2, 0.4, 0.6), channels=("w",), sigma=(("w", 1.0),))


def test_d_optimal_quadratic_regression_is_0_half_1(regression_design) -> None:
    """Same Ipopt code path as the model, on an analytic problem."""
    fm = _Regression()
    opt = optimise_design(fm, regression_design, criterion="D",  # type: ignore[arg-type]
                          thetas=np.ones((1, 3)), min_spacing=0.0)
    # Ipopt tol 1e-10 on a smooth interior optimum: positions to ~1e-6
    np.testing.assert_allclose(opt.design.sensors, [0.0, 0.5, 1.0], atol=1e-6)
    # log det of the Vandermonde Gram matrix at {0, 1/2, 1}: log(((1/2)(1)(1/2))^2)
    assert opt.value == pytest.approx(math.log(0.0625), abs=1e-9)


def test_relaxation_of_quadratic_regression_is_tight(regression_design) -> None:
    """The relaxation's weights pick {0, 1/2, 1}; bound = rounded (the optimum is integral)."""
    fm = _Regression()
    cand = np.linspace(0.0, 1.0, 21)
    Fi = candidate_informations(fm, regression_design, cand, np.ones((1, 3)))  # type: ignore[arg-type]
    r = relaxed_design(Fi, cand, 3, criterion="D")
    assert r.positions == (0.0, 0.5, 1.0)
    # conic solver tolerance (Clarabel's default gap 1e-8) on log det
    assert r.bound >= r.rounded - 1e-6
    assert r.gap == pytest.approx(0.0, abs=1e-6)


@pytest.fixture(scope="module")
def model_c() -> tuple[FisherModel, ExperimentDesign]:
    ex = Experiment(name="force")
    d = ExperimentDesign.from_experiment(ex, input_step=20.0)
    fm = FisherModel(ex, d)
    return fm, replace(d, sigma=tuple(fm.sigmas(d, PH76).items()))


@pytest.mark.parametrize("criterion", ["D", "A", "E"])
def test_relaxation_bounds_the_rounded_design_on_model_c(model_c, criterion) -> None:
    """Three sensors: the rounding loses a little (gap > 0), never more than the bound."""
    fm, d = model_c
    cand = np.linspace(0.0, 1.0, 21)
    Fi = candidate_informations(fm, d, cand, PH76[None, :])
    r = relaxed_design(Fi, cand, 3, criterion=criterion, min_spacing=0.1)
    tol = 1e-6 * abs(r.bound)  # the conic solver's relative tolerance, with margin
    assert r.gap >= -tol
    assert 0.0 < r.efficiency <= 1.0 + 1e-6
    # the rounded value is recomputed independently from the chosen candidates
    chosen = replace(d, sensors=r.positions)
    direct = criterion_value(relative_information(fm.information(chosen, PH76), PH76),
                             criterion)
    assert r.rounded == pytest.approx(direct, rel=1e-10)


def test_ipopt_design_beats_a_brute_force_grid(model_c) -> None:
    """Two sensors, D: the Ipopt optimum against every pair of a 21-point grid."""
    fm, d = model_c
    opt = optimise_design(fm, d, criterion="D", thetas=PH76[None, :], min_spacing=0.05)
    grid = np.linspace(0.0, 1.0, 21)
    best = -np.inf
    for i, a in enumerate(grid):
        for b in grid[i + 1:]:
            F = fm.information(replace(d, sensors=(float(a), float(b))), PH76)
            best = max(best, criterion_value(relative_information(F, PH76), "D"))
    assert opt.value >= best - 1e-8  # Ipopt's tolerance; the grid contains the optimum
    assert opt.design.sensors == pytest.approx((0.0, 1.0), abs=1e-6)


@pytest.fixture(scope="module")
def designed():
    return run_design_experiment(sensors=2, criterion="D")


def test_designed_stderr_below_the_thesis_layout(designed) -> None:
    """Same noise, rate and duration: every predicted error is halved (x = 0, 1)."""
    d = designed.to_dict()
    for k in ("beta1", "beta2", "beta_mu"):
        assert d["predicted_stderr"][k] < d["baseline_stderr"][k]
    rel = np.array(list(d["predicted_rel_stderr"].values()))
    base = np.array(list(d["baseline_rel_stderr"].values()))
    # baseline: 48 %, 48 %, 40 % (docs/tutorial-identify.md, 2 digits)
    np.testing.assert_allclose(base, [0.48, 0.48, 0.40], atol=0.005)
    # both end sensors see the same signals (symmetric end forces), each as much as
    # the best single position: the errors are 1/2 of the baseline's within 2 %
    # (measured: 0.504, 0.505, 0.505)
    np.testing.assert_allclose(rel / base, 0.5, atol=0.01)
    assert d["relaxation"]["gap"] >= -1e-6 * abs(d["relaxation"]["bound"])
    assert set(d) >= {"sensors", "channels", "input", "predicted_stderr", "baseline_stderr",
                      "criterion", "status"}
    assert d["status"] == "ok" and d["criterion"] == "D"


def test_default_baseline_is_force_toml() -> None:
    """Experiment() defaults are problems/sensing/force.toml (the job's default baseline)."""
    ex = load_experiment(ROOT / "problems/sensing/force.toml")
    assert replace(ex, name="force") == Experiment(name="force")


def test_designed_experiment_file_round_trip(designed, tmp_path) -> None:
    """The written file loads with the experiment loader into the designed experiment,
    and simulate-sensor on it reproduces the design's predictions."""
    path = write_designed_experiment(designed, tmp_path / "designed.toml")
    ex = load_experiment(path)
    assert replace(ex, name="x") == replace(designed_experiment(designed), name="x")
    des = designed.design
    sim = SensorSimulation(beta1=0.80, beta2=0.19, beta_mu=3.76, noise=0.0,
                           sensors=des.sensors, t_end=100.0, rate=1.0)
    out = run_simulate_sensor(ex, sim)
    fm = FisherModel(ex, replace(des, input_step=1.0, levels=(1.0,) * 20 + (0.0,) * 80))
    pred = fm.predictions(replace(des, input_step=1.0, levels=(1.0,) * 20 + (0.0,) * 80),
                          PH76)
    # the same exact discretisation by scipy and by CasADi: roundoff
    assert np.abs(pred["w"].ravel() - out.data.w).max() <= 1e-10 * np.abs(out.data.w).max()
    text = path.read_text()
    assert "--sensors 0,1" in text


def test_simulate_sensor_samples_the_designed_layout(designed, tmp_path) -> None:
    """The designed file carries its sampling ([measurement]); simulate-sensor on it
    samples the designed sensors (0 and 1), not the thesis's 0.5, 0.75, unless told
    otherwise on the command line."""
    import json

    from click.testing import CliRunner

    from mbopt.cli import cli

    path = write_designed_experiment(designed, tmp_path / "designed.toml")
    ex = load_experiment(path)
    assert tuple(ex.measurement["sensors"]) == tuple(designed.design.sensors)
    assert ex.measurement["with_psi"] == ("psi" in designed.design.channels)
    runner = CliRunner()
    args = ["simulate-sensor", "--experiment", str(path), "--beta1", "0.8", "--beta2",
            "0.19", "--beta-mu", "3.76", "--json"]
    r = runner.invoke(cli, [*args, "-o", str(tmp_path / "a.csv")])
    assert r.exit_code == 0, r.output
    x = np.unique(np.loadtxt(tmp_path / "a.csv", delimiter=",", skiprows=1, usecols=1,
                             comments="#"))
    np.testing.assert_array_equal(x, sorted(designed.design.sensors))
    assert json.loads(r.output)["rows"] > 0
    r = runner.invoke(cli, [*args, "--sensors", "0.5,0.75", "-o", str(tmp_path / "b.csv")])
    assert r.exit_code == 0, r.output
    x = np.unique(np.loadtxt(tmp_path / "b.csv", delimiter=",", skiprows=1, usecols=1,
                             comments="#"))
    np.testing.assert_array_equal(x, [0.5, 0.75])


def test_profile_input_cannot_be_written(designed, tmp_path) -> None:
    levels = (1.0, -1.0) + (0.0,) * (len(designed.design.levels) - 2)
    bad = replace(designed, design=replace(designed.design, levels=levels))
    with pytest.raises(ConfigError, match="input"):
        write_designed_experiment(bad, tmp_path / "x.toml")


@pytest.mark.parametrize(("kwargs", "key"), [
    ({"sensors": 0}, "sensors"),
    ({"criterion": "G"}, "criterion"),
    ({"sensors": 3, "min_spacing": 0.6}, "min_spacing"),
    ({"input": "chirp"}, "input"),
    ({"channels": ("eta",)}, "channels"),
    ({"nominal": (0.8, -0.19, 3.76)}, "nominal.beta2"),
    ({"prior_spread": 1.0, "prior_points": 4}, "prior_points"),
])
def test_bad_settings_are_config_errors_naming_the_key(kwargs, key) -> None:
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        DesignSettings(**kwargs)


def test_input_off_the_sample_grid_is_refused() -> None:
    ex = replace(Experiment(), t_off=20.5)
    with pytest.raises(ConfigError, match="t_on/t_off"):
        run_design_experiment(ex)


def test_an_experiment_without_legs_is_refused_as_uninformative() -> None:
    """With alpha3 = alpha4 = 0 the substrate does not act on the beam: the Fisher
    information of beta is exactly zero, and the job says so (before: an internal
    error from the conic solver after RuntimeWarnings)."""
    ex = replace(load_experiment(ROOT / "problems/sensing/force.toml"), alpha3=0.0,
                 alpha4=0.0)
    with pytest.raises(ConfigError, match=r"no information on \['beta1', 'beta2', "
                                          r"'beta_mu'\].*alpha3 = alpha4 = 0"):
        run_design_experiment(ex)
