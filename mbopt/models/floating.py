"""Model B core: the floating-frame Lagrangian of chapter 5, derived symbolically.

The body's placement is a rigid motion ``x = d + R(theta) (X - delta E1)`` (eq 5.1) plus a
small Timoshenko deformation in the floating frame (eqs 5.5, 5.7)::

    chi(X1, X2) = d + R(theta) [ (X1 - delta + u - X2 psi) E1 + (w + X2) E2 ]

with ``u, w, psi`` expanded on modal bases (axial ``cos(i pi X1)``, and Timoshenko
modes on springs ``alpha3`` for ``w, psi``, as in Table 5.2).  The kinetic energy
``K = 1/2 int (|chi_0'|^2 + alpha2 |chi_1'|^2) dX1`` (``chi = chi_0 + X2 chi_1``; the
cross-section integrals of eq 5.21: ``int X2 dA = 0``, ``int X2^2 dA = I``) is built
in CasADi by Gauss quadrature, and the generalised mass matrix ``mu_M`` is its Hessian
in the generalised velocities, the Christoffel matrix ``mu_C`` follows from eq 5.36
by differentiation: nothing is typed entry by entry.

``frame="body"`` takes ``(d1, d2)`` as components of ``d`` in the rotating basis, as the
thesis does below eq 5.19 (this reproduces eq 5.30 pointwise in ``X1`` with
``epsilon = 1``, see the tests); ``frame="fixed"`` takes them in the fixed basis, the
consistent choice for path following, where the target position is given in the fixed
frame. Time is the physical time (the thesis's ``epsilon d/dtau`` is the physical rate
of the deformation amplitudes).

Chapter 5's groups are used: ``alpha1 = E/(kG)``, ``alpha2 = I/(A l^2)`` (Table 5.1:
10 and 1e-3); the strain energy is ``1/2 int alpha1 u'^2 + (w' - psi)^2 +
alpha1 alpha2 psi'^2`` (eqs 5.31, 5.32).

Legs per segment
----------------
``alpha3`` enters model B in two places: the modal basis (free-free Timoshenko modes on
springs ``alpha3``, Table 5.2) and the leg springs of the quasi-static morphing, eq 5.76
``(K_bar + alpha3 H) q = alpha3 f_q(q^d)``, which is ``dV/dq = 0`` for the strain energy
plus the legs' potential ``1/2 int alpha3 (u^2 + (w - w_d)^2 + psi^2) dX1`` with the
desired deflection ``w_d`` of eq 5.63: ``H = int Phi Phi^T dX1`` (block diagonal over
``Phi = U, W, P``) and ``f_q = (0, int W w_d dX1, 0)``. The rigid equations (eq 5.68,
``mu_Mx xi'' + mu_Cx xi' = F``) carry the head force only; the legs reach the frame
through the deformation ``q`` in ``mu_Mx, mu_Cx``, so no rigid term changes.

With a stiffness density ``alpha3(X1) = sum_k c_k phi_k(X1)`` on model A's segment basis
(``legs``, :class:`mbopt.models.legs.LegField`) the potential is
``1/2 int alpha3(X1) (u^2 + (w - w_d)^2 + psi^2) dX1`` and eq 5.76 becomes::

    (K_bar + H(c)) q = f_q(c),   H(c) = sum_k c_k H^(k),  H^(k) = int phi_k Phi Phi^T,
                                 f_q(c) = (0, int alpha3(X1) W w_d dX1, 0)

``H^(k)`` are computed once by exact quadrature on the pieces between breakpoints
(:class:`mbopt.models.legs.LegMatrices`); ``f_q(c)`` by Gauss quadrature on each piece
(``w_d`` comes from the path, :class:`mbopt.control.passivity.PathFollowing`). The basis
sums to 1, so equal coefficients ``c_k = a`` give ``a H`` and ``a f_q``: eq 5.76. The
modes cannot be those of non-uniform springs (:class:`mbopt.beam.modes.ModalBasis` has
uniform ones), so the basis stays at the model's ``alpha3``; the follow scenario sets it
to the field's mean ``int alpha3(X1) dX1`` (the uniform value for uniform legs). The
Galerkin projection is exact on any basis; the field is carried entirely by ``H(c)`` and
``f_q(c)``. The legs' coefficients must be resolved by the modes: ``K`` may not exceed
the rank of ``c -> (H(c), f_q(c) for w_d = 1, X1 - delta, (X1 - delta)^2)``
(:attr:`mbopt.models.legs.LegMatrices.rank`) unless the field sets
``allow_unresolved``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt._validate import choice, count, nonnegative, positive, real
from mbopt.beam.groups import Groups
from mbopt.beam.modes import ModalBasis
from mbopt.beam.quadrature import gauss_legendre
from mbopt.errors import ConfigError
from mbopt.models.legs import LegField, LegMatrices

__all__ = ["FloatingFrameModel"]


@dataclass(frozen=True)
class FloatingFrameModel:
    """Lagrangian of the floating-frame beam: ``mu_M(z) v' + mu_C(z, v) v + dV/dz = tau``.

    Parameters
    ----------
    alpha1 : float
        Chapter-5 ``E/(kG)`` (Table 5.1: 10).
    alpha2 : float
        Chapter-5 ``I/(A l^2)`` (Table 5.1: 1e-3).
    alpha3 : float
        Spring stiffness of the modal basis (Table 5.2: 0.5 or 20), and the uniform leg
        stiffness when ``legs`` is not given.
    n : int
        Modes for each of ``u, w, psi``.
    delta : float
        Position of the rotation centre on the axis (the head is at ``X1 = delta``).
    frame : {"body", "fixed"}
        Components of ``d``: rotating basis (thesis) or fixed basis (consistent).
    legs : LegField, optional
        Leg stiffness per segment along the body (default: uniform ``alpha3``). The
        basis stays at ``alpha3`` (give the field's mean, as the follow scenario does).

    Attributes
    ----------
    mass : casadi.Function
        ``z -> mu_M(z)`` with ``z = (d1, d2, theta, q_u, q_w, q_psi)``.
    coriolis : casadi.Function
        ``(z, v) -> mu_C(z, v)`` (Christoffel construction, eq 5.36-5.37).
    dynamics : casadi.Function
        ``(x, tau) -> x'`` with ``x = (z, v)`` and generalised forces ``tau``.
    modal_basis : ModalBasis
        The deflection and rotation modes.
    leg_matrices : LegMatrices or None
        Each leg coefficient's ``H^(k)`` (``None`` without ``legs``).
    """

    alpha1: float = 10.0
    alpha2: float = 1e-3
    alpha3: float = 0.5
    n: int = 1
    delta: float = 1.0
    frame: Literal["body", "fixed"] = "fixed"
    legs: LegField | None = None
    mass: ca.Function = field(init=False, repr=False, compare=False)
    coriolis: ca.Function = field(init=False, repr=False, compare=False)
    dynamics: ca.Function = field(init=False, repr=False, compare=False)
    energy: ca.Function = field(init=False, repr=False, compare=False)
    pointwise_mass: ca.Function = field(init=False, repr=False, compare=False)
    nodes: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    weights: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    shapes: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    stiffness: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    modal_basis: ModalBasis = field(init=False, repr=False, compare=False)
    leg_matrices: LegMatrices | None = field(init=False, repr=False, compare=False)
    _mdot: ca.Function = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        positive("alpha1", self.alpha1)
        positive("alpha2", self.alpha2)
        nonnegative("alpha3", self.alpha3)
        count("n", self.n, minimum=1, maximum=12)
        real("delta", self.delta)
        choice("frame", self.frame, ("body", "fixed"))
        if self.legs is not None and not isinstance(self.legs, LegField):
            raise ConfigError(f"legs must be a LegField or None, got "
                              f"{type(self.legs).__name__}")
        self._build()
        mats = None
        if self.legs is not None:
            mats = LegMatrices(basis=self.modal_basis, legs=self.legs, delta=self.delta)
            k = self.legs.segments
            if k > mats.rank and not self.legs.allow_unresolved:
                raise ConfigError(
                    f"legs: {k} coefficients are more than the {self.n}-mode basis "
                    f"resolves: the legs enter eq 5.76 only through {mats.rank} "
                    f"independent combinations (rank of the segment matrices); use at "
                    f"most {mats.rank} segments, more beam modes, or legs.allow_unresolved "
                    f"= true")
        object.__setattr__(self, "leg_matrices", mats)

    @property
    def nz(self) -> int:
        """Number of generalised coordinates ``3 + 3 n``."""
        return 3 + 3 * self.n

    def _build(self) -> None:
        n = self.n
        g4 = Groups.from_chapter5(self.alpha1, self.alpha2)  # chapter-4 groups for the modes
        basis = ModalBasis(alpha1=g4.alpha1, alpha2=g4.alpha2, alpha3=self.alpha3, n=n,
                           normalization="max")
        object.__setattr__(self, "modal_basis", basis)
        xq, wq = gauss_legendre(panels=max(4, n), order=12)
        st = basis.state(xq)
        W, dW, P, dP = st[:, :, 0], st[:, :, 1], st[:, :, 2], st[:, :, 3]
        ii = np.arange(1, n + 1)[:, None]
        U = np.cos(ii * np.pi * xq[None, :])
        dU = -ii * np.pi * np.sin(ii * np.pi * xq[None, :])
        z = ca.SX.sym("z", self.nz)
        v = ca.SX.sym("v", self.nz)
        d1, d2, th = z[0], z[1], z[2]
        qu, qw, qp = z[3:3 + n], z[3 + n:3 + 2 * n], z[3 + 2 * n:]
        c, s = ca.cos(th), ca.sin(th)
        e1 = ca.vertcat(c, s)
        e2 = ca.vertcat(-s, c)
        dvec = d1 * e1 + d2 * e2 if self.frame == "body" else ca.vertcat(d1, d2)

        def chi(k: int, X1: float) -> tuple[ca.SX, ca.SX]:
            u = ca.dot(ca.DM(U[:, k]), qu)
            w = ca.dot(ca.DM(W[:, k]), qw)
            p = ca.dot(ca.DM(P[:, k]), qp)
            chi0 = dvec + (X1 - self.delta + u) * e1 + w * e2  # centroid
            chi1 = -p * e1 + e2  # coefficient of X2
            return chi0, chi1

        K = ca.SX(0)
        Vs = ca.SX(0)
        for k, X1 in enumerate(xq):
            c0, c1 = chi(k, float(X1))
            v0 = ca.jtimes(c0, z, v)
            v1 = ca.jtimes(c1, z, v)
            K += 0.5 * wq[k] * (ca.sumsqr(v0) + self.alpha2 * ca.sumsqr(v1))
            up = ca.dot(ca.DM(dU[:, k]), qu)
            shear = ca.dot(ca.DM(dW[:, k]), qw) - ca.dot(ca.DM(P[:, k]), qp)
            curv = ca.dot(ca.DM(dP[:, k]), qp)
            Vs += 0.5 * wq[k] * (self.alpha1 * up**2 + shear**2
                                 + self.alpha1 * self.alpha2 * curv**2)
        Mz = ca.hessian(K, v)[0]
        Kq = np.asarray(ca.Function("Kq", [z], [ca.hessian(Vs, z)[0]])(np.zeros(self.nz)))
        object.__setattr__(self, "nodes", xq)
        object.__setattr__(self, "weights", wq)
        object.__setattr__(self, "shapes", np.stack([U, W, P]))  # (3, n, nodes)
        object.__setattr__(self, "stiffness", Kq[3:, 3:])
        # Christoffel: C_kj = sum_i c_kij v_i, c_kij = 1/2 (dM_kj/dz_i + dM_ki/dz_j - dM_ij/dz_k)
        nz = self.nz
        dM = [ca.jacobian(Mz[:, j], z) for j in range(nz)]  # dM[j][k, i] = dM_kj / dz_i
        C = ca.SX.zeros(nz, nz)
        for kk in range(nz):
            for j in range(nz):
                acc = ca.SX(0)
                for i in range(nz):
                    acc += 0.5 * (dM[j][kk, i] + dM[i][kk, j] - dM[j][i, kk]) * v[i]
                C[kk, j] = acc
        tau = ca.SX.sym("tau", nz)
        dV = ca.gradient(Vs, z)
        vdot = ca.solve(Mz, tau - C @ v - dV)
        x = ca.vertcat(z, v)
        self_set = object.__setattr__
        self_set(self, "mass", ca.Function("mu_M", [z], [Mz], ["z"], ["M"]))
        self_set(self, "_mdot", ca.Function("mu_M_dot", [z, v], [ca.jtimes(Mz, z, v)],
                                            ["z", "v"], ["Mdot"]))
        self_set(self, "coriolis", ca.Function("mu_C", [z, v], [C], ["z", "v"], ["C"]))
        self_set(self, "dynamics", ca.Function("floating", [x, tau], [ca.vertcat(v, vdot)],
                                               ["x", "tau"], ["xdot"]))
        self_set(self, "energy", ca.Function("energy", [z, v], [K, Vs], ["z", "v"],
                                             ["kinetic", "strain"]))
        # pointwise mass density (before the X1 integral), for comparison with eq 5.30
        X1s = ca.SX.sym("X1")
        us, ws, ps = (ca.SX.sym(nm) for nm in ("u", "w", "psi"))
        zz = ca.vertcat(d1, d2, th, us, ws, ps)
        vv = ca.SX.sym("vv", 6)
        c0 = dvec + (X1s - self.delta + us) * e1 + ws * e2
        c1 = -ps * e1 + e2
        Kp = 0.5 * (ca.sumsqr(ca.jtimes(c0, zz, vv)) + self.alpha2 * ca.sumsqr(
            ca.jtimes(c1, zz, vv)))
        self_set(self, "pointwise_mass",
                 ca.Function("M_pointwise", [zz, X1s], [ca.hessian(Kp, vv)[0]],
                             ["z", "X1"], ["M"]))

    def rigid_blocks(self) -> ca.Function:
        """Compact rigid blocks ``(z, xi') -> (mu_Mx, mu_Cx)`` at rest deformation rates.

        With the deformation rates zero (the quasi-static limit) and ``d`` in the fixed
        frame, the kinetic energy of the rigid motion is
        ``1/2 (|d'|^2 + 2 theta' d' . R J a_bar + theta'^2 (int |a|^2 + alpha2 |b|^2))``
        with ``a = (X1 - delta + u, w)``, ``b = (-psi, 1)`` and ``R' = R J``, so the rigid
        block needs only a few modal integrals; the Christoffel matrix follows by
        differentiation in ``theta``. This is a second derivation of the 3x3 blocks of
        :attr:`mass` and :attr:`coriolis` (the tests compare them) and a much smaller
        graph for optimal control.

        Returns
        -------
        casadi.Function
            ``(z, dxi) -> (Mx, Cx)``.

        Raises
        ------
        ConfigError
            For ``frame = "body"``.
        """
        if self.frame != "fixed":
            raise ConfigError("rigid_blocks is derived for frame='fixed'")
        n, w, x = self.n, self.weights, self.nodes - self.delta
        U, W, P = self.shapes
        z = ca.SX.sym("z", self.nz)
        dxi = ca.SX.sym("dxi", 3)
        th = z[2]
        qu, qw, qp = z[3:3 + n], z[3 + n:3 + 2 * n], z[3 + 2 * n:]
        a_bar = ca.vertcat(float(w @ x) + ca.dot(ca.DM(U @ w), qu), ca.dot(ca.DM(W @ w), qw))
        G = {k: ca.DM((S * w) @ S.T) for k, S in (("U", U), ("W", W), ("P", P))}
        a2 = (float(w @ x**2) + 2 * ca.dot(ca.DM(U @ (w * x)), qu)
              + ca.bilin(G["U"], qu, qu) + ca.bilin(G["W"], qw, qw))
        m_th = a2 + self.alpha2 * (ca.bilin(G["P"], qp, qp) + float(w.sum()))
        c, s = ca.cos(th), ca.sin(th)
        RJ = ca.vertcat(ca.horzcat(-s, -c), ca.horzcat(c, -s))
        m = ca.mtimes(RJ, a_bar)
        Mx = ca.vertcat(ca.horzcat(float(w.sum()) * ca.SX.eye(2), m), ca.horzcat(m.T, m_th))
        xi = z[:3]
        dM = [ca.jacobian(Mx[:, j], xi) for j in range(3)]
        C = ca.SX.zeros(3, 3)
        for k in range(3):
            for j in range(3):
                C[k, j] = sum(0.5 * (dM[j][k, i] + dM[i][k, j] - dM[j][i, k]) * dxi[i]
                              for i in range(3))
        return ca.Function("rigid_blocks", [z, dxi], [Mx, C], ["z", "dxi"], ["Mx", "Cx"])

    def skew_defect(self, z: NDArray[np.float64], v: NDArray[np.float64],
                    vdot: NDArray[np.float64]) -> float:
        """Largest entry of the symmetric part of ``dM/dt - 2 C`` (0 for a Christoffel C).

        Parameters
        ----------
        z, v : ndarray
            Coordinates and velocities.
        vdot : ndarray
            Accelerations (unused by the identity, accepted for a trajectory check).

        Returns
        -------
        float
            ``max |sym(dM/dt - 2C)|`` relative to ``max |dM/dt|``.
        """
        Md = np.asarray(self._mdot(z, v))
        D = Md - 2 * np.asarray(self.coriolis(z, v))
        S = 0.5 * (D + D.T)
        return float(np.abs(S).max() / max(np.abs(Md).max(), 1e-300))
