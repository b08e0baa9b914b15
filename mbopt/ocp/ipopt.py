"""The Ipopt backend: solve a transcribed OCP and report failures, never return them.

:class:`OcpSolver` transcribes a problem and builds the ``casadi.nlpsol`` once; its
:meth:`OcpSolver.solve` can then be called again with other parameter values or
another initial guess (sweeps, warm-started re-solves) without rebuilding anything.
:func:`solve_ocp` is the one-shot form.
"""

from __future__ import annotations

import logging
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, Protocol

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import choice, count, positive
from mbopt.errors import ConfigError, SolverError
from mbopt.ocp._watch import (
    Iteration,
    IterationTap,
    ambient_hook,
    raise_if_interrupted,
    sigint_seen,
    watching,
)
from mbopt.ocp.bounds import check_bounds
from mbopt.ocp.nlp import TranscribedNLP
from mbopt.ocp.problem import OptimalControlProblem
from mbopt.ocp.result import OcpResult

__all__ = ["IPOPT_SUCCESS", "IPOPT_SUCCESS_WARM", "Ipopt", "OcpSolver", "Transcription",
           "make_nlpsol", "run_nlpsol", "solve_ocp"]

log = logging.getLogger(__name__)

#: Ipopt return statuses that count as a solution, in every module that calls Ipopt:
#: ``"Solve_Succeeded"``: the scaled KKT error (primal and dual infeasibility,
#: complementarity) is below ``tol``; ``"Solved_To_Acceptable_Level"``: it stayed below
#: the looser ``acceptable_tol`` for ``acceptable_iter`` consecutive iterations, which
#: is still a KKT point to that tolerance (callers also check that the solution is
#: finite).
IPOPT_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

#: :data:`IPOPT_SUCCESS` and ``"Search_Direction_Becomes_Too_Small"``, for warm-started
#: re-solves (the moving-horizon estimator): a warm start already optimal to round-off
#: ends with a step below machine precision relative to the iterate, which is the
#: optimum. From a cold start the same status can mean stagnation away from a KKT
#: point, so it is not in :data:`IPOPT_SUCCESS`.
IPOPT_SUCCESS_WARM = (*IPOPT_SUCCESS, "Search_Direction_Becomes_Too_Small")


class Transcription(Protocol):
    """What :func:`solve_ocp` needs from a transcription."""

    @property
    def name(self) -> str:
        """Transcription name."""

    def transcribe(self, problem: OptimalControlProblem) -> TranscribedNLP:
        """Build the NLP.

        Parameters
        ----------
        problem : OptimalControlProblem
            The OCP.

        Returns
        -------
        TranscribedNLP
            Variables, constraints and bounds.
        """


@dataclass(frozen=True)
class Ipopt:
    """Ipopt options.

    Parameters
    ----------
    max_iter : int
        Iteration limit.
    tol : float
        Convergence tolerance.
    hessian : {"exact", "limited-memory"}
        Exact second derivatives (CasADi) or L-BFGS.
    print_level : int
        Ipopt's verbosity (0-12).
    objective_scale : float
        Ipopt's ``obj_scaling_factor``: set it to about ``1 / |cost|`` when the cost is
        far from unit size, so that ``tol`` means what it says.
    mu_strategy : {"monotone", "adaptive"}
        Ipopt's barrier update: Fiacco-McCormick decrease (default) or the adaptive
        rule, which takes fewer iterations from a near-optimal warm start.
    """

    max_iter: int = 500
    tol: float = 1e-8
    hessian: Literal["exact", "limited-memory"] = "exact"
    print_level: int = 0
    objective_scale: float = 1.0
    mu_strategy: Literal["monotone", "adaptive"] = "monotone"

    def __post_init__(self) -> None:
        count("max_iter", self.max_iter, minimum=1)
        positive("tol", self.tol)
        choice("hessian", self.hessian, ("exact", "limited-memory"))
        count("print_level", self.print_level, minimum=0, maximum=12)
        positive("objective_scale", self.objective_scale)
        choice("mu_strategy", self.mu_strategy, ("monotone", "adaptive"))

    def options(self) -> dict[str, Any]:
        """Options for ``casadi.nlpsol``.

        Returns
        -------
        dict
            Plugin options.
        """
        return {"ipopt.print_level": self.print_level, "print_time": False,
                "ipopt.sb": "yes", "ipopt.max_iter": self.max_iter, "ipopt.tol": self.tol,
                "ipopt.hessian_approximation": self.hessian,
                "ipopt.obj_scaling_factor": self.objective_scale,
                "ipopt.mu_strategy": self.mu_strategy}


