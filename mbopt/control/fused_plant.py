"""The fused CasADi plant of the path-following scenario and its CVODES integration.

The closest points (unrolled Newton steps, :class:`~mbopt.control.quasi_static.
SymbolicScenario`), the target, the rigid blocks and the law are one CasADi function of
``(t, y, p)``, whose parameters ``p`` select the law (passivity, open-loop schedule,
tracking) and carry the current interval's feedforward and reference. CVODES
integrates it (BDF, exact Jacobian) in a pseudo-time mapped to each block of equal
output intervals, so a few integrators, built once per scenario and tolerance, serve
every run; CVODES restarts only at mesh points, where the spacing of the outputs
changes, and every 64 outputs. :meth:`FusedPlant.projection_defect` checks the
symbolic closest points of a run against a Newton polish and a global scan.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt.control.follow_result import PathFollowingResult, ProgressReporter
from mbopt.control.quasi_static import (
    NEWTON_STEPS,
    PathScenario,
    SymbolicScenario,
    expand,
    mod_2pi,
)
from mbopt.errors import SolverError

__all__ = ["P_FF", "FusedPlant"]

# CVODES runs at this fraction of the requested tolerances. At equal nominal tolerances
# its global error on the 30-unit test run is 20x that of SciPy's BDF in the state
# (3e-7 against 1e-8 at rtol 1e-7, against a rtol 1e-12 reference); at 1/100 of them it
# is below SciPy's in every output (2e-9 in the state, 4e-8 relative in the effort
# against SciPy's 2e-6; tests/test_follow.py), for about 30 % more steps.
_CVODES_TIGHTER = 1e-2

# Output intervals per call of the CVODES integrators (CVODES restarts between calls):
# a run of equal intervals is cut into blocks of these sizes, largest first.
_BLOCKS = (64, 16, 4, 1)

# Parameters of the fused plant: weight of the target (1: passivity law, 0: schedule),
# weight of the feedback, feedforward force, interval of the reference and its Hermite
# data (states and rates at both ends).
_P_TARGET, _P_FEEDBACK, _P_FF, _P_TA, _P_TB, _P_XA, _P_XB = 0, 1, 2, 5, 6, 7, 13
#: Column of the first of the three feedforward forces in a row of
#: :meth:`FusedPlant.law_params` (columns ``P_FF .. P_FF + 2``): a force added to the
#: law's output, e.g. a disturbance under the passivity law.
P_FF = _P_FF
_NP = 19


class FusedPlant:
    """The fused symbolic plant of a scenario, its integrators and their run loop.

    Built once per scenario (:class:`~mbopt.control.passivity.PathFollowing` holds
    one); the plant, the integrators and the mapped plants are built on first use and
    cached here.

    Parameters
    ----------
    follow : PathScenario
        The scenario (model, curve, gains, variant and projection data).
    """

    def __init__(self, follow: PathScenario) -> None:
        self.model, self.curve, self.variant = follow.model, follow.curve, follow.variant
        self.speed, self.s0 = follow.speed, follow.s0
        self.Lambda, self.L = follow.Lambda, follow.L
        self.symbolic = SymbolicScenario(follow)
        self._aux = follow._aux
        self._fun: ca.Function | None = None
        self._integrators: dict[str, ca.Function] = {}
        self._maps: dict[int, ca.Function] = {}

    def plant(self) -> ca.Function:
        """The fused plant ``(t, y, p) -> (y', F, gamma, V, |e_head|^2, s_bar)`` (cached).

        ``y = (xi, xi', int |F|^2, int |e_head|^2)``; ``p`` (19 numbers) selects the
        law: ``F = F_ff + mu_Mx (w_T xi_d'' + w_F Lambda g') + mu_Cx (w_T xi_d' +
        w_F Lambda g) + w_F L (g' + Lambda g)`` with ``g = w_T gamma + (1 - w_T)
        (xi_r - xi)``, the target error ``gamma`` (eq 5.72 for ``w_T = w_F = 1``) or the
        error from the cubic Hermite reference ``xi_r`` on ``[t_a, t_b]``. ``gamma``,
        ``V`` (eq 5.77) and the head error are the target's, whatever the law.

        Returns
        -------
        casadi.Function
            The plant, expanded to SX when possible.
        """
        if self._fun is not None:
            return self._fun
        m = self.model
        t, y, p = ca.MX.sym("t"), ca.MX.sym("y", 8), ca.MX.sym("p", _NP)
        xi, dxi = y[:3], y[3:6]
        q, head, s_bar = self.symbolic.deformation(xi, self.s0 + self.speed * t,
                                                   NEWTON_STEPS)
        z = ca.vertcat(xi, q)
        if self.variant == "consistent":
            Mx, Cx = self._aux["blocks"](z, dxi)
        else:
            Mx = m.mass(z)[:3, :3]
            Cx = m.coriolis(z, ca.vertcat(dxi, ca.MX.zeros(3 * m.n)))[:3, :3]
        xd, dxd, ddxd, eta = self.symbolic.target(t, xi[2])
        g = xd - xi
        g = ca.vertcat(g[:2], mod_2pi(g[2] + np.pi) - np.pi)
        dg = dxd - dxi
        lam, L = ca.DM(self.Lambda), ca.DM(self.L)
        wT, wF = p[_P_TARGET], p[_P_FEEDBACK]
        Xa, Xb = p[_P_XA:_P_XA + 6], p[_P_XB:_P_XB + 6]
        hr, x = p[_P_TB] - p[_P_TA], t - p[_P_TA]
        dl = (Xb[:3] - Xa[:3]) / hr
        c2 = (3 * dl - 2 * Xa[3:] - Xb[3:]) / hr
        c3 = (Xa[3:] + Xb[3:] - 2 * dl) / hr**2
        xr = ((c3 * x + c2) * x + Xa[3:]) * x + Xa[:3]
        dxr = (3 * c3 * x + 2 * c2) * x + Xa[3:]
        gr = wT * g + (1 - wT) * (xr - xi)
        dgr = wT * dg + (1 - wT) * (dxr - dxi)
        F = (p[_P_FF:_P_FF + 3] + ca.mtimes(Mx, wT * ddxd + wF * (lam @ dgr))
             + ca.mtimes(Cx, wT * dxd + wF * (lam @ gr)) + wF * (L @ (dgr + lam @ gr)))
        ddxi = ca.solve(Mx, F - ca.mtimes(Cx, dxi), "symbolicqr")
        beta = dg + lam @ g
        V = 0.5 * ca.bilin(Mx, beta, beta) + ca.bilin(ca.DM(self.Lambda @ self.L), g, g)
        e2 = ca.sumsqr(eta - head)
        self._fun = expand(ca.Function(
            "path_following_plant", [t, y, p],
            [ca.vertcat(dxi, ddxi, ca.sumsqr(F), e2), F, g, V, e2, s_bar],
            ["t", "y", "p"], ["ydot", "F", "gamma", "V", "e_head2", "s_bar"]))
        return self._fun

    def cvodes(self, rtol: float, atol: float, size: int) -> ca.Function:
        """A CVODES integrator of the fused plant with ``size`` outputs (cached).

        Pseudo-time ``tau`` runs over ``[0, 1]`` with outputs at ``j / size``; the
        parameters ``(t_a, h, p)`` map it to physical time ``t = t_a + h tau`` and set
        the plant's parameters, so one call advances the state through ``size`` equal
        output intervals under one law, and the integrators (``size`` in
        ``(64, 16, 4, 1)``) serve every run of this scenario at this tolerance. BDF,
        Jacobian by CasADi's AD; CVODES gets 1/100 of the requested tolerances.

        Parameters
        ----------
        rtol, atol : float
            Requested relative and absolute tolerances.
        size : int
            Output intervals per call.

        Returns
        -------
        casadi.Function
            The integrator (inputs ``x0`` and ``p = (t_a, h, plant parameters)``).
        """
        rtol, atol = float(rtol) * _CVODES_TIGHTER, float(atol) * _CVODES_TIGHTER
        key = f"{rtol!r} {atol!r} {size}"
        if key not in self._integrators:
            plant = self.plant()
            sym: Any = ca.SX.sym if plant.is_a("SXFunction") else ca.MX.sym
            tau, y, pp = sym("tau"), sym("y", 8), sym("p", 2 + _NP)
            ode = pp[1] * plant(pp[0] + pp[1] * tau, y, pp[2:])[0]
            self._integrators[key] = ca.integrator(
                "path_following", "cvodes", {"x": y, "p": pp, "t": tau, "ode": ode}, 0.0,
                list(np.arange(1, size + 1) / size),
                {"reltol": rtol, "abstol": atol, "disable_internal_warnings": True})
        return self._integrators[key]

    @staticmethod
    def law_params(kind: str, tm: NDArray[np.float64] | None = None,
                   forces: NDArray[np.float64] | None = None,
                   states: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Rows of fused-plant parameters: one (passivity) or one per mesh interval.

        Parameters
        ----------
        kind : {"passivity", "replay", "track"}
            The law.
        tm : ndarray, optional
            Mesh (``"replay"``, ``"track"``).
        forces : ndarray, optional
            Forces (feedforward) on each mesh interval.
        states : ndarray, optional
            Reference ``(xi, xi')`` at the mesh points (``"track"``).

        Returns
        -------
        ndarray, shape (K, 19)
            Parameters, row ``k`` on mesh interval ``k``.
        """
        if kind == "passivity":
            P = np.zeros((1, _NP))
            P[0, [_P_TARGET, _P_FEEDBACK, _P_TB]] = 1.0
            return P
        assert tm is not None and forces is not None
        P = np.zeros((tm.size - 1, _NP))
        P[:, _P_FF:_P_FF + 3] = forces
        P[:, _P_TA], P[:, _P_TB] = tm[:-1], tm[1:]
        if kind == "track":
            assert states is not None
            P[:, _P_FEEDBACK] = 1.0
            P[:, _P_XA:_P_XA + 6], P[:, _P_XB:_P_XB + 6] = states[:-1], states[1:]
        return P

    def run(self, ts: NDArray[np.float64], breaks: NDArray[np.float64],
            P: NDArray[np.float64], y0: NDArray[np.float64], *, rtol: float,
            atol: float, controller: str, progress: ProgressReporter
            ) -> tuple[PathFollowingResult, NDArray[np.float64]]:
        """Integrate the fused plant with CVODES.

        ``P[k]`` holds on ``[breaks[k], breaks[k + 1])``. The intervals between output
        times and breaks are grouped into runs of equal length under one law (equally
        spaced outputs of one law make a single run), and each run goes to the
        integrators in blocks of 64, 16, 4 and 1 intervals; CVODES restarts between
        blocks only.

        Parameters
        ----------
        ts : ndarray
            Output times, from 0.
        breaks : ndarray
            Mesh of the parameter rows.
        P : ndarray
            Parameter rows (:meth:`law_params`).
        y0 : ndarray, shape (8,)
            Initial state.
        rtol, atol : float
            Requested tolerances.
        controller : str
            Label of the result.
        progress : callable
            Called with the time reached.

        Returns
        -------
        result : PathFollowingResult
            The run.
        s_bar : ndarray, shape (len(ts), nodes)
            The symbolic closest points at the output times.

        Raises
        ------
        SolverError
            If CVODES fails.
        """
        stops = np.union1d(ts, breaks[breaks < ts[-1]])
        n = stops.size - 1
        h = np.diff(stops)
        k_of = np.clip(np.searchsorted(breaks, stops[:-1], side="right") - 1, 0, len(P) - 1)
        cut = np.flatnonzero((k_of[1:] != k_of[:-1])
                             | (np.abs(h[1:] - h[:-1]) > 1e-12 * h[:-1])) + 1
        X = np.empty((y0.size, n + 1))
        X[:, 0] = y0
        y: Any = y0
        for lo, hi in zip(np.r_[0, cut], np.r_[cut, n], strict=True):
            i = int(lo)
            while i < hi:
                size = next(k for k in _BLOCKS if k <= hi - i)
                a, b = float(stops[i]), float(stops[i + size])
                try:
                    xf = np.asarray(self.cvodes(rtol, atol, size)(
                        x0=y, p=np.r_[a, b - a, P[k_of[i]]])["xf"])
                except RuntimeError as exc:
                    msg = str(exc).strip().splitlines()[-1] if str(exc).strip() else "failed"
                    raise SolverError(f"integration of the path-following plant failed on "
                                      f"[{a:g}, {b:g}]: {msg}",
                                      status="integrator_failed") from None
                X[:, i + 1:i + size + 1] = xf
                y = xf[:, -1]
                i += size
                progress(b)
        out = X[:, np.searchsorted(stops, ts)].T
        k_ts = np.clip(np.searchsorted(breaks, ts, side="right") - 1, 0, len(P) - 1)
        _, Fo, g, V, e2, s_bar = (np.asarray(v) for v in
                                  self.plant_map(ts.size)(ts[None, :], out.T, P[k_ts].T))
        res = PathFollowingResult(t=ts, xi=out[:, :3], head_error=np.sqrt(e2.ravel()),
                                  orientation_error=g[2].copy(), force=Fo.T.copy(),
                                  lyapunov=V.ravel(), effort=float(out[-1, 6]),
                                  integrated_head_error=float(out[-1, 7]),
                                  controller=controller)
        return res, s_bar.T

    def plant_map(self, k: int) -> ca.Function:
        """The fused plant mapped over ``k`` output times (cached, a few sizes).

        Parameters
        ----------
        k : int
            Number of output times.

        Returns
        -------
        casadi.Function
            ``plant().map(k)``.
        """
        maps = self._maps
        if k not in maps:
            if len(maps) > 16:
                maps.clear()
            maps[k] = self.plant().map(k)
        return maps[k]

    def projection_defect(self, xi: NDArray[np.float64], s_bar: NDArray[np.float64]
                          ) -> int | None:
        """First row whose symbolic closest points are not the closest points, if any.

        Every row must survive a Newton polish (:meth:`PlanarCurve.closest_many` from
        ``s_bar`` moves it by at most 1e-9), and on up to 64 rows spread over the run no
        point of a 2001-point scan of the curve (the scan of :meth:`PlanarCurve.closest`)
        may be nearer than ``eta(s_bar)`` by more than 1e-9.

        Parameters
        ----------
        xi : ndarray, shape (N, 3)
            Rigid coordinates at the output times.
        s_bar : ndarray, shape (N, nodes)
            Their symbolic closest points.

        Returns
        -------
        int or None
            The first defective row, or ``None``.
        """
        m, curve = self.model, self.curve
        x = self._aux["x"] - m.delta
        th = xi[:, 2]
        e1 = np.stack([np.cos(th), np.sin(th)], axis=-1)
        if self.variant == "consistent":
            d = xi[:, :2]
        else:
            d = np.stack([e1[:, 0] * xi[:, 0] - e1[:, 1] * xi[:, 1],
                          e1[:, 1] * xi[:, 0] + e1[:, 0] * xi[:, 1]], axis=-1)
        pts = d[:, None, :] + x[None, :, None] * e1[:, None, :]
        sb = s_bar.reshape(-1)
        polished = curve.closest_many(pts.reshape(-1, 2), start=sb)
        bad = (np.abs(polished - sb) > 1e-9 * np.maximum(1.0, np.abs(sb))).reshape(s_bar.shape)
        rows = np.unique(np.linspace(0, len(xi) - 1, min(len(xi), 64)).astype(int))
        grid = self._aux.get("scan")
        if grid is None:
            grid = curve.point(np.linspace(curve.s_min, curve.s_max, 2001))
            self._aux["scan"] = grid
        P = pts[rows].reshape(-1, 2)
        d_sym = np.linalg.norm(curve.point(s_bar[rows].reshape(-1)) - P, axis=1)
        d_scan = np.sqrt(((P[:, None, :] - grid[None, :, :]) ** 2).sum(axis=2).min(axis=1))
        bad[rows] |= (d_scan < d_sym - 1e-9).reshape(len(rows), -1)
        first = np.flatnonzero(bad.any(axis=1))
        return int(first[0]) if first.size else None
