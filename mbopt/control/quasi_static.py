"""Symbolic quasi-static deformation of the path-following scenario (eq 5.76).

CasADi expressions of the pieces of :class:`mbopt.control.passivity.PathFollowing`
that the fused plant and the head-force OCP differentiate: the fixed-frame position of
the frame origin, the target and its derivatives, and the quasi-static deformation with
the head position, whose closest points are unrolled safeguarded Newton iterations
(optionally differentiated only through the last iterations, from a frozen iterate: the
implicit-function derivatives of the optimality condition).
"""

from __future__ import annotations

from typing import Any, Protocol

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt._validate import choice, count
from mbopt.geometry.curves import PlanarCurve
from mbopt.models.floating import FloatingFrameModel

__all__ = [
    "CLOSEST_POINT_DERIVATIVES",
    "NEWTON_STEPS",
    "PathScenario",
    "SymbolicScenario",
    "expand",
    "mod_2pi",
]


class PathScenario(Protocol):
    """What the symbolic pieces and the fused plant read from a path-following scenario
    (:class:`mbopt.control.passivity.PathFollowing` is one); declared here so that these
    lower modules do not depend on the class that uses them."""

    @property
    def model(self) -> FloatingFrameModel:
        """The floating-frame model."""

    @property
    def curve(self) -> PlanarCurve:
        """The substrate path."""

    @property
    def variant(self) -> str:
        """``"consistent"`` or ``"thesis"``."""

    @property
    def speed(self) -> float:
        """Target speed along the path."""

    @property
    def s0(self) -> float:
        """Start of the target on the path."""

    @property
    def alpha3(self) -> float:
        """Leg stiffness."""

    @property
    def Lambda(self) -> NDArray[np.float64]:
        """Gain of the law's sliding variable."""

    @property
    def L(self) -> NDArray[np.float64]:
        """Damping gain of the law."""

    @property
    def _aux(self) -> dict[str, Any]:
        """Shared quadrature data and cached functions."""

#: Newton iterations of the symbolic closest points of the fused plant (the OCP's default).
NEWTON_STEPS = 6

#: Ways :meth:`SymbolicScenario.function` differentiates the closest points.
CLOSEST_POINT_DERIVATIVES = ("implicit", "unrolled")

# Newton iterations differentiated in the implicit form, from a frozen iterate: at a
# converged root one gives the exact first derivatives of s_bar (the implicit-function
# theorem on the optimality condition), two also the exact second derivatives (Newton's
# map has zero slope at the root), which Ipopt's exact Hessian needs.
_IMPLICIT_STEPS = 2


def expand(fun: ca.Function) -> ca.Function:
    """``fun`` as an SX function when it can be expanded (interpolants cannot).

    Parameters
    ----------
    fun : casadi.Function
        An MX function.

    Returns
    -------
    casadi.Function
        ``fun.expand()``, or ``fun`` itself when it holds MX-only primitives (the
        interpolants of a sampled curve).
    """
    try:
        return fun.expand()
    except RuntimeError:  # pragma: no cover - MX-only primitives (sampled curves)
        return fun


def _frozen(s: Any, bound: float) -> Any:
    """``s`` rounded to a multiple of ``2**-k`` (``2**k bound < 2**50``): a value within
    ``2e-15 max(bound, 1)`` of ``s`` that every derivative treats as a constant.

    CasADi's ``stop_diff`` wraps an MX call, which SX expansion does not differentiate;
    ``floor`` has zero derivative in both SX and MX, so the derivative graph stops here
    and the expression stays expandable.
    """
    scale = 2.0 ** (50 - int(np.ceil(np.log2(max(abs(bound), 1.0)))))
    return ca.floor(s * scale + 0.5) / scale


