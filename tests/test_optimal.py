"""Head-force trajectory optimisation against the passivity law (chapter-5 scenario)."""

import json
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from mbopt.control import PathFollowing
from mbopt.control.optimal import HeadForceOCP, passivity_guess, quasi_static_function
from mbopt.errors import ConfigError
from mbopt.geometry import PlanarCurve
from mbopt.models.floating import FloatingFrameModel
from mbopt.ocp import Collocation, MultipleShooting

ROOT = Path(__file__).resolve().parents[1]
OFFSET = np.array([0.1, -0.2, 0.1])  # problems/locomotion/*.toml [initial]


@pytest.fixture(scope="module")
def follow():
    m = FloatingFrameModel(n=1, frame="fixed", alpha3=20.0)
    return PathFollowing(model=m, curve=PlanarCurve.thesis_path(), speed=0.03, alpha3=20.0)


@pytest.fixture(scope="module")
def solved(follow):
    xi0 = follow.target(0.0)[0] + OFFSET
    out, progress = {}, {}
    for m, ex in ((MultipleShooting(), "open-loop"), (Collocation(), "tracking")):
        ocp = HeadForceOCP(follow=follow, t_end=12.0, dt_max=1.0, execution=ex)
        progress[m.name] = []
        out[m.name] = ocp.solve(xi0, method=m, samples=61, progress=progress[m.name].append)
    return out, progress


@pytest.mark.parametrize("n", [1, 3])
def test_compact_rigid_blocks_match_the_lagrangian(n):
    """The closed-form rigid blocks (modal integrals, Christoffel in theta) equal the 3x3
    blocks of mu_M and mu_C derived from the full kinetic energy, to rounding, at
    random configurations and rigid velocities."""
    m = FloatingFrameModel(n=n, frame="fixed", alpha3=20.0)
    f = m.rigid_blocks()
    rng = np.random.default_rng(1)
    for _ in range(10):
        z = 0.1 * rng.normal(size=m.nz)
        z[2] = rng.uniform(-3, 3)
        v = rng.normal(size=3)
        Mx, Cx = (np.asarray(a) for a in f(z, v))
        assert Mx == pytest.approx(np.asarray(m.mass(z))[:3, :3], abs=1e-13)
        C = np.asarray(m.coriolis(z, np.r_[v, np.zeros(3 * n)]))[:3, :3]
        assert Cx == pytest.approx(C, abs=1e-13)
    with pytest.raises(ConfigError, match="fixed"):
        FloatingFrameModel(n=1, frame="body").rigid_blocks()


def test_symbolic_deformation_matches_numerical_closest_points(follow):
    """The unrolled Newton closest points of the OCP give the same quasi-static
    deformation and head as the plant's scan-and-polish projection, to 1e-12, along
    a closed-loop run that starts 0.2 off the path."""
    qs = quasi_static_function(follow)
    r = follow.simulate(20.0, samples=41, xi0=follow.target(0.0)[0] + OFFSET)
    for t, xi in zip(r.t, r.xi, strict=True):
        follow._aux.pop("s_bar", None)
        qn = follow.deformation(xi)
        q, head = qs(xi, follow.s0 + follow.speed * t)
        assert np.asarray(q).ravel() == pytest.approx(qn, abs=1e-12)
        assert np.asarray(head).ravel() == pytest.approx(follow.head(xi, qn), abs=1e-12)


