"""The Ipopt backend: solve a transcribed OCP and report failures, never return them."""

from __future__ import annotations

import logging
import re
import time
from dataclasses import dataclass
from typing import Any, Literal, Protocol

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt._validate import choice, count, positive
from mbopt.errors import SolverError
from mbopt.ocp.nlp import TranscribedNLP
from mbopt.ocp.problem import OptimalControlProblem
from mbopt.ocp.result import OcpResult

__all__ = ["Ipopt", "Transcription", "solve_ocp"]

log = logging.getLogger(__name__)

SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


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
    """

    max_iter: int = 500
    tol: float = 1e-8
    hessian: Literal["exact", "limited-memory"] = "exact"
    print_level: int = 0
    objective_scale: float = 1.0

    def __post_init__(self) -> None:
        count("max_iter", self.max_iter, minimum=1)
        positive("tol", self.tol)
        choice("hessian", self.hessian, ("exact", "limited-memory"))
        count("print_level", self.print_level, minimum=0, maximum=12)
        positive("objective_scale", self.objective_scale)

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
                "ipopt.obj_scaling_factor": self.objective_scale}


def solve_ocp(problem: OptimalControlProblem, method: Transcription, *,
              guess: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
              solver: Ipopt | None = None) -> OcpResult:
    """Transcribe ``problem`` with ``method`` and solve it with Ipopt.

    Parameters
    ----------
    problem : OptimalControlProblem
        The OCP.
    method : MultipleShooting or Collocation
        The transcription.
    guess : (ndarray, ndarray), optional
        Node states ``(N + 1, nx)`` and controls ``(N, nu)`` (default: ``x0``
        everywhere and zero controls, clipped to the bounds).
    solver : Ipopt, optional
        Options.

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
    solver = solver or Ipopt()
    tr = method.transcribe(problem)
    label = re.sub(r"[^A-Za-z0-9]+", "_", f"{problem.name}_{method.name}").strip("_")
    nlp = ca.nlpsol(label if label[:1].isalpha() else f"ocp_{label}", "ipopt",
                    tr.nlp, solver.options())  # type: ignore[arg-type]
    if guess is None:
        Xg = np.tile(problem.x0, (problem.intervals + 1, 1))
        Ug = np.zeros((problem.intervals, problem.nu))
    else:
        Xg, Ug = guess
    z0 = tr.pack(Xg, Ug)
    t0 = time.perf_counter()
    sol = nlp(x0=z0, lbx=tr.lbx, ubx=tr.ubx, lbg=tr.lbg, ubg=tr.ubg)
    wall = time.perf_counter() - t0
    st = nlp.stats()
    status = str(st.get("return_status", "unknown"))
    g = np.asarray(sol["g"]).ravel()
    viol = tr.violations(g)
    log.info("%s/%s: %s in %d iterations, %.2f s", problem.name, method.name, status,
             int(st.get("iter_count", -1)), wall)
    if status not in SUCCESS:
        worst = max(viol, key=lambda k: viol[k]) if viol else "none"
        raise SolverError(f"{problem.name} ({method.name}) failed: {status}; largest "
                          f"violation {viol.get(worst, 0.0):.2e} in {worst} constraints",
                          status=status)
    zs = np.asarray(sol["x"]).ravel()
    X, U = tr.unpack(zs)
    # Ipopt relaxes bounds by 1e-8 relative (bound_relax_factor): project the controls back
    U = np.clip(U, problem.u_lower, problem.u_upper)
    cost, ints = tr.quadratures(zs)
    return OcpResult(t=problem.mesh.copy(), x=X, u=U, cost=float(cost),
                     integrals=np.asarray(ints).ravel(), status=status,
                     iterations=int(st.get("iter_count", -1)), wall_s=wall,
                     method=method.name, violations=viol, stats=dict(st))
