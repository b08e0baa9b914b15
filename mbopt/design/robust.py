"""Robust distributed design: one leg design shared by several scenarios.

::

    expected:  minimise  sum_i w_i J_i(c) / sum_i w_i  +  R(c)
    worst:     minimise  t + R(c)  subject to  J_i(c) <= t  (every i)
    both:      lower <= c <= upper,  Re lambda_j(A_i(c)) <= -margin_i  (every i, j)

Each scenario ``i`` is a :class:`~mbopt.design.problem.DesignProblem` (its own
profile, horizon, beam and damping, so its own ``A_i(c)`` and exact cost ``J_i``); all
share one :class:`~mbopt.design.segments.SegmentDesign`, whose price and smoothness
``R(c)`` are counted once. The worst case is the epigraph form (``t`` an NLP variable,
one constraint per scenario), not a ``max()``: Ipopt sees smooth functions only. The
worst case ignores the weights (the worst of a sample is not weighted by its
probability). Scenarios with the same ``A_i(c)`` (same beam and damping) share one
abscissa constraint.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt.design.margin import PairedMargin
from mbopt.design.margin_nlp import margin_bounds, margin_sensitivity, shared_constraints
from mbopt.design.problem import DesignProblem
from mbopt.design.result import DesignResult
from mbopt.design.segments import SegmentDesign, quadratic_hessians, regularisation_terms
from mbopt.design.simulate import simulated_cost
from mbopt.errors import ConfigError
from mbopt.ocp.ipopt import make_nlpsol, run_nlpsol

__all__ = ["AGGREGATES", "RobustDesignProblem"]

#: The values of ``aggregate``.
AGGREGATES = ("expected", "worst")

#: Design attributes every scenario must share (besides names and bounds).
_SHARED = ("parametrisation", "degree", "price", "price_form", "smoothness",
           "smoothness_order", "damping_price")


def _same_design(a: SegmentDesign, b: SegmentDesign) -> str | None:
    """What differs between two designs (``None``: nothing)."""
    if a.names != b.names:
        return f"names {a.names[:2]}... ({len(a.names)}), got {b.names[:2]}... ({len(b.names)})"
    for what in ("lower", "upper"):
        x, y = getattr(a, what), getattr(b, what)
        if not np.array_equal(x, y):
            i = int(np.flatnonzero(x != y)[0])
            return f"{what} bound {a.names[i]} = {x[i]:g}, got {y[i]:g}"
    for what in _SHARED:
        if getattr(a, what) != getattr(b, what):
            return f"{what} = {getattr(a, what)!r}, got {getattr(b, what)!r}"
    return None


@dataclass(frozen=True)
class RobustDesignProblem:
    """Leg stiffness fields of model A chosen for several scenarios at once.

    Parameters
    ----------
    problems : tuple of DesignProblem
        The scenarios, all with the same design (names, bounds, price, smoothness).
    weights : tuple of float
        Positive weights of the expected cost (empty: all 1).
    aggregate : {"expected", "worst"}
        Weighted mean of the tracking costs, or their maximum (epigraph form).
    scenario_names : tuple of str
        Names of the scenarios (empty: ``scenario0``, ...).
    hessian : {"exact", "limited-memory"}
        Ipopt's Hessian: exact through each scenario's resolved directions (for
        ``"worst"`` weighted by the epigraph multipliers; the eigenvalue constraints'
        curvature left out), or L-BFGS.
    max_iter : int
        Ipopt iterations.
    tol : float
        Ipopt's tolerance (on the objective scaled by its start value).

    Attributes
    ----------
    names : tuple of str
        Design variable names.
    design : SegmentDesign
        The shared design (the first scenario's).
    """

    problems: tuple[DesignProblem, ...]
    weights: tuple[float, ...] = ()
    aggregate: str = "expected"
    scenario_names: tuple[str, ...] = ()
    hessian: str = "exact"
    max_iter: int = 500
    tol: float = 1e-10
    names: tuple[str, ...] = field(init=False)
    design: SegmentDesign = field(init=False, repr=False)
    _w: NDArray[np.float64] = field(init=False, repr=False)
    _cache: dict[str, Any] = field(init=False, repr=False, default_factory=dict)
    _start: NDArray[np.float64] | None = field(init=False, repr=False, default=None)
    _baseline: dict[str, Any] | None = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        pbs = tuple(self.problems) if isinstance(self.problems, (list, tuple)) else ()
        if not pbs or not all(isinstance(p, DesignProblem) for p in pbs):
            raise ConfigError(f"problems must be a non-empty sequence of DesignProblem, got "
                              f"{type(self.problems).__name__}")
        for i, p in enumerate(pbs[1:], start=1):
            why = _same_design(pbs[0].design, p.design)
            if why is not None:
                raise ConfigError(f"every scenario must share one design: scenario {i}'s "
                                  f"design differs from scenario 0's: expected {why}")
        n = len(pbs)
        w = tuple(float(v) for v in self.weights) if self.weights else (1.0,) * n
        if len(w) != n:
            raise ConfigError(f"weights must have one entry per scenario ({n}), got {len(w)}")
        if not all(math.isfinite(v) and v > 0 for v in w):
            raise ConfigError(f"weights must be finite and > 0, got {list(w)}")
        if self.aggregate not in AGGREGATES:
            raise ConfigError(f"aggregate must be one of {list(AGGREGATES)}, got "
                              f"{self.aggregate!r}")
        if self.hessian not in ("exact", "limited-memory"):
            raise ConfigError(f"hessian must be 'exact' or 'limited-memory', got "
                              f"{self.hessian!r}")
        names = tuple(self.scenario_names) or tuple(f"scenario{i}" for i in range(n))
        if len(names) != n or len(set(names)) != n:
            raise ConfigError(f"scenario_names must be {n} distinct names, got {list(names)}")
        if isinstance(self.max_iter, bool) or int(self.max_iter) < 1:
            raise ConfigError(f"max_iter must be >= 1, got {self.max_iter!r}")
        if not (math.isfinite(self.tol) and self.tol > 0):
            raise ConfigError(f"tol must be finite and > 0, got {self.tol}")
        object.__setattr__(self, "problems", pbs)
        object.__setattr__(self, "weights", w)
        object.__setattr__(self, "scenario_names", names)
        object.__setattr__(self, "names", pbs[0].names)
        object.__setattr__(self, "design", pbs[0].design)
        object.__setattr__(self, "_w", np.asarray(w) / sum(w))

    # ------------------------------------------------------------------ API
    @property
    def lower(self) -> NDArray[np.float64]:
        """Lower bounds of the design vector (a copy)."""
        return self.design.lower.copy()

    @property
    def upper(self) -> NDArray[np.float64]:
        """Upper bounds of the design vector (a copy)."""
        return self.design.upper.copy()

    @property
    def start(self) -> NDArray[np.float64]:
        """Start of the design vector (a copy)."""
        return (self.problems[0].start if self._start is None else self._start).copy()

    @property
    def margin(self) -> float | None:
        """The largest margin any scenario requires (``None``: none does)."""
        ms = [p.margin for p in self.problems if p.margin is not None]
        return max(ms) if ms else None

    def with_start(self, x: ArrayLike, *, baseline: dict[str, Any] | None = None
                   ) -> RobustDesignProblem:
        """The same problem with another start (scenarios and solver shared).

        Parameters
        ----------
        x : array_like
            Start design, inside the bounds.
        baseline : dict, optional
            What the start is (``design``, ``cost``, ``spectral_abscissa``), reported
            as the result's ``grid_best``.

        Returns
        -------
        RobustDesignProblem
        """
        xv = self._check(x)
        if np.any(xv < self.design.lower) or np.any(xv > self.design.upper):
            raise ConfigError("the start must lie inside the design bounds")
        new = copy.copy(self)
        object.__setattr__(new, "_start", xv)
        object.__setattr__(new, "_baseline", None if baseline is None else dict(baseline))
        return new

    def _check(self, x: ArrayLike) -> NDArray[np.float64]:
        return self.problems[0]._check(x)

    def regularisation(self, x: ArrayLike) -> float:
        """Stiffness price plus smoothness penalty of a design (counted once).

        Parameters
        ----------
        x : array_like
            Design vector.

        Returns
        -------
        float
        """
        return self.problems[0].regularisation(x)

    def combine(self, costs: ArrayLike) -> float:
        """The aggregate of per-scenario tracking costs.

        Parameters
        ----------
        costs : array_like
            One cost per scenario.

        Returns
        -------
        float
            Their weighted mean (``"expected"``) or maximum (``"worst"``).
        """
        cv = np.asarray(costs, dtype=float).ravel()
        return float(self._w @ cv) if self.aggregate == "expected" else float(np.max(cv))

    def tracking_costs(self, x: ArrayLike) -> NDArray[np.float64]:
        """Each scenario's exact tracking cost (no margin check).

        Parameters
        ----------
        x : array_like
            Design vector.

        Returns
        -------
        ndarray, shape (scenarios,)
        """
        xv = self._check(x)
        return np.array([float(p._f(xv)) for p in self.problems])

    def margin_met(self, x: ArrayLike) -> tuple[bool, float]:
        """Whether a design meets every scenario's margin, by numpy's eigenvalues.

        Parameters
        ----------
        x : array_like
            Design vector.

        Returns
        -------
        met : bool
            Every scenario meets its margin.
        abscissa : float
            The largest spectral abscissa over the scenarios.
        """
        xv = self._check(x)
        out = [p.margin_met(xv) for p in self.problems]
        return all(m for m, _ in out), max(a for _, a in out)

    def evaluate(self, x: ArrayLike) -> float:
        """The objective of a design (exact, no derivatives).

        Parameters
        ----------
        x : array_like
            Design vector.

        Returns
        -------
        float
            Aggregate tracking cost plus price plus smoothness; ``inf`` outside the
            bounds or when any scenario misses its margin.
        """
        xv = self._check(x)
        if not np.all(np.isfinite(xv)) or np.any(xv < self.design.lower) or np.any(
                xv > self.design.upper) or not self.margin_met(xv)[0]:
            return float("inf")
        val = self.combine(self.tracking_costs(xv)) + self.regularisation(xv)
        return val if math.isfinite(val) else float("inf")

    def simulated_costs(self, x: ArrayLike) -> NDArray[np.float64]:
        """Each scenario's tracking cost by the independent time simulation.

        Parameters
        ----------
        x : array_like
            Design vector.

        Returns
        -------
        ndarray, shape (scenarios,)
        """
        xv = self._check(x)
        return np.array([simulated_cost(p.system, p.profile, xv, t_end=float(p.t_end),
                                        weight_psi=p.weight_psi,
                                        weight_terminal=p.weight_terminal)
                         for p in self.problems])

    def simulate_objective(self, x: ArrayLike) -> float:
        """The same objective by independent time simulations.

        Parameters
        ----------
        x : array_like
            Design vector.

        Returns
        -------
        float
            The aggregate of :meth:`simulated_costs` plus price and smoothness
            (``inf`` where :meth:`evaluate` is).
        """
        xv = self._check(x)
        if not math.isfinite(self.evaluate(xv)):
            return float("inf")
        return self.combine(self.simulated_costs(xv)) + self.regularisation(xv)

    # ------------------------------------------------------------------ NLP
    def _constraints(self) -> list[tuple[Any, float, int]]:
        """:func:`shared_constraints` of the scenarios (built once)."""
        if "constraints" not in self._cache:
            self._cache["constraints"] = shared_constraints(self.problems)
        return list(self._cache["constraints"])

    def _quadratic_hessian(self) -> NDArray[np.float64]:
        """Hessian of the price and smoothness terms (constant)."""
        p, d = self.problems[0], self.design
        Hp, Hd, Hs = quadratic_hessians(d, p._G, p._D)
        return np.asarray(d.price * Hp + d.damping_price * Hd + d.smoothness * Hs)

    def _solver(self, max_iter: int) -> ca.Function:
        if self._cache.get("solver_max_iter") == max_iter:
            return self._cache["solver"]
        n, ns, worst = self.design.size, len(self.problems), self.aggregate == "worst"
        z = ca.MX.sym("z", n + (1 if worst else 0))
        c = z[:n]
        scale = ca.MX.sym("scale")
        base = self.problems[0]
        d = self.design
        price, damp, smooth = regularisation_terms(d, c, base._G, base._g, base._D)
        reg = d.price * price + d.damping_price * damp + d.smoothness * smooth
        costs = [p._f(c) for p in self.problems]
        g = [con(c) for con, _, _ in self._constraints()]
        if worst:
            obj = z[n] + reg / scale
            g = [ca.vertcat(*costs) / scale - z[n], *g]
        else:
            obj = (sum(float(w) * f for w, f in zip(self._w, costs, strict=True)) + reg) / scale
        opts: dict[str, Any] = {
            "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.max_iter": max_iter, "ipopt.tol": self.tol,
            "ipopt.acceptable_tol": 1e-8, "ipopt.mu_strategy": "adaptive"}
        ng = sum(m for _, _, m in self._constraints()) + (ns if worst else 0)
        if self.hessian == "exact":
            opts["hess_lag"] = self._hess_lag(scale, ng)
        else:
            opts["ipopt.hessian_approximation"] = "limited-memory"
        nlp = {"x": z, "p": scale, "f": obj, "g": ca.vertcat(*g) if g else ca.MX()}
        solver = make_nlpsol("robust_design", nlp, opts)
        self._cache["solver"], self._cache["solver_max_iter"] = solver, max_iter
        return solver

    def _hess_lag(self, scale: ca.MX, ng: int) -> ca.Function:
        """Exact Hessian of the Lagrangian (the margin's curvature by differences of its
        exact gradients, :meth:`PairedMargin.curvature`).

        Each scenario's ``V_i H_i(V_i^T c) V_i^T`` (:meth:`DesignProblem.reduced_basis`)
        weighted by ``w_i / sum w`` times ``lam_f`` (expected) or by the epigraph
        multiplier ``lam_g[i]`` (worst), plus ``lam_f`` times the quadratic terms.
        """
        n, worst = self.design.size, self.aggregate == "worst"
        nz = n + (1 if worst else 0)
        x = ca.MX.sym("x", nz)
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", ng)
        H = lam_f * ca.DM(self._quadratic_hessian())
        at = len(self.problems) if worst else 0
        curv = ca.MX(n, n)
        for con, _, m in self._constraints():
            if isinstance(con, PairedMargin):
                Va = ca.DM(con.basis)
                curv = curv + ca.mtimes([Va, con.curvature_function()(x[:n],
                                                                    lam_g[at:at + m]), Va.T])
            at += m
        for i, p in enumerate(self.problems):
            V = ca.DM(p.reduced_basis())
            y = ca.MX.sym("y", V.shape[1])
            Hy = ca.Function(f"Hy{i}", [y], [ca.hessian(p._f(ca.mtimes(V, y)), y)[0]])
            mult = lam_g[i] if worst else lam_f * float(self._w[i])
            H = H + mult * ca.mtimes([V, Hy(ca.mtimes(V.T, x[:n])), V.T])
        H = H / scale + curv
        if worst:
            H = ca.diagcat(H, ca.MX(1, 1))
        H = ca.triu(H)
        return ca.Function("nlp_hess_l", [x, scale, lam_f, lam_g], [H],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])

    def _margin_sensitivity(self, x: NDArray[np.float64], scale: float,
                            lam: NDArray[np.float64]) -> float:
        """``d objective* / d margin``, summed over the constraints."""
        out, at = 0.0, 0
        for con, _, m in self._constraints():
            out += margin_sensitivity(con, x, scale, lam[at:at + m])
            at += m
        return out

    def solve(self, *, start: ArrayLike | None = None, check: bool = False,
              max_iter: int | None = None) -> DesignResult:
        """Solve the robust design NLP (built once, on the first call).

        Parameters
        ----------
        start : array_like, optional
            Start design (default :attr:`start`).
        check : bool
            Also simulate every scenario's tracking cost independently.
        max_iter : int, optional
            Ipopt's iteration limit (default :attr:`max_iter`).

        Returns
        -------
        DesignResult
            As :meth:`DesignProblem.solve`; ``tracking_cost`` is the aggregate,
            ``spectral_abscissa`` and ``eigenvalues`` are those of the scenario with
            the rightmost eigenvalue, ``scenarios`` lists each scenario's ``name``,
            ``weight``, ``tracking_cost``, ``spectral_abscissa``, ``certified``,
            ``multiplier`` (``d objective / d J_i``: ``w_i / sum w`` for
            ``"expected"``, the epigraph multiplier for ``"worst"``, which sum to 1
            and vanish for scenarios below the worst case) and
            ``simulated_tracking_cost``.
        """
        t0 = time.perf_counter()
        x0 = self.start if start is None else self._check(start)
        its = self.max_iter if max_iter is None else int(max_iter)
        if its < 1:
            raise ConfigError(f"max_iter must be >= 1, got {its}")
        solver = self._solver(its)
        n, worst = self.design.size, self.aggregate == "worst"
        f0 = self.tracking_costs(x0)
        j0 = self.combine(f0) + self.regularisation(x0)
        scale = j0 if math.isfinite(j0) and j0 > 0 else 1.0
        cons = self._constraints()
        for con, _, _ in cons:
            if isinstance(con, PairedMargin):
                con.reset(x0)
        ubg = [margin_bounds(con, mg) for con, mg, _ in cons]
        z0, lbx, ubx = x0, self.design.lower, self.design.upper
        if worst:
            ubg.insert(0, np.zeros(len(self.problems)))
            z0 = np.append(x0, float(np.max(f0)) / scale)
            lbx, ubx = np.append(lbx, 0.0), np.append(ubx, np.inf)
        ub = np.concatenate(ubg) if ubg else None
        lb = None if ub is None else np.full(ub.size, -np.inf)
        sol, st, status, _ = run_nlpsol(solver, x0=z0, lbx=lbx, ubx=ubx, lbg=lb, ubg=ub,
                                        p=[scale])
        x = np.clip(np.asarray(sol["x"]).ravel()[:n], self.design.lower, self.design.upper)
        lam_g = np.asarray(sol["lam_g"]).ravel() if ub is not None else np.zeros(0)
        lam_abs = lam_g[len(self.problems):] if worst else lam_g
        track = self.tracking_costs(x)
        per = [p.margin_met(x) for p in self.problems]
        sims = self.simulated_costs(x) if check else None
        worst_i = int(np.argmax([a for _, a in per]))
        ev = np.linalg.eigvals(self.problems[worst_i].system.A(x)).astype(complex)
        ev = ev[np.argsort(-ev.real, kind="stable")]
        price, smooth = self.problems[0].regularisation_parts(x)
        obj = self.evaluate(x)
        mult = lam_g[:len(self.problems)] if worst else self._w
        scen = [{"name": nm, "weight": float(w), "tracking_cost": float(tc),
                 "spectral_abscissa": float(a), "certified": bool(m),
                 "multiplier": float(mu),
                 "simulated_tracking_cost": None if sims is None else float(sims[i])}
                for i, (nm, w, tc, (m, a), mu) in enumerate(zip(
                    self.scenario_names, self.weights, track, per, mult, strict=True))]
        return DesignResult(
            names=self.names, x=x, objective=obj,
            evaluations=int(st.get("n_call_nlp_f", 0)),
            gradient_evaluations=int(st.get("n_call_nlp_grad_f", 0)),
            iterations=int(st.get("iter_count", 0)), wall_s=time.perf_counter() - t0,
            certified=bool(all(m for m, _ in per) and math.isfinite(obj)),
            spectral_abscissa=max(a for _, a in per), status=status,
            segments=self.design.segments, parametrisation=self.design.parametrisation,
            tracking_cost=self.combine(track), stiffness_cost=price,
            smoothness_cost=smooth, damping_cost=self.problems[0].damping_cost(x),
            margin=self.margin, eigenvalues=ev,
            lower=self.design.lower, upper=self.design.upper,
            multipliers=scale * np.asarray(sol["lam_x"]).ravel()[:n],
            margin_sensitivity=self._margin_sensitivity(x, scale, lam_abs),
            start=x0, start_objective=self.evaluate(x0), grid_best=self._baseline,
            simulated_tracking_cost=None if sims is None else self.combine(sims),
            scenarios=scen, aggregate=self.aggregate)