def mod_2pi(x: Any) -> Any:
    """``x mod 2 pi`` in ``[0, 2 pi)``, as numpy's ``%`` computes it.

    Parameters
    ----------
    x : casadi.SX, casadi.MX, casadi.DM or float
        An angle or an expression of one.

    Returns
    -------
    casadi.SX, casadi.MX, casadi.DM or float
        ``x - 2 pi floor(x / (2 pi))``, of the type of ``x``.
    """
    return x - 2 * np.pi * ca.floor(x / (2 * np.pi))


def _unwrap_correction(dd: Any) -> Any:
    """What :func:`numpy.unwrap` adds to a step ``dd`` (0 unless ``|dd| >= pi``)."""
    return ca.if_else(ca.fabs(dd) < np.pi, 0.0, mod_2pi(dd + np.pi) - np.pi - dd)


class SymbolicScenario:
    """CasADi expressions of a path-following scenario's kinematics and morphing.

    Parameters
    ----------
    follow : PathScenario
        The scenario: its model, curve, speed, start, variant, ``alpha3`` and the
        quadrature data of its projection (shared, not copied; functions built here are
        cached with it).
    """

    def __init__(self, follow: PathScenario) -> None:
        self.model, self.curve, self.variant = follow.model, follow.curve, follow.variant
        self.speed, self.s0, self.alpha3 = follow.speed, follow.s0, follow.alpha3
        self._aux = follow._aux

    def position(self, xi: Any) -> Any:
        """Fixed-frame position of the frame origin ``d`` for a CasADi ``xi``.

        Parameters
        ----------
        xi : casadi.MX or casadi.SX
            ``(d1, d2, theta)`` in the variant's components.

        Returns
        -------
        casadi.MX or casadi.SX
            ``d`` (for the ``"thesis"`` variant ``d1 e1 + d2 e2``).
        """
        if self.variant == "consistent":
            return xi[:2]
        c, s = ca.cos(xi[2]), ca.sin(xi[2])
        return ca.vertcat(c * xi[0] - s * xi[1], s * xi[0] + c * xi[1])

    def deformation(self, xi: Any, s_star: Any, newton_steps: int, *,
                    implicit: bool = False) -> tuple[Any, Any, Any]:
        """Eq 5.76 for CasADi ``xi`` and ``s*``.

        The closest points of the quadrature nodes are ``newton_steps`` safeguarded
        Newton iterations on ``(eta(s) - P) . eta'(s) = 0`` from
        ``s* + (X1 - delta) / |eta'(s*)|``, clipped to the curve's range. With
        ``implicit``, the iterate before the last two iterations is frozen (no
        derivatives pass): the value is the same converged root, and its first and
        second derivatives are those of the implicit function defined by the optimality
        condition, instead of derivatives of every unrolled iteration.

        Parameters
        ----------
        xi : casadi.MX
            Rigid coordinates ``(d1, d2, theta)``.
        s_star : casadi.MX
            Target's path coordinate.
        newton_steps : int
            Newton iterations for each closest point.
        implicit : bool
            Differentiate only the last iterations, from a frozen iterate.

        Returns
        -------
        q, head, s_bar : casadi.MX
            Amplitudes ``(q_u, q_w, q_psi)``, head position and the closest points.
        """
        m, aux, curve = self.model, self._aux, self.curve
        n = m.n
        th = xi[2]
        e1 = ca.vertcat(ca.cos(th), ca.sin(th))
        e2 = ca.vertcat(-ca.sin(th), ca.cos(th))
        d = self.position(xi)
        speed = curve.function(s_star)[5]
        bound = max(abs(curve.s_min), abs(curve.s_max))
        last = min(_IMPLICIT_STEPS, newton_steps)  # the differentiated iterations

        def newton(s: Any, P: Any) -> Any:
            e, d1, d2 = curve.function(s)[:3]
            r = e - P
            s = s - ca.dot(r, d1) / (ca.dot(d1, d1) + ca.dot(r, d2))
            return ca.fmin(ca.fmax(s, curve.s_min), curve.s_max)

        wd, s_bar = [], []
        for X1 in aux["x"]:
            P = d + (float(X1) - m.delta) * e1
            s = s_star + (float(X1) - m.delta) / speed
            for k in range(newton_steps):
                if implicit and k == newton_steps - last:
                    s = _frozen(s, bound)
                s = newton(s, P)
            wd.append(ca.dot(curve.function(s)[0] - P, e2))
            s_bar.append(s)
        fw = ca.mtimes(ca.DM(aux["W"]), ca.DM(aux["w"]) * ca.vertcat(*wd))
        f = ca.vertcat(ca.MX.zeros(n), fw, ca.MX.zeros(n))
        q = ca.mtimes(ca.DM(aux["A"]), self.alpha3 * f)
        u1 = ca.dot(ca.DM(np.cos(np.arange(1, n + 1) * np.pi)), q[:n])
        w1 = ca.dot(ca.DM(aux["W1"]), q[n:2 * n])
        return q, d + u1 * e1 + w1 * e2, ca.vertcat(*s_bar)

    def function(self, *, newton_steps: int = NEWTON_STEPS,
                 derivatives: str = "implicit") -> ca.Function:
        """The deformation as a function ``(xi, s*) -> (q, head)`` (cached).

        Parameters
        ----------
        newton_steps : int
            Newton iterations for each closest point.
        derivatives : {"implicit", "unrolled"}
            ``"implicit"``: only the last two iterations are differentiated, from a
            frozen iterate; ``"unrolled"``: derivatives of all the iterations.

        Returns
        -------
        casadi.Function
            ``q`` (amplitudes ``(q_u, q_w, q_psi)``, eq 5.76) and the head position.
        """
        steps = count("newton_steps", newton_steps, minimum=1, maximum=50)
        choice("derivatives", derivatives, CLOSEST_POINT_DERIVATIVES)
        key = f"quasi_static {steps} {derivatives}"
        if key not in self._aux:
            xi, s_star = ca.MX.sym("xi", 3), ca.MX.sym("s_star")
            q, head, _ = self.deformation(xi, s_star, steps,
                                          implicit=derivatives == "implicit")
            self._aux[key] = expand(ca.Function("quasi_static", [xi, s_star], [q, head],
                                                 ["xi", "s_star"], ["q", "head"]))
        fun: ca.Function = self._aux[key]
        return fun

    def target(self, t: Any, theta: Any) -> tuple[Any, Any, Any, Any]:
        """The target and its derivatives for CasADi ``t`` and ``theta``.

        The same difference quotients of the tangent angle as the numerical target of
        :meth:`mbopt.control.passivity.PathFollowing.target` (unwrapped as
        :func:`numpy.unwrap` does).

        Parameters
        ----------
        t : casadi.MX
            Time.
        theta : casadi.MX
            Current orientation (used by the ``"thesis"`` variant).

        Returns
        -------
        xi_d, xi_d', xi_d'', eta : casadi.MX
            Target, its time derivatives and the fixed-frame target point ``eta(s*)``.
        """
        s = self.s0 + self.speed * t
        h = 1e-4
        fun = self.curve.function
        t0, t1, t2 = (fun(s + k * h)[3] for k in (-1, 0, 1))
        c1 = _unwrap_correction(t1 - t0)
        c2 = c1 + _unwrap_correction(t2 - t1)
        th1, th2 = t1 + c1, t2 + c2
        e, d1, d2 = fun(s)[:3]
        v = self.speed
        pos, vel, acc = e, v * d1, v**2 * d2
        if self.variant == "thesis":
            c, sn = ca.cos(theta), ca.sin(theta)
            R = ca.vertcat(ca.horzcat(c, sn), ca.horzcat(-sn, c))  # rows e1, e2
            pos, vel, acc = R @ pos, R @ vel, R @ acc
        return (ca.vertcat(pos, th1), ca.vertcat(vel, v * (th2 - t0) / (2 * h)),
                ca.vertcat(acc, v**2 * (th2 - 2 * th1 + t0) / h**2), e)
