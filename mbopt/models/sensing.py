"""Model C: the beam on a two-layer viscoelastic foundation as a sensor (chapter 6).

Legs (springs ``alpha3``, ``alpha4``) connect the Timoshenko beam to the interface
``eta(x, t) = eta_bar(x) c(t)`` of a standard-linear-solid substrate of depth
``d(x)``, with ``eta_bar = x (x - 1)`` (eq 6.15). Reduced-order model (eq 6.17)::

    M1 a'' + (alpha_w/omega*) M1 a' + (K1 + alpha3 M1) a - Kc b - alpha3 K_eta_w c = F_w
    alpha1 M2 b'' + (alpha_psi/omega*) M2 b' + (K2 + (alpha1 alpha2 + alpha4) M2) b
        - alpha1 alpha2 Kc^T a - alpha4 K_psi_eta c = F_psi
    beta_mu (M3 + (beta1 + beta2) K3) c' + beta1 (M3 + beta2 K3) c
        - K_eta_w^T (beta1 a + beta_mu a') = 0

with ``M3 = int eta_bar^2``, ``K3 = int eta_bar^2 / d``, ``K_eta_w = int eta_bar w``,
``K_psi_eta = int psi eta_bar'`` and the loads of eq 6.18::

    F_w = -(Q0 w(0) + Q1 w(1)) + int p_b w      F_psi = -(T0 psi(0) + T1 psi(1)) + int p_c psi

State ``x = (a, b, c, a', b')``, input ``u = (F_w, F_psi)``, parameters
``p = (beta1, beta2, beta_mu, alpha3, alpha4, alpha_w, alpha_psi, omega_star)``, all
symbolic in :attr:`SensingModel.dynamics`, so any of them can be estimated.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import choice, count, positive
from mbopt.beam.galerkin import GalerkinMatrices, field_matrices
from mbopt.beam.modes import ModalBasis
from mbopt.beam.quadrature import gauss_legendre
from mbopt.errors import ConfigError
from mbopt.models._sizes import FieldSizes

__all__ = ["SENSING_PARAMS", "SensingModel", "eta_bar"]

SENSING_PARAMS: tuple[str, ...] = ("beta1", "beta2", "beta_mu", "alpha3", "alpha4",
                                   "alpha_w", "alpha_psi", "omega_star")
Basis = Literal["elastic", "with_rigid"]


def eta_bar(x: ArrayLike) -> NDArray[np.float64]:
    """Interface basis function ``x (x - 1)`` (eq 6.15).

    Parameters
    ----------
    x : array_like
        Positions.

    Returns
    -------
    ndarray
        ``eta_bar(x)``.
    """
    xa = np.asarray(x, dtype=float)
    return np.asarray(xa * (xa - 1.0))


@dataclass(frozen=True)
class SensingModel(FieldSizes):
    """Reduced-order model C (eq 6.17).

    Parameters
    ----------
    alpha1, alpha2 : float
        Beam groups.
    n : int
        Elastic modes (the thesis uses 2).
    basis : {"elastic", "with_rigid"}
        Free beam's elastic modes (thesis), or with the rigid-body modes added
        (translation enters the deflection basis only).
    depth : float or callable
        Undisturbed substrate depth ``d`` (thesis: 1), or a vectorised function
        ``d(x) > 0`` on ``[0, 1]``.
    normalization, antisymmetric : str
        Mode normalisation (see :class:`mbopt.beam.ModalBasis`).

    Examples
    --------
    >>> m = SensingModel(alpha1=0.1, alpha2=1000.0, n=2)
    >>> m.nx, m.nu
    (9, 4)
    """

    alpha1: float
    alpha2: float
    n: int = 2
    basis: Basis = "elastic"
    depth: float | Callable[[NDArray[np.float64]], NDArray[np.float64]] = 1.0
    normalization: str = "midpoint"
    antisymmetric: str = "end"
    modes: ModalBasis = field(init=False, repr=False, compare=False)
    matrices: GalerkinMatrices = field(init=False, repr=False, compare=False)
    M3: float = field(init=False, repr=False, compare=False)
    K3: float = field(init=False, repr=False, compare=False)
    K_eta_w: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    K_psi_eta: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    dynamics: ca.Function = field(init=False, repr=False, compare=False)
    _ip: NDArray[np.int_] = field(init=False, repr=False, compare=False)
    _jac: ca.Function = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "alpha1", positive("alpha1", self.alpha1))
        object.__setattr__(self, "alpha2", positive("alpha2", self.alpha2))
        object.__setattr__(self, "n", count("n", self.n, minimum=1, maximum=60))
        choice("basis", self.basis, ("elastic", "with_rigid"))
        modes = ModalBasis(alpha1=self.alpha1, alpha2=self.alpha2, n=self.n,
                           rigid=self.basis == "with_rigid",
                           normalization=self.normalization,  # type: ignore[arg-type]
                           antisymmetric=self.antisymmetric)  # type: ignore[arg-type]
        mats, ip = field_matrices(modes)
        xq, wq = gauss_legendre(panels=max(8, modes.size), order=16)
        if callable(self.depth):
            dq = np.asarray(self.depth(xq), dtype=float)
            if dq.shape != xq.shape or not np.all(np.isfinite(dq)) or np.any(dq <= 0):
                raise ConfigError("depth d(x) must be finite and > 0 on [0, 1]; got min "
                                  f"{np.nanmin(dq) if dq.size else float('nan'):g}")
        else:
            dq = np.full_like(xq, positive("depth", self.depth))
        st = modes.state(xq)
        eb = eta_bar(xq)
        deb = 2.0 * xq - 1.0
        object.__setattr__(self, "modes", modes)
        object.__setattr__(self, "matrices", mats)
        object.__setattr__(self, "_ip", ip)
        object.__setattr__(self, "M3", float(wq @ eb**2))
        object.__setattr__(self, "K3", float(wq @ (eb**2 / dq)))
        object.__setattr__(self, "K_eta_w", np.asarray(st[:, :, 0] @ (wq * eb)))
        object.__setattr__(self, "K_psi_eta", np.asarray(st[ip, :, 2] @ (wq * deb)))
        f = self._build()
        object.__setattr__(self, "dynamics", f)
        x, u, p = (ca.SX.sym(s, f.size1_in(i)) for i, s in enumerate("xup"))
        xd = f(x, u, p)
        jac = ca.Function("sensing_state_space", [p],
                          [ca.jacobian(xd, x), ca.jacobian(xd, u)], ["p"], ["A", "B"])
        object.__setattr__(self, "_jac", jac)

    # ------------------------------------------------------------------ sizes
    @property
    def nx(self) -> int:
        """Number of states ``2 nw + 2 npsi + 1``: ``(a, b, c, a', b')``."""
        return 2 * (self.nw + self.npsi) + 1

    @property
    def nu(self) -> int:
        """Number of inputs ``nw + npsi``: ``(F_w, F_psi)``."""
        return self.nq

    @property
    def omega1(self) -> float:
        """Fundamental elastic frequency of the free beam (the default ``omega*``)."""
        return float(self.modes.elastic()[0])

    # ------------------------------------------------------------------ symbolic model
    def _build(self) -> ca.Function:
        m = self.matrices
        nw, npsi = self.nw, self.npsi
        nq = nw + npsi
        a1a2 = self.alpha1 * self.alpha2
        x = ca.SX.sym("x", 2 * nq + 1)
        u = ca.SX.sym("u", nq)
        p = ca.SX.sym("p", 8)
        b1, b2, bm, a3, a4, aw, ap, ws = (p[i] for i in range(8))
        a, b, c = x[:nw], x[nw:nq], x[nq]
        ad, bd = x[nq + 1:nq + 1 + nw], x[nq + 1 + nw:]
        Fw, Fp = u[:nw], u[nw:]
        M1i, M2i = np.linalg.inv(m.M1), np.linalg.inv(m.M2)
        kew = ca.DM(self.K_eta_w)
        kpe = ca.DM(self.K_psi_eta)
        add = (ca.DM(M1i) @ (Fw - ca.DM(m.K1) @ a + ca.DM(m.Kc) @ b + a3 * kew * c)
               - a3 * a - (aw / ws) * ad)
        bdd = (ca.DM(M2i) @ (Fp - ca.DM(m.K2) @ b + a1a2 * (ca.DM(m.Kc.T) @ a)
                             + a4 * kpe * c) - (a1a2 + a4) * b
               - (ap / ws) * bd) / self.alpha1
        cd = ((ca.dot(kew, b1 * a + bm * ad) - b1 * (self.M3 + b2 * self.K3) * c)
              / (bm * (self.M3 + (b1 + b2) * self.K3)))
        xdot = ca.vertcat(ad, bd, cd, add, bdd)
        return ca.Function("sensing", [x, u, p], [xdot], ["x", "u", "p"], ["xdot"])

    # ------------------------------------------------------------------ numerics
    def parameters(self, **values: float | None) -> NDArray[np.float64]:
        """Numeric parameter vector in the order of :data:`SENSING_PARAMS`.

        Parameters
        ----------
        **values : float
            ``beta1, beta2, beta_mu`` (required, > 0), ``alpha3, alpha4,
            alpha_w, alpha_psi`` (>= 0, default 0) and ``omega_star`` (> 0,
            default: ``omega_1`` of the free beam).

        Returns
        -------
        ndarray, shape (8,)
            The parameters.
        """
        unknown = set(values) - set(SENSING_PARAMS)
        if unknown:
            raise ConfigError(f"unknown parameter(s) {sorted(unknown)}; expected some of "
                              f"{list(SENSING_PARAMS)}")
        out = []
        for name in SENSING_PARAMS:
            v = values.get(name)
            if name in ("beta1", "beta2", "beta_mu"):
                if v is None:
                    raise ConfigError(f"{name} is required")
                out.append(positive(name, v))
            elif name == "omega_star":
                out.append(self.omega1 if v is None else positive(name, v))
            else:
                from mbopt._validate import nonnegative

                out.append(0.0 if v is None else nonnegative(name, v))
        return np.array(out)

    def state_space(self, p: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``A(p), B(p)`` of ``x' = A x + B u``.

        Parameters
        ----------
        p : array_like, shape (8,)
            Parameters.

        Returns
        -------
        A, B : ndarray
            Shapes ``(nx, nx)``, ``(nx, nu)``.
        """
        pv = np.asarray(p, dtype=float).ravel()
        if pv.shape != (8,) or not np.all(np.isfinite(pv)):
            raise ConfigError(f"p must hold 8 finite numbers {SENSING_PARAMS}, got {pv}")
        A, B = self._jac(pv)
        return np.asarray(A), np.asarray(B)

    def simulate(self, p: ArrayLike, t: ArrayLike, u: ArrayLike,
                 x0: ArrayLike | None = None) -> NDArray[np.float64]:
        """Response to a sampled load time series (linear between samples, exact).

        For steps and pulses of a fixed load shape, :class:`mbopt.identification.experiment.
        Experiment` and :func:`mbopt.identification.discretize.simulate_states` handle the
        switching times exactly; this takes any sampled ``u(t)``.

        Parameters
        ----------
        p : array_like, shape (8,)
            Parameters.
        t : array_like, shape (N,)
            Sample times, strictly increasing.
        u : array_like, shape (N, nu)
            Projected loads ``(F_w, F_psi)`` at those times (for example a sum of
            :meth:`boundary_load` and :meth:`distributed_load` vectors times a
            time signal).
        x0 : array_like, optional
            Initial state (default: at rest).

        Returns
        -------
        ndarray, shape (N, nx)
            States at the sample times.
        """
        from mbopt.numerics.lti import simulate_foh

        A, B = self.state_space(p)
        return simulate_foh(A, B, t, u, x0)

    def boundary_load(self, *, Q0: float = 0.0, Q1: float = 0.0, T0: float = 0.0,
                      T1: float = 0.0) -> NDArray[np.float64]:
        """Projected end forces and torques (eq 6.18).

        Parameters
        ----------
        Q0, Q1 : float
            Shear forces at ``x = 0`` and ``x = 1``.
        T0, T1 : float
            Bending moments at ``x = 0`` and ``x = 1``.

        Returns
        -------
        ndarray, shape (nu,)
            ``(F_w, F_psi)``.

        Examples
        --------
        >>> m = SensingModel(alpha1=0.1, alpha2=1000.0, n=2)
        >>> round(float(m.boundary_load(Q0=-1.0, Q1=-1.0)[0]), 5)
        -3.16233
        """
        st = self.modes.state([0.0, 1.0])
        Fw = -(Q0 * st[:, 0, 0] + Q1 * st[:, 1, 0])
        Fp = -(T0 * st[self._ip, 0, 2] + T1 * st[self._ip, 1, 2])
        return np.concatenate([Fw, Fp])

    def distributed_load(self, *, p_b: Callable[[NDArray[np.float64]], NDArray[np.float64]]
                         | None = None,
                         p_c: Callable[[NDArray[np.float64]], NDArray[np.float64]]
                         | None = None) -> NDArray[np.float64]:
        """Projected distributed force ``p_b(x)`` and couple ``p_c(x)`` (eq 6.18).

        The quadrature has panel boundaries at ``x = 1/2`` (an even number of
        panels), so loads that jump there, as eq 6.23 does, are integrated exactly.

        Parameters
        ----------
        p_b, p_c : callable, optional
            Vectorised functions of ``x``.

        Returns
        -------
        ndarray, shape (nu,)
            ``(F_w, F_psi)``.
        """
        xq, wq = gauss_legendre(panels=2 * max(8, self.modes.size), order=16)
        st = self.modes.state(xq)
        Fw = np.zeros(self.nw)
        Fp = np.zeros(self.npsi)
        if p_b is not None:
            Fw = st[:, :, 0] @ (wq * np.asarray(p_b(xq), dtype=float))
        if p_c is not None:
            Fp = st[self._ip, :, 2] @ (wq * np.asarray(p_c(xq), dtype=float))
        out = np.concatenate([Fw, Fp])
        if not np.all(np.isfinite(out)):
            raise ConfigError("distributed load is not finite on [0, 1]")
        return out

    def output_matrices(self, positions: ArrayLike) -> tuple[NDArray[np.float64], ...]:
        """Rows mapping the state to ``w``, ``psi`` and ``eta`` at sensor positions.

        Parameters
        ----------
        positions : array_like
            Sensor positions in ``[0, 1]``.

        Returns
        -------
        Cw, Cpsi, Ceta : ndarray, shape (len(positions), nx)
            ``w(x_s) = Cw @ x`` and so on.
        """
        xs = np.atleast_1d(np.asarray(positions, dtype=float))
        st = self.modes.state(xs)
        nw, nq = self.nw, self.nw + self.npsi
        Cw = np.zeros((len(xs), self.nx))
        Cp = np.zeros((len(xs), self.nx))
        Ce = np.zeros((len(xs), self.nx))
        Cw[:, :nw] = st[:, :, 0].T
        Cp[:, nw:nq] = st[self._ip, :, 2].T
        Ce[:, nq] = eta_bar(xs)
        return Cw, Cp, Ce
