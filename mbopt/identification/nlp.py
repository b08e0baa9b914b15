"""The Ipopt NLP of the identification problem, by single or multiple shooting.

:meth:`mbopt.identification.problem.SensorProblem.nlp_solver` builds it here once per
transcription and caches it; every solve goes through
:func:`mbopt.ocp.ipopt.run_nlpsol` (:mod:`mbopt.identification.solvers`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import casadi as ca

from mbopt.errors import ConfigError
from mbopt.ocp.ipopt import Ipopt, make_nlpsol

if TYPE_CHECKING:
    from mbopt.identification.problem import SensorProblem

__all__ = ["INITIAL_STATE_RIDGE", "build_nlp_solver"]

#: Weight of ``1/2 ||x0||^2`` added to Ipopt's objective when the initial state is
#: estimated.
INITIAL_STATE_RIDGE = 1e-10


def build_nlp_solver(problem: SensorProblem, transcription: str) -> tuple[Any, int]:
    """Build the Ipopt solver of one transcription of ``problem`` (not cached here).

    The variables are ``u`` (``log(theta)`` for unknowns with a positive lower bound,
    ``theta`` otherwise), then, for multiple shooting, the node states; the parameter
    is ``(y, scale)``.

    Parameters
    ----------
    problem : SensorProblem
        The problem (its symbolic residual and defects).
    transcription : {"multiple_shooting", "single_shooting"}
        How the dynamics enter the NLP.

    Returns
    -------
    solver, n_states : (casadi.Function, int)
        The ``nlpsol`` and the number of state unknowns after ``u``.

    Raises
    ------
    ConfigError
        For an unknown transcription.
    """
    u = ca.MX.sym("u", len(problem.names))
    th = ca.vertcat(*[ca.exp(u[i]) if m else u[i] for i, m in enumerate(problem.log_mask)])
    # bound_relax_factor = 0: Ipopt by default relaxes every bound by 1e-8 relative
    # (absolute below 1) and, since 3.14, returns the point without moving it back,
    # so an estimate on a bound could lie outside it (2.00999952e-6 for an upper
    # bound 2e-6).  The relaxation guards against bounds with an empty interior;
    # here every bound has lo < hi (Experiment checks it), the states are free, and
    # an unknown fixed by a profile (lo = hi) is removed from the problem by
    # Ipopt's default fixed_variable_treatment = make_parameter.  The iterates then
    # stay strictly inside the true bounds (fraction-to-the-boundary rule).
    opts = {**Ipopt(max_iter=problem.experiment.max_iter, tol=1e-12).options(),
            "ipopt.acceptable_tol": 1e-8, "ipopt.bound_relax_factor": 0.0}
    # an estimated initial state may have directions the sensors do not see (the
    # residual does not change along them): a vanishing ridge term picks the
    # smallest such state and keeps Ipopt's Hessian regular, without moving the
    # parameters (it acts on exactly flat directions; elsewhere its weight, 1e-10 of
    # the unit-scaled residual's, is far below the solver's tolerance)
    ridge = 0.5 * INITIAL_STATE_RIDGE * ca.sumsqr(th[problem.n_params:]) \
        if problem.state_names else 0.0
    if transcription == "single_shooting":
        r = problem.residual(th, problem._y, problem._sc)
        nlp = {"x": u, "f": 0.5 * ca.sumsqr(r) + ridge,
               "p": ca.vertcat(problem._y, problem._sc)}
        solver = make_nlpsol("identify_ss", nlp, opts)
        out = (solver, 0)
    elif transcription == "multiple_shooting":
        nx = problem.model.nx  # type: ignore[union-attr]
        N = len(problem.base.steps)
        S = ca.MX.sym("S", nx, N)
        Xm = ca.horzcat(problem._x0, S)
        # theta -> exp(u) through functions of (theta, S): the defects, and the
        # residual (which depends on theta too when times are shifted off nodes)
        defects = ca.Function("defects", [problem._theta, S], [problem._defects(Xm)])
        residual = ca.Function("ms_residual", [problem._theta, S, problem._y, problem._sc],
                               [problem._residual_of(Xm)])
        r = residual(th, S, problem._y, problem._sc)
        nlp = {"x": ca.vertcat(u, ca.vec(S)), "f": 0.5 * ca.sumsqr(r) + ridge,
               "g": defects(th, S), "p": ca.vertcat(problem._y, problem._sc)}
        solver = make_nlpsol("identify_ms", nlp, opts)
        out = (solver, nx * N)
    else:
        raise ConfigError(f"transcription must be 'multiple_shooting' or "
                          f"'single_shooting', got {transcription!r}")
    return out
