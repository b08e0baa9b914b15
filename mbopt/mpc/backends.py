"""QP backends behind one interface: OSQP, and CasADi's ``conic`` plugins.

A backend is set up once with the QP::

    minimise 1/2 v' H v + g' v   subject to   lb <= A v <= ub

(``H`` and ``A`` sparse and constant, ``g`` constant) and then solved for new bounds at
every MPC step (the initial state and the previous input enter only the bounds).
:class:`OsqpBackend` keeps one OSQP workspace, warm-started from the previous solution;
:class:`CasadiConicBackend` builds one ``casadi.conic`` solver (qpOASES, HPIPM, DAQP,
OSQP, ProxQP, whatever the CasADi build has) with the sparsity fixed at set-up.
:func:`make_backend` builds one for a formulation and a solver
(:mod:`mbopt.mpc.formulation`).
"""

from __future__ import annotations

import contextlib
import io
import logging
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Protocol

import casadi as ca
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from mbopt._validate import positive
from mbopt.errors import ConfigError
from mbopt.mpc.formulation import SOLVERS, backend_name, check_qp

__all__ = ["BACKENDS", "CONDENSED_PLUGINS", "DAQP_EXIT", "CasadiConicBackend", "CondensedBackend",
           "OsqpBackend", "QpBackend", "QpOutcome", "StructuredBackend",
           "casadi_output_to_log", "conic_status", "make_backend", "make_conic"]

log = logging.getLogger(__name__)

#: Labels of every formulation and solver combination (:func:`make_backend`,
#: :func:`mbopt.mpc.formulation.backend_name`): ``osqp`` and ``casadi-<plugin>`` solve the
#: sparse QP; ``condensed-<plugin>`` solve the condensed QP (:mod:`mbopt.mpc.condensed`,
#: the states eliminated) with a dense active-set solver.
#: ``riccati`` solves the sparse QP with input bounds only by a Riccati recursion
#: (:mod:`mbopt.mpc.riccati`). HPIPM is not among them: measured through
#: ``casadi.conic`` it was slower than the condensed QP at ``N = 20`` and did not reach
#: ``1e-10`` (``docs/mpc.md``).
BACKENDS: tuple[str, ...] = tuple(backend_name(f, s) for f, names in SOLVERS.items()
                                  for s in names)


@dataclass(frozen=True)
class QpOutcome:
    """One QP solve.

    Parameters
    ----------
    v : ndarray
        Primal solution (meaningful only when ``ok``).
    ok : bool
        Whether the solver reports success.
    status : str
        The solver's own status string.
    iterations : int
        Iterations (``-1`` when the solver does not report them).
    solve_time : float
        Wall-clock seconds of the solve call.
    objective : float
        ``1/2 v' H v + g' v``.
    """

    v: NDArray[np.float64]
    ok: bool
    status: str
    iterations: int
    solve_time: float
    objective: float


class QpBackend(Protocol):
    """What the MPC needs from a QP solver."""

    name: str

    def setup(self, H: sp.csc_matrix, g: NDArray[np.float64], A: sp.csc_matrix,
              lb: NDArray[np.float64], ub: NDArray[np.float64]) -> None:
        """Take the QP (once).

        Parameters
        ----------
        H, g, A, lb, ub
            See the module docstring.
        """

    def solve(self, lb: NDArray[np.float64], ub: NDArray[np.float64]) -> QpOutcome:
        """Solve with new bounds.

        Parameters
        ----------
        lb, ub : ndarray
            Constraint bounds.

        Returns
        -------
        QpOutcome
            The result.
        """


