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
the projection check in :mod:`mbopt.control.fused_plant`. :class:`PathFollowing` is
built in three layers: its geometry (the target, the closest points, the quasi-static
deformation: :class:`mbopt.control.follow_geometry.PathGeometry`), its plant (the
numerical and the fused plant, the runs of a force schedule:
:class:`mbopt.control.follow_plant.PathPlant`), and, in this module, the scenario's
fields and the passivity law with the public runs (:meth:`PathFollowing.simulate`,
:meth:`PathFollowing.replay`, :meth:`PathFollowing.track`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import choice, float_array, positive
from mbopt.beam.groups import Groups
from mbopt.beam.modes import ModalBasis
from mbopt.beam.quadrature import gauss_legendre
from mbopt.control.follow_plant import Law, PathPlant
from mbopt.control.follow_result import PathFollowingResult, Progress, ProgressReporter
from mbopt.control.quasi_static import CLOSEST_POINT_DERIVATIVES as CLOSEST_POINT_DERIVATIVES
from mbopt.errors import ConfigError, SolverError
from mbopt.geometry.curves import PlanarCurve
from mbopt.models.floating import FloatingFrameModel
from mbopt.models.legs import piece_nodes

__all__ = ["INTEGRATORS", "LEG_NODES_MIN", "PathFollowing", "PathFollowingResult",
           "Progress"]

#: Fewest Gauss points on each piece of a per-segment leg field (the projection of the
#: desired deflection has ``max(LEG_NODES_MIN, ceil(nodes / pieces))`` on each).
LEG_NODES_MIN = 4

#: Integrators of :meth:`PathFollowing.simulate`, ``replay`` and ``track``.
INTEGRATORS = ("cvodes", "scipy")


@dataclass(frozen=True)
class PathFollowing(PathPlant):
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
        Leg stiffness of the quasi-static morphing (thesis: 20 or 0.5). With per-segment
        legs (``model.legs``) it must be their mean, and the field's own ``H(c)`` and
        ``f_q(c)`` replace ``alpha3 H`` and ``alpha3 f_q`` in eq 5.76.
    Lambda, L : array_like, shape (3, 3)
        Gains (thesis: identity and diag(4, 10, 20)).
    s0 : float
        Start of the target on the path.
    nodes : int
        Gauss points for the projection of the desired deflection (with per-segment
        legs, ``max(4, ceil(nodes / pieces))`` on each piece of the field).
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
        xs = np.linspace(0.0, 1.0, 41)
        xq, wq, legs = self._legs()
        self._aux.update(x=xq, w=wq, W=basis.W(xq), W1=basis.W([1.0])[:, 0],
                         A=np.linalg.inv(m.stiffness + legs), xs=xs, Ws=basis.W(xs))
        if self.variant == "consistent":
            self._aux["blocks"] = m.rigid_blocks()

    def _legs(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Nodes and weights of the desired deflection's projection, and the legs'
        stiffness in eq 5.76: ``alpha3 H`` for uniform legs; for a field, ``H(c)`` and
        Gauss nodes on each piece of the field, whose weights carry
        ``alpha3(X1) / alpha3`` (so ``alpha3 f_q`` below is ``f_q(c)``)."""
        m = self.model
        n = m.n
        if m.legs is None or m.leg_matrices is None:
            xq, wq = gauss_legendre(panels=1, order=self.nodes)
            H = np.zeros((3 * n, 3 * n))
            for j, Phi in enumerate(m.shapes):
                H[j * n:(j + 1) * n, j * n:(j + 1) * n] = (Phi * m.weights) @ Phi.T
            return xq, wq, self.alpha3 * H
        legs = m.legs
        if not np.isclose(self.alpha3, legs.mean, rtol=1e-12, atol=0.0):
            raise ConfigError(f"alpha3 must be the mean {legs.mean:.12g} of the model's "
                              f"legs (a per-segment field), got {self.alpha3:.12g}")
        bp = legs.breakpoints
        order = max(LEG_NODES_MIN, -(-self.nodes // (bp.size - 1)))
        xq, wq = piece_nodes(bp, panels=1, order=order)
        return xq, wq * (legs(xq) / self.alpha3), m.leg_matrices.stiffness()

    # ------------------------------------------------------------------ the law
    def _passivity_force(self, Mx: Any, Cx: Any, g: Any, dg: Any, dxd: Any,
                         ddxd: Any) -> Any:
        """Eq 5.72: the force of the passivity-based law for the rigid blocks ``Mx``,
        ``Cx``, the error ``g = xi_d - xi``, its rate ``dg`` and the target's rates."""
        return (Mx @ (ddxd + self.Lambda @ dg) + Cx @ (dxd + self.Lambda @ g)
                + self.L @ (dg + self.Lambda @ g))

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
