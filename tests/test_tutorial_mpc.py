"""docs/tutorial-mpc.md stays true: its commands, Python blocks and numbers.

The page's Python blocks are executed in order, in one namespace, from the repository
root, and what each prints is compared with the ``text`` block that follows it on the
page, number by number. The CLI commands of sections 3 and 5 are run through
``python -m mbopt`` (exit codes and stderr are part of the contract). Second methods:
the passive cost and the closed-loop cost are recomputed by integrating the continuous
plant with scipy's ``solve_ivp`` (instead of the matrix exponential), and the horizon
study is compared with the infinite-horizon (DARE) terminal weight.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
import subprocess
import sys
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mbopt.jobs.mpc.build import build
from mbopt.jobs.mpc.run import run_mpc
from mbopt.jobs.mpc.scenario import load_mpc_scenario, mpc_scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "tutorial-mpc.md"
LAYOUT = ROOT / "problems" / "mpc" / "tutorial_layout.toml"
CONSTRAINED = ROOT / "problems" / "mpc" / "tutorial_constrained.toml"
FIGURE = ROOT / "docs" / "figures" / "tutorial_mpc.png"
SCHEMA = json.loads((ROOT / "docs" / "schemas" / "mpc.schema.json").read_text())

_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
_FENCE = re.compile(r"^```(\w+)\n(.*?)^```", flags=re.S | re.M)
# the quoted closed-loop costs (6 significant digits, as the page prints them)
J_LAYOUT = 0.0490676
J_CONSTRAINED = 0.0496555


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "mbopt", "mpc", *args], capture_output=True,
                          text=True, timeout=120, cwd=ROOT)


def _ulp(token: str) -> float:
    """One unit in the last printed digit of a number as written on the page (0: an integer)."""
    mant, _, exp = token.lower().partition("e")
    if "." not in mant and not exp:
        return 0.0  # counts (steps, sizes) are exact
    decimals = len(mant.partition(".")[2])
    return 10.0 ** (int(exp or 0) - decimals)


def _assert_same_output(printed: str, page: str) -> None:
    """Same text, and every number within its printed precision of the page's."""
    got, want = _NUMBER.findall(printed), _NUMBER.findall(page)
    assert len(got) == len(want), (printed, page)
    # the text between the numbers, whitespace aside (numpy's column padding varies)
    squash = lambda s: re.sub(r"\s+", "", _NUMBER.sub("#", s))  # noqa: E731
    assert squash(printed) == squash(page), (printed, page)
    for g, w in zip(got, want, strict=True):
        # one unit in the last printed digit (a value within the solver tolerance of a
        # rounding boundary may print one unit off) plus 1e-6 relative: the QPs are
        # solved to 1e-9 and KKT-checked to 1e-7, accumulated over 200 steps; counts
        # are exact
        tol = _ulp(w) + (1e-6 * abs(float(w)) if _ulp(w) else 0.0)
        assert abs(float(g) - float(w)) <= tol, (g, w, printed)


def _blocks() -> list[tuple[str, str | None]]:
    """The page's Python blocks, each with the ``text`` block that follows it (or None)."""
    fences = _FENCE.findall(PAGE.read_text(encoding="utf-8"))
    out: list[tuple[str, str | None]] = []
    for i, (lang, body) in enumerate(fences):
        if lang == "python":
            nxt = fences[i + 1] if i + 1 < len(fences) else None
            out.append((body, nxt[1] if nxt is not None and nxt[0] == "text" else None))
    return out