def test_implicit_closest_point_derivatives_match_the_unrolled_iterations(follow):
    """The OCP's closest points differentiate only the last two Newton iterations from a
    frozen iterate (the implicit-function derivatives of the optimality condition);
    differentiating all six unrolled iterations gives, at the converged roots along a
    closed-loop run that starts 0.2 off the path, the same values, Jacobians and
    Hessians of ``(q, head)`` with respect to ``xi``, to rounding (5e-15)."""
    xi, s = ca.SX.sym("xi", 3), ca.SX.sym("s")
    funs = []
    for d in ("implicit", "unrolled"):
        y = ca.vertcat(*quasi_static_function(follow, derivatives=d)(xi, s))
        funs.append(ca.Function(d, [xi, s], [y, ca.jacobian(y, xi), ca.vertcat(
            *(ca.hessian(y[i], xi)[0] for i in range(y.shape[0])))]))
    r = follow.simulate(20.0, samples=41, xi0=follow.target(0.0)[0] + OFFSET)
    for t, x in zip(r.t, r.xi, strict=True):
        a, b = ([np.asarray(v) for v in f(x, follow.s0 + follow.speed * t)] for f in funs)
        for va, vb in zip(a, b, strict=True):
            assert va == pytest.approx(vb, abs=5e-15)
    with pytest.raises(ConfigError, match="derivatives"):
        follow.quasi_static(derivatives="finite")


@pytest.mark.parametrize("method", [MultipleShooting(), Collocation()], ids=lambda m: m.name)
def test_shared_implicit_formulation_is_the_same_nlp(follow, method):
    """The OCP as built (dynamics and cost in one function, implicit closest-point
    derivatives, common subexpressions merged) and the earlier formulation (separate
    functions, derivatives through the unrolled iterations, no merging) transcribe to
    the same NLP: objective, constraints, gradient and constraint Jacobian agree at the
    passivity warm start to 1e-12."""
    hf = HeadForceOCP(follow=follow, t_end=3.0, dt_max=1.0)
    xi0 = follow.target(0.0)[0] + OFFSET
    base = follow.simulate(3.0, xi0=xi0, t_eval=hf.mesh)
    kw = {"force_bound": np.abs(base.force).max(axis=0), "budget": base.effort}
    old = type(method)(cse=False).transcribe(
        hf.problem(xi0, shared=False, derivatives="unrolled", **kw))
    new = method.transcribe(hf.problem(xi0, **kw))
    z0 = new.pack(*passivity_guess(base, hf.mesh))
    vals = []
    for tr in (old, new):
        z = tr.nlp["x"]
        f = ca.Function("fg", [z], [tr.nlp["f"], tr.nlp["g"], ca.gradient(tr.nlp["f"], z),
                                    ca.jacobian(tr.nlp["g"], z)])
        vals.append([np.asarray(ca.densify(v)) for v in f(z0)])
    for a, b in zip(*vals, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["multiple-shooting", "collocation-radau-3"])
def test_optimal_forces_beat_passivity_at_equal_effort(solved, name):
    """The acceptance criterion: on the same scenario and plant, the optimised forces
    (open loop after shooting, tracked by the passivity law around the plan after
    collocation) have a lower integrated squared head error than the passivity law, at
    an effort no larger than the law's (budget 0.999 of it; Ipopt's tolerance 1e-8 and
    the tracking feedback, which vanishes on the plan, stay inside the margin)."""
    r = solved[0][name]
    d = r.to_dict()
    assert d["solver_status"] == "Solve_Succeeded"
    assert d["effort"] <= d["passivity"]["effort"]
    assert d["effort_budget"] == pytest.approx(0.999 * d["passivity"]["effort"])
    assert d["integrated_head_error"] < 0.85 * d["passivity"]["integrated_head_error"]
    assert d["rms_head_error"] < d["passivity"]["rms_head_error"]
    # the replay follows the OCP's own trajectory (transcription error only)
    assert r.replay_defect < 1e-4
    assert np.all(np.abs(r.ocp.u).max(axis=0)
                  <= np.abs(r.passivity.force).max(axis=0) * (1 + 1e-6))


def test_transcriptions_agree(solved):
    """Shooting (RK4) and Radau collocation are different discretisations of the same
    OCP: their executed integrated head errors agree to 1e-3 relative; the tracked run
    stays closer to its plan than the open-loop one."""
    runs = solved[0]
    a = runs["multiple-shooting"].replay.integrated_head_error
    b = runs["collocation-radau-3"].replay.integrated_head_error
    assert a == pytest.approx(b, rel=1e-3)
    assert runs["collocation-radau-3"].replay_defect < runs["multiple-shooting"].replay_defect