class OsqpBackend:
    """OSQP with one workspace, warm-started between steps.

    Parameters
    ----------
    eps : float
        Absolute and relative tolerance.
    max_iter : int
        Iteration limit.
    polish : bool
        Solution polishing (active-set refinement, exact on success).
    """

    name = "osqp"

    def __init__(self, *, eps: float = 1e-6, max_iter: int = 20000, polish: bool = True):
        self.eps = positive("eps", eps)
        self.max_iter = int(max_iter)
        self.polish = bool(polish)
        self._solver: Any = None
        self._H: Any = None
        self._g: NDArray[np.float64] = np.zeros(0)

    def setup(self, H: sp.csc_matrix, g: NDArray[np.float64], A: sp.csc_matrix,
              lb: NDArray[np.float64], ub: NDArray[np.float64]) -> None:
        """Build the OSQP workspace.

        Parameters
        ----------
        H, g, A, lb, ub
            The QP.
        """
        import osqp

        self._solver = osqp.OSQP()
        self._H, self._g = H, np.asarray(g, dtype=float)
        self._solver.setup(sp.triu(H, format="csc"), self._g, sp.csc_matrix(A), lb, ub,
                           verbose=False, eps_abs=self.eps, eps_rel=self.eps,
                           warm_starting=True, polishing=self.polish,
                           max_iter=self.max_iter)

    def solve(self, lb: NDArray[np.float64], ub: NDArray[np.float64]) -> QpOutcome:
        """Update the bounds and solve.

        Parameters
        ----------
        lb, ub : ndarray
            Constraint bounds.

        Returns
        -------
        QpOutcome
            The result; ``ok`` for ``solved`` (``solved inaccurate`` is a failure).
        """
        if self._solver is None:
            raise ConfigError("OsqpBackend.solve called before setup")
        t0 = time.perf_counter()
        self._solver.update(l=lb, u=ub)
        res = self._solver.solve(raise_error=False)
        dt = time.perf_counter() - t0
        status = str(res.info.status)
        v = np.asarray(res.x, dtype=float)
        ok = status == "solved" and bool(np.all(np.isfinite(v)))
        return QpOutcome(v=v, ok=ok, status=status, iterations=int(res.info.iter),
                         solve_time=dt, objective=float(res.info.obj_val))


class CasadiConicBackend:
    """A ``casadi.conic`` QP solver, built once with the problem's sparsity.

    Parameters
    ----------
    plugin : str
        CasADi conic plugin (``"qpoases"``, ``"daqp"``, ``"osqp"``, ``"proxqp"``).
    options : dict, optional
        Plugin options (merged over quiet defaults).
    """

    def __init__(self, plugin: str, *, options: dict[str, Any] | None = None):
        if not ca.has_conic(plugin):
            raise ConfigError(f"CasADi has no conic plugin {plugin!r} in this build")
        self.plugin = plugin
        self.name = f"casadi-{plugin}"
        quiet: dict[str, dict[str, Any]] = {
            "qpoases": {"printLevel": "none", "sparse": True},
            # the sparse QP's Hessian is only semidefinite (velocities, exosystem and
            # slacks are not weighted): DAQP needs its proximal-point iterations
            "daqp": {"daqp": {"eps_prox": 1e-6, "iter_limit": 10000}},
            "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9,
                              "max_iter": 20000}},
            "proxqp": {"proxqp": {"eps_abs": 1e-9}},
        }
        self.options = {"error_on_fail": False, **quiet.get(plugin, {}), **(options or {})}
        self._solver: Any = None
        self._args: dict[str, Any] = {}
        self._H: Any = None
        self._g: NDArray[np.float64] = np.zeros(0)

    def setup(self, H: sp.csc_matrix, g: NDArray[np.float64], A: sp.csc_matrix,
              lb: NDArray[np.float64], ub: NDArray[np.float64]) -> None:
        """Build the conic solver for the problem's sparsity.

        Parameters
        ----------
        H, g, A, lb, ub
            The QP.
        """
        Hc, Acs = sp.csc_matrix(H), sp.csc_matrix(A)
        Hd = _dm(Hc)
        Ad = _dm(Acs)
        self._solver = make_conic("mpc_qp", self.plugin,
                                  {"h": Hd.sparsity(), "a": Ad.sparsity()}, self.options)
        self._H, self._g = Hc, np.asarray(g, dtype=float)
        self._args = {"h": Hd, "a": Ad, "g": ca.DM(self._g)}

    def solve(self, lb: NDArray[np.float64], ub: NDArray[np.float64]) -> QpOutcome:
        """Solve with new bounds.

        Parameters
        ----------
        lb, ub : ndarray
            Constraint bounds.

        Returns
        -------
        QpOutcome
            The result; ``ok`` when CasADi's stats report success.
        """
        if self._solver is None:
            raise ConfigError("CasadiConicBackend.solve called before setup")
        t0 = time.perf_counter()
        try:
            res = self._solver(lba=ca.DM(lb), uba=ca.DM(ub), **self._args)
            stats = self._solver.stats()
            v = np.asarray(res["x"], dtype=float).ravel()
            ok = bool(stats.get("success", False)) and bool(np.all(np.isfinite(v)))
            status = conic_status(self.plugin, stats)
            it = int(stats.get("iter_count", stats.get("n_iter", -1)) or -1)
        except RuntimeError as exc:  # a plugin may raise instead of reporting
            v = np.full(self._H.shape[0], np.nan)
            ok, status, it = False, f"error: {str(exc).splitlines()[0][:120]}", -1
        dt = time.perf_counter() - t0
        obj = float(0.5 * v @ (self._H @ v) + self._g @ v) if ok else float("nan")
        return QpOutcome(v=v, ok=ok, status=status, iterations=it, solve_time=dt,
                         objective=obj)


