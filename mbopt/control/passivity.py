"""Path following with the passivity-based law of chapter 5 (eqs 5.62-5.76).

In the quasi-static limit ``epsilon -> 0`` the deformation follows the substrate
statically, ``(K_bar + alpha3 H) q = alpha3 f_q(q^d)`` (eq 5.76), with the desired
deflection ``q^d = (0, (eta(s_bar(X1)) - p(X1)) . e2, 0)`` measured from the undeformed
axis ``p(X1) = d + (X1 - delta) e1`` to the closest point of the substrate (eq 5.63), and
the rigid coordinates ``xi = (d1, d2, theta)`` obey ``mu_Mx xi'' + mu_Cx xi' = F``
(eq 5.68) with the 3x3 rigid blocks of :class:`mbopt.models.floating.FloatingFrameModel`.
The law (eq 5.72)::

    F = mu_Mx (xi_d'' + Lambda gamma') + mu_Cx (xi_d' + Lambda gamma) + L (gamma' + Lambda gamma)

with ``gamma = xi_d - xi`` gives the error dynamics of eq 5.75. This module uses the
consistent variant: ``d`` and the target ``xi_d = (eta(s*), theta_eta(s*))`` in the fixed
frame (the thesis writes ``xi_d`` in the rotating basis). The closed loop is stiff
(rates ``L / mu_M`` up to about 60 with the thesis's gains), so it is integrated by
an implicit BDF method.

Two implementations of the same plant are kept. The default (``integrator="cvodes"``)
fuses the closest points (the unrolled Newton steps of the head-force OCP), the target,
the rigid blocks and the law into one CasADi function of ``(t, y, p)``, whose
parameters ``p`` select the law (passivity, open-loop schedule, tracking) and carry the
current interval's feedforward and reference. CVODES integrates it (BDF, exact
Jacobian) in a pseudo-time mapped to each block of equal output intervals, so a few
integrators, built once per scenario and tolerance, serve every run; CVODES restarts
only at mesh points, where the spacing of the outputs changes, and every 64 outputs.
``integrator="scipy"`` is the numerical plant (scan-and-polish closest points,
:meth:`PathFollowing._rhs`) under SciPy's BDF with finite-difference Jacobians, the
independent reference. After a CVODES run the symbolic closest points at the output
times are checked against a Newton polish and a global scan of the curve; should they
have left the closest branch, the run is repeated on the numerical plant (with a
warning).

The pieces live in their own modules: the result record in
:mod:`mbopt.control.follow_result`, the symbolic closest points and quasi-static
deformation in :mod:`mbopt.control.quasi_static`, the fused plant, its integrators and
the projection check in :mod:`mbopt.control.fused_plant`. This module holds the law,
the numerical plant and :class:`PathFollowing`'s public API, which delegates to them.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import choice, count, float_array, positive
from mbopt.beam.groups import Groups
from mbopt.beam.modes import ModalBasis
from mbopt.beam.quadrature import gauss_legendre
from mbopt.control.follow_result import PathFollowingResult, Progress, ProgressReporter
from mbopt.control.fused_plant import FusedPlant
from mbopt.control.quasi_static import CLOSEST_POINT_DERIVATIVES as CLOSEST_POINT_DERIVATIVES
from mbopt.control.quasi_static import NEWTON_STEPS, SymbolicScenario
from mbopt.errors import ConfigError, SolverError
from mbopt.geometry.curves import PlanarCurve
from mbopt.models.floating import FloatingFrameModel

__all__ = ["INTEGRATORS", "PathFollowing", "PathFollowingResult", "Progress"]

log = logging.getLogger(__name__)

#: A force law ``(t, xi, xi', mu_Mx, mu_Cx) -> F``.
Law = Callable[[float, Any, Any, Any, Any], Any]

#: Integrators of :meth:`PathFollowing.simulate`, ``replay`` and ``track``.
INTEGRATORS = ("cvodes", "scipy")


@dataclass(frozen=True)
class PathFollowing:
    """The thesis's path-following scenario with the passivity-based law.

    Parameters
    ----------
    model : FloatingFrameModel
        Model B core (``frame="fixed"``, ``delta = 1``: the head leads).
    curve : PlanarCurve
        Substrate.
    speed : float
        ``s*' = v`` (thesis: 0.005 or 0.03).
    alpha3 : float
        Leg stiffness of the quasi-static morphing (thesis: 20 or 0.5).
    Lambda, L : array_like, shape (3, 3)
        Gains (thesis: identity and diag(4, 10, 20)).
    s0 : float
        Start of the target on the path.
    nodes : int
        Gauss points for the projection of the desired deflection.
    variant : {"consistent", "thesis"}
        ``"consistent"``: ``d`` and the target in the fixed frame, exact target
        derivatives (eq 5.75 holds, so eq 5.77 decreases). ``"thesis"``: as printed,
        ``d`` in the body frame (``FloatingFrameModel(frame="body")``), the target
        ``xi_d = ((eta(s*) - g) . e1, (eta(s*) - g) . e2, theta_eta)`` with ``g = 0``
        and its derivatives by eqs 5.73-5.74, which differentiate ``eta`` but not the
        rotating basis ``e_i`` (the ``theta' e_perp`` terms are dropped).
    """

    model: FloatingFrameModel
    curve: PlanarCurve
    speed: float = 0.03
    alpha3: float = 20.0
    Lambda: Any = field(default_factory=lambda: np.eye(3))
    L: Any = field(default_factory=lambda: np.diag([4.0, 10.0, 20.0]))
    s0: float = 0.0
    nodes: int = 8
    variant: str = "consistent"
    _aux: dict[str, Any] = field(init=False, repr=False, compare=False, default_factory=dict)

    def __post_init__(self) -> None:
        choice("variant", self.variant, ("consistent", "thesis"))
        want = "fixed" if self.variant == "consistent" else "body"
        if self.model.frame != want:
            raise ConfigError(f"the {self.variant} variant needs "
                              f"FloatingFrameModel(frame={want!r}), got frame="
                              f"{self.model.frame!r}")
        positive("speed", self.speed)
        positive("alpha3", self.alpha3)
        for name in ("Lambda", "L"):
            G = float_array(name, getattr(self, name))
            if G.shape != (3, 3) or not np.allclose(G, G.T) or \
                    np.min(np.linalg.eigvalsh(G)) <= 0:
                raise ConfigError(f"{name} must be a symmetric positive definite 3x3 matrix")
            object.__setattr__(self, name, G)
        m = self.model
        g4 = Groups.from_chapter5(m.alpha1, m.alpha2)
        basis = ModalBasis(alpha1=g4.alpha1, alpha2=g4.alpha2, alpha3=m.alpha3, n=m.n,
                           normalization="max")
        xq, wq = gauss_legendre(panels=1, order=self.nodes)
        U, W, P = m.shapes
        n = m.n
        H = np.zeros((3 * n, 3 * n))
        for j, Phi in enumerate((U, W, P)):
            H[j * n:(j + 1) * n, j * n:(j + 1) * n] = (Phi * m.weights) @ Phi.T
        xs = np.linspace(0.0, 1.0, 41)
        self._aux.update(x=xq, w=wq, W=basis.W(xq), W1=basis.W([1.0])[:, 0],
                         A=np.linalg.inv(m.stiffness + self.alpha3 * H), xs=xs,
                         Ws=basis.W(xs))
        if self.variant == "consistent":
            self._aux["blocks"] = m.rigid_blocks()

    # ------------------------------------------------------------------ pieces
    def target(self, t: float, theta: float | None = None
               ) -> tuple[NDArray[np.float64], ...]:
        """Desired rigid state and its derivatives (eqs 5.63, 5.73, 5.74).

        Parameters
        ----------
        t : float
            Time.
        theta : float, optional
            Current orientation: the ``"thesis"`` variant projects the target on the
            body basis ``e_i(theta)`` (default: the path's tangent angle).

        Returns
        -------
        xi_d, xi_d', xi_d'' : ndarray
            Target position and tangent angle, and their time derivatives.
        """
        return self._target(t, theta)[:3]

    def _target(self, t: float, theta: float | None) -> tuple[NDArray[np.float64], ...]:
        """:meth:`target` and the fixed-frame target point ``eta(s*)``, one evaluation."""
        s = self.s0 + self.speed * t
        h = 1e-4
        ev = self.curve.evaluate([s - h, s, s + h])
        th = np.unwrap(ev["theta"])
        d2 = np.asarray(self.curve.function(s)[2]).ravel()
        v = self.speed
        pos, vel, acc = ev["eta"][1], v * ev["deta"][1], v**2 * d2
        if self.variant == "thesis":
            a = th[1] if theta is None else float(theta)
            R = np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])  # rows e1, e2
            pos, vel, acc = R @ pos, R @ vel, R @ acc
        return (np.r_[pos, th[1]], np.r_[vel, v * (th[2] - th[0]) / (2 * h)],
                np.r_[acc, v**2 * (th[2] - 2 * th[1] + th[0]) / h**2], ev["eta"][1])

    @property
    def projection(self) -> dict[str, NDArray[np.float64]]:
        """Data of the quasi-static projection (copies).

        Returns
        -------
        dict
            ``x``, ``w``: Gauss nodes and weights of the desired deflection; ``W``: the
            deflection modes at the nodes; ``W1``: at the head; ``A``:
            ``(K_bar + alpha3 H)^-1`` of eq 5.76.
        """
        return {k: np.array(self._aux[k]) for k in ("x", "w", "W", "W1", "A")}

    def position(self, xi: NDArray[np.float64]) -> NDArray[np.float64]:
        """Fixed-frame position of the frame origin ``d``.

        Parameters
        ----------
        xi : ndarray
            ``(d1, d2, theta)`` in the variant's components.

        Returns
        -------
        ndarray, shape (2,)
            ``d`` (for the ``"thesis"`` variant ``d1 e1 + d2 e2``).
        """
        if self.variant == "consistent":
            return np.asarray(xi[:2], dtype=float)
        c, s = np.cos(xi[2]), np.sin(xi[2])
        return np.array([c * xi[0] - s * xi[1], s * xi[0] + c * xi[1]])

    def snapshot(self, xi: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        """Body shape at one placement: deflection and desired deflection along the axis.

        Parameters
        ----------
        xi : ndarray
            ``(d1, d2, theta)``.

        Returns
        -------
        dict
            ``X1`` (41 points), ``w`` (quasi-static deflection), ``w_desired`` (the
            substrate's offset from the undeformed axis, eq 5.63) and ``centreline``
            (fixed-frame points of the deformed axis, shape (41, 2)).
        """
        m, aux = self.model, self._aux
        q = self.deformation(xi)
        n, th = m.n, xi[2]
        e1 = np.array([np.cos(th), np.sin(th)])
        e2 = np.array([-np.sin(th), np.cos(th)])
        xs = aux["xs"]
        P = self.position(xi)[None, :] + (xs - m.delta)[:, None] * e1[None, :]
        s_bar = np.array([self.curve.closest(p) for p in P])
        wd = (self.curve.point(s_bar) - P) @ e2
        w = aux["Ws"].T @ q[n:2 * n]
        u = np.cos(np.outer(xs, np.arange(1, n + 1)) * np.pi) @ q[:n]
        line = P + u[:, None] * e1[None, :] + w[:, None] * e2[None, :]
        return {"X1": xs, "w": w, "w_desired": wd, "centreline": line}

    def deformation(self, xi: NDArray[np.float64]) -> NDArray[np.float64]:
        """Quasi-static deformation of eq 5.76 for rigid coordinates ``xi``.

        Parameters
        ----------
        xi : ndarray
            ``(d1, d2, theta)``.

        Returns
        -------
        ndarray
            Amplitudes ``(q_u, q_w, q_psi)``.
        """
        m, aux = self.model, self._aux
        th = xi[2]
        e1 = np.array([np.cos(th), np.sin(th)])
        e2 = np.array([-np.sin(th), np.cos(th)])
        P = self.position(xi)[None, :] + (aux["x"] - m.delta)[:, None] * e1[None, :]
        guess = aux.get("s_bar")
        if guess is None:
            s_bar = np.array([self.curve.closest(p) for p in P])
        else:
            s_bar = self.curve.closest_many(P, start=guess)
        aux["s_bar"] = s_bar
        wd = (self.curve.point(s_bar) - P) @ e2
        f = np.zeros(3 * m.n)
        f[m.n:2 * m.n] = aux["W"] @ (aux["w"] * wd)
        return np.asarray(aux["A"] @ (self.alpha3 * f))

    def head(self, xi: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Head position: the deformed axis point at ``X1 = delta``.

        Parameters
        ----------
        xi : ndarray
            ``(d1, d2, theta)``.
        q : ndarray
            Deformation amplitudes.

        Returns
        -------
        ndarray, shape (2,)
            ``d + u(1) e1 + w(1) e2``.
        """
        th, n = xi[2], self.model.n
        e1 = np.array([np.cos(th), np.sin(th)])
        e2 = np.array([-np.sin(th), np.cos(th)])
        u1 = np.cos(np.arange(1, n + 1) * np.pi) @ q[:n]
        return np.asarray(self.position(xi) + u1 * e1 + (self._aux["W1"] @ q[n:2 * n]) * e2)

    # ------------------------------------------------------------------ symbolic plant
    @property
    def _symbolic(self) -> SymbolicScenario:
        """The CasADi expressions of this scenario (built once, cached)."""
        sym = self._aux.get("symbolic")
        if sym is None:
            sym = self._aux["symbolic"] = SymbolicScenario(self)
        return sym

    @property
    def _fused(self) -> FusedPlant:
        """The fused plant and its integrators (built once, cached)."""
        fused = self._aux.get("fused")
        if fused is None:
            fused = self._aux["fused"] = FusedPlant(self)
        return fused

    def _position_expr(self, xi: Any) -> Any:
        """:meth:`position` for a CasADi ``xi``."""
        return self._symbolic.position(xi)

    def _quasi_static_expr(self, xi: Any, s_star: Any, newton_steps: int, *,
                           implicit: bool = False) -> tuple[Any, Any, Any]:
        """Eq 5.76 for CasADi ``xi`` and ``s*``: ``(q, head, s_bar)``
        (:meth:`SymbolicScenario.deformation`)."""
        return self._symbolic.deformation(xi, s_star, newton_steps, implicit=implicit)

    def quasi_static(self, *, newton_steps: int = NEWTON_STEPS,
                     derivatives: str = "implicit") -> ca.Function:
        """Symbolic quasi-static deformation and head position, ``(xi, s*) -> (q, head)``.

        The closest points ``s_bar(X1)`` of the quadrature nodes are ``newton_steps``
        safeguarded Newton iterations started from ``s* + (X1 - delta) / |eta'(s*)|``
        (the target shifted back along the body), so the deformation is an explicit
        expression with exact derivatives. Along a closed-loop run that starts 0.2 off
        the path it equals :meth:`deformation` (global scan, then Newton polish) to
        1e-12 (tested). Built once per ``newton_steps`` and ``derivatives`` and cached.

        Parameters
        ----------
        newton_steps : int
            Newton iterations for each closest point.
        derivatives : {"implicit", "unrolled"}
            ``"implicit"`` (default): only the last two iterations are differentiated,
            from a frozen iterate, so the first and second derivatives are those of
            the implicit function of ``(eta(s) - P) . eta'(s) = 0`` at the converged
            root and do not pass through the earlier iterations. ``"unrolled"``:
            derivatives of all ``newton_steps`` iterations (the form of the fused
            plant). The values agree to rounding.

        Returns
        -------
        casadi.Function
            ``q`` (amplitudes ``(q_u, q_w, q_psi)``, eq 5.76) and the head position.
        """
        return self._symbolic.function(newton_steps=newton_steps, derivatives=derivatives)

    def _target_expr(self, t: Any, theta: Any) -> tuple[Any, Any, Any, Any]:
        """:meth:`_target` for CasADi ``t`` and ``theta`` (:meth:`SymbolicScenario.target`)."""
        return self._symbolic.target(t, theta)

    def _plant(self) -> ca.Function:
        """The fused plant ``(t, y, p) -> (y', F, gamma, V, |e_head|^2, s_bar)`` (cached,
        :meth:`FusedPlant.plant`)."""
        return self._fused.plant()

    def _cvodes(self, rtol: float, atol: float, size: int) -> ca.Function:
        """A CVODES integrator of the fused plant with ``size`` outputs (cached,
        :meth:`FusedPlant.cvodes`)."""
        return self._fused.cvodes(rtol, atol, size)

    @staticmethod
    def _law_params(kind: str, tm: NDArray[np.float64] | None = None,
                    forces: NDArray[np.float64] | None = None,
                    states: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Rows of fused-plant parameters: one (passivity) or one per mesh interval
        (:meth:`FusedPlant.law_params`)."""
        return FusedPlant.law_params(kind, tm, forces, states)

    def _run_fused(self, ts: NDArray[np.float64], breaks: NDArray[np.float64],
                   P: NDArray[np.float64], y0: NDArray[np.float64], *, rtol: float,
                   atol: float, controller: str, progress: ProgressReporter
                   ) -> PathFollowingResult | None:
        """Integrate the fused plant with CVODES (:meth:`FusedPlant.run`); ``None`` if
        the projection check fails."""
        res, s_bar = self._fused.run(ts, breaks, P, y0, rtol=rtol, atol=atol,
                                     controller=controller, progress=progress)
        bad = self._projection_defect(res.xi, s_bar)
        if bad is not None:
            log.warning("the symbolic closest points leave the closest branch of %r at "
                        "t = %.6g; integrating the numerical plant with SciPy instead",
                        self.curve.name, ts[bad])
            return None
        return res

    def _plant_map(self, k: int) -> ca.Function:
        """The fused plant mapped over ``k`` output times (:meth:`FusedPlant.plant_map`)."""
        return self._fused.plant_map(k)

    def _projection_defect(self, xi: NDArray[np.float64], s_bar: NDArray[np.float64]
                           ) -> int | None:
        """First row whose symbolic closest points are not the closest points, if any
        (:meth:`FusedPlant.projection_defect`)."""
        return self._fused.projection_defect(xi, s_bar)

    def _rhs(self, t: float, y: NDArray[np.float64], force: Law | None = None
             ) -> tuple[Any, ...]:
        """Plant (eq 5.68 with eq 5.76) under the law 5.72 or another ``force`` law."""
        m = self.model
        xi, dxi = y[:3], y[3:6]
        q = self.deformation(xi)
        z = np.r_[xi, q]
        if self.variant == "consistent":  # the compact blocks (equal to rounding, tested)
            Mx, Cx = (np.asarray(a) for a in self._aux["blocks"](z, dxi))
        else:
            Mx = np.asarray(m.mass(z))[:3, :3]
            Cx = np.asarray(m.coriolis(z, np.r_[dxi, np.zeros(3 * m.n)]))[:3, :3]
        xd, dxd, ddxd, eta = self._target(t, xi[2])
        g, dg = xd - xi, dxd - dxi
        g[2] = (g[2] + np.pi) % (2 * np.pi) - np.pi
        if force is None:
            F = (Mx @ (ddxd + self.Lambda @ dg) + Cx @ (dxd + self.Lambda @ g)
                 + self.L @ (dg + self.Lambda @ g))
        else:
            F = np.asarray(force(t, xi, dxi, Mx, Cx), dtype=float).ravel()
        ddxi = np.linalg.solve(Mx, F - Cx @ dxi)
        beta = dg + self.Lambda @ g
        V = 0.5 * beta @ Mx @ beta + g @ self.Lambda @ self.L @ g
        eh = float(np.linalg.norm(eta - self.head(xi, q)))
        return np.r_[dxi, ddxi, F @ F, eh**2], F, q, g, V, eh

    def _collect(self, ts: NDArray[np.float64], Y: NDArray[np.float64],
                 force: Law | None, controller: str) -> PathFollowingResult:
        self._aux.pop("s_bar", None)
        rows = [self._rhs(float(t), y, force) for t, y in zip(ts, Y, strict=True)]
        return PathFollowingResult(t=ts, xi=Y[:, :3], head_error=np.array([r[5] for r in rows]),
                                   orientation_error=np.array([r[3][2] for r in rows]),
                                   force=np.array([r[1] for r in rows]),
                                   lyapunov=np.array([r[4] for r in rows]),
                                   effort=float(Y[-1, 6]),
                                   integrated_head_error=float(Y[-1, 7]),
                                   controller=controller)

    def simulate(self, t_end: float, *, samples: int = 201,
                 xi0: NDArray[np.float64] | None = None, rtol: float = 1e-7,
                 t_eval: ArrayLike | None = None, integrator: str = "cvodes",
                 progress: Progress | None = None) -> PathFollowingResult:
        """Closed-loop simulation from rest.

        Parameters
        ----------
        t_end : float
            Horizon.
        samples : int
            Output times (equally spaced), unless ``t_eval`` is given.
        xi0 : ndarray, optional
            Initial rigid coordinates (default: on the target).
        rtol : float
            Integrator tolerance (absolute tolerance ``rtol * 1e-2``).
        t_eval : array_like, optional
            Output times in ``[0, t_end]`` (increasing, starting at 0).
        integrator : {"cvodes", "scipy"}
            ``"cvodes"``: the fused symbolic plant under CasADi's CVODES (BDF, exact
            Jacobian), built once per scenario; ``"scipy"``: the numerical plant under
            SciPy's BDF (finite-difference Jacobian), the independent reference. They
            agree to the integrator tolerance (tested).
        progress : callable, optional
            Called with the fraction of the horizon done (increasing, ending at 1);
            cheap, for a progress bar.

        Returns
        -------
        PathFollowingResult
            Trajectory, errors and forces; the effort and the integrated squared head
            error are integrated with the state.

        Raises
        ------
        SolverError
            If the integrator fails.
        """
        positive("t_end", t_end)
        choice("integrator", integrator, INTEGRATORS)
        xi = self.target(0.0)[0] if xi0 is None else np.asarray(xi0, dtype=float)
        ts = self._output_times(t_end, samples, t_eval)
        y0 = np.r_[xi, 0, 0, 0, 0, 0]
        report = ProgressReporter(progress, float(ts[-1]))
        if integrator == "cvodes":
            res = self._run_fused(ts, np.array([0.0, ts[-1]]), self._law_params("passivity"),
                                  y0, rtol=rtol, atol=rtol * 1e-2, controller="passivity",
                                  progress=report)
            if res is not None:
                return res
        from scipy.integrate import solve_ivp

        self._aux.pop("s_bar", None)

        def rhs(t: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
            report(t)
            return np.asarray(self._rhs(t, y)[0])

        sol = solve_ivp(rhs, (0.0, t_end), y0, method="BDF", t_eval=ts, rtol=rtol,
                        atol=rtol * 1e-2)
        if not sol.success:
            raise SolverError(f"closed-loop integration failed: {sol.message}",
                              status="integrator_failed")
        report(ts[-1])
        return self._collect(sol.t, sol.y.T, None, "passivity")

    @staticmethod
    def _output_times(t_end: float, samples: int, t_eval: ArrayLike | None
                      ) -> NDArray[np.float64]:
        if t_eval is None:
            return np.linspace(0.0, t_end, count("samples", samples, minimum=2))
        ts = np.asarray(t_eval, dtype=float).ravel()
        if ts.size < 2 or ts[0] != 0.0 or np.any(np.diff(ts) <= 0) or ts[-1] > t_end * (
                1 + 1e-12):
            raise ConfigError("t_eval must increase from 0 and stay within t_end")
        return ts

    def replay(self, mesh: ArrayLike, forces: ArrayLike, *,
               xi0: NDArray[np.float64] | None = None, samples: int = 201,
               rtol: float = 1e-9, t_eval: ArrayLike | None = None,
               integrator: str = "cvodes", progress: Progress | None = None
               ) -> PathFollowingResult:
        """Open-loop simulation of the plant under piecewise-constant forces.

        The plant is the one :meth:`simulate` closes the loop on (eq 5.76), integrated
        with the forces as a parameter that jumps at the mesh points (the integrator
        restarts there), so an optimised force schedule is scored exactly as the
        passivity law is.

        Parameters
        ----------
        mesh : array_like, shape (N + 1,)
            Interval boundaries, from 0.
        forces : array_like, shape (N, 3)
            ``(f1, f2, f3)`` on each interval.
        xi0 : ndarray, optional
            Initial rigid coordinates (default: on the target), at rest.
        samples : int
            Output times (equally spaced), unless ``t_eval`` is given.
        rtol : float
            Integrator tolerance (absolute tolerance ``rtol * 1e-3``).
        t_eval : array_like, optional
            Output times.
        integrator : {"cvodes", "scipy"}
            As in :meth:`simulate` (``"scipy"`` uses its explicit DOP853 method here, one
            solve per mesh interval).
        progress : callable, optional
            Called with the fraction of the horizon done.

        Returns
        -------
        PathFollowingResult
            Trajectory and errors (``controller = "optimal"``).

        Raises
        ------
        SolverError
            If the integrator fails.
        """
        choice("integrator", integrator, INTEGRATORS)
        tm, Fk = self._check_schedule(mesh, forces)

        def law(k: int) -> Law:
            return lambda t, xi, dxi, Mx, Cx: Fk[k]

        return self._run_schedule(tm, law, self._law_params("replay", tm, Fk), xi0=xi0,
                                  samples=samples, rtol=rtol, t_eval=t_eval,
                                  method="DOP853", name="optimal", integrator=integrator,
                                  progress=progress)

    def track(self, mesh: ArrayLike, states: ArrayLike, forces: ArrayLike, *,
              xi0: NDArray[np.float64] | None = None, samples: int = 201,
              rtol: float = 1e-8, t_eval: ArrayLike | None = None,
              integrator: str = "cvodes", progress: Progress | None = None
              ) -> PathFollowingResult:
        """Feedforward forces plus the passivity law around a reference trajectory.

        ``F = F_ff + mu_Mx Lambda gamma' + mu_Cx Lambda gamma + L (gamma' + Lambda gamma)``
        with ``gamma = xi_r - xi``: eq 5.72 with the target replaced by the reference
        ``xi_r(t)`` (cubic Hermite through the reference's mesh states and rates) and
        its inversion ``mu_Mx xi_r'' + mu_Cx xi_r'`` replaced by the feedforward
        ``F_ff``. On the reference the feedback vanishes, so the effort is the
        feedforward's; off it, the error obeys eq 5.75's structure and decays.

        Parameters
        ----------
        mesh : array_like, shape (N + 1,)
            Interval boundaries, from 0.
        states : array_like, shape (N + 1, 6)
            Reference ``(xi, xi')`` at the mesh points (an OCP's node states).
        forces : array_like, shape (N, 3)
            Feedforward on each interval.
        xi0 : ndarray, optional
            Initial rigid coordinates (default: on the target), at rest.
        samples : int
            Output times (equally spaced), unless ``t_eval`` is given.
        rtol : float
            Integrator tolerance (absolute tolerance ``rtol * 1e-3``).
        t_eval : array_like, optional
            Output times.
        integrator : {"cvodes", "scipy"}
            As in :meth:`simulate` (``"scipy"``: one BDF solve per mesh interval).
        progress : callable, optional
            Called with the fraction of the horizon done.

        Returns
        -------
        PathFollowingResult
            Trajectory and errors (``controller = "optimal"``).

        Raises
        ------
        SolverError
            If the integrator fails.
        """
        choice("integrator", integrator, INTEGRATORS)
        tm, Fk = self._check_schedule(mesh, forces)
        X = np.asarray(states, dtype=float)
        if X.shape != (tm.size, 6) or not np.all(np.isfinite(X)):
            raise ConfigError(f"states must be finite with shape ({tm.size}, 6), "
                              f"got {X.shape}")
        lam, L = self.Lambda, self.L
        cache: dict[str, Any] = {}

        def law(k: int) -> Law:
            if not cache:
                from scipy.interpolate import CubicHermiteSpline

                cache["ref"] = CubicHermiteSpline(tm, X[:, :3], X[:, 3:])
                cache["dref"] = cache["ref"].derivative()

            def f(t: float, xi: Any, dxi: Any, Mx: Any, Cx: Any) -> Any:
                g, dg = cache["ref"](t) - xi, cache["dref"](t) - dxi
                return Fk[k] + Mx @ (lam @ dg) + Cx @ (lam @ g) + L @ (dg + lam @ g)
            return f

        return self._run_schedule(tm, law, self._law_params("track", tm, Fk, X), xi0=xi0,
                                  samples=samples, rtol=rtol, t_eval=t_eval, method="BDF",
                                  name="optimal", integrator=integrator, progress=progress)

    @staticmethod
    def _check_schedule(mesh: ArrayLike, forces: ArrayLike
                        ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        tm = np.asarray(mesh, dtype=float).ravel()
        Fk = np.asarray(forces, dtype=float)
        if tm.size < 2 or tm[0] != 0.0 or np.any(np.diff(tm) <= 0):
            raise ConfigError("mesh must increase from 0")
        if Fk.shape != (tm.size - 1, 3) or not np.all(np.isfinite(Fk)):
            raise ConfigError(f"forces must be finite with shape ({tm.size - 1}, 3), "
                              f"got {Fk.shape}")
        return tm, Fk

    def _run_schedule(self, tm: NDArray[np.float64], law: Callable[[int], Law],
                      params: NDArray[np.float64], *, xi0: NDArray[np.float64] | None,
                      samples: int, rtol: float, t_eval: ArrayLike | None, method: str,
                      name: str, integrator: str, progress: Progress | None
                      ) -> PathFollowingResult:
        """Integrate a schedule: the fused plant with ``params[k]`` on interval ``k``
        (CVODES), or the numerical plant under ``law(k)`` with one SciPy solve per
        interval (the forces jump at the mesh points)."""
        ts = self._output_times(float(tm[-1]), samples, t_eval)
        y = np.r_[self.target(0.0)[0] if xi0 is None else np.asarray(xi0, dtype=float),
                  0, 0, 0, 0, 0]
        report = ProgressReporter(progress, float(ts[-1]))
        if integrator == "cvodes":
            res = self._run_fused(ts, tm, params, y, rtol=rtol, atol=rtol * 1e-3,
                                  controller=name, progress=report)
            if res is not None:
                return res
        from scipy.integrate import solve_ivp

        self._aux.pop("s_bar", None)
        out = np.empty((ts.size, y.size))
        out[0] = y
        for k in range(tm.size - 1):
            a, b = tm[k], tm[k + 1]
            if a >= ts[-1]:
                break
            inside = ts[(ts > a) & (ts <= b)]
            fk = law(k)
            sol = solve_ivp(lambda t, yy, f=fk: self._rhs(t, yy, f)[0], (a, b), y,
                            method=method, t_eval=np.unique(np.r_[inside, b]), rtol=rtol,
                            atol=rtol * 1e-3)
            if not sol.success:
                raise SolverError(f"simulation under the force schedule failed on "
                                  f"[{a:g}, {b:g}]: {sol.message}",
                                  status="integrator_failed")
            if inside.size:
                out[np.searchsorted(ts, inside)] = sol.y.T[:inside.size]
            y = sol.y[:, -1]
            report(b)

        def whole(t: float, xi: Any, dxi: Any, Mx: Any, Cx: Any) -> Any:
            k = int(np.clip(np.searchsorted(tm, t, side="right") - 1, 0, tm.size - 2))
            return law(k)(t, xi, dxi, Mx, Cx)

        report(ts[-1])
        return self._collect(ts, out, whole, name)
