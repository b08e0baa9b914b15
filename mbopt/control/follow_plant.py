"""The plant of the path-following scenario: eq 5.68 with the quasi-static deformation
of eq 5.76, fused into one CasADi function under CVODES or evaluated numerically under
SciPy, and the runs of a schedule of forces.

:class:`PathPlant` is the second layer of :class:`mbopt.control.passivity.PathFollowing`:
it integrates the plant under a force law (the passivity law when none is given, which
:class:`~mbopt.control.passivity.PathFollowing` supplies), delegating the fused plant
to :mod:`mbopt.control.fused_plant` and the symbolic pieces to
:mod:`mbopt.control.quasi_static`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import count
from mbopt.control.follow_geometry import PathGeometry
from mbopt.control.follow_result import PathFollowingResult, Progress, ProgressReporter
from mbopt.control.fused_plant import FusedPlant
from mbopt.control.quasi_static import NEWTON_STEPS, SymbolicScenario
from mbopt.errors import ConfigError, SolverError

__all__ = ["Law", "PathPlant"]

log = logging.getLogger(__name__)

#: A force law ``(t, xi, xi', mu_Mx, mu_Cx) -> F``.
Law = Callable[[float, Any, Any, Any, Any], Any]


class PathPlant(PathGeometry):
    """Mixin: the plant of a path-following scenario and its integrators."""

    def _passivity_force(self, Mx: Any, Cx: Any, g: Any, dg: Any, dxd: Any,
                         ddxd: Any) -> Any:
        """The default force law (the passivity law, defined by the scenario class)."""
        raise NotImplementedError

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
            F = self._passivity_force(Mx, Cx, g, dg, dxd, ddxd)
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