def _plant_cost_by_ode(scenario_path: Path, u: np.ndarray) -> float:
    """J of the scenario's plant under the held inputs ``u``, by solve_ivp (no expm)."""
    sc = load_mpc_scenario(scenario_path)
    b = build(sc)
    pl, dt = b.plant, sc.mpc.dt
    z = pl.initial_state()
    J = 0.0
    for uk in u:
        J += float(b.cost.stage(z, uk))
        def rhs(_t: float, x: np.ndarray, uk: np.ndarray = uk) -> np.ndarray:
            return pl.Ac @ x + pl.Bc @ uk

        z = solve_ivp(rhs, (0.0, dt), z, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
    return J


@pytest.mark.timeout(240)
def test_python_blocks_print_what_the_page_says(monkeypatch: pytest.MonkeyPatch,
                                                tmp_path: Path) -> None:
    monkeypatch.chdir(ROOT)
    (ROOT / "out").mkdir(exist_ok=True)
    blocks = _blocks()
    # sections 4 (two blocks), 5, 6 and 7 (two blocks)
    assert len(blocks) == 6 and all(text is not None for _, text in blocks)
    ns: dict[str, object] = {}
    for code, text in blocks:
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            exec(compile(code, str(PAGE), "exec"), ns)  # the page's own code
        if text is not None:
            _assert_same_output(buf.getvalue(), text)  # no solver banner in the output
    # section 7 wrote its figure
    assert (ROOT / "out" / "tutorial_mpc_python.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # section 7: BVLS on the condensed QP reproduces the applied input; the active-set
    # method is exact on its active set and BVLS runs to 1e-12, so 1e-8 absolute
    sol, res = ns["sol"], ns["res"]
    assert np.allclose(sol.x[:3], res.loop.u[57], rtol=0, atol=1e-8)  # type: ignore[attr-defined]


@pytest.mark.timeout(120)
def test_costs_by_a_second_method() -> None:
    res = run_mpc(LAYOUT)
    d = res.to_dict()
    assert d["closed_loop_cost"] == pytest.approx(J_LAYOUT, abs=1e-7)  # 6 digits quoted
    # replaying the applied inputs through the continuous plant (DOP853 at 1e-12
    # instead of the matrix exponential) gives the same J: the integrator's tolerance
    # over 200 steps, 1e-9 relative
    assert _plant_cost_by_ode(LAYOUT, res.loop.u) == pytest.approx(d["closed_loop_cost"],
                                                                   rel=1e-9)
    # the passive cost of section 4 (0.0515648, 6 digits) by the same integration
    steps = load_mpc_scenario(LAYOUT).mpc.steps
    J0 = _plant_cost_by_ode(LAYOUT, np.zeros((steps, 3)))
    assert pytest.approx(0.0515648, abs=1e-7) == J0
    # the horizon study: the page quotes J = 0.0490676 for N = 20 and N = 40 with the
    # stage terminal weight (P = Q); the infinite-horizon terminal weight (DARE), a
    # different route to the long-horizon limit, gives the same to the 6 digits quoted
    raw = load_mpc_scenario(LAYOUT).document()
    raw["mpc"]["terminal"] = "dare"
    J_dare = run_mpc(mpc_scenario_from_dict(raw)).to_dict()["closed_loop_cost"]
    assert J_dare == pytest.approx(J_LAYOUT, rel=1e-6)


@pytest.mark.timeout(180)
def test_cli_commands_of_the_page(tmp_path: Path) -> None:
    text = PAGE.read_text(encoding="utf-8")
    # section 3: the text line and the figure
    png = tmp_path / "tutorial_mpc.png"
    proc = _cli(str(LAYOUT.relative_to(ROOT)), "--plot", str(png))
    assert proc.returncode == 0, proc.stderr
    line = proc.stdout.strip()
    assert "\n" not in line
    m = re.fullmatch(r"tutorial_layout: J = (\S+) over 200 steps, condensed-pdas \S+ ms "
                     r"median / \S+ ms max per step, 0 failed, max violation 0\.00e\+00", line)
    assert m is not None, line
    assert float(m.group(1)) == pytest.approx(J_LAYOUT, abs=1e-7)  # printed to 6 digits
    assert f"tutorial_layout: J = {J_LAYOUT} over 200 steps" in text
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the committed figure is the page's and small
    assert FIGURE.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert FIGURE.stat().st_size < 200_000
    assert "](figures/tutorial_mpc.png)" in text
    # section 3: --json, against the schema and the fields the page explains
    proc = _cli(str(LAYOUT.relative_to(ROOT)), "--json")
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    jsonschema.validate(d, SCHEMA)
    assert d["closed_loop_cost"] == pytest.approx(J_LAYOUT, abs=1e-7)
    assert (d["status"], d["steps"], d["failed_steps"], d["input_bound_active_steps"],
            d["iterations_median"], d["backend"], d["horizon"], d["plant_modes"]) == \
        ("ok", 200, 0, 182, 1.0, "condensed-pdas", 20, 2)
    assert d["inputs"] == ["torque@0.25", "torque@0.75", "force_pattern[sin(pi*x)]"]
    assert d["solver_statuses"] == ["pdas: solved"]
    # section 5: the forgotten solver is bad input: exit 2, one line on stderr, the
    # line the page shows
    proc = _cli(str(CONSTRAINED.relative_to(ROOT)), "--solver", "pdas")
    assert proc.returncode == 2
    assert proc.stdout == ""
    err = proc.stderr.strip()
    assert len(proc.stderr.splitlines()) == 1
    assert err.startswith("mbopt: error: solver 'pdas' solves QPs with input bounds only")
    assert f"\n{err}\n$ echo $?\n2\n" in text
    # section 5: the constrained file itself, with the solver it names; qpOASES's
    # licence banner goes to the debug log, so stdout is the one result line
    proc = _cli(str(CONSTRAINED.relative_to(ROOT)))
    assert proc.returncode == 0, proc.stderr
    assert len(proc.stdout.strip().splitlines()) == 1, proc.stdout
    last = proc.stdout.strip()
    m = re.match(r"tutorial_constrained: J = (\S+) over 200 steps, condensed-qpoases .*, "
                 r"0 failed, max violation 0\.00e\+00$", last)
    assert m is not None, last
    assert float(m.group(1)) == pytest.approx(J_CONSTRAINED, abs=1e-7)  # 6 digits
    assert f"tutorial_constrained: J = {J_CONSTRAINED} over 200 steps" in text


def test_scenarios_are_what_the_page_says() -> None:
    lay, con = load_mpc_scenario(LAYOUT), load_mpc_scenario(CONSTRAINED)
    assert lay.actuators.as_dict() == {"forces": [], "torques": [0.25, 0.75],
                                       "force_patterns": ["sin(pi*x)"], "torque_patterns": []}
    assert (lay.mpc.formulation, lay.mpc.solver, lay.mpc.u_max, lay.mpc.horizon,
            lay.mpc.steps, lay.mpc.du_max) == ("condensed", "pdas", (0.02,), 20, 200, 0.0)
    assert lay.constraints.positions == ()
    # the constrained file is the layout file plus the marked changes, nothing else
    ld, cd = lay.document(), con.document()
    changed = {(t, k) for t in ld for k in ld[t] if ld[t][k] != cd[t][k]}
    assert changed == {("mpc", "du_max"), ("mpc", "solver"), ("constraints", "positions"),
                       ("constraints", "y_lower"), ("constraints", "y_upper"),
                       ("constraints", "penalty")}
    assert (con.mpc.du_max, con.mpc.formulation, con.mpc.solver, con.constraints.positions,
            con.constraints.y_upper, con.constraints.penalty) == \
        (0.004, "condensed", "qpoases", (0.5,), 0.0087, 10.0)
