r"""Exact finite-horizon tracking cost of fixed legs, by one augmented matrix exponential.

Model A with fixed legs is linear time-invariant, ``x' = A(c) x + f(c, t)``, and the
tracking error ``e = W (r(t) - C x)`` (``W = diag(1, sqrt(rho))``, ``C x = (M1 a, K3 b)``)
is affine in the state. The cost is
``J = int_0^T |e|^2 dt + w_T |e(T)|^2``.

Time-invariant profile (the valley step)
    Augment the state with the constant input, ``z = (x, 1)``,
    ``z' = Ahat z``, ``Ahat = [[A, f], [0, 0]]``, ``e = Ce z``. Then
    ``J = z0^T (int_0^T e^{Ahat^T s} Q e^{Ahat s} ds) z0`` with ``Q = Ce^T Ce``. Van Loan's
    block matrix ``H = [[-Ahat^T, Q], [0, Ahat]]`` gives ``expm(H h) = [[., F12], [0,
    F22]]``, ``e^{Ahat h} = F22`` and ``G(h) = F22^T F12``. Over the whole horizon ``-Ahat^T``
    would overflow (``e^{+|Re lambda| T}``), so ``h = T / 2^s`` with ``||H h||_1 <= 1/2``
    for every design inside the bounds (a degree-16 Taylor polynomial is then exact to
    ``2e-20`` relative, :mod:`mbopt.numerics.expm`), and ``s`` doublings
    ``G(2h) = G(h) + Phi(h)^T G(h) Phi(h)``, ``Phi(2h) = Phi(h)^2`` reach ``T``: a sum of
    positive semidefinite terms, no cancellation.

Time-varying profile (sine valley)
    Exact discretisation between ``N`` uniform profile samples: the forcing ``v`` and
    the reference ``r`` are linear on each interval (first-order hold), the state
    ``w = (x, v, v', r, r')`` is LTI on it, one Van Loan exponential over ``h = T / N``
    gives ``Phi_h`` and ``G_h``, and ``J = sum_j w_j^T G_h w_j``. It is the exact cost of
    the piecewise-linear profile; its difference from the true profile's cost is
    ``O(h^2)`` (measured in docs/design-at-scale.md).

Both are written in CasADi (:meth:`ExactCost.function`, built once) so that the
solver differentiates them exactly, and in numpy (:meth:`ExactCost.value`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from mbopt.design.matrices import DesignSystem
from mbopt.errors import ConfigError
from mbopt.numerics.expm import TAYLOR_DEGREE
from mbopt.profiles.profile import Profile

__all__ = ["ExactCost"]


def _gramian_np(Ah: NDArray[np.float64], Q: NDArray[np.float64], h: float,
                s: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(e^{Ah h}, int_0^h e^{Ah^T t} Q e^{Ah t} dt)``: Van Loan on ``h / 2^s``, s doublings."""
    nz = Q.shape[0]
    E = sla.expm(np.block([[-Ah.T, Q], [np.zeros_like(Q), Ah]]) * (h / 2.0**s))
    Phi = E[nz:, nz:]
    G = Phi.T @ E[:nz, nz:]
    for _ in range(s):
        G = G + Phi.T @ G @ Phi
        Phi = Phi @ Phi
    return Phi, G


def _gramian_ca(Ah: ca.MX, Q: ca.DM, h: float, s: int) -> tuple[ca.MX, ca.MX]:
    """Symbolic :func:`_gramian_np` (degree-16 Taylor, ``||H h / 2^s||_1 <= 1/2``).

    The Taylor polynomial of the block-triangular ``H = [[-Ah^T, Q], [0, Ah]]`` is
    evaluated by blocks: with ``T = [[X, Y], [0, Z]]`` Horner's step ``T <- I + H T / k``
    is ``Y <- (-Ah^T Y + Q Z) / k``, ``Z <- I + Ah Z / k``; ``X = e^{-Ah^T h}`` is never
    needed, so one step costs 3 products of size ``nz`` instead of one of ``2 nz``
    (8 of ``nz``).
    """
    nz = Q.shape[0]
    tau = h / 2.0**s
    A = Ah * tau
    Qt = Q * tau
    eye = ca.MX.eye(nz)
    Y = ca.MX(nz, nz)
    Z = eye
    for k in range(TAYLOR_DEGREE, 0, -1):
        Y = (ca.mtimes(Qt, Z) - ca.mtimes(A.T, Y)) / k
        Z = eye + ca.mtimes(A, Z) / k
    Phi = Z
    G = ca.mtimes(Phi.T, Y)
    for _ in range(s):
        G = G + ca.mtimes([Phi.T, G, Phi])
        Phi = ca.mtimes(Phi, Phi)
    return Phi, G


