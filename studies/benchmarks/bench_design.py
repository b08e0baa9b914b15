"""Benchmark: distributed leg design, mbopt's design NLP against derivative-free peers.

Run ``python -m studies.benchmarks.bench_design [--segments 2 8 32 128 256]
[--budget-s 90] [--json PATH] [--quick]``.

For each ``K`` the problem is a shipped file read by ``mbopt.codesign.load`` (``K = 2``:
``problems/design/valley.toml`` as shipped, the two design variables alpha3, alpha4 of
uniform legs; otherwise ``problems/design/segments_K<K>.toml``, ``2 K`` variables), the
valley step with margin 0.5. Every method works on the same
:meth:`mbopt.design.DesignProblem.evaluate` (the exact cost plus price and smoothness,
``inf`` outside the bounds or the margin) from the same start (the best uniform design
of the thesis grid) inside the same bounds:

* **mbopt**: ``problem.solve()`` (NLP built on the call, Ipopt with the exact gradient
  and the objective's exact Hessian, the abscissa constraint, numpy's eigenvalue
  check), timed whole; its objective ``J*`` is the target;
* **Nelder-Mead**, **L-BFGS-B** (two-point finite differences): ``scipy.optimize``;
* **CMA-ES** (``cma``, on the box scaled to ``[0, 1]``, ``sigma0 = 0.2``);
* **GA** (``pymoo``'s genetic algorithm, population 50).

CMA-ES and the GA receive ``1e30`` for an ``inf`` (they rank, and ``inf`` breaks their
updates); the SciPy methods receive ``evaluate`` unchanged. A peer *reaches* ``J*``
at its first evaluation ``<= J* (1 + 1e-4)`` and is stopped there; otherwise it runs to
its budget (``--budget-s`` wall seconds or ``--budget-evals`` evaluations) and its
time is a lower bound of its time to ``J*``. Peak memory is the process's resident
peak (``ru_maxrss``) after each ``K`` (an upper bound for that ``K``: it includes
the earlier ones). ``--quick`` (for the tests): ``K = 2`` only, budgets 5 s / 300
evaluations.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import resource
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import minimize

from mbopt import codesign
from mbopt.design import DesignProblem
from mbopt.io.atomic import atomic_write_text

ROOT = Path(__file__).resolve().parents[2]
RTOL = 1e-4
log = logging.getLogger(__name__)


class _ReachedError(Exception):
    """Raised inside a peer's objective to stop it at the target."""


class _BudgetError(Exception):
    """Raised inside a peer's objective when its budget is spent."""


class Counter:
    """``evaluate`` with counts, times, the best value and the stop rules."""

    def __init__(self, problem: DesignProblem, target: float, budget_s: float,
                 budget_evals: int, finite: bool = False) -> None:
        self.problem, self.target = problem, target
        self.budget_s, self.budget_evals, self.finite = budget_s, budget_evals, finite
        self.n, self.best = 0, math.inf
        self.t0 = time.perf_counter()
        self.reached_s: float | None = None
        self.reached_n: int | None = None

    def __call__(self, x: Any) -> float:
        if self.n >= self.budget_evals or time.perf_counter() - self.t0 > self.budget_s:
            raise _BudgetError
        v = self.problem.evaluate(np.asarray(x, dtype=float))
        self.n += 1
        self.best = min(self.best, v)
        if v <= self.target * (1 + RTOL):
            self.reached_s, self.reached_n = time.perf_counter() - self.t0, self.n
            raise _ReachedError
        return 1e30 if (self.finite and not math.isfinite(v)) else v

    def row(self) -> dict[str, Any]:
        total = time.perf_counter() - self.t0
        return {"reached": self.reached_s is not None,
                "time_s": self.reached_s if self.reached_s is not None else total,
                "evaluations": self.reached_n if self.reached_n is not None else self.n,
                "best": self.best, "best_rel_gap": self.best / self.target - 1}


def _nelder_mead(p: DesignProblem, f: Counter) -> None:
    # SciPy's default simplex steps 5 % outward, which the bounds clip back onto the
    # start for coordinates on an upper bound (the grid start has alpha3 = 100): a
    # degenerate simplex. Step 10 % of the span inward instead.
    span = p.upper - p.lower
    inward = np.where(p.start + 0.1 * span <= p.upper, 0.1, -0.1) * span
    simplex = np.vstack([p.start, p.start + np.diag(inward)])
    minimize(f, p.start, method="Nelder-Mead", bounds=list(zip(p.lower, p.upper,
                                                               strict=True)),
             options={"maxfev": f.budget_evals, "xatol": 1e-10, "fatol": 0.0,
                      "initial_simplex": simplex})


def _lbfgsb(p: DesignProblem, f: Counter) -> None:
    minimize(f, p.start, method="L-BFGS-B", bounds=list(zip(p.lower, p.upper, strict=True)),
             options={"maxfun": f.budget_evals, "ftol": 0.0, "gtol": 0.0})


def _cma(p: DesignProblem, f: Counter) -> None:
    import cma

    span = p.upper - p.lower
    span = np.where(span > 0, span, 1.0)
    es = cma.CMAEvolutionStrategy((p.start - p.lower) / span, 0.2,
                                  {"bounds": [0, 1], "verbose": -9, "seed": 1,
                                   "maxfevals": f.budget_evals, "tolfun": 0, "tolx": 0})
    while not es.stop():
        xs = es.ask()
        es.tell(xs, [f(p.lower + span * np.asarray(x)) for x in xs])


