"""Several scenarios in one NLP, sharing one design.

Each scenario is an :class:`mbopt.ocp.problem.OptimalControlProblem` with its own
dynamics, mesh, initial state, constraints and parameters; all declare the same
design variables ``d``, which become one set of NLP variables. With running costs
``J_i`` and weights ``w_i`` the objective is::

    sum:    J_d(d) + sum_i w_i J_i
    worst:  J_d(d) + s,   w_i J_i <= s for every i   (an epigraph variable s)

so the worst case stays a smooth NLP. Every scenario is transcribed by the same
method (:class:`mbopt.ocp.shooting.MultipleShooting` or
:class:`mbopt.ocp.collocation.Collocation`); the design's cost enters once.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt._validate import choice, float_array
from mbopt.errors import ConfigError
from mbopt.ocp.design import DesignVariables
from mbopt.ocp.ipopt import Ipopt, Transcription, build_nlpsol, solve_checked, trajectory_guess
from mbopt.ocp.nlp import TranscribedNLP
from mbopt.ocp.problem import OptimalControlProblem
from mbopt.ocp.result import OcpResult

__all__ = ["Aggregate", "MultiScenarioProblem", "MultiScenarioResult",
           "MultiScenarioSolver", "aggregate", "solve_multi"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MultiScenarioProblem:
    """Scenarios sharing one design, with a weighted-sum or worst-case objective.

    Parameters
    ----------
    scenarios : sequence of OptimalControlProblem
        At least one; all declare design variables with the same names and bounds
        (the first one's guess and cost are used, the cost counted once).
    weights : array_like, optional
        One positive weight per scenario (default 1 each).
    objective : {"sum", "worst"}
        Weighted sum of the running costs, or their weighted maximum (epigraph).
    name : str
        Label used in solver messages.

    Examples
    --------
    >>> import casadi as ca
    >>> from mbopt.ocp import DesignVariables, OptimalControlProblem
    >>> x, u, t, p = (ca.SX.sym(n) for n in "xutp")
    >>> d = DesignVariables(["p"], lower=0, upper=2)
    >>> def ocp(x0):
    ...     return OptimalControlProblem(
    ...         dynamics=ca.Function("f", [x, u, t, p], [-p * x + u]),
    ...         running_cost=ca.Function("l", [x, u, t], [x**2 + u**2]),
    ...         mesh=[0, 0.5, 1], x0=[x0], design=d)
    >>> MultiScenarioProblem([ocp(1.0), ocp(-1.0)], objective="worst").size
    2
    """

    scenarios: Sequence[OptimalControlProblem]
    weights: Any = None
    objective: Literal["sum", "worst"] = "sum"
    name: str = "multi"
    design: DesignVariables = field(init=False)

    def __post_init__(self) -> None:
        sc = tuple(self.scenarios)
        if not sc or not all(isinstance(s, OptimalControlProblem) for s in sc):
            raise ConfigError("scenarios must be one or more OptimalControlProblem")
        object.__setattr__(self, "scenarios", sc)
        choice("objective", self.objective, ("sum", "worst"))
        d0 = sc[0].design
        if d0 is None:
            raise ConfigError("the scenarios must declare their shared design variables")
        for i, s in enumerate(sc[1:], start=1):
            d = s.design
            if d is None or d.names != d0.names or not np.array_equal(d.lower, d0.lower) \
                    or not np.array_equal(d.upper, d0.upper):
                raise ConfigError(f"scenario {i} ({s.name}) must declare the design of "
                                  f"scenario 0: names {list(d0.names)}, bounds "
                                  f"{d0.lower.tolist()}..{d0.upper.tolist()}")
        object.__setattr__(self, "design", d0)
        w = np.ones(len(sc)) if self.weights is None else \
            float_array("weights", self.weights).ravel()
        if w.shape != (len(sc),) or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise ConfigError(f"weights must be {len(sc)} positive numbers, got "
                              f"{np.asarray(self.weights).tolist()}")
        object.__setattr__(self, "weights", w)

    @property
    def size(self) -> int:
        """Number of scenarios."""
        return len(self.scenarios)


@dataclass(frozen=True)
class MultiScenarioResult:
    """The shared design and every scenario's trajectory.

    Parameters
    ----------
    design : dict
        Optimal design variables by name, projected onto their bounds.
    cost : float
        Optimal objective (design cost plus the weighted sum or the weighted worst
        running cost).
    design_cost : float
        The design cost's part of ``cost``.
    scenario_costs : ndarray
        Running cost of each scenario (unweighted).
    scenarios : list of OcpResult
        Each scenario's trajectory; its ``cost`` is its running cost.
    status : str
        Solver's return status.
    iterations : int
        Solver iterations.
    wall_s : float
        Solve time.
    violations : dict
        Largest violation per constraint group (prefixed by the scenario).
    """

    design: dict[str, float]
    cost: float
    design_cost: float
    scenario_costs: NDArray[np.float64]
    scenarios: list[OcpResult]
    status: str
    iterations: int
    wall_s: float
    violations: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary.

        Returns
        -------
        dict
            Design, costs, status, iterations, time, violations and each scenario's
            summary.
        """
        return {"design": dict(self.design), "cost": self.cost,
                "design_cost": self.design_cost,
                "scenario_costs": self.scenario_costs.tolist(), "status": self.status,
                "iterations": self.iterations, "wall_s": self.wall_s,
                "violations": self.violations,
                "scenarios": [r.to_dict() for r in self.scenarios]}


@dataclass(frozen=True)
class Aggregate:
    """The scenario costs combined into one smooth objective.

    Parameters
    ----------
    objective : casadi.MX
        ``sum_i w_i J_i`` or the epigraph variable ``s``.
    variables : casadi.MX
        Extra NLP variables (``s`` for the worst case, else empty).
    lbx, ubx : ndarray
        Their bounds.
    constraints : casadi.MX
        ``w_i J_i - s`` (worst case, ``<= 0``), else empty.
    lbg, ubg : ndarray
        Their bounds.
    """

    objective: ca.MX
    variables: ca.MX
    lbx: NDArray[np.float64]
    ubx: NDArray[np.float64]
    constraints: ca.MX
    lbg: NDArray[np.float64]
    ubg: NDArray[np.float64]


def aggregate(costs: Sequence[ca.MX], weights: Any, objective: str) -> Aggregate:
    """Weighted sum or weighted worst case (epigraph) of scenario costs.

    Parameters
    ----------
    costs : sequence of casadi.MX
        Scalar cost of each scenario.
    weights : array_like
        One weight per scenario.
    objective : {"sum", "worst"}
        ``sum_i w_i J_i``, or ``s`` with ``w_i J_i <= s`` for every ``i``.

    Returns
    -------
    Aggregate
        Objective term, extra variables and constraints with their bounds.

    Examples
    --------
    >>> import casadi as ca
    >>> a, b = ca.MX.sym("a"), ca.MX.sym("b")
    >>> aggregate([a, b], [1.0, 2.0], "worst").constraints.shape
    (2, 1)
    """
    choice("objective", objective, ("sum", "worst"))
    w = float_array("weights", weights).ravel()
    if w.shape != (len(costs),) or len(costs) == 0:
        raise ConfigError(f"need one weight per scenario ({len(costs)}), got {w.tolist()}")
    weighted = [float(wi) * J for wi, J in zip(w, costs, strict=True)]
    n = len(costs)
    if objective == "sum":
        return Aggregate(objective=sum(weighted[1:], weighted[0]), variables=ca.MX(0, 1),
                         lbx=np.zeros(0), ubx=np.zeros(0), constraints=ca.MX(0, 1),
                         lbg=np.zeros(0), ubg=np.zeros(0))
    epi = ca.MX.sym("s")
    return Aggregate(objective=epi, variables=epi, lbx=np.array([-np.inf]),
                     ubx=np.array([np.inf]), constraints=ca.vertcat(*weighted) - epi,
                     lbg=np.full(n, -np.inf), ubg=np.zeros(n))


class MultiScenarioSolver:
    """Every scenario transcribed, stacked into one NLP and its Ipopt solver built once.

    Parameters
    ----------
    problem : MultiScenarioProblem
        The scenarios.
    method : MultipleShooting or Collocation
        The transcription of every scenario.
    solver : Ipopt, optional
        Options.

    Attributes
    ----------
    build_s : float
        Time spent transcribing and constructing the ``nlpsol``.
    """

    def __init__(self, problem: MultiScenarioProblem, method: Transcription,
                 solver: Ipopt | None = None) -> None:
        self.problem = problem
        self.method = method
        self.options = solver or Ipopt()
        t0 = time.perf_counter()
        nd = problem.design.size
        self.parts: list[TranscribedNLP] = []
        ys, ws, costs, gs = [], [], [], []
        lbx, ubx, lbg, ubg = [], [], [], []
        self.groups: dict[str, slice] = {}
        D = ca.MX.sym("D", nd)
        k = 0
        for i, sc in enumerate(problem.scenarios):
            tr = method.transcribe(sc)
            self.parts.append(tr)
            nz = tr.nlp["x"].shape[0] - nd
            Y = ca.MX.sym(f"Y{i}", nz)
            W = ca.MX.sym(f"W{i}", tr.n_parameters)
            # the scenario's own NLP as a function of its variables, called on new
            # ones whose design part is the shared D; its design cost is left out
            ins = [tr.nlp["x"]] + ([tr.nlp["p"]] if tr.n_parameters else [])
            cost, _, jd_i = tr.quadratures(*ins)
            fun = ca.Function(f"scenario_{i}", ins, [cost - jd_i, tr.nlp["g"]])
            J, g = fun(*([ca.vertcat(Y, D)] + ([W] if tr.n_parameters else [])))
            ys.append(Y)
            ws.append(W)
            costs.append(J)
            gs.append(g)
            lbx.append(tr.lbx[:nz])
            ubx.append(tr.ubx[:nz])
            lbg.append(tr.lbg)
            ubg.append(tr.ubg)
            for gname, s in tr.groups.items():
                self.groups[f"scenario {i} ({sc.name}): {gname}"] = \
                    slice(k + s.start, k + s.stop)
            k += tr.lbg.size
        Wall = ca.vertcat(*ws)
        jd = problem.design.cost_expr(D, ws[0])
        d = problem.design
        agg = aggregate(costs, problem.weights, problem.objective)
        z = ca.vertcat(*ys, D, agg.variables)
        f = jd + agg.objective
        if agg.constraints.shape[0]:
            gs.append(agg.constraints)
            lbg.append(agg.lbg)
            ubg.append(agg.ubg)
            self.groups["worst-case epigraph"] = slice(k, k + problem.size)
        extra_lo, extra_hi = agg.lbx, agg.ubx
        self.lbx = np.concatenate([*lbx, d.lower, extra_lo])
        self.ubx = np.concatenate([*ubx, d.upper, extra_hi])
        self.lbg = np.concatenate(lbg)
        self.ubg = np.concatenate(ubg)
        nlp: dict[str, Any] = {"x": z, "f": f, "g": ca.vertcat(*gs)}
        self.n_parameters = Wall.shape[0]
        if self.n_parameters:
            nlp["p"] = Wall
        self.evaluate = ca.Function("multi_costs", [z] + ([Wall] if self.n_parameters
                                                          else []),
                                    [f, jd, ca.vertcat(*costs)])
        self.nlpsol = build_nlpsol(problem.name, method.name, nlp, self.options)
        self.build_s = time.perf_counter() - t0

    def _violations(self, g: NDArray[np.float64]) -> dict[str, float]:
        v = np.maximum(np.maximum(self.lbg - g, g - self.ubg), 0.0)
        return {k: float(v[s].max(initial=0.0)) for k, s in self.groups.items()}

    def solve(self, guess: Sequence[Any] | None = None, *,
              design_guess: Any = None, parameter_values: Sequence[Any] | None = None
              ) -> MultiScenarioResult:
        """Solve the scenarios together.

        Parameters
        ----------
        guess : sequence, optional
            Per scenario: ``None``, ``(X nodes, U)`` or an earlier :class:`OcpResult`
            (default: ``x0`` everywhere and zero controls).
        design_guess : array_like or dict, optional
            Initial design (default: the design's guess).
        parameter_values : sequence, optional
            Per scenario: ``None`` (its defaults), a dict by name or all values in
            order.

        Returns
        -------
        MultiScenarioResult
            The shared design and the trajectories.

        Raises
        ------
        SolverError
            If Ipopt does not converge; the message names the status and the
            constraint group with the largest violation.
        """
        pb, d = self.problem, self.problem.design
        n = pb.size
        guesses = list(guess) if guess is not None else [None] * n
        pvals = list(parameter_values) if parameter_values is not None else [None] * n
        if len(guesses) != n or len(pvals) != n:
            raise ConfigError(f"guess and parameter_values need one entry per scenario "
                              f"({n})")
        dg = np.clip(d.guess if design_guess is None else
                     (np.array([design_guess[k] for k in d.names], dtype=float)
                      if isinstance(design_guess, dict) else
                      float_array("design_guess", design_guess).ravel()),
                     d.lower, d.upper)
        z0, ws = [], []
        for sc, tr, gi, pv in zip(pb.scenarios, self.parts, guesses, pvals, strict=True):
            Xg, Ug, _ = trajectory_guess(sc, gi)
            z0.append(tr.pack(Xg, Ug, dg)[:-d.size])
            if sc.parameters is not None:
                ws.append(sc.parameters.resolve(pv))
            elif pv is not None:
                raise ConfigError(f"parameter values given for scenario {sc.name!r}, "
                                  "which has no parameters")
        zv = np.concatenate([*z0, dg])
        if pb.objective == "worst":
            zv = np.r_[zv, 0.0]
        w = np.concatenate(ws) if ws else np.zeros(0)
        sol, st, status, wall, viol = solve_checked(
            self.nlpsol, name=pb.name, method=self.method.name, x0=zv, lbx=self.lbx,
            ubx=self.ubx, lbg=self.lbg, ubg=self.ubg,
            p=w if self.n_parameters else np.zeros(0), violations=self._violations,
            tol=self.options.tol)
        zs = np.asarray(sol["x"]).ravel()
        nz_all = sum(tr.nlp["x"].shape[0] - d.size for tr in self.parts)
        dv = np.clip(zs[nz_all:nz_all + d.size], d.lower, d.upper)
        zs[nz_all:nz_all + d.size] = dv
        cost, jd, Js = self.evaluate(zs, *([w] if self.n_parameters else []))
        Js = np.asarray(Js).ravel()
        results, k, kw = [], 0, 0
        design = d.as_dict(dv)
        for i, (sc, tr) in enumerate(zip(pb.scenarios, self.parts, strict=True)):
            nz = tr.nlp["x"].shape[0] - d.size
            X, U = tr.unpack(zs[k:k + nz])
            k += nz
            wi = w[kw:kw + sc.n_parameters]
            kw += sc.n_parameters
            _, ints, _ = tr.quadratures(np.r_[zs[k - nz:k], dv], *([wi] if wi.size else []))
            prefix = f"scenario {i} ({sc.name}): "
            results.append(OcpResult(
                t=sc.mesh.copy(), x=X, u=np.clip(U, sc.u_lower, sc.u_upper),
                cost=float(Js[i]), integrals=np.asarray(ints).ravel(), status=status,
                iterations=int(st.get("iter_count", -1)), wall_s=wall,
                method=self.method.name,
                violations={g_[len(prefix):]: x for g_, x in viol.items()
                            if g_.startswith(prefix)},
                design=dict(design),
                parameters=sc.parameters.as_dict(wi) if sc.parameters is not None else {}))
        return MultiScenarioResult(design=design, cost=float(cost), design_cost=float(jd),
                                   scenario_costs=Js, scenarios=results, status=status,
                                   iterations=int(st.get("iter_count", -1)), wall_s=wall,
                                   violations=viol)


def solve_multi(problem: MultiScenarioProblem, method: Transcription, *,
                solver: Ipopt | None = None,
                parameter_values: Sequence[Any] | None = None) -> MultiScenarioResult:
    """Transcribe every scenario with ``method`` and solve them together with Ipopt.

    Parameters
    ----------
    problem : MultiScenarioProblem
        The scenarios and the objective.
    method : MultipleShooting or Collocation
        The transcription.
    solver : Ipopt, optional
        Options.
    parameter_values : sequence, optional
        Per scenario: ``None``, a dict by name or all values in order.

    Returns
    -------
    MultiScenarioResult
        The shared design and the trajectories.

    Raises
    ------
    SolverError
        If Ipopt does not converge.
    """
    return MultiScenarioSolver(problem, method, solver).solve(
        parameter_values=parameter_values)