@pytest.mark.parametrize("name", ["multiple-shooting", "collocation-radau-3"])
def test_solve_reports_progress(solved, name):
    """HeadForceOCP.solve's progress hook: increasing fractions, the baseline's up to
    0.05, the solver's end at 0.95, the execution's up to 1."""
    seen = np.array(solved[1][name])
    assert np.all(np.diff(seen) > 0) and seen[0] >= 0.0 and seen[-1] == 1.0
    assert np.any(seen == 0.95) and np.any((seen > 0.0) & (seen <= 0.05))
    assert np.any((seen > 0.95) & (seen < 1.0))


def test_validation(follow):
    """Bad options are refused at construction."""
    with pytest.raises(ConfigError, match="force_bound"):
        HeadForceOCP(follow=follow, t_end=1.0, force_bound=[1.0, -1.0, 1.0])
    with pytest.raises(ConfigError, match="t_end"):
        HeadForceOCP(follow=follow, t_end=-1.0)
    with pytest.raises(ConfigError, match="PathFollowing"):
        HeadForceOCP(follow=None, t_end=1.0)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="execution"):
        HeadForceOCP(follow=follow, t_end=1.0, execution="closed")
    with pytest.raises(ConfigError, match="effort_margin"):
        HeadForceOCP(follow=follow, t_end=1.0, effort_margin=1.0)


def _scenario(tmp_path, extra=""):
    """The shipped scenario, shortened; ``extra`` is added to its [optimal] table
    (or appended, when it opens a table of its own)."""
    text = ((ROOT / "problems/locomotion/a3_20_v0.03.toml").read_text()
            .replace("samples = 301", "samples = 31\nt_end = 8.0")
            .replace("dt_max = 2.5", "dt_max = 1.0"))
    if isinstance(extra, tuple):
        text = text.replace(*extra)
    elif extra.lstrip().startswith("["):
        text += extra
    else:
        text = text.replace("[optimal]\n", "[optimal]\n" + extra)
    sc = tmp_path / "f.toml"
    sc.write_text(text)
    return sc


def test_cli_follow_optimal(tmp_path):
    """mbopt follow --controller optimal: the JSON contract with both runs' numbers."""
    sc = _scenario(tmp_path)
    r = subprocess.run([sys.executable, "-m", "mbopt", "follow", str(sc), "--controller",
                        "optimal", "--json"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert {"max_head_error", "rms_head_error", "max_orientation_error", "effort", "t_end",
            "status"} <= set(d)
    assert d["controller"] == "optimal" and d["status"] == "ok"
    assert d["solver_status"] == "Solve_Succeeded"
    assert d["integrated_head_error"] < d["passivity"]["integrated_head_error"]
    assert d["effort"] <= d["passivity"]["effort"] and d["execution"] == "tracking"


@pytest.mark.parametrize("extra,code,needle", [
    ("solver = \"euler\"\n", 2, "solver"),
    (("transcription = \"collocation\"", "transcription = \"euler\""), 2, "transcription"),
    (("force_rate = [2.0, 2.0, 2.0]", "force_rate = \"a\""), 2, "force_rate must be"),
    (("Lambda = [1.0, 1.0, 1.0]", "Lambda = \"a\""), 2, "Lambda must be"),
    ("substeps = \"a\"\n", 2, "substeps"),
    ("force_bound = [1, 0, 1]\n", 2, "force_bound"),
    ("max_iter = 2\n", 3, "Maximum_Iterations_Exceeded"),
    ("\n[gait]\nomega = 0.3\nradius = 0.1\n", 2, "not both"),
    ("\n[controller]\nvariant = \"thesis\"\n", 2, "consistent"),
])
def test_cli_follow_optimal_errors(tmp_path, extra, code, needle):
    """Bad [optimal] input: one line, exit 2; Ipopt stopped early: exit 3 with status."""
    sc = _scenario(tmp_path, extra)
    r = subprocess.run([sys.executable, "-m", "mbopt", "follow", str(sc), "--controller",
                        "optimal"], capture_output=True, text=True, timeout=600)
    assert r.returncode == code, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and needle in r.stderr