@dataclass(frozen=True)
class ExactCost:
    """The exact tracking cost ``J(c)`` of a design vector ``c``.

    Parameters
    ----------
    system : DesignSystem
        ``A(c)``, forcing and outputs.
    profile : Profile
        Substrate profile.
    t_end : float
        Horizon ``T``.
    weight_psi : float
        ``rho`` of the rotation error.
    weight_terminal : float
        ``w_T`` of the terminal error ``|e(T)|^2``.
    design_bound : ndarray
        Largest ``|c_k|`` of every design coefficient (the upper bounds): sets the
        number of doublings so that ``||H h||_1 <= 1/2`` for every design inside.
    samples : int
        Profile samples ``N`` for a time-varying profile.

    Attributes
    ----------
    squarings : int
        Doublings ``s`` (time-invariant profile) or Taylor squarings per interval.
    """

    system: DesignSystem
    profile: Profile
    t_end: float
    weight_psi: float = 0.0
    weight_terminal: float = 0.0
    design_bound: NDArray[np.float64] | None = None
    samples: int = 200
    squarings: int = field(init=False)
    _Ce: NDArray[np.float64] = field(init=False, repr=False)
    _Lf: NDArray[np.float64] = field(init=False, repr=False)
    _ref: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t_end) and self.t_end > 0):
            raise ConfigError(f"t_end must be finite and > 0, got {self.t_end}")
        for name in ("weight_psi", "weight_terminal"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"{name} must be finite and >= 0, got {v}")
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or \
                not 1 <= self.samples <= 100_000:
            raise ConfigError(f"samples must be an integer in [1, 100000], got "
                              f"{self.samples!r}")
        sysm = self.system
        nx, nq = sysm.nx, sysm.B1.shape[1]
        C = sysm.tracking_output(self.weight_psi)
        wv = np.ones(nq)
        wv[sysm.matrices.model.nw:] = np.sqrt(self.weight_psi)
        nc = sysm.LA.shape[1]
        bound = np.ones(nc) if self.design_bound is None else np.abs(
            np.asarray(self.design_bound, dtype=float))
        if bound.shape != (nc,):
            raise ConfigError(f"design_bound must have {nc} entries, got {bound.shape}")
        norm_a = float(np.abs(sysm.A0).sum(axis=0).max()) + float(
            np.abs(sysm.LA).reshape(nx, nx, nc, order="F").sum(axis=0).max(axis=0) @ bound)
        if self.profile.time_varying:
            ts = np.linspace(0.0, self.t_end, self.samples + 1)
            Lf = np.stack([sysm.forcing_map(self.profile, t)[nq:] for t in ts])
            ref = np.stack([wv * sysm.reference(self.profile, t) for t in ts])
            h = self.t_end / self.samples
            Ce = np.concatenate([-C, np.zeros((nq, 2 * nq)), np.eye(nq),
                                 np.zeros((nq, nq))], axis=1)
            qn = float(np.abs(Ce.T @ Ce).sum(axis=0).max())
            s = max(0, math.ceil(math.log2(max((norm_a + 1 + qn) * h, 1e-300) / 0.5)))
        else:
            Lf = sysm.forcing_map(self.profile, 0.0)[None]
            ref = (wv * sysm.reference(self.profile, 0.0))[None]
            Ce = np.concatenate([-C, ref.T], axis=1)
            qn = float(np.abs(Ce.T @ Ce).sum(axis=0).max())
            nf = float(np.abs(Lf[0]).sum(axis=0) @ bound)
            s = max(0, math.ceil(math.log2(max((norm_a + nf + qn) * self.t_end, 1e-300)
                                           / 0.5)))
        object.__setattr__(self, "squarings", int(s))
        object.__setattr__(self, "_Ce", Ce)
        object.__setattr__(self, "_Lf", Lf)
        object.__setattr__(self, "_ref", ref)

    # ------------------------------------------------------------------ helpers
    def _aug_np(self, A: NDArray[np.float64],
                f: NDArray[np.float64] | None) -> NDArray[np.float64]:
        nx = self.system.nx
        if f is not None:
            return np.block([[A, f.reshape(nx, 1)], [np.zeros((1, nx + 1))]])
        E = self._shift()
        E[:nx, :nx] = A
        return E

    def _aug_ca(self, A: ca.MX, f: ca.MX | None) -> ca.MX:
        nx = self.system.nx
        if f is not None:
            return ca.vertcat(ca.horzcat(A, f), ca.MX(1, nx + 1))
        nw = nx + 4 * self.system.B1.shape[1]
        return ca.vertcat(ca.horzcat(A, ca.MX(nx, nw - nx)), ca.MX(nw - nx, nw)) + \
            ca.DM(self._shift())

    def _shift(self) -> NDArray[np.float64]:
        """Constant part of the sampled case's augmented matrix: ``x' += v``, ``v' =
        v_dot``, ``r' = r_dot``."""
        nx = self.system.nx
        nq = self.system.B1.shape[1]
        nw = nx + 4 * nq
        E = np.zeros((nw, nw))
        E[nq:nx, nx:nx + nq] = np.eye(nq)
        E[nx:nx + nq, nx + nq:nx + 2 * nq] = np.eye(nq)
        E[nx + 2 * nq:nx + 3 * nq, nx + 3 * nq:] = np.eye(nq)
        return E

    def _q(self) -> NDArray[np.float64]:
        return np.asarray(self._Ce.T @ self._Ce)

    # ------------------------------------------------------------------ numeric
    def value(self, c: NDArray[np.float64]) -> float:
        """``J(c)`` in numpy (no derivatives).

        Parameters
        ----------
        c : ndarray, shape (2 K,)
            Design vector.

        Returns
        -------
        float
            The cost (``inf`` if it overflows).
        """
        cv = np.asarray(c, dtype=float).ravel()
        A = self.system.A(cv)
        Q = self._q()
        with np.errstate(over="ignore", invalid="ignore"):
            if self.profile.time_varying:
                Ah = self._aug_np(A, None)
                Phi, G = _gramian_np(Ah, Q, self.t_end / self.samples, self.squarings)
                val = self._sampled_numeric(cv, Phi, G)
            else:
                Ah = self._aug_np(A, self._Lf[0] @ cv)
                Phi, G = _gramian_np(Ah, Q, self.t_end, self.squarings)
                val = float(G[-1, -1])
                if self.weight_terminal:
                    eT = self._Ce @ Phi[:, -1]
                    val += self.weight_terminal * float(eT @ eT)
        return val if math.isfinite(val) else float("inf")

    def _sampled_numeric(self, c: NDArray[np.float64], Phi: NDArray[np.float64],
                         G: NDArray[np.float64]) -> float:
        nx = self.system.nx
        h = self.t_end / self.samples
        v = self._Lf @ c  # (N+1, nq)
        r = self._ref
        dv, dr = np.diff(v, axis=0) / h, np.diff(r, axis=0) / h
        x = np.zeros(nx)
        total = 0.0
        P = Phi[:nx]
        for j in range(self.samples):
            w = np.concatenate([x, v[j], dv[j], r[j], dr[j]])
            total += float(w @ G @ w)
            x = P @ w
        if self.weight_terminal:
            e = r[-1] + self._Ce[:, :nx] @ x
            total += self.weight_terminal * float(e @ e)
        return total

    # ------------------------------------------------------------------ symbolic
    def function(self) -> ca.Function:
        """CasADi ``J(c)``, exactly differentiable (build once and keep).

        Returns
        -------
        casadi.Function
            ``c -> J``.
        """
        ncoef = self.system.LA.shape[1]
        c = ca.MX.sym("c", ncoef)
        A = self.system.A_symbolic(c)
        Q = ca.DM(self._q())
        nz = Q.shape[0]
        if self.profile.time_varying:
            Ah = self._aug_ca(A, None)
            Phi, G = _gramian_ca(Ah, Q, self.t_end / self.samples, self.squarings)
            J = self._sampled_symbolic(c, Phi, G)
        else:
            Ah = self._aug_ca(A, ca.mtimes(ca.DM(self._Lf[0]), c))
            Phi, G = _gramian_ca(Ah, Q, self.t_end, self.squarings)
            J = G[nz - 1, nz - 1]
            if self.weight_terminal:
                eT = ca.mtimes(ca.DM(self._Ce), Phi[:, nz - 1])
                J = J + self.weight_terminal * ca.sumsqr(eT)
        return ca.Function("exact_cost", [c], [J], ["c"], ["J"])

    def _sampled_symbolic(self, c: ca.MX, Phi: ca.MX, G: ca.MX) -> ca.MX:
        nx = self.system.nx
        h = self.t_end / self.samples
        x = ca.MX(nx, 1)
        total = ca.MX(0)
        P = Phi[:nx, :]
        for j in range(self.samples):
            vj = ca.mtimes(ca.DM(self._Lf[j]), c)
            dv = ca.mtimes(ca.DM((self._Lf[j + 1] - self._Lf[j]) / h), c)
            w = ca.vertcat(x, vj, dv, ca.DM(self._ref[j]),
                           ca.DM((self._ref[j + 1] - self._ref[j]) / h))
            total = total + ca.bilin(G, w, w)
            x = ca.mtimes(P, w)
        if self.weight_terminal:
            e = ca.DM(self._ref[-1]) + ca.mtimes(ca.DM(self._Ce[:, :nx]), x)
            total = total + self.weight_terminal * ca.sumsqr(e)
        return total