def make_conic(name: str, plugin: str, sparsity: dict[str, Any],
               options: dict[str, Any]) -> ca.Function:
    """``casadi.conic`` with what the plugin prints while it is built sent to the log.

    qpOASES prints its licence banner on construction through CasADi's output stream,
    which is Python's ``sys.stdout``, whatever ``printLevel`` says; on a command's
    ``--json`` output that would break the JSON. The text is logged at debug level.

    Parameters
    ----------
    name, plugin : str
        Function name and conic plugin.
    sparsity : dict
        ``{"h": ..., "a": ...}`` sparsity patterns.
    options : dict
        Plugin options.

    Returns
    -------
    casadi.Function
        The QP solver.
    """
    with casadi_output_to_log(plugin):
        return ca.conic(name, plugin, sparsity, options)


@contextlib.contextmanager
def casadi_output_to_log(label: str) -> Iterator[None]:
    """Log at debug level what CasADi prints on Python's ``sys.stdout`` in the block.

    Use it around whatever builds a solver's memory: the conic's construction and
    ``Function.buffer()``, which each create a qpOASES object and its banner.

    Parameters
    ----------
    label : str
        Prefix of the log lines.

    Yields
    ------
    None
    """
    buf = io.StringIO()
    try:
        with contextlib.redirect_stdout(buf):
            yield
    finally:
        for line in buf.getvalue().splitlines():
            if line.strip():
                log.debug("%s: %s", label, line)


def _dm(M: sp.csc_matrix) -> ca.DM:
    M = sp.csc_matrix(M)
    M.sort_indices()
    spy = ca.Sparsity(M.shape[0], M.shape[1], M.indptr.tolist(), M.indices.tolist())
    return ca.DM(spy, M.data.tolist())


#: CasADi conic plugins usable on the condensed QP, with their quiet defaults.
CONDENSED_PLUGINS: dict[str, dict[str, Any]] = {
    # eps_prox = 0: plain active set on a positive definite Hessian (no output slacks);
    # with slacks the Hessian is only semidefinite and DAQP needs its proximal-point
    # iterations (set in CondensedQp).
    # primal_tol/eta_prox: DAQP's defaults (1e-6) leave errors of that size in the
    # slacks; tightened to the 1e-9 of the other backends
    "daqp": {"daqp": {"eps_prox": 0.0, "iter_limit": 10000, "primal_tol": 1e-10,
                      "eta_prox": 1e-10}},
    "qpoases": {"printLevel": "none", "sparse": False},
    # warm-started primal-dual active set (mbopt.mpc.box_qp) on QPs with input bounds
    # only, DAQP (cold) when it does not settle
    "pdas": {"daqp": {"eps_prox": 0.0, "iter_limit": 10000, "primal_tol": 1e-10}},
}


#: DAQP's exit flags (its ``constants.h``) by name; CasADi reports ``0`` when DAQP's
#: set-up failed before it iterated (a Hessian it cannot factor).
DAQP_EXIT = {2: "soft_optimal", 1: "optimal", 0: "setup_failed", -1: "infeasible",
             -2: "cycling", -3: "unbounded", -4: "iteration_limit", -5: "nonconvex",
             -6: "overdetermined_initial_active_set"}


