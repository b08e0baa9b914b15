"""One local solve of the identification problem from one start: Ipopt (through
:func:`mbopt.ocp.ipopt.run_nlpsol`), Nelder-Mead or scipy's least squares.

Each returns a dict with ``theta``, ``status``, ``success``, ``iterations`` and
``nfev`` (Ipopt also ``z``, the full NLP solution). A Ctrl-C during an Ipopt solve
raises ``KeyboardInterrupt`` (:func:`~mbopt.ocp.ipopt.run_nlpsol`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares, minimize

from mbopt.identification.problem import SensorProblem
from mbopt.ocp.ipopt import IPOPT_SUCCESS, run_nlpsol

__all__: list[str] = []


def _rss(problem: SensorProblem, theta: NDArray[np.float64]) -> float:
    r = problem.r(theta)
    return float(r @ r)


def _solve_ipopt(problem: SensorProblem, x0: NDArray[np.float64], transcription: str,
                 *, fix: tuple[int, float] | None = None,
                 warm: NDArray[np.float64] | None = None) -> dict[str, Any]:
    solver, ns = problem.nlp_solver(transcription)
    k = len(x0)
    lbx = np.r_[problem.to_nlp(problem.lower), np.full(ns, -np.inf)]
    ubx = np.r_[problem.to_nlp(problem.upper), np.full(ns, np.inf)]
    if warm is not None:
        z0 = warm.copy()
    else:
        z0 = np.r_[problem.to_nlp(x0), problem.base_states(x0)[1:].ravel()] if ns \
            else problem.to_nlp(x0)
    if fix is not None:
        fixed = np.array(x0, dtype=float)
        fixed[fix[0]] = fix[1]
        lbx[fix[0]] = ubx[fix[0]] = z0[fix[0]] = problem.to_nlp(fixed)[fix[0]]
    g_bounds: dict[str, Any] = {"lbg": 0.0, "ubg": 0.0} if ns else {}
    sol, st, status, _ = run_nlpsol(solver, x0=z0, lbx=lbx, ubx=ubx, p=problem.pvec,
                                    **g_bounds)
    z = np.asarray(sol["x"]).ravel()
    # Ipopt keeps its iterates inside the bounds (bound_relax_factor = 0); from_nlp's
    # clip only removes the rounding of exp(log(bound))
    theta = problem.from_nlp(z[:k])
    if fix is not None:
        theta[fix[0]] = fix[1]
    return {"theta": theta, "z": z, "status": status,
            "success": status in IPOPT_SUCCESS,
            "iterations": int(st.get("iter_count", -1)),
            "nfev": int(st.get("n_call_nlp_f", -1))}


def _solve_nelder_mead(problem: SensorProblem, x0: NDArray[np.float64]) -> dict[str, Any]:
    # max_iter bounds the iterations of each start, as for Ipopt (a Nelder-Mead
    # iteration costs 1 to n + 2 evaluations)
    limit = problem.experiment.max_iter

    def f(th: NDArray[np.float64]) -> float:
        return 0.5 * _rss(problem, th)

    res = minimize(f, x0, method="Nelder-Mead",
                   bounds=list(zip(problem.lower, problem.upper, strict=True)),
                   options={"xatol": 1e-10, "fatol": 1e-14, "maxiter": limit,
                            "maxfev": (len(x0) + 2) * limit, "adaptive": True})
    return {"theta": np.clip(np.asarray(res.x), problem.lower, problem.upper),
            "status": str(res.message), "success": bool(res.success),
            "iterations": int(res.nit), "nfev": int(res.nfev)}


def _solve_least_squares(problem: SensorProblem, x0: NDArray[np.float64]) -> dict[str, Any]:
    def r(th: NDArray[np.float64]) -> NDArray[np.float64]:
        return problem.r(th)

    # max_iter bounds the iterations of each start, as for Ipopt: every trust-region
    # iteration evaluates the residuals at least once (the finite-difference Jacobians
    # are not counted in nfev), so max_nfev = max_iter bounds the reported iterations
    res = least_squares(r, x0, bounds=(problem.lower, problem.upper), method="trf",
                        jac="2-point", x_scale="jac", ftol=1e-14, xtol=1e-14, gtol=1e-14,
                        max_nfev=problem.experiment.max_iter)
    nfev = int(res.nfev) + int(res.njev or 0) * len(x0)  # FD Jacobians cost k evals each
    return {"theta": np.clip(np.asarray(res.x), problem.lower, problem.upper),
            "status": str(res.message),
            "success": bool(res.status > 0), "iterations": int(res.njev or res.nfev),
            "nfev": nfev}