#: An initial guess: node states and controls, optionally a design; or a result.
Guess = (tuple[NDArray[np.float64], NDArray[np.float64]]
         | tuple[NDArray[np.float64], NDArray[np.float64], ArrayLike] | OcpResult)


def run_nlpsol(nlpsol: ca.Function, *, x0: Any, lbx: Any, ubx: Any, lbg: Any = None,
               ubg: Any = None, p: ArrayLike = (), lam_x0: Any = None, lam_g0: Any = None,
               progress: Callable[[Iteration], None] | None = None
               ) -> tuple[dict[str, Any], dict[str, Any], str, float]:
    """Call a built ``casadi.nlpsol`` once and time it; a Ctrl-C raises.

    Every Ipopt solve of the package goes through here (the solver is built once by
    its caller, with :func:`make_nlpsol`, and may be called many times), so the return
    status is read one way and compared with :data:`IPOPT_SUCCESS`, and a Ctrl-C
    during the solve (which CasADi reports as a status or a ``RuntimeError``) is raised
    as :class:`KeyboardInterrupt` again.

    Parameters
    ----------
    nlpsol : casadi.Function
        The solver.
    x0, lbx, ubx : array_like
        Initial guess and bounds of the variables.
    lbg, ubg : array_like, optional
        Bounds of the constraints (omitted when ``None``: an NLP without constraints,
        or the defaults).
    p : array_like
        Parameter values (passed only when there are any).
    lam_x0, lam_g0 : array_like, optional
        Multipliers of the bounds and constraints to start from (a warm start).
    progress : callable, optional
        Called with an :class:`~mbopt.ocp._watch.Iteration` (iteration, objective,
        constraint violation, elapsed time) after each Ipopt iteration; only solvers
        built by :func:`make_nlpsol` report iterations. Default: the hook of
        :func:`mbopt.ocp._watch.reporting` (the CLI's progress display), if any.

    Returns
    -------
    sol, stats, status, wall
        The solution, Ipopt's statistics, its return status and the wall time.

    Raises
    ------
    KeyboardInterrupt
        On Ctrl-C during the solve.
    """
    args: dict[str, Any] = {"x0": x0, "lbx": lbx, "ubx": ubx}
    for key, val in (("lbg", lbg), ("ubg", ubg), ("lam_x0", lam_x0), ("lam_g0", lam_g0)):
        if val is not None:
            args[key] = val
    if np.size(p):
        args["p"] = p
    t0 = time.perf_counter()
    hook = progress if progress is not None else ambient_hook()
    with sigint_seen() as seen, watching(hook, lbg, ubg):
        try:
            sol = nlpsol(**args)
        except RuntimeError as exc:
            # a Ctrl-C can also come back as a RuntimeError naming KeyboardInterrupt
            # (CasADi's Function::call), not as a solver status
            if seen or "KeyboardInterrupt" in str(exc):
                raise KeyboardInterrupt("interrupted during an Ipopt solve") from exc
            raise
    wall = time.perf_counter() - t0
    st = nlpsol.stats()
    status = str(st.get("return_status", "unknown"))
    raise_if_interrupted(status, seen)
    return sol, st, status, wall


