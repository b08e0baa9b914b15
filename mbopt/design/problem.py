"""The distributed leg design problem: exact cost, exact margin, design-only NLP.

::

    minimise   J(c) + rho_s int alpha3^2 + alpha4^2 dx + rho_d int alpha_w^2 + alpha_psi^2 dx
               + mu int (alpha^(d))^2 dx
    over       c = (alpha3, alpha4 [, alpha_w, alpha_psi] coefficients), lower <= c <= upper
    subject to Re lambda_i(A(c)) <= -margin  (on tracked pairs, mbopt.design.margin)

``J`` is the exact tracking cost of :mod:`mbopt.design.exact_cost` (from rest, over
``[0, T]``), the margin the exact abscissa constraint of :mod:`mbopt.design.certificate`.
The NLP's variables are the design only (no trajectory); Ipopt gets the exact gradient
of the CasADi graph (built once, on the first :meth:`DesignProblem.solve`, with the
price ``rho_s`` a parameter, so :meth:`DesignProblem.with_price` shares it) and its
exact Hessian or L-BFGS. The smoothness term is ``mu h^(1 - 2d) sum (Delta^d c)^2``
(``h`` the piece length), a discretisation of ``mu int (alpha^(d))^2 dx`` that does
not change meaning with ``K``.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt.design.certificate import AbscissaConstraint, abscissa
from mbopt.design.exact_cost import ExactCost
from mbopt.design.margin import PairedMargin
from mbopt.design.margin_nlp import margin_bounds, margin_sensitivity
from mbopt.design.matrices import DesignSystem, SegmentMatrices, resolved_rank
from mbopt.design.result import DesignResult
from mbopt.design.segments import SegmentDesign, quadratic_hessians, regularisation_terms
from mbopt.design.simulate import simulated_cost
from mbopt.errors import ConfigError
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.ocp.ipopt import make_nlpsol, run_nlpsol
from mbopt.profiles.profile import Profile

__all__ = ["DesignProblem", "DesignResult"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DesignProblem:
    """Leg stiffness fields of model A chosen by optimisation.

    Parameters
    ----------
    model : ShapeTrackingModel
        Model A (beam and modes; the gains come from the design and ``damping``).
    design : SegmentDesign
        Design basis, bounds, start, prices, smoothness.
    profile : Profile
        Substrate profile.
    t_end : float
        Horizon.
    damping : tuple of float
        ``(alpha_w, alpha_psi, omega_star)``.
    weight_psi : float
        ``rho`` of the rotation tracking error.
    weight_terminal : float
        Weight of ``|e(T)|^2``.
    margin : float or None
        Required margin: spectral abscissa ``<= -margin`` (``None``: none).
    samples : int
        Profile samples of a time-varying profile.
    eigenvalues : int
        0 (default): the margin on tracked eigenvalue pairs
        (:class:`~mbopt.design.margin.PairedMargin`, smooth where eigenvalues meet);
        ``m >= 1``: on the ``m`` rightmost real parts, sorted
        (:class:`~mbopt.design.certificate.AbscissaConstraint`).
    hessian : {"exact", "limited-memory"}
        Ipopt's Hessian: the objective's exact Hessian (through the resolved design
        directions, :meth:`reduced_basis`; the eigenvalue constraints' curvature left
        out) or L-BFGS.
    max_iter : int
        Ipopt iterations.
    tol : float
        Ipopt's tolerance (on the objective scaled by its start value).

    Attributes
    ----------
    names : tuple of str
        Design variable names.
    resolved : tuple of int
        Independent combinations of each field's coefficients (``alpha3``, ``alpha4``
        and, for designed damping, ``alpha_w``, ``alpha_psi``) that the modes resolve
        (:func:`mbopt.design.matrices.resolved_rank`).
    """

    model: ShapeTrackingModel
    design: SegmentDesign
    profile: Profile
    t_end: float = 50.0
    damping: tuple[float, float, float] = (10.0, 10.0, 0.5)
    weight_psi: float = 0.0
    weight_terminal: float = 0.0
    margin: float | None = None
    samples: int = 200
    eigenvalues: int = 0
    hessian: str = "exact"
    max_iter: int = 500
    tol: float = 1e-10
    names: tuple[str, ...] = field(init=False)
    resolved: tuple[int, ...] = field(init=False)
    system: DesignSystem = field(init=False, repr=False)
    cost: ExactCost = field(init=False, repr=False)
    _f: ca.Function = field(init=False, repr=False)
    _G: NDArray[np.float64] = field(init=False, repr=False)
    _g: NDArray[np.float64] = field(init=False, repr=False)
    _D: NDArray[np.float64] = field(init=False, repr=False)
    _cache: dict[str, Any] = field(init=False, repr=False, default_factory=dict)
    _start: NDArray[np.float64] | None = field(init=False, repr=False, default=None)
    _baseline: dict[str, Any] | None = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        if not isinstance(self.design, SegmentDesign):
            raise ConfigError(f"design must be a SegmentDesign, got {type(self.design)}")
        if self.margin is not None and not (math.isfinite(self.margin) and
                                            self.margin >= 0):
            raise ConfigError(f"margin must be finite and >= 0, got {self.margin}")
        if self.hessian not in ("limited-memory", "exact"):
            raise ConfigError(f"hessian must be 'limited-memory' or 'exact', got "
                              f"{self.hessian!r}")
        if not 0 <= self.eigenvalues <= 20:
            raise ConfigError(f"eigenvalues must be in [0, 20] (0: tracked pairs), got "
                              f"{self.eigenvalues}")
        d = self.design
        mats = SegmentMatrices(model=self.model, design=d)
        ranks = resolved_rank(mats, self.profile)
        if d.segments > min(ranks) and d.smoothness == 0:
            seen = ", ".join(f"{r} of {n}" for r, n in zip(ranks, d.field_names, strict=True))
            raise ConfigError(
                f"design.segments = {d.segments} is more than the {self.model.n}-mode basis "
                f"resolves: the legs enter model A only through {seen} independent "
                f"combinations of the coefficients (rank of the segment matrices); use "
                f"segments <= {min(ranks)}, more beam modes, or a smoothness penalty "
                f"(design.smoothness > 0) to fix the rest")
        system = DesignSystem(mats, self.damping)
        cost = ExactCost(system=system, profile=self.profile, t_end=float(self.t_end),
                         weight_psi=self.weight_psi, weight_terminal=self.weight_terminal,
                         design_bound=d.upper, samples=self.samples)
        G, g = d.gram()
        Dm = d.difference_matrix()
        h = 1.0 / (d.breakpoints.size - 1)
        object.__setattr__(self, "names", d.names)
        object.__setattr__(self, "resolved", tuple(ranks))
        object.__setattr__(self, "system", system)
        object.__setattr__(self, "cost", cost)
        object.__setattr__(self, "_f", cost.function())
        object.__setattr__(self, "_G", G)
        object.__setattr__(self, "_g", g)
        object.__setattr__(self, "_D", Dm * math.sqrt(h ** (1 - 2 * d.smoothness_order)))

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
        return (self.design.start if self._start is None else self._start).copy()

    def with_start(self, x: ArrayLike, *, baseline: dict[str, Any] | None = None
                   ) -> DesignProblem:
        """The same problem with another start (matrices and solver shared).

        Parameters
        ----------
        x : array_like
            Start design, inside the bounds.
        baseline : dict, optional
            What the start is (the grid's best uniform design: ``design``, ``cost``,
            ``spectral_abscissa``), reported as the result's ``grid_best``.

        Returns
        -------
        DesignProblem
        """
        xv = self._check(x)
        if np.any(xv < self.design.lower) or np.any(xv > self.design.upper):
            raise ConfigError("the start must lie inside the design bounds")
        new = copy.copy(self)
        object.__setattr__(new, "_start", xv)
        object.__setattr__(new, "_baseline", None if baseline is None else dict(baseline))
        return new

    def with_price(self, price: float) -> DesignProblem:
        """The same problem with another stiffness price ``rho_s`` (solver shared).

        The NLP takes the price as a parameter, so no matrix or graph is rebuilt.

        Parameters
        ----------
        price : float
            ``rho_s >= 0``.

        Returns
        -------
        DesignProblem
        """
        new = copy.copy(self)
        object.__setattr__(new, "design", dataclasses.replace(self.design, price=price))
        return new

    def _check(self, x: ArrayLike) -> NDArray[np.float64]:
        xv = np.array(x, dtype=float).ravel()
        if xv.shape != (self.design.size,):
            raise ConfigError(f"x must have {self.design.size} entries {self.names[:2]}..., "
                              f"got {xv.size}")
        return xv

    def regularisation(self, x: ArrayLike) -> float:
        """Stiffness price plus damping price plus smoothness penalty of a design.

        Parameters
        ----------
        x : array_like
            Design vector.

        Returns
        -------
        float
        """
        return float(sum(self.regularisation_parts(x)) + self.damping_cost(x))

    def regularisation_parts(self, x: ArrayLike) -> tuple[float, float]:
        """Stiffness price and smoothness penalty of a design, apart (the damping price
        is :meth:`damping_cost`).

        Parameters
        ----------
        x : array_like
            Design vector.

        Returns
        -------
        price, smoothness : float
        """
        stiff, _, smooth = regularisation_terms(self.design, self._check(x), self._G,
                                                self._g, self._D)
        return float(self.design.price * stiff), float(self.design.smoothness * smooth)

    def damping_cost(self, x: ArrayLike) -> float:
        """The damping price ``rho_d int alpha_w^2 + alpha_psi^2 dx`` (0 undamped).

        Parameters
        ----------
        x : array_like
            Design vector.

        Returns
        -------
        float
        """
        _, damp, _ = regularisation_terms(self.design, self._check(x), self._G, self._g,
                                          self._D)
        return float(self.design.damping_price * damp)

    def price_measure(self, x: ArrayLike) -> float:
        """The priced measure without its weight: ``int alpha3^2 + alpha4^2 dx``
        (``"quadratic"``) or ``int alpha3 + alpha4 dx`` (``"linear"``).

        Parameters
        ----------
        x : array_like
            Design vector.

        Returns
        -------
        float
        """
        return float(regularisation_terms(self.design, self._check(x), self._G, self._g,
                                          self._D)[0])

    def margin_met(self, x: ArrayLike) -> tuple[bool, float]:
        """Whether a design meets the margin, by numpy's eigenvalues.

        Parameters
        ----------
        x : array_like
            Design vector.

        Returns
        -------
        met : bool
        abscissa : float
        """
        a = abscissa(self.system.A(self._check(x)))
        lim = 0.0 if self.margin is None else -self.margin
        return bool(a <= lim if self.margin is not None else a < 0), a

    def evaluate(self, x: ArrayLike) -> float:
        """The objective of a design (exact, no derivatives).

        Parameters
        ----------
        x : array_like
            Design vector.

        Returns
        -------
        float
            Tracking cost plus price plus smoothness; ``inf`` outside the bounds or
            when the design misses the margin (or is unstable without one).
        """
        xv = self._check(x)
        if not np.all(np.isfinite(xv)) or np.any(xv < self.design.lower) or np.any(
                xv > self.design.upper):
            return float("inf")
        if not self.margin_met(xv)[0]:
            return float("inf")
        val = float(self._f(xv)) + self.regularisation(xv)
        return val if math.isfinite(val) else float("inf")

    def simulate_objective(self, x: ArrayLike) -> float:
        """The same objective by an independent time simulation.

        Parameters
        ----------
        x : array_like
            Design vector.

        Returns
        -------
        float
            :func:`mbopt.design.simulate.simulated_cost` plus price and smoothness
            (``inf`` where :meth:`evaluate` is).
        """
        xv = self._check(x)
        if not math.isfinite(self.evaluate(xv)):
            return float("inf")
        return simulated_cost(self.system, self.profile, xv, t_end=float(self.t_end),
                              weight_psi=self.weight_psi,
                              weight_terminal=self.weight_terminal) + self.regularisation(xv)

    # ------------------------------------------------------------------ NLP
    def _solver(self, max_iter: int) -> tuple[ca.Function,
                                              AbscissaConstraint | PairedMargin | None]:
        if self._cache.get("solver_max_iter") == max_iter:
            return self._cache["solver"], self._cache["constraint"]
        nc = self.design.size
        c = ca.MX.sym("c", nc)
        p = ca.MX.sym("p", 2)  # (objective scale, price rho_s): one NLP for every price
        scale = p[0]
        d = self.design
        price, damp, smooth = regularisation_terms(d, c, self._G, self._g, self._D)
        obj = (self._f(c) + p[1] * price + d.damping_price * damp + d.smoothness * smooth
               ) / scale
        con: AbscissaConstraint | PairedMargin | None = None
        if self.margin is not None:
            con = (PairedMargin(self.system, self.margin) if self.eigenvalues == 0 else
                   AbscissaConstraint(self.system, self.eigenvalues))
        ng = con.count if con is not None else 0
        nlp = {"x": c, "p": p, "f": obj, "g": con(c) if con is not None else ca.MX()}
        opts: dict[str, Any] = {
            "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.max_iter": max_iter, "ipopt.tol": self.tol,
            "ipopt.acceptable_tol": 1e-8, "ipopt.mu_strategy": "adaptive"}
        if self.hessian == "exact":
            opts["hess_lag"] = self._hess_lag(ng, con)
        else:
            opts["ipopt.hessian_approximation"] = "limited-memory"
        solver = make_nlpsol("design", nlp, opts)
        self._cache["solver"], self._cache["constraint"] = solver, con
        self._cache["solver_max_iter"] = max_iter
        return solver, con

    def reduced_basis(self) -> NDArray[np.float64]:
        """Orthonormal basis ``V`` of the design directions the model sees.

        ``A(c)`` and the forcing depend on ``c`` only through ``V^T c``: ``V`` spans the
        row space of the stacked maps ``[LA; Lf]`` (singular values above ``1e-13``
        of the largest, so the discarded part changes ``A`` by rounding only).

        Returns
        -------
        ndarray, shape (2 K, r)
        """
        if "V" not in self._cache:
            L = np.concatenate([self.system.LA, self.cost._Lf.reshape(
                -1, self.design.size)], axis=0)
            _, sv, Vt = np.linalg.svd(L, full_matrices=False)
            r = int(np.sum(sv > 1e-13 * sv[0]))
            self._cache["V"] = Vt[:r].T.copy()
        return np.asarray(self._cache["V"])

    def _hess_lag(self, ng: int, con: AbscissaConstraint | PairedMargin | None
                  ) -> ca.Function:
        """Hessian of the Lagrangian: the objective's exactly (``V H(y) V^T`` plus the
        quadratic terms) and, for the paired margin, the constraints' curvature
        (:meth:`PairedMargin.curvature`, differences of exact gradients) weighted by
        their multipliers; the sorted constraints' curvature is left out."""
        V = self.reduced_basis()
        d = self.design
        y = ca.MX.sym("y", V.shape[1])
        Hy = ca.Function("Hy", [y], [ca.hessian(self._f(ca.mtimes(ca.DM(V), y)), y)[0]])
        Hp, Hd, Hs = quadratic_hessians(d, self._G, self._D)
        Hs = d.smoothness * Hs + d.damping_price * Hd
        p = ca.MX.sym("p", 2)
        x = ca.MX.sym("x", d.size)
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", ng)
        Vd = ca.DM(V)
        Hr = lam_f * Hy(ca.mtimes(Vd.T, x)) / p[0]
        if isinstance(con, PairedMargin):  # its basis lies in V's span: map it into V
            M = ca.DM(V.T @ con.basis)
            Hr = Hr + ca.mtimes([M, con.curvature_function()(x, lam_g), M.T])
        H = ca.mtimes([Vd, Hr, Vd.T]) + lam_f * (ca.DM(Hs) + p[1] * ca.DM(Hp)) / p[0]
        H = ca.triu(H)
        return ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [H],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])

    def solve(self, *, start: ArrayLike | None = None, check: bool = False,
              max_iter: int | None = None) -> DesignResult:
        """Solve the design NLP.

        Parameters
        ----------
        start : array_like, optional
            Start design (default :attr:`start`).
        check : bool
            Also simulate the design's tracking cost independently
            (:meth:`simulate_objective`; the job does, a benchmark need not).
        max_iter : int, optional
            Ipopt's iteration limit (default :attr:`max_iter`).

        Returns
        -------
        DesignResult
            The design, its objective by :meth:`evaluate`, counts, time, whether
            numpy's eigenvalues certify the margin, the bound and margin
            sensitivities.
        """
        t0 = time.perf_counter()
        x0 = self.start if start is None else self._check(start)
        its = self.max_iter if max_iter is None else int(max_iter)
        if its < 1:
            raise ConfigError(f"max_iter must be >= 1, got {its}")
        solver, con = self._solver(its)
        j0 = float(self._f(x0)) + self.regularisation(x0)
        scale = j0 if math.isfinite(j0) and j0 > 0 else 1.0
        lbg = ubg = None
        if con is not None and self.margin is not None:
            if isinstance(con, PairedMargin):
                con.reset(x0)
            ubg = margin_bounds(con, self.margin)
            lbg = np.full(con.count, -np.inf)
        sol, st, status, _ = run_nlpsol(solver, x0=x0, lbx=self.design.lower,
                                        ubx=self.design.upper, lbg=lbg, ubg=ubg,
                                        p=[scale, self.design.price])
        x = np.clip(np.asarray(sol["x"]).ravel(), self.design.lower, self.design.upper)
        met, a = self.margin_met(x)
        obj = self.evaluate(x)
        price, smooth = self.regularisation_parts(x)
        damp = self.damping_cost(x)
        track = float(self._f(x))
        ev = np.linalg.eigvals(self.system.A(x)).astype(complex)
        ev = ev[np.argsort(-ev.real, kind="stable")]
        lam_g = np.asarray(sol["lam_g"]).ravel() if lbg is not None else np.zeros(0)
        sim = None
        if check and math.isfinite(obj):
            sim = self.simulate_objective(x) - price - smooth - damp
        wall = time.perf_counter() - t0
        res = DesignResult(
            names=self.names, x=x, objective=obj,
            evaluations=int(st.get("n_call_nlp_f", 0)),
            gradient_evaluations=int(st.get("n_call_nlp_grad_f", 0)),
            iterations=int(st.get("iter_count", 0)), wall_s=wall,
            certified=bool(met and math.isfinite(obj)), spectral_abscissa=a, status=status,
            segments=self.design.segments, parametrisation=self.design.parametrisation,
            tracking_cost=track, stiffness_cost=price, smoothness_cost=smooth,
            damping_cost=damp,
            margin=self.margin, eigenvalues=ev, lower=self.design.lower,
            upper=self.design.upper,
            multipliers=scale * np.asarray(sol["lam_x"]).ravel(),
            margin_sensitivity=margin_sensitivity(con, x, scale, lam_g),
            start=x0, start_objective=self.evaluate(x0), grid_best=self._baseline,
            stiffness_measure=self.price_measure(x),
            simulated_tracking_cost=sim)
        log.info("design solved: %s, objective %.6g, abscissa %.4g, %.2f s", res.status,
                 obj, a, wall)
        return res
