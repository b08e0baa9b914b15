"""The geometry of the path-following scenario: the target on the path, the closest
points, the quasi-static deformation (eq 5.76) and the head.

:class:`PathGeometry` is the first layer of :class:`mbopt.control.passivity.PathFollowing`
(its numerical pieces, evaluated at one placement of the rigid coordinates); the plant
(:mod:`mbopt.control.follow_plant`) integrates them, the law
(:mod:`mbopt.control.passivity`) closes the loop.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt.geometry.curves import PlanarCurve
from mbopt.models.floating import FloatingFrameModel

__all__ = ["PathGeometry"]


class PathGeometry:
    """Mixin: the target, the closest points and the quasi-static deformation of a
    path-following scenario (the fields are those of
    :class:`mbopt.control.passivity.PathFollowing`)."""

    model: FloatingFrameModel
    curve: PlanarCurve
    speed: float
    alpha3: float
    Lambda: Any
    L: Any
    s0: float
    nodes: int
    variant: str
    _aux: dict[str, Any]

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