def make_nlpsol(name: str, nlp: dict[str, Any], options: dict[str, Any]) -> Any:
    """Construct an Ipopt ``casadi.nlpsol`` that can report its iterations.

    Parameters
    ----------
    name : str
        The solver's name (made a valid identifier).
    nlp : dict
        ``x``, ``f``, optionally ``g`` and ``p``.
    options : dict
        Plugin options (e.g. :meth:`Ipopt.options`).

    Returns
    -------
    casadi.Function
        The solver; pass it to :func:`run_nlpsol`.
    """
    label = re.sub(r"[^A-Za-z0-9]+", "_", name).strip("_")
    label = label if label[:1].isalpha() else f"nlp_{label}"
    sizes = [int(ca.MX(nlp[k]).numel()) if k in nlp else 0 for k in ("x", "g", "p")]
    tap = IterationTap(*sizes)
    solver: Any = ca.nlpsol(label, "ipopt", nlp, {**options, "iteration_callback": tap})
    solver.iteration_tap = tap  # CasADi keeps no Python reference to the callback
    return solver


def build_nlpsol(name: str, method: str, nlp: dict[str, Any], options: Ipopt) -> Any:
    """Construct the Ipopt ``casadi.nlpsol`` of a problem, named after it.

    Parameters
    ----------
    name : str
        The problem's name.
    method : str
        The transcription's name.
    nlp : dict
        ``x``, ``f``, ``g`` and optionally ``p``.
    options : Ipopt
        Solver options.

    Returns
    -------
    casadi.Function
        The solver.
    """
    label = re.sub(r"[^A-Za-z0-9]+", "_", f"{name}_{method}").strip("_")
    return make_nlpsol(label if label[:1].isalpha() else f"ocp_{label}", nlp,
                       options.options())


def trajectory_guess(problem: OptimalControlProblem, guess: Any
                     ) -> tuple[Any, Any, ArrayLike | None]:
    """The node states, controls and design of an initial guess.

    Parameters
    ----------
    problem : OptimalControlProblem
        The OCP.
    guess : tuple or OcpResult or None
        ``(X, U)`` or ``(X, U, design)``, an earlier result, or None (``x0``
        everywhere, zero controls, no design).

    Returns
    -------
    X, U, design
        Node states ``(N + 1, nx)``, controls ``(N, nu)`` and the design guess
        (None: the design's own).
    """
    if guess is None:
        return (np.tile(problem.x0, (problem.intervals + 1, 1)),
                np.zeros((problem.intervals, problem.nu)), None)
    if isinstance(guess, OcpResult):
        return guess.x, guess.u, (list(guess.design.values()) if guess.design else None)
    return guess[0], guess[1], (guess[2] if len(guess) > 2 else None)


def solve_checked(nlpsol: ca.Function, *, name: str, method: str, x0: Any, lbx: Any,
                  ubx: Any, lbg: Any, ubg: Any, p: NDArray[np.float64],
                  violations: Callable[[NDArray[np.float64]], dict[str, float]],
                  tol: float = 1e-8, groups: dict[str, slice] | None = None
                  ) -> tuple[dict[str, Any], dict[str, Any], str, float, dict[str, float]]:
    """Call a built solver (:func:`run_nlpsol`), log it, and raise unless it converged
    and meets its inequality bounds relative to their size
    (:func:`mbopt.ocp.bounds.check_bounds`).

    Parameters
    ----------
    nlpsol : casadi.Function
        The solver.
    name, method : str
        The problem's and the transcription's names, for the log and the message.
    x0, lbx, ubx, lbg, ubg : array_like
        Initial guess and bounds.
    p : ndarray
        Parameter values (passed only when there are any).
    violations : callable
        Constraint values -> largest violation per constraint group.
    tol : float
        Ipopt's ``tol`` (sets the relative tolerance of the bound check).
    groups : dict, optional
        Constraint group name -> slice of ``g`` (names the violated constraint).

    Returns
    -------
    sol, stats, status, wall, violations
        As :func:`run_nlpsol`, with the violations of the solution.

    Raises
    ------
    SolverError
        If Ipopt's status is not in :data:`IPOPT_SUCCESS`; the message names the status
        and the constraint group with the largest violation. With status
        ``constraint_violated`` if an inequality bound is exceeded by more than
        ``100 tol`` of its size plus ``1e-4 tol``
        (:func:`mbopt.ocp.bounds.bound_tolerance`; the constraint, value and bound in
        the message).
    """
    sol, st, status, wall = run_nlpsol(nlpsol, x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg,
                                       p=p)
    viol = violations(np.asarray(sol["g"]).ravel())
    log.info("%s/%s: %s in %d iterations, %.2f s", name, method, status,
             int(st.get("iter_count", -1)), wall)
    if status not in IPOPT_SUCCESS:
        worst = max(viol, key=lambda k: viol[k]) if viol else "none"
        raise SolverError(f"{name} ({method}) failed: {status}; largest violation "
                          f"{viol.get(worst, 0.0):.2e} in {worst} constraints",
                          status=status)
    check_bounds(np.asarray(sol["g"]).ravel(), lbg, ubg, tol=tol, what=f"{name} ({method})",
                 groups=groups)
    return sol, st, status, wall, viol


