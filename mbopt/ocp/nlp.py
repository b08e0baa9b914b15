"""The NLP a transcription produces, and the constraints all transcriptions share.

A transcription decides how the state between mesh points is represented (shooting:
integrated; collocation: polynomial) and hands over the defects and the quadratures;
:func:`assemble` adds what is common: control bounds, rate limits between neighbouring
intervals, and the bounded integrals.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt.ocp.problem import OptimalControlProblem

__all__ = ["TranscribedNLP", "assemble", "expand_if_possible"]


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
        ``(X nodes (N+1, nx), U (N, nu)) -> z`` initial guess.
    unpack : callable
        ``z -> (X nodes, U)``.
    quadratures : casadi.Function
        ``z -> (cost, integrals)``.
    method : str
        Name of the transcription.
    """

    nlp: dict[str, Any]
    lbx: NDArray[np.float64]
    ubx: NDArray[np.float64]
    lbg: NDArray[np.float64]
    ubg: NDArray[np.float64]
    groups: dict[str, slice]
    pack: Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]]
    unpack: Callable[[NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64]]]
    quadratures: ca.Function
    method: str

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
                                  NDArray[np.float64]]) -> TranscribedNLP:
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

    Returns
    -------
    TranscribedNLP
        The NLP.
    """
    nx, nu, N = problem.nx, problem.nu, problem.intervals
    h = np.diff(problem.mesh)
    z = ca.vertcat(ca.vec(X), ca.vec(U), extra)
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
        gs.append(ca.sum2(Q[1:, :]))
        lbg.append(np.full(m, -np.inf))
        ubg.append(problem.integral_upper)
        groups["integral bounds"] = slice(k, k + m)
        k += m
    n_extra = extra.shape[0]
    lbx = np.r_[problem.x0, np.tile(problem.x_lower, N - 1), problem.xf_lower,
                np.tile(problem.u_lower, N), np.full(n_extra, -np.inf)]
    ubx = np.r_[problem.x0, np.tile(problem.x_upper, N - 1), problem.xf_upper,
                np.tile(problem.u_upper, N), np.full(n_extra, np.inf)]
    nX = nx * (N + 1)

    def pack(Xn: NDArray[np.float64], Un: NDArray[np.float64]) -> NDArray[np.float64]:
        Xn = np.asarray(Xn, dtype=float).reshape(N + 1, nx)
        Un = np.clip(np.asarray(Un, dtype=float).reshape(N, nu), problem.u_lower,
                     problem.u_upper)
        return np.r_[Xn.ravel(), Un.ravel(), pack_extra(Xn, Un)]

    def unpack(zv: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        zv = np.asarray(zv, dtype=float).ravel()
        return zv[:nX].reshape(N + 1, nx), zv[nX:nX + nu * N].reshape(N, nu)

    quad = ca.Function("quadratures", [z], [ca.sum2(Q[0, :]), ca.sum2(Q[1:, :])])
    return TranscribedNLP(nlp={"x": z, "f": ca.sum2(Q[0, :]), "g": ca.vertcat(*gs)},
                          lbx=lbx, ubx=ubx, lbg=np.concatenate(lbg),
                          ubg=np.concatenate(ubg), groups=groups, pack=pack,
                          unpack=unpack, quadratures=quad, method=method)
