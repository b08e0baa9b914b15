"""The NLP a transcription produces, and the constraints all transcriptions share.

A transcription decides how the state between mesh points is represented (shooting:
integrated; collocation: polynomial) and hands over the defects and the quadratures;
:func:`assemble` adds what is common: control bounds, rate limits between neighbouring
intervals, the bounded integrals, and the design variables (the last NLP variables,
bounded, with their cost added to the objective) and the parameters (the NLP's
input ``p``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt.ocp.problem import OptimalControlProblem

__all__ = ["TranscribedNLP", "assemble", "default_p", "design_symbols",
           "expand_if_possible"]


def design_symbols(problem: OptimalControlProblem) -> tuple[ca.MX, ca.MX, list[ca.MX]]:
    """Symbols of the design variables and parameters of a transcription.

    Parameters
    ----------
    problem : OptimalControlProblem
        The OCP.

    Returns
    -------
    D, W : casadi.MX
        Design variables (NLP variables) and parameters (NLP input), column vectors
        (possibly empty).
    P : list of casadi.MX
        ``[vertcat(D, W)]``, the extra argument of the interval functions, or ``[]``
        when the problem has neither.
    """
    D = ca.MX.sym("D", problem.n_design)
    W = ca.MX.sym("W", problem.n_parameters)
    return D, W, [ca.vertcat(D, W)] if problem.n_p else []


def default_p(problem: OptimalControlProblem) -> NDArray[np.float64]:
    """``p`` at the design guess and the parameters' default values.

    Parameters
    ----------
    problem : OptimalControlProblem
        The OCP.

    Returns
    -------
    ndarray
        Design guess then parameter values.
    """
    d = problem.design.guess if problem.design is not None else np.zeros(0)
    w = problem.parameters.values if problem.parameters is not None else np.zeros(0)
    return np.r_[d, w]


def expand_if_possible(fun: ca.Function, *, cse: bool = False) -> ca.Function:
    """``fun`` as an SX function (cheaper exact derivatives) when it can be expanded.

    Parameters
    ----------
    fun : casadi.Function
        An MX function.
    cse : bool
        Merge common subexpressions of the expanded graph (CasADi's ``cse`` option):
        the values are the same operations on the same operands, the derivative
        graphs smaller (the collocation interval of the head-force OCP: about 20 %
        cheaper Hessians).

    Returns
    -------
    casadi.Function
        The expanded function, or ``fun`` if it calls MX-only primitives.
    """
    try:
        return fun.expand(fun.name(), {"cse": True} if cse else {})
    except RuntimeError:  # pragma: no cover - MX-only primitives (e.g. interpolants)
        return fun


@dataclass(frozen=True)
class TranscribedNLP:
    """An NLP with bounds, constraint groups and the map to and from trajectories.

    Parameters
    ----------
    nlp : dict
        ``{"x", "f", "g"}`` for ``casadi.nlpsol``.
    lbx, ubx, lbg, ubg : ndarray
        Bounds.
    groups : dict
        Constraint group name -> slice of ``g`` (for failure reports).
    pack : callable
        ``(X nodes (N+1, nx), U (N, nu)[, design]) -> z`` initial guess (the design
        guess of the problem by default).
    unpack : callable
        ``z -> (X nodes, U)``.
    quadratures : casadi.Function
        ``(z[, w]) -> (cost, integrals, design_cost)``: the objective (running cost
        plus design cost), the bounded integrals and the design cost; ``w`` (the
        parameters) only when the problem has some.
    method : str
        Name of the transcription.
    n_design : int
        Number of design variables (the last entries of ``z``).
    n_parameters : int
        Number of parameters (``nlp["p"]``).
    """

    nlp: dict[str, Any]
    lbx: NDArray[np.float64]
    ubx: NDArray[np.float64]
    lbg: NDArray[np.float64]
    ubg: NDArray[np.float64]
    groups: dict[str, slice]
    pack: Callable[..., NDArray[np.float64]]
    unpack: Callable[[NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64]]]
    quadratures: ca.Function
    method: str
    n_design: int = 0
    n_parameters: int = 0

    def design_values(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        """The design variables in a vector of NLP variables.

        Parameters
        ----------
        z : ndarray
            NLP variables.

        Returns
        -------
        ndarray
            The last ``n_design`` entries.
        """
        zv = np.asarray(z, dtype=float).ravel()
        return zv[zv.size - self.n_design:].copy()

    def violations(self, g: NDArray[np.float64]) -> dict[str, float]:
        """Largest violation of each constraint group.

        Parameters
        ----------
        g : ndarray
            Constraint values.

        Returns
        -------
        dict
            Group name -> ``max(lbg - g, g - ubg, 0)``.
        """
        v = np.maximum(np.maximum(self.lbg - g, g - self.ubg), 0.0)
        return {k: float(v[s].max(initial=0.0)) for k, s in self.groups.items()}


def assemble(problem: OptimalControlProblem, *, X: ca.MX, U: ca.MX, extra: ca.MX,
             defects: ca.MX, Q: ca.MX, method: str,
             pack_extra: Callable[[NDArray[np.float64], NDArray[np.float64]],
                                  NDArray[np.float64]],
             D: ca.MX | None = None, W: ca.MX | None = None) -> TranscribedNLP:
    """Stack variables and constraints into a :class:`TranscribedNLP`.

    Parameters
    ----------
    problem : OptimalControlProblem
        The OCP.
    X : casadi.MX, shape (nx, N + 1)
        States at the mesh points (the first is fixed to ``x0`` by its bounds).
    U : casadi.MX, shape (nu, N)
        Controls.
    extra : casadi.MX
        Further variables (collocation states), column vector, unbounded.
    defects : casadi.MX
        Equality constraints of the transcription (``= 0``).
    Q : casadi.MX, shape (1 + m, N)
        Per-interval quadratures of the running cost and the bounded integrands.
    method : str
        Name of the transcription.
    pack_extra : callable
        ``(X nodes, U) -> extra`` initial guess.
    D, W : casadi.MX, optional
        Design variables and parameters (from :func:`design_symbols`) the quadratures
        depend on; required when the problem declares them.

    Returns
    -------
    TranscribedNLP
        The NLP.
    """
    nx, nu, N = problem.nx, problem.nu, problem.intervals
    nd, nw = problem.n_design, problem.n_parameters
    if (nd and (D is None or D.shape != (nd, 1))) or (nw and (W is None or
                                                      W.shape != (nw, 1))):
        raise ValueError("assemble needs the design and parameter symbols of the problem")
    D = ca.MX(0, 1) if D is None or not nd else D
    W = ca.MX(0, 1) if W is None or not nw else W
    h = np.diff(problem.mesh)
    z = ca.vertcat(ca.vec(X), ca.vec(U), extra, D)
    gs: list[ca.MX] = [defects]
    lbg = [np.zeros(defects.shape[0])]
    ubg = [np.zeros(defects.shape[0])]
    groups = {"dynamics": slice(0, defects.shape[0])}
    k = defects.shape[0]
    if N > 1 and np.any(np.isfinite(problem.u_rate)):
        r = np.outer(problem.u_rate, 0.5 * (h[1:] + h[:-1]))  # (nu, N-1)
        keep = np.isfinite(r).ravel(order="F")
        dU = ca.vec(U[:, 1:] - U[:, :-1])
        idx = np.flatnonzero(keep).tolist()
        gs.append(dU[idx])
        rr = r.ravel(order="F")[keep]
        lbg.append(-rr)
        ubg.append(rr)
        groups["control rate"] = slice(k, k + len(idx))
        k += len(idx)
    m = problem.n_integrals
    if m:
        # each row divided by its bound's size: Ipopt then meets an integral bound
        # relative to it (its tolerances are absolute), so a small budget such as 1e-6
        # is met to 1e-8 of itself, not to 1e-8 absolute (the bound check of the
        # solution, mbopt.ocp.bounds, is relative)
        ub = np.asarray(problem.integral_upper, dtype=float)
        size = np.where(np.isfinite(ub) & (ub != 0.0), np.abs(ub), 1.0)
        gs.append(ca.sum2(Q[1:, :]) / ca.DM(size))
        lbg.append(np.full(m, -np.inf))
        ubg.append(ub / size)
        groups["integral bounds"] = slice(k, k + m)
        k += m
    n_extra = extra.shape[0]
    dlo, dhi, dguess = ((problem.design.lower, problem.design.upper, problem.design.guess)
                        if problem.design is not None else (np.zeros(0),) * 3)
    lbx = np.r_[problem.x0, np.tile(problem.x_lower, N - 1), problem.xf_lower,
                np.tile(problem.u_lower, N), np.full(n_extra, -np.inf), dlo]
    ubx = np.r_[problem.x0, np.tile(problem.x_upper, N - 1), problem.xf_upper,
                np.tile(problem.u_upper, N), np.full(n_extra, np.inf), dhi]
    nX = nx * (N + 1)

    def pack(Xn: NDArray[np.float64], Un: NDArray[np.float64],
             design: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        Xn = np.asarray(Xn, dtype=float).reshape(N + 1, nx)
        Un = np.clip(np.asarray(Un, dtype=float).reshape(N, nu), problem.u_lower,
                     problem.u_upper)
        dv = dguess if design is None else np.clip(
            np.asarray(design, dtype=float).reshape(nd), dlo, dhi)
        return np.r_[Xn.ravel(), Un.ravel(), pack_extra(Xn, Un), dv]

    def unpack(zv: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        zv = np.asarray(zv, dtype=float).ravel()
        return zv[:nX].reshape(N + 1, nx), zv[nX:nX + nu * N].reshape(N, nu)

    if problem.design is not None:
        jd = problem.design.cost_expr(D, W)
        f = ca.sum2(Q[0, :]) + jd
    else:
        jd, f = ca.MX(0), ca.sum2(Q[0, :])
    ins, names = ([z, W], ["z", "w"]) if nw else ([z], ["z"])
    quad = ca.Function("quadratures", ins, [f, ca.sum2(Q[1:, :]), jd], names,
                       ["cost", "integrals", "design_cost"])
    nlp = {"x": z, "f": f, "g": ca.vertcat(*gs)}
    if nw:
        nlp["p"] = W
    return TranscribedNLP(nlp=nlp, lbx=lbx, ubx=ubx, lbg=np.concatenate(lbg),
                          ubg=np.concatenate(ubg), groups=groups, pack=pack,
                          unpack=unpack, quadratures=quad, method=method, n_design=nd,
                          n_parameters=nw)