class OcpSolver:
    """A problem transcribed and its Ipopt solver built once, to be solved many times.

    Parameters
    ----------
    problem : OptimalControlProblem
        The OCP.
    method : MultipleShooting or Collocation
        The transcription.
    solver : Ipopt, optional
        Options.

    Attributes
    ----------
    transcribed : TranscribedNLP
        The NLP.
    build_s : float
        Time spent transcribing and constructing the ``nlpsol`` (paid once).

    Examples
    --------
    ``x' = -w x + u`` from ``x(0) = 1`` with ``w`` a parameter; the second solve re-uses
    the built solver:

    >>> import casadi as ca
    >>> from mbopt.ocp import Collocation, OptimalControlProblem, Parameters
    >>> x, u, t, p = (ca.SX.sym(n) for n in "xutp")
    >>> ocp = OptimalControlProblem(
    ...     dynamics=ca.Function("f", [x, u, t, p], [-p * x + u]),
    ...     running_cost=ca.Function("l", [x, u, t, p], [x**2 + u**2]),
    ...     mesh=np.linspace(0, 1, 11), x0=[1], parameters=Parameters(["w"], [1.0]))
    >>> s = OcpSolver(ocp, Collocation())
    >>> a, b = s.solve(), s.solve(parameter_values={"w": 3.0})
    >>> b.parameters, bool(b.cost < a.cost)
    ({'w': 3.0}, True)
    """

    def __init__(self, problem: OptimalControlProblem, method: Transcription,
                 solver: Ipopt | None = None) -> None:
        self.problem = problem
        self.method = method
        self.options = solver or Ipopt()
        t0 = time.perf_counter()
        self.transcribed = method.transcribe(problem)
        self.nlpsol = build_nlpsol(problem.name, method.name, self.transcribed.nlp,
                                   self.options)
        self.build_s = time.perf_counter() - t0

    def solve(self, guess: Guess | None = None, *, parameter_values: Any = None
              ) -> OcpResult:
        """Solve with the given parameter values and initial guess.

        Parameters
        ----------
        guess : tuple or OcpResult, optional
            Node states ``(N + 1, nx)`` and controls ``(N, nu)``, optionally a design
            vector third, or an earlier result (its trajectory and design: a warm
            start). Default: ``x0`` everywhere, zero controls clipped to the bounds,
            and the design's guess.
        parameter_values : dict or array_like, optional
            Parameter values by name (others keep their default) or all in order.

        Returns
        -------
        OcpResult
            The solution.

        Raises
        ------
        SolverError
            If Ipopt does not converge; the message names the status and the
            constraint group with the largest violation.
        """
        problem, tr, method = self.problem, self.transcribed, self.method
        Xg, Ug, design = trajectory_guess(problem, guess)
        z0 = tr.pack(Xg, Ug) if design is None else tr.pack(Xg, Ug, design)
        if parameter_values is not None and problem.parameters is None:
            raise ConfigError("parameter_values given but the problem has no parameters")
        w = problem.parameters.resolve(parameter_values) if problem.parameters is not None \
            else np.zeros(0)
        sol, st, status, wall, viol = solve_checked(
            self.nlpsol, name=problem.name, method=method.name, x0=z0, lbx=tr.lbx,
            ubx=tr.ubx, lbg=tr.lbg, ubg=tr.ubg, p=w, violations=tr.violations,
            tol=self.options.tol, groups=tr.groups)
        zs = np.asarray(sol["x"]).ravel()
        X, U = tr.unpack(zs)
        # Ipopt relaxes bounds by 1e-8 relative (bound_relax_factor): project the
        # controls and the design back
        U = np.clip(U, problem.u_lower, problem.u_upper)
        design_d: dict[str, float] = {}
        if problem.design is not None:
            dv = np.clip(tr.design_values(zs), problem.design.lower, problem.design.upper)
            zs[zs.size - dv.size:] = dv
            design_d = problem.design.as_dict(dv)
        cost, ints, jd = tr.quadratures(zs, *([w] if w.size else []))
        params = problem.parameters.as_dict(w) if problem.parameters is not None else {}
        ig = tr.groups.get("integral bounds")
        lam = np.zeros(0)
        if ig is not None:  # the rows are divided by their bounds' sizes (nlp.assemble)
            ub = np.asarray(problem.integral_upper, dtype=float)
            lam = np.asarray(sol["lam_g"]).ravel()[ig] / np.where(
                np.isfinite(ub) & (ub != 0.0), np.abs(ub), 1.0)
        return OcpResult(t=problem.mesh.copy(), x=X, u=U, cost=float(cost),
                         integrals=np.asarray(ints).ravel(), status=status,
                         iterations=int(st.get("iter_count", -1)), wall_s=wall,
                         method=method.name, violations=viol, stats=dict(st),
                         design=design_d, design_cost=float(jd), parameters=params,
                         integral_multipliers=lam)