def conic_status(plugin: str, stats: dict[str, Any]) -> str:
    """A conic solve's return status as a name (DAQP reports a number).

    Parameters
    ----------
    plugin : str
        The CasADi conic plugin.
    stats : dict
        Its ``stats()``.

    Returns
    -------
    str
        The status name (``"unknown"`` when there is none).

    Examples
    --------
    >>> conic_status("daqp", {"return_status": -4})
    'iteration_limit'
    >>> conic_status("qpoases", {"return_status": "SUCCESSFUL_RETURN"})
    'SUCCESSFUL_RETURN'
    """
    raw = stats.get("return_status", "unknown")
    if plugin == "daqp" and isinstance(raw, (int, np.integer)) and not isinstance(raw, bool):
        return DAQP_EXIT.get(int(raw), f"exit_{int(raw)}")
    return str(raw)


class CondensedBackend:
    """A named dense active-set solver for the condensed QP
    (:class:`~mbopt.mpc.condensed.CondensedQp`).

    Parameters
    ----------
    plugin : str
        CasADi conic plugin, one of :data:`CONDENSED_PLUGINS`.
    options : dict, optional
        Plugin options (merged over the quiet defaults).
    """

    formulation = "condensed"

    def __init__(self, plugin: str, *, options: dict[str, Any] | None = None):
        if plugin not in CONDENSED_PLUGINS:
            raise ConfigError(f"condensed backend plugin must be one of "
                              f"{', '.join(CONDENSED_PLUGINS)}, got {plugin!r}")
        self.conic = "daqp" if plugin == "pdas" else plugin
        if not ca.has_conic(self.conic):
            raise ConfigError(f"CasADi has no conic plugin {self.conic!r} in this build")
        self.plugin = plugin
        self.name = f"condensed-{plugin}"
        self.options = {"error_on_fail": False, **CONDENSED_PLUGINS[plugin], **(options or {})}


class StructuredBackend:
    """The Riccati-structured solver of the sparse QP with input bounds only
    (:class:`~mbopt.mpc.riccati.RiccatiBoxQp`, built by the controller).

    Parameters
    ----------
    max_iter : int
        Riccati recursions per step before the OSQP fallback.
    """

    formulation = "sparse"
    name = "riccati"
    plugin = "riccati"

    def __init__(self, *, max_iter: int = 10) -> None:
        if int(max_iter) < 1:
            raise ConfigError(f"max_iter must be >= 1, got {max_iter}")
        self.max_iter = int(max_iter)


def make_backend(formulation: str, solver: str, *, eps: float = 1e-6) -> Any:
    """The solver of one formulation (neither ``"auto"``: see
    :func:`mbopt.mpc.formulation.choose_qp`).

    Parameters
    ----------
    formulation : {"sparse", "condensed"}
        The QP's formulation.
    solver : str
        One of its solvers (:data:`mbopt.mpc.formulation.SOLVERS`).
    eps : float
        Tolerance of OSQP (the other solvers use their own tight defaults).

    Returns
    -------
    QpBackend or CondensedBackend or StructuredBackend
        A new, not yet set up, solver (a :class:`CondensedBackend` for the condensed QP,
        a :class:`StructuredBackend` for ``riccati``).

    Raises
    ------
    ConfigError
        For ``"auto"`` or a solver that does not solve the formulation.
    """
    check_qp(formulation, solver)
    if "auto" in (formulation, solver):
        raise ConfigError(f"make_backend needs a formulation and a solver, not 'auto' "
                          f"(resolve it with choose_qp), got {formulation!r}, {solver!r}")
    if formulation == "condensed":
        return CondensedBackend(solver)
    if solver == "osqp":
        return OsqpBackend(eps=eps)
    if solver == "riccati":
        return StructuredBackend()
    plugin = solver.removeprefix("casadi-")
    opts: dict[str, Any] = {}
    if plugin == "osqp":
        opts = {"osqp": {"verbose": False, "eps_abs": eps, "eps_rel": eps,
                         "max_iter": 20000, "polishing": True}}
    return CasadiConicBackend(plugin, options=opts or None)