def _ga(p: DesignProblem, f: Counter) -> None:
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.core.problem import ElementwiseProblem
    from pymoo.optimize import minimize as pmin

    class _P(ElementwiseProblem):  # type: ignore[misc]
        def __init__(self) -> None:
            super().__init__(n_var=p.lower.size, n_obj=1, xl=p.lower, xu=p.upper)

        def _evaluate(self, x: Any, out: dict[str, Any], *args: Any, **kw: Any) -> None:
            out["F"] = f(x)

    pop = np.clip(p.start + 0.05 * (p.upper - p.lower) * np.random.default_rng(1).normal(
        size=(50, p.lower.size)), p.lower, p.upper)
    pop[0] = p.start
    pmin(_P(), GA(pop_size=50, sampling=pop), ("n_evals", f.budget_evals), seed=1,
         verbose=False)


PEERS: dict[str, tuple[Callable[[DesignProblem, Counter], None], bool]] = {
    "scipy Nelder-Mead": (_nelder_mead, False),
    "scipy L-BFGS-B (finite differences)": (_lbfgsb, False),
    "CMA-ES (cma)": (_cma, True),
    "GA (pymoo)": (_ga, True),
}


def _problem(k: int) -> DesignProblem:
    path = ROOT / ("problems/design/valley.toml" if k == 2 else
                   f"problems/design/segments_K{k}.toml")
    problem = codesign.load(path)
    if not isinstance(problem, DesignProblem):
        raise TypeError(f"{path} is not solved by the design formulation")
    return problem


def run_one(k: int, *, budget_s: float, budget_evals: int) -> dict[str, Any]:
    """Solve one ``K`` with mbopt and every peer.

    Parameters
    ----------
    k : int
        Segments.
    budget_s, budget_evals : float, int
        Each peer's budget.

    Returns
    -------
    dict
        Rows per method, the target and the memory peak.
    """
    t0 = time.perf_counter()
    problem = _problem(k)
    load_s = time.perf_counter() - t0
    res = problem.solve()
    target = res.objective
    rows: dict[str, Any] = {"mbopt (Ipopt, exact gradient and Hessian)": {
        "reached": True, "time_s": res.wall_s, "evaluations": res.evaluations,
        "gradient_evaluations": res.gradient_evaluations, "iterations": res.iterations,
        "best": target, "best_rel_gap": 0.0, "certified": res.certified,
        "abscissa": res.spectral_abscissa, "status": res.status}}
    for name, (fun, finite) in PEERS.items():
        c = Counter(problem, target, budget_s, budget_evals, finite=finite)
        try:
            fun(problem, c)
        except (_ReachedError, _BudgetError):
            pass
        except ImportError as exc:  # cma / pymoo are in the bench extra only
            rows[name] = {"skipped": f"not installed: {exc.name}", "reached": False,
                          "time_s": math.nan, "evaluations": 0, "best": math.nan,
                          "best_rel_gap": math.nan, "speedup": math.nan}
            continue
        rows[name] = c.row()
        rows[name]["speedup"] = rows[name]["time_s"] / res.wall_s
        log.info("K=%d %s: %s", k, name, rows[name])
    reached = {n: r for n, r in rows.items() if n in PEERS and r["reached"]}
    best_peer = min(reached, key=lambda n: reached[n]["time_s"]) if reached else None
    return {"K": k, "variables": problem.design.size, "modes": problem.model.n,
            "resolved": list(problem.resolved), "load_s": load_s, "target": target,
            "rows": rows, "best_peer": best_peer,
            "best_peer_speedup": (rows[best_peer]["speedup"] if best_peer else
                                  min((r["speedup"] for n, r in rows.items()
                                       if n in PEERS and "skipped" not in r),
                                      default=math.nan)),
            "best_peer_reached": best_peer is not None,
            "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the benchmark.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments.

    Returns
    -------
    dict
        ``{"load": uptime, "runs": [...]}``.
    """
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--segments", type=int, nargs="+", default=[2, 8, 32, 128, 256])
    ap.add_argument("--budget-s", type=float, default=90.0)
    ap.add_argument("--budget-evals", type=int, default=200_000)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    if a.quick:
        a.segments, a.budget_s, a.budget_evals = [2], 5.0, 300
    out: dict[str, Any] = {"load_before": os.getloadavg(), "runs": []}
    for k in a.segments:
        out["runs"].append(run_one(k, budget_s=a.budget_s, budget_evals=a.budget_evals))
        out["load_after"] = os.getloadavg()
        if a.json:
            atomic_write_text(a.json, json.dumps(out, indent=1, default=float))
        r = out["runs"][-1]
        print(f"K={k}: mbopt {r['rows']['mbopt (Ipopt, exact gradient and Hessian)']['time_s']:.3f}"
              f" s, best peer {r['best_peer']} x{r['best_peer_speedup']:.1f}, "
              f"peak {r['peak_rss_mib']:.0f} MiB", flush=True)
        for n, row in r["rows"].items():
            print(f"   {n:40s} reached={row['reached']!s:5s} {row['time_s']:9.3f} s "
                  f"{row['evaluations']:7d} evals gap {row['best_rel_gap']:.2e}", flush=True)
    return out


if __name__ == "__main__":
    main()