def solve_ocp(problem: OptimalControlProblem, method: Transcription, *,
              guess: Guess | None = None, solver: Ipopt | None = None,
              parameter_values: Any = None) -> OcpResult:
    """Transcribe ``problem`` with ``method`` and solve it with Ipopt.

    Parameters
    ----------
    problem : OptimalControlProblem
        The OCP.
    method : MultipleShooting or Collocation
        The transcription.
    guess : tuple or OcpResult, optional
        Node states ``(N + 1, nx)`` and controls ``(N, nu)``, optionally a design
        vector third, or an earlier result (default: ``x0`` everywhere, zero controls
        clipped to the bounds, and the design's guess).
    solver : Ipopt, optional
        Options.
    parameter_values : dict or array_like, optional
        Parameter values (default: the declared ones). To solve again with other
        values without rebuilding the NLP, use :class:`OcpSolver`.

    Returns
    -------
    OcpResult
        The solution.

    Raises
    ------
    SolverError
        If Ipopt does not converge; the message names the status and the constraint
        group with the largest violation.

    Examples
    --------
    Minimum-energy transfer of a double integrator (analytic cost 12 for unit
    distance in unit time):

    >>> import casadi as ca
    >>> from mbopt.ocp import MultipleShooting, OptimalControlProblem
    >>> x, u, t = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("t")
    >>> f = ca.Function("f", [x, u, t], [ca.vertcat(x[1], u)])
    >>> l = ca.Function("l", [x, u, t], [u**2])
    >>> import numpy as np
    >>> ocp = OptimalControlProblem(dynamics=f, running_cost=l,
    ...                             mesh=np.linspace(0, 1, 41), x0=[0, 0],
    ...                             xf_lower=[1, 0], xf_upper=[1, 0])
    >>> r = solve_ocp(ocp, MultipleShooting())
    >>> r.status, round(r.cost, 2)
    ('Solve_Succeeded', 12.01)
    """
    return OcpSolver(problem, method, solver).solve(
        guess, parameter_values=parameter_values)
