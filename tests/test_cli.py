"""The CLI contract: JSON keys, exit codes, one-line errors on stderr."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems" / "shape_tracking"


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "mbopt", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=120)


def test_version():
    """--version prints the package version."""
    import mbopt

    r = run("--version")
    assert r.returncode == 0 and mbopt.__version__ in r.stdout


def test_modes_json_contract():
    """JSON keys and Table 4.1 values (3 significant digits, as printed)."""
    r = run("modes", "--alpha1", "0.1", "--alpha2", "1000", "-n", "7", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert set(d) == {"omega", "symmetric", "alpha1", "alpha2", "alpha3", "mbopt_version",
                      "command", "status", "solver_status"}
    assert d["status"] == "ok" and d["command"] == "modes"
    assert [float(f"{w:.3g}") for w in d["omega"]] == [2.07, 4.96, 8.32, 11.8, 15.3, 18.7,
                                                       22.0]
    r = run("modes", "--alpha3", "0.5", "-n", "3", "--json")
    assert [round(w, 4) for w in json.loads(r.stdout)["omega"]] == [2.1836, 5.0041, 8.3508]


def test_modes_table_output():
    """Without --json a table is printed."""
    r = run("modes", "-n", "3")
    assert r.returncode == 0 and "2.070521" in r.stdout


def test_track_scenario_json(tmp_path):
    """valley.toml: steady eps_w for alpha3 = 10, alpha4 = 0 is Table 4.2's 1.85e-3."""
    png = tmp_path / "fig.png"
    r = run("track", str(PROBLEMS / "valley.toml"), "--json", "--plot", str(png))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert {"eps_w", "eps_psi", "stable", "t_end"} <= set(d)
    assert d["stable"] is True and d["t_end"] == 50.0
    assert 1.85e-3 <= d["eps_w"] < 1.86e-3
    assert png.stat().st_size > 10_000


def test_track_flags_equal_scenario():
    """The flag form gives the same answer as the scenario file it mirrors."""
    r1 = run("track", str(PROBLEMS / "valley.toml"), "--json")
    r2 = run("track", "--profile", "valley", "--alpha3", "10", "--alpha4", "0", "--damping",
             "10", "--modes", "2", "--json")
    d1, d2 = json.loads(r1.stdout), json.loads(r2.stdout)
    assert d1["eps_w"] == pytest.approx(d2["eps_w"], rel=1e-12)
    assert d1["eps_psi"] == pytest.approx(d2["eps_psi"], rel=1e-12)


def test_track_unstable_is_an_answer():
    """An unstable design: "stable": false, no numbers, exit code 0."""
    r = run("track", str(PROBLEMS / "unstable.toml"), "--json")
    assert r.returncode == 0
    d = json.loads(r.stdout)
    assert d["stable"] is False and d["eps_w"] is None and d["eps_psi"] is None
    assert d["max_real_eigenvalue"] > 0


def test_track_time_varying():
    """valley_sin.toml runs and reports errors at t_end."""
    r = run("track", str(PROBLEMS / "valley_sin.toml"), "--json")
    d = json.loads(r.stdout)
    assert r.returncode == 0 and d["stable"] and d["eps_w_steady"] is None
    assert 0 < d["eps_w"] < 1e-2


@pytest.mark.parametrize("args, needle", [
    (("modes", "--alpha1", "nan"), "finite"),
    (("modes", "--alpha2", "-1"), "alpha2 must be in (0, inf)"),
    (("modes", "-n", "0"), "n must be in"),
    (("modes", "--bogus"), "No such option"),
    (("track", "/does/not/exist.toml"), "cannot read scenario"),
    (("track", "--alpha3", "-2"), "alpha3 must be >= 0"),
    (("track", "--modes", "0"), "modes must be in"),
    (("track", "--profile", "expression", "--expression", "log(x)"), "not finite"),
    (("track", "--profile", "expression", "--expression", "import os"), "not valid"),
    (("track", "--profile", "expression", "--expression", "y*x"), "unknown name"),
])
def test_bad_input_one_line_exit_2(args, needle):
    """Bad input: exit 2, exactly one line on stderr, no traceback."""
    r = run(*args)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert needle in lines[0] and "Traceback" not in r.stderr


@pytest.mark.parametrize("content, needle", [
    ("[gains]\nalpha5 = 1\n", "unknown key(s) ['alpha5'] in [gains]"),
    ("[solver]\nx = 1\n", "unknown table"),
    ("[gains]\nalpha3 = nan\n", "alpha3 must be finite"),
    ("[gains]\nalpha3 = 'ten'\n", "alpha3 must be a number"),
    ("[gains]\nomega_star = 'slow'\n", "omega_star must be a number or one of 'fundamental'"),
    ("[beam]\nmodes = 0\n", "modes must be in"),
    ("[simulation]\ndt = 100.0\n", "dt must be <="),
    ("[profile]\nkind = 'expression'\n", "needs profile.expression"),
    ("not toml = = 1", "not valid TOML"),
])
def test_bad_scenario_file(tmp_path, content, needle):
    """Scenario errors name the key and the value."""
    f = tmp_path / "bad.toml"
    f.write_text(content)
    r = run("track", str(f))
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and needle in r.stderr


def test_main_in_process(capsys):
    """main() can be called in-process (for embedding) and exits with the contract code."""
    from mbopt.cli import main

    with pytest.raises(SystemExit) as e:
        main(["modes", "--alpha1", "-1"])
    assert e.value.code == 2
    assert "alpha1" in capsys.readouterr().err


def test_modes_all_lists_every_root_with_its_rigid_share():
    """alpha3 = 100: the rotation-like root 9.9279 and the translation sqrt(alpha3) = 10
    are rigid, 9.9968 lies between them and is elastic (the finite-element roots in
    the reference notes, 4 decimals)."""
    r = run("modes", "--alpha3", "100", "-n", "3", "--all", "--json")
    assert r.returncode == 0, r.stderr
    roots = json.loads(r.stdout)["roots"]
    got = [(round(x["omega"], 4), x["kind"]) for x in roots]
    assert got[:5] == [(9.9279, "rigid"), (9.9968, "elastic"), (10.0, "rigid"),
                       (10.8841, "elastic"), (12.7627, "elastic")]
    assert roots[2]["rigid_share"] == pytest.approx(1.0, abs=1e-12)


def test_verbose_is_accepted_after_the_command_too():
    """``-v`` means the same before and after the command (and counts with it); every
    command takes it."""
    before = run("-v", "design-experiment")
    after = run("design-experiment", "-v")
    assert before.returncode == after.returncode == 0, (before.stderr, after.stderr)
    assert "INFO mbopt.jobs.design_experiment.run" in before.stderr
    assert "INFO" in after.stderr and after.stderr == before.stderr
    both = run("-v", "design-experiment", "-v")
    assert "DEBUG" in both.stderr
    quiet = run("design-experiment")
    assert "INFO" not in quiet.stderr
    from mbopt.cli import cli

    def commands(group, path=()):
        for name, cmd in group.commands.items():
            yield (*path, name), cmd
            if hasattr(cmd, "commands"):
                yield from commands(cmd, (*path, name))

    for name, cmd in commands(cli):
        opts = [o for p in cmd.params for o in getattr(p, "opts", [])]
        assert opts.count("-v") == 1 and opts.count("--verbose") == 1, name
