r"""System matrices of a distributed leg design: each segment's share computed once.

Derivation (per-segment form of eq 4.8)
---------------------------------------
With legs of stiffness varying along the body, the foundation laws (4.3b, c) are
local: the force and couple densities at ``x`` are, nondimensionally,
``p_w = -alpha3(x) (w - eta)`` and ``p_psi = alpha4(x) (psi_x - eta_xx)``, so
eqs 4.4b, c read::

    w_tt + (alpha_w/omega*) w_t - w_xx + psi_x + alpha3(x) w = alpha3(x) eta
    alpha1 psi_tt + (alpha_psi/omega*) psi_t - psi_xx - alpha4(x) psi_x
        - alpha1 alpha2 (w_x - psi) = -alpha4(x) eta_xx

Substituting ``w = wbar^T a``, ``psi = psibar^T b`` (eq 4.6), multiplying by the test
functions ``wbar``, ``psibar`` and integrating over ``[0, 1]``: the leg terms carry
no ``x``-derivative of a test function, so the integrations by parts (and the free-end
boundary terms they produce) are those of the uniform beam, and the leg terms become
``int alpha3(x) wbar wbar^T dx a`` and ``-int alpha4(x) psibar psibar_x^T dx b``.
With the design field ``alpha(x) = sum_k c_k phi_k(x)`` (:mod:`mbopt.design.segments`)
these are sums over the design basis::

    M1 a'' + (alpha_w/omega*) M1 a' + (K1 + sum_k c3_k M1^(k)) a - Kc b
        = sum_k c3_k F_w^(k)
    alpha1 M2 b'' + (alpha_psi/omega*) M2 b' + (K2 + alpha1 alpha2 M2
        - sum_k c4_k K3^(k)) b - alpha1 alpha2 Kc^T a = -sum_k c4_k F_psi^(k)

with ``M1^(k) = int phi_k wbar wbar^T``, ``K3^(k) = int phi_k psibar psibar_x^T``,
``F_w^(k) = int phi_k wbar eta``, ``F_psi^(k) = int phi_k psibar eta_xx``. The
inertia and damping terms keep the whole-body ``M1``, ``M2`` (the legs add stiffness,
not mass); the tracking errors keep the whole-body ``F_w - M1 a``,
``F_psi - K3 b``. For a uniform design (``c_k = alpha`` for every ``k``) the basis
sums to 1 (indicators of a partition, or B-splines) and the sums are ``alpha M1``,
``alpha K3``, ``alpha F_w``, ``alpha F_psi``: eq 4.8.

Leg damping along the body (``[design] damping = true``)
--------------------------------------------------------
The damping terms of eq 4.4b, c are the legs' dashpots: velocity-proportional force
and couple densities ``-(alpha_w/omega*) w_t`` and ``-(alpha_psi/omega*) psi_t``. With
dashpots that vary along the body, ``alpha_w(x) = sum_k dw_k phi_k(x)`` and
``alpha_psi(x) = sum_k dpsi_k phi_k(x)``, the same Galerkin projection (the damping
term carries no derivative, so no boundary term changes) turns them into::

    (1/omega*) int alpha_w(x) wbar wbar^T dx a'   = (1/omega*) sum_k dw_k M1^(k) a'
    (1/omega*) int alpha_psi(x) psibar psibar^T dx b' = (1/omega*) sum_k dpsi_k M2^(k) b'

with ``M2^(k) = int phi_k psibar psibar^T`` (computed by the same quadrature as
``M1^(k)``). So eq 4.8 with designed damping replaces ``(alpha_w/omega*) M1`` by
``(1/omega*) sum_k dw_k M1^(k)`` and ``(alpha_psi/omega*) M2`` by
``(1/omega*) sum_k dpsi_k M2^(k)``; for uniform damping the basis sums to 1 and these
are the model's terms. In first-order form ``x = (a, b, a', b')`` the damping enters
only the velocity columns: ``a''`` gains ``-(1/omega*) M1^-1 sum_k dw_k M1^(k) a'`` and
``b''`` gains ``-(1/omega*) (inertia M2)^-1 sum_k dpsi_k M2^(k) b'`` (``inertia`` is
``alpha1``, or 1 for the ``"compact"`` variant, as in :class:`ShapeTrackingModel`). This
is linear in the coefficients, so ``A(c) = A0 + reshape(LA c)`` still holds, with
``A0`` now the model's ``A`` without legs *and* without damping and ``LA`` extended by
``2 K`` velocity columns. The forcing does not change: the dashpots act on the beam's
velocity relative to the ground, which is at rest (the profile is a shape, not a
motion of the substrate, in eq 4.3), so they add no load and ``Lf(t)`` gets ``2 K``
zero columns.

Quadrature: every ``phi_k`` is a polynomial on each piece between breakpoints, and
the mode shapes are smooth, so composite Gauss-Legendre on panels inside the pieces
converges spectrally; the panels are doubled once and the change is reported (and must
be below ``tol``), as :func:`mbopt.beam.galerkin.galerkin_matrices` does.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt.design.segments import SegmentDesign
from mbopt.errors import ConfigError, SolverError
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.profiles.profile import Profile

__all__ = ["RANK_TOLERANCE", "DesignSystem", "SegmentMatrices", "resolved_rank",
           "segment_matrices"]

#: Relative singular-value cut-off of :func:`resolved_rank`.
RANK_TOLERANCE = 1e-8


def _nodes(bp: NDArray[np.float64], panels: int, order: int) -> tuple[
        NDArray[np.float64], NDArray[np.float64]]:
    t, wt = np.polynomial.legendre.leggauss(order)
    edges = np.concatenate([np.linspace(a, b, panels + 1)[:-1] for a, b in
                            itertools.pairwise(bp)] + [bp[-1:]])
    h = np.diff(edges)
    x = ((edges[:-1, None] + edges[1:, None]) / 2 + h[:, None] / 2 * t).ravel()
    w = (h[:, None] / 2 * wt).ravel()
    return x, w


@dataclass(frozen=True)
class SegmentMatrices:
    """Each design basis function's share of the leg matrices (computed once).

    Parameters
    ----------
    model : ShapeTrackingModel
        Model A (modes, whole-body matrices).
    design : SegmentDesign
        The design basis.
    panels : int
        Gauss panels per piece (doubled once for the error estimate).
    order : int
        Gauss points per panel.

    Attributes
    ----------
    M1 : ndarray, shape (K, nw, nw)
        ``M1^(k)``.
    K3 : ndarray, shape (K, np, np)
        ``K3^(k)``.
    M2 : ndarray, shape (K, np, np)
        ``M2^(k) = int phi_k psibar psibar^T`` (the rotation-mode mass over the basis
        function, for designed damping).
    quadrature_error : float
        Largest change of an entry on doubling the panels, relative to the largest
        whole-body entry.
    """

    model: ShapeTrackingModel
    design: SegmentDesign
    panels: int = 0
    order: int = 16
    M1: NDArray[np.float64] = field(init=False, repr=False)
    K3: NDArray[np.float64] = field(init=False, repr=False)
    M2: NDArray[np.float64] = field(init=False, repr=False)
    quadrature_error: float = field(init=False)
    _x: NDArray[np.float64] = field(init=False, repr=False)
    _wphi: NDArray[np.float64] = field(init=False, repr=False)
    _st: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        pieces = self.design.breakpoints.size - 1
        n = self.model.basis.size
        panels = self.panels or max(1, -(-2 * max(8, n) // pieces))
        object.__setattr__(self, "panels", int(panels))
        coarse = self._compute(panels)
        fine = self._compute(2 * panels)
        err = 0.0
        for c, f in zip(coarse, fine, strict=True):
            scale = max(float(np.abs(f.sum(axis=0)).max()), 1.0)
            err = max(err, float(np.abs(f - c).max()) / scale)
        if err > 1e-11:
            raise SolverError(f"segment quadrature not converged: relative change {err:.2e} "
                              f"> 1e-11 with {2 * panels} panels per piece",
                              status="quadrature_not_converged")
        object.__setattr__(self, "M1", fine[0])
        object.__setattr__(self, "K3", fine[1])
        object.__setattr__(self, "M2", fine[2])
        object.__setattr__(self, "quadrature_error", err)

    def _compute(self, panels: int) -> tuple[NDArray[np.float64], ...]:
        x, w = _nodes(self.design.breakpoints, panels, self.order)
        st = self.model.basis.state(x)
        ip = self.model._ip
        W, P, dP = st[:, :, 0], st[ip, :, 2], st[ip, :, 3]
        wphi = self.design.basis(x) * w  # (K, nx_quad)
        M1 = np.einsum("kq,iq,jq->kij", wphi, W, W, optimize=True)
        K3 = np.einsum("kq,iq,jq->kij", wphi, P, dP, optimize=True)
        M2 = np.einsum("kq,iq,jq->kij", wphi, P, P, optimize=True)
        object.__setattr__(self, "_x", x)
        object.__setattr__(self, "_wphi", wphi)
        object.__setattr__(self, "_st", st)
        return M1, K3, M2

    def projections(self, profile: Profile, t: float) -> tuple[NDArray[np.float64],
                                                                NDArray[np.float64]]:
        """Each basis function's share of the profile loads at time ``t``.

        Parameters
        ----------
        profile : Profile
            Substrate profile.
        t : float
            Time.

        Returns
        -------
        Fw : ndarray, shape (K, nw)
            ``F_w^(k) = int phi_k wbar eta dx``.
        Fpsi : ndarray, shape (K, np)
            ``F_psi^(k) = int phi_k psibar eta_xx dx``.
        """
        eta, _, exx = profile.evaluate(self._x, float(t))
        st = self._st
        W, P = st[:, :, 0], st[self.model._ip, :, 2]
        return (np.asarray((self._wphi * eta) @ W.T),
                np.asarray((self._wphi * exx) @ P.T))


def resolved_rank(matrices: SegmentMatrices, profile: Profile, *,
                  tol: float = RANK_TOLERANCE) -> tuple[int, ...]:
    """How many independent combinations of each field's coefficients the modes see.

    The design enters the model only through ``sum_k c3_k (M1^(k), F_w^(k))`` and
    ``sum_k c4_k (K3^(k), F_psi^(k))``; the rank of these linear maps (singular values
    above ``tol`` times the largest) is the number of coefficients the basis resolves.
    Products of ``n`` mode shapes span only about ``2.5 n`` functions, so this is far
    below ``K`` for fine segments.

    Parameters
    ----------
    matrices : SegmentMatrices
        The segment matrices.
    profile : Profile
        Profile (its loads at ``t = 0`` and ``t = 1``).
    tol : float
        Relative singular-value cut-off.

    Returns
    -------
    tuple of int
        Resolved combinations of ``alpha3`` and ``alpha4`` (and, for a damped design,
        of ``alpha_w`` through ``M1^(k)`` and ``alpha_psi`` through ``M2^(k)``).
    """
    k = matrices.design.segments
    cols3, cols4 = [matrices.M1.reshape(k, -1)], [matrices.K3.reshape(k, -1)]
    for t in (0.0, 1.0):
        fw, fp = matrices.projections(profile, t)
        cols3.append(fw)
        cols4.append(fp)
    maps = [cols3, cols4]
    if matrices.design.damped:
        maps += [[matrices.M1.reshape(k, -1)], [matrices.M2.reshape(k, -1)]]
    out = []
    for cols in maps:
        s = np.linalg.svd(np.concatenate(cols, axis=1), compute_uv=False)
        out.append(int(np.sum(s > tol * s[0])) if s[0] > 0 else 0)
    return tuple(out)


@dataclass(frozen=True)
class DesignSystem:
    """``x' = A(c) x + f(c, t)``: model A's matrices, affine in the design vector.

    ``A(c) = A0 + reshape(LA c)`` and ``f(c, t) = Lf(t) c`` with ``c = (c3, c4)`` (or
    ``(c3, c4, cw, cpsi)`` for a damped design) the design vector; ``A0`` is the model's
    ``A`` without legs (and, for a damped design, without damping), from
    :meth:`ShapeTrackingModel.state_space`, so the beam (and a fixed damping) are the
    model's. The damping columns follow the module docstring's derivation.

    Parameters
    ----------
    matrices : SegmentMatrices
        The segment matrices.
    damping : tuple of float
        ``(alpha_w, alpha_psi, omega_star)`` (for a damped design only ``omega_star``
        is used: the damping comes from the design vector).

    Attributes
    ----------
    A0 : ndarray, shape (nx, nx)
    LA : ndarray, shape (nx * nx, F K)
        Column-major ``vec(A(c) - A0) = LA c``.
    B1 : ndarray, shape (nx, nq)
        The model's input matrix for unit legs: ``f = B1 (F_w, F_psi)`` per unit
        stiffness.
    """

    matrices: SegmentMatrices
    damping: tuple[float, float, float]
    A0: NDArray[np.float64] = field(init=False, repr=False)
    LA: NDArray[np.float64] = field(init=False, repr=False)
    B1: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        aw, ap, ws = (float(v) for v in self.damping)
        if not (aw >= 0 and ap >= 0 and ws > 0):
            raise ConfigError(f"damping (alpha_w, alpha_psi, omega_star) must be >= 0, >= 0, "
                              f"> 0, got {self.damping}")
        m = self.matrices.model
        damped = self.matrices.design.damped
        A0, _ = m.state_space([0.0, 0.0, 0.0, 0.0, ws] if damped else [0.0, 0.0, aw, ap, ws])
        _, B1 = m.state_space([1.0, 1.0, aw, ap, ws])
        nw, nq, nx, k = m.nw, m.nq, m.nx, self.matrices.design.segments
        M1i = np.linalg.inv(m.matrices.M1)
        # the b'' rows of B1 are -M2^-1 / inertia: recover the factor from the model
        Bp = B1[nq + nw:, nw:]
        nc = self.matrices.design.size
        LA = np.zeros((nx, nx, nc))
        LA[nq:nq + nw, :nw, :k] = -np.einsum("ij,kjl->ilk", M1i, self.matrices.M1)
        LA[nq + nw:, nw:nq, k:2 * k] = -np.einsum("ij,kjl->ilk", Bp, self.matrices.K3)
        if damped:
            # velocity columns: -(1/omega*) M1^-1 M1^(k) a', -(1/omega*) (inertia M2)^-1
            # M2^(k) b' (Bp = -(inertia M2)^-1)
            LA[nq:nq + nw, nq:nq + nw, 2 * k:3 * k] = -np.einsum(
                "ij,kjl->ilk", M1i, self.matrices.M1) / ws
            LA[nq + nw:, nq + nw:, 3 * k:] = np.einsum("ij,kjl->ilk", Bp,
                                                        self.matrices.M2) / ws
        object.__setattr__(self, "damping", (aw, ap, ws))
        object.__setattr__(self, "A0", A0)
        object.__setattr__(self, "LA", LA.reshape(nx * nx, nc, order="F"))
        object.__setattr__(self, "B1", B1)

    @property
    def nx(self) -> int:
        """Number of states."""
        return int(self.A0.shape[0])

    def forcing_map(self, profile: Profile, t: float) -> NDArray[np.float64]:
        """``Lf(t)``: the leg forcing is ``Lf(t) c``.

        Parameters
        ----------
        profile : Profile
            Substrate profile.
        t : float
            Time.

        Returns
        -------
        ndarray, shape (nx, F K)
            Zero columns for the damping fields (the dashpots add no load).
        """
        fw, fp = self.matrices.projections(profile, t)
        nw = self.matrices.model.nw
        d = self.matrices.design
        cols = [self.B1[:, :nw] @ fw.T, self.B1[:, nw:] @ fp.T]
        if d.damped:
            cols.append(np.zeros((self.nx, 2 * d.segments)))
        return np.concatenate(cols, axis=1)

    def reference(self, profile: Profile, t: float) -> NDArray[np.float64]:
        """Whole-body loads ``(F_w, F_psi)`` at ``t`` (the tracking reference).

        Parameters
        ----------
        profile : Profile
            Substrate profile.
        t : float
            Time.

        Returns
        -------
        ndarray, shape (nq,)
        """
        fw, fp = self.matrices.projections(profile, t)
        return np.concatenate([fw.sum(axis=0), fp.sum(axis=0)])

    def A(self, c: NDArray[np.float64]) -> NDArray[np.float64]:
        """Numeric ``A(c)``.

        Parameters
        ----------
        c : ndarray, shape (F K,)
            Design vector.

        Returns
        -------
        ndarray, shape (nx, nx)
        """
        return np.asarray(self.A0 + (self.LA @ np.asarray(c, dtype=float)).reshape(
            self.nx, self.nx, order="F"))

    def A_symbolic(self, c: ca.MX) -> ca.MX:
        """Symbolic ``A(c)`` (one sparse matrix-vector product).

        Parameters
        ----------
        c : casadi.MX
            Design vector.

        Returns
        -------
        casadi.MX
        """
        return ca.DM(self.A0) + ca.reshape(ca.mtimes(ca.sparsify(ca.DM(self.LA)), c),
                                           self.nx, self.nx)

    def tracking_output(self, weight_psi: float) -> NDArray[np.float64]:
        """``C`` with tracking error ``e = W (r - C x)``, ``W = diag(1, sqrt(rho))``.

        Parameters
        ----------
        weight_psi : float
            ``rho`` of the rotation error.

        Returns
        -------
        ndarray, shape (nq, nx)
            ``C x = (M1 a, K3 b)`` scaled by ``(1, sqrt(rho))``.
        """
        m = self.matrices.model
        nw, nq = m.nw, m.nq
        C = np.zeros((nq, self.nx))
        C[:nw, :nw] = m.matrices.M1
        C[nw:, nw:nq] = np.sqrt(weight_psi) * m.matrices.K3
        return C


def segment_matrices(model: ShapeTrackingModel, design: SegmentDesign, *,
                     order: int = 16) -> SegmentMatrices:
    """Compute every segment's matrices once.

    Parameters
    ----------
    model : ShapeTrackingModel
        Model A.
    design : SegmentDesign
        Design basis.
    order : int
        Gauss points per panel.

    Returns
    -------
    SegmentMatrices
        The matrices with their measured quadrature error.
    """
    return SegmentMatrices(model=model, design=design, order=order)
