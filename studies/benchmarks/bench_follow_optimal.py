"""Benchmark: the whole ``mbopt follow --controller optimal`` process against
``--controller passivity`` on every shipped locomotion scenario, and its growth with
the horizon.

Run ``python -m studies.benchmarks.bench_follow_optimal [--quick] [--horizons 60 250
500 3000] [--scenario a3_20_v0.03]``.

Each row runs both commands as subprocesses one after the other in this run and
reports their wall time and CPU time (user + system, which shared cores inflate less
than wall time) and the ratio optimal / passivity of each, with the optimal run's
Ipopt iterations, its transcription (``+steady``: the OCP on the transient window, the
head held on the path after it, :mod:`mbopt.control.steady_follow`) and its integrated
head error against the passivity law's. ``--horizons`` repeats the comparison on one
scenario with the path cut at ``s_end = v T`` (``--set path.s_end``), so the horizon
is ``T``. ``--quick`` runs ``mpc_push`` (6 time units) only. The machine's load
(``os.getloadavg``) is printed before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = sorted((ROOT / "problems/locomotion").glob("*.toml"))


def _run(path: Path, controller: str, sets: list[str]) -> dict[str, Any]:
    """One ``mbopt follow`` process: wall and CPU seconds and its JSON."""
    cmd = [sys.executable, "-m", "mbopt", "follow", str(path), "--controller", controller,
           "--json", *[a for s in sets for a in ("--set", s)]]
    env = {**os.environ, "MBOPT_PROGRESS": "off", "PYTHONPATH": str(ROOT)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode:
        raise RuntimeError(f"{' '.join(cmd)} failed: {r.stderr.strip()}")
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, **json.loads(r.stdout)}


def compare(path: Path, sets: list[str] | None = None) -> dict[str, Any]:
    """Both controllers on one scenario, in this order, and their ratios.

    Parameters
    ----------
    path : Path
        The scenario file.
    sets : list of str, optional
        ``--set`` overrides.

    Returns
    -------
    dict
        ``passivity`` and ``optimal`` (times and JSON), ``wall_ratio``, ``cpu_ratio``.
    """
    sets = sets or []
    pas = _run(path, "passivity", sets)
    opt = _run(path, "optimal", sets)
    return {"passivity": pas, "optimal": opt, "wall_ratio": opt["wall_s"] / pas["wall_s"],
            "cpu_ratio": opt["cpu_s"] / pas["cpu_s"]}


def _print(label: str, d: dict[str, Any]) -> None:
    p, o = d["passivity"], d["optimal"]
    gain = 1.0 - o["integrated_head_error"] / p["integrated_head_error"]
    print(f"  {label:16s} {p['wall_s']:6.2f} {o['wall_s']:7.2f} {d['wall_ratio']:6.1f}x "
          f"{p['cpu_s']:6.2f} {o['cpu_s']:7.2f} {d['cpu_ratio']:6.1f}x "
          f"{o['intervals']:6d} {o['iterations']:5d} {100 * gain:5.1f}%  {o['transcription']}")


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run and print the comparison.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments.

    Returns
    -------
    dict
        Per scenario (or per horizon ``"T=..."``): :func:`compare`'s output.
    """
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="mpc_push only")
    ap.add_argument("--horizons", type=float, nargs="*", default=None,
                    help="horizons for the growth table (on --scenario)")
    ap.add_argument("--scenario", default="a3_20_v0.03", help="scenario of --horizons")
    args = ap.parse_args(argv)
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    head = (f"  {'':16s} {'pas [s]':>6s} {'opt [s]':>7s} {'wall':>7s} {'pas cpu':>6s} "
            f"{'opt cpu':>7s} {'cpu':>7s} {'N':>6s} {'iter':>5s} {'gain':>6s}  transcription")
    out: dict[str, Any] = {}
    if args.horizons:
        path = ROOT / f"problems/locomotion/{args.scenario}.toml"
        from mbopt.jobs.follow import load_follow

        v = load_follow(path).controller.speed
        print(f"{args.scenario}: whole processes, optimal / passivity, horizon T "
              f"(path.s_end = {v:g} T)")
        print(head)
        for T in args.horizons:
            d = compare(path, [f"path.s_end={v * T!r}"])
            out[f"T={T:g}"] = d
            _print(f"T = {T:g}", d)
    else:
        paths = [p for p in SCENARIOS if not args.quick or p.stem == "mpc_push"]
        print("shipped scenarios: whole processes, optimal / passivity")
        print(head)
        for path in paths:
            d = compare(path)
            out[path.stem] = d
            _print(path.stem, d)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return out


if __name__ == "__main__":
    main()
