"""Model A: shape tracking with a Timoshenko beam on legs (thesis eqs 4.4-4.12).

Reduced-order dynamics (eq 4.8), with ``q = (a, b)`` the deflection and
rotation amplitudes on the free beam's elastic modes::

    M1 a'' + (alpha_w/omega*) M1 a' + (K1 + alpha3 M1) a - Kc b = alpha3 F_w
    alpha1 M2 b'' + (alpha_psi/omega*) M2 b'
        + (K2 + alpha1 alpha2 M2 - alpha4 K3) b - alpha1 alpha2 Kc^T a = -alpha4 F_psi

``variant="compact"`` instead uses the compact form printed as eq 4.10 with
``M = diag(M1, M2)`` (no ``alpha1`` on the rotary inertia), which does not
follow from eq 4.4c; it is kept to study the thesis's text (see
docs/reproduction.md).

The model is written once in CasADi: :attr:`ShapeTrackingModel.dynamics` is a
``casadi.Function`` ``xdot = f(x, u, p)`` with

* ``x = (a, b, a', b')`` (``nx = 2 nq``, ``nq = 2 n`` or ``2 n + 3`` with rigid modes),
* ``u = (F_w, F_psi)`` (``nq``), the projected profile,
* ``p = (alpha3, alpha4, alpha_w, alpha_psi, omega_star)`` (``5``).

Since ``p`` is symbolic, leg-stiffness schedules ``alpha3(t), alpha4(t)`` are
just time-varying values of ``p``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import choice, count, positive
from mbopt.beam.galerkin import GalerkinMatrices, field_matrices
from mbopt.beam.groups import Groups
from mbopt.beam.modes import ModalBasis
from mbopt.beam.quadrature import gauss_legendre
from mbopt.errors import ConfigError, UnstableError
from mbopt.models._sizes import FieldSizes
from mbopt.profiles.profile import Profile

__all__ = ["GAIN_NAMES", "ShapeTrackingModel"]

#: How far below 0 a gain may come back from a solver's bound relaxation.
BOUND_RELAX = 1e-8
GAIN_NAMES: tuple[str, ...] = ("alpha3", "alpha4", "alpha_w", "alpha_psi", "omega_star")
Variant = Literal["consistent", "compact"]

#: eigenvalues with real part above this count as unstable (double precision
#: eigen-solves of a matrix of norm ~1e3 are accurate to ~1e-12 absolute).
STABILITY_MARGIN = 1e-9


@dataclass(frozen=True)
class ShapeTrackingModel(FieldSizes):
    """Reduced-order model A on the free beam's elastic modes.

    Parameters
    ----------
    alpha1, alpha2 : float
        Beam groups (chapter-4 convention).
    n : int
        Number of modes for each of ``w`` and ``psi``.
    normalization, antisymmetric : str
        Mode normalisation, see :class:`mbopt.beam.ModalBasis`.
    variant : {"consistent", "compact"}
        Eq 4.8 as derived (default) or eq 4.10 as printed.
    rigid : bool
        Add the two rigid-body modes (translation, rotation) to the basis. The
        thesis leaves them out (default ``False``, for reproduction); with them
        the body can also translate and tilt onto the substrate, which the
        elastic-only basis cannot (see docs/reproduction.md, Figure 4.10).

    Attributes
    ----------
    basis : ModalBasis
        The modes (free beam, elastic only: the thesis's chapter-4 basis).
    matrices : GalerkinMatrices
        Eq 4.7.
    dynamics : casadi.Function
        ``f(x, u, p) -> xdot``.

    Examples
    --------
    >>> m = ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=2)
    >>> m.dynamics.size1_in(0), m.dynamics.size1_in(1), m.dynamics.size1_in(2)
    (8, 4, 5)
    """

    alpha1: float
    alpha2: float
    n: int = 2
    normalization: str = "midpoint"
    antisymmetric: str = "end"
    variant: Variant = "consistent"
    rigid: bool = False
    basis: ModalBasis = field(init=False, repr=False, compare=False)
    matrices: GalerkinMatrices = field(init=False, repr=False, compare=False)
    dynamics: ca.Function = field(init=False, repr=False, compare=False)
    _jac: ca.Function = field(init=False, repr=False, compare=False)
    _ip: NDArray[np.int_] = field(init=False, repr=False, compare=False)
    _ucache: dict[tuple[str, int, int], ca.Function] = field(
        init=False, repr=False, compare=False, default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "alpha1", positive("alpha1", self.alpha1))
        object.__setattr__(self, "alpha2", positive("alpha2", self.alpha2))
        object.__setattr__(self, "n", count("n", self.n, minimum=1, maximum=60))
        choice("variant", self.variant, ("consistent", "compact"))
        basis = ModalBasis(alpha1=self.alpha1, alpha2=self.alpha2, n=self.n, rigid=self.rigid,
                           normalization=self.normalization,  # type: ignore[arg-type]
                           antisymmetric=self.antisymmetric)  # type: ignore[arg-type]
        mats, ip = field_matrices(basis)
        object.__setattr__(self, "basis", basis)
        object.__setattr__(self, "matrices", mats)
        object.__setattr__(self, "_ip", ip)
        f = self._build(mats)
        object.__setattr__(self, "dynamics", f)
        x, u, p = (ca.SX.sym(s, f.size1_in(i)) for i, s in enumerate("xup"))
        xd = f(x, u, p)
        jac = ca.Function("state_space", [p], [ca.jacobian(xd, x), ca.jacobian(xd, u)],
                          ["p"], ["A", "B"])
        object.__setattr__(self, "_jac", jac)

    @classmethod
    def from_groups(cls, groups: Groups, *, n: int = 2, **options: str) -> ShapeTrackingModel:
        """Build the model for the beam of ``groups``.

        Parameters
        ----------
        groups : Groups
            Only ``alpha1`` and ``alpha2`` are used here; the gains go to
            :meth:`parameters`.
        n : int
            Number of modes.
        **options : str
            ``normalization``, ``antisymmetric``, ``variant``.

        Returns
        -------
        ShapeTrackingModel
            The model.
        """
        return cls(alpha1=groups.alpha1, alpha2=groups.alpha2, n=n, **options)  # type: ignore[arg-type]

    # ------------------------------------------------------------------ symbolic model
    def _build(self, m: GalerkinMatrices) -> ca.Function:
        nw, nq = m.M1.shape[0], m.M2.shape[0]
        nu = nw + nq
        a1a2 = self.alpha1 * self.alpha2
        x = ca.SX.sym("x", 2 * nu)
        u = ca.SX.sym("u", nu)
        p = ca.SX.sym("p", 5)
        a3, a4, aw, ap, ws = p[0], p[1], p[2], p[3], p[4]
        a, b, ad, bd = x[:nw], x[nw:nu], x[nu:nu + nw], x[nu + nw:]
        Fw, Fp = u[:nw], u[nw:]
        M1i = np.linalg.inv(m.M1)
        M2i = np.linalg.inv(m.M2)
        inertia_psi = self.alpha1 if self.variant == "consistent" else 1.0
        add = (ca.DM(M1i) @ (a3 * Fw - ca.DM(m.K1) @ a + ca.DM(m.Kc) @ b)
               - a3 * a - (aw / ws) * ad)
        bdd = (ca.DM(M2i) @ (-a4 * Fp - ca.DM(m.K2) @ b + a4 * (ca.DM(m.K3) @ b)
                             + a1a2 * (ca.DM(m.Kc.T) @ a))
               - a1a2 * b - (ap / ws) * bd) / inertia_psi
        xdot = ca.vertcat(ad, bd, add, bdd)
        return ca.Function("shape_tracking", [x, u, p], [xdot], ["x", "u", "p"], ["xdot"])

    # ------------------------------------------------------------------ numerics
    @property
    def nx(self) -> int:
        """Number of states ``2 nq``: ``(a, b, a', b')``."""
        return 2 * self.nq

    @property
    def omega1(self) -> float:
        """Fundamental elastic frequency of the free beam (default ``omega*``)."""
        return float(self.basis.elastic()[0])

    def parameters(self, groups: Groups | None = None, **gains: float) -> NDArray[np.float64]:
        """Numeric parameter vector ``p`` with ``omega*`` resolved.

        Parameters
        ----------
        groups : Groups, optional
            Take the gains from here (its ``alpha1, alpha2`` must match the model).
        **gains : float
            Or give ``alpha3, alpha4, alpha_w, alpha_psi, omega_star`` directly;
            missing ones default to 0 (``omega_star``: ``omega_1``). A value in
            ``[-1e-8, 0)`` (a solver's relaxation of the bound 0) is taken as 0.

        Returns
        -------
        ndarray, shape (5,)
            ``(alpha3, alpha4, alpha_w, alpha_psi, omega_star)``.
        """
        if groups is not None:
            if gains:
                raise ConfigError("give either groups or keyword gains, not both")
            if not (np.isclose(groups.alpha1, self.alpha1)
                    and np.isclose(groups.alpha2, self.alpha2)):
                raise ConfigError(f"groups are for alpha1={groups.alpha1}, alpha2="
                                  f"{groups.alpha2}; the model is for alpha1={self.alpha1},"
                                  f" alpha2={self.alpha2}")
            g = groups
        else:
            unknown = set(gains) - set(GAIN_NAMES)
            if unknown:
                raise ConfigError(f"unknown gain(s) {sorted(unknown)}; expected some of "
                                  f"{list(GAIN_NAMES)}")
            # a gain a solver returns from the bound 0 may sit up to Ipopt's bound
            # relaxation (bound_relax_factor = 1e-8) below it: that is the bound itself
            gains = {k: 0.0 if isinstance(v, float) and -BOUND_RELAX <= v < 0.0 else v
                     for k, v in gains.items()}
            g = Groups(alpha1=self.alpha1, alpha2=self.alpha2, **gains)
        ws = self.omega1 if g.omega_star is None else g.omega_star
        return np.array([g.alpha3, g.alpha4, g.alpha_w, g.alpha_psi, ws])

    def state_space(self, p: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Matrices of ``x' = A x + B u`` for fixed gains.

        Parameters
        ----------
        p : array_like, shape (5,)
            Gains, see :meth:`parameters`.

        Returns
        -------
        A, B : ndarray
            Shapes ``(nx, nx)`` and ``(nx, nq)``.
        """
        pv = self.check_gains(p)
        A, B = self._jac(pv)
        return np.asarray(A), np.asarray(B)

    def check_gains(self, p: ArrayLike) -> NDArray[np.float64]:
        """Validate a gain vector ``p = (alpha3, alpha4, alpha_w, alpha_psi, omega_star)``.

        Parameters
        ----------
        p : array_like, shape (5,)
            Gains.

        Returns
        -------
        ndarray, shape (5,)
            The gains as floats (a new array); a gain no more than
            :data:`BOUND_RELAX` below 0 (a solver's bound relaxation) is returned as 0.

        Raises
        ------
        ConfigError
            Not 5 finite numbers, a negative gain or ``omega_star <= 0``.
        """
        pv = np.array(p, dtype=float).ravel()
        if pv.shape != (5,) or not np.all(np.isfinite(pv)):
            raise ConfigError(f"p must be 5 finite numbers {GAIN_NAMES}, got {pv}")
        # a gain up to a solver's bound relaxation below 0 is the bound itself (as in
        # parameters()); Ipopt returns such values from a bound at 0
        small = (pv[:4] < 0) & (pv[:4] >= -BOUND_RELAX)
        pv[:4][small] = 0.0
        if np.any(pv[:4] < 0) or pv[4] <= 0:
            raise ConfigError(f"gains must be >= 0 and omega_star > 0, got "
                              f"{dict(zip(GAIN_NAMES, pv.tolist(), strict=True))}")
        return pv

    def eigenvalues(self, p: ArrayLike) -> NDArray[np.complex128]:
        """Closed-loop eigenvalues for fixed gains.

        Parameters
        ----------
        p : array_like, shape (5,)
            Gains.

        Returns
        -------
        ndarray
            Eigenvalues of ``A``, sorted by decreasing real part.
        """
        ev = np.linalg.eigvals(self.state_space(p)[0])
        return np.asarray(ev[np.argsort(-ev.real)])

    def is_stable(self, p: ArrayLike) -> bool:
        """Whether all closed-loop eigenvalues have negative real part.

        Parameters
        ----------
        p : array_like, shape (5,)
            Gains.

        Returns
        -------
        bool
            ``max Re(lambda) < -STABILITY_MARGIN``.
        """
        return bool(self.eigenvalues(p)[0].real < -STABILITY_MARGIN)

    def require_stable(self, p: ArrayLike) -> None:
        """Raise :class:`UnstableError` unless the gains are stable.

        Parameters
        ----------
        p : array_like, shape (5,)
            Gains.
        """
        lam = self.eigenvalues(p)[0]
        if not lam.real < -STABILITY_MARGIN:
            raise UnstableError(
                f"closed loop is unstable for gains "
                f"{dict(zip(GAIN_NAMES, np.asarray(p, float).tolist(), strict=True))}: "
                f"eigenvalue {lam:.4g}", max_real=float(lam.real))

    # ------------------------------------------------------------------ inputs
    def input_function(self, profile: Profile, *, panels: int | None = None,
                       order: int = 16) -> ca.Function:
        """``casadi.Function`` ``t -> u(t) = (F_w(t), F_psi(t))`` for a profile.

        Built once per profile and quadrature, then cached on the model (the
        Gauss quadrature is unrolled symbolically, which is the costly part).

        Parameters
        ----------
        profile : Profile
            Substrate profile.
        panels, order : int
            Quadrature (default: as for the Galerkin matrices).

        Returns
        -------
        casadi.Function
            ``u(t)`` of size ``nq``.
        """
        npan = max(8, self.basis.size) if panels is None else panels
        key = (str(profile.expression), npan, order)
        if key in self._ucache:
            return self._ucache[key]
        xq, wq = gauss_legendre(panels=npan, order=order)
        st = self.basis.state(xq)
        t = ca.SX.sym("t")
        eta, _, eta_xx = profile.function(ca.DM(xq).T, t)
        Fw = ca.DM(st[:, :, 0] * wq) @ eta.T
        Fp = ca.DM(st[self._ip, :, 2] * wq) @ eta_xx.T
        fun = ca.Function("u_of_t", [t], [ca.vertcat(Fw, Fp)], ["t"], ["u"])
        self._ucache[key] = fun
        return fun

    def loads(self, profile: Profile, t: ArrayLike) -> NDArray[np.float64]:
        """Numeric ``u(t)`` on a time grid.

        Parameters
        ----------
        profile : Profile
            Substrate profile.
        t : array_like
            Times.

        Returns
        -------
        ndarray, shape (len(t), nq)
            ``(F_w, F_psi)`` at each time.
        """
        ta = np.atleast_1d(np.asarray(t, dtype=float))
        f = self.input_function(profile)
        return np.asarray(f.map(len(ta))(ta[None, :])).T

    # ------------------------------------------------------------------ steady state
    def steady_state(self, p: ArrayLike, u: ArrayLike) -> NDArray[np.float64]:
        """Equilibrium ``q = (a, b)`` for a constant input.

        Parameters
        ----------
        p : array_like, shape (5,)
            Gains.
        u : array_like, shape (nq,)
            Constant ``(F_w, F_psi)``.

        Returns
        -------
        ndarray, shape (nq,)
            ``(a, b)``.

        Raises
        ------
        UnstableError
            If the gains are unstable (an unstable equilibrium is no result).
        """
        self.require_stable(p)
        A, B = self.state_space(p)
        ua = np.asarray(u, dtype=float).ravel()
        if ua.shape != (self.nq,):
            raise ConfigError(f"u must have {self.nq} entries, got {ua.shape}")
        x = np.linalg.solve(A, -B @ ua)
        return np.asarray(x[: self.nq])

    # ------------------------------------------------------------------ errors
    def tracking_errors(self, q: ArrayLike, u: ArrayLike) -> tuple[NDArray[np.float64],
                                                                  NDArray[np.float64]]:
        """Thesis tracking errors ``||F_w - M1 a||`` and ``||F_psi - K3 b||``.

        Parameters
        ----------
        q : array_like, shape (..., >= nq)
            Amplitudes ``(a, b, ...)``; extra trailing entries (velocities) are ignored.
        u : array_like, shape (..., nq)
            ``(F_w, F_psi)``, broadcast against ``q``.

        Returns
        -------
        eps_w, eps_psi : ndarray
            Euclidean norms over the modes.
        """
        nw, nq = self.nw, self.nq
        qa = np.asarray(q, dtype=float)
        ua = np.asarray(u, dtype=float)
        a, b = qa[..., :nw], qa[..., nw:nq]
        ew = ua[..., :nw] - a @ self.matrices.M1.T
        ep = ua[..., nw:nq] - b @ self.matrices.K3.T
        return np.linalg.norm(ew, axis=-1), np.linalg.norm(ep, axis=-1)

    def fields(self, q: ArrayLike, x: ArrayLike) -> tuple[NDArray[np.float64], ...]:
        """Reconstruct ``w, w_x, psi, psi_x`` at positions ``x``.

        Parameters
        ----------
        q : array_like, shape (..., >= nq)
            Amplitudes.
        x : array_like
            Positions in ``[0, 1]``.

        Returns
        -------
        tuple of ndarray
            Each of shape ``(..., len(x))``.
        """
        nw, nq = self.nw, self.nq
        qa = np.asarray(q, dtype=float)
        st = self.basis.state(x)
        a, b = qa[..., :nw], qa[..., nw:nq]
        sp = st[self._ip]
        return (a @ st[:, :, 0], a @ st[:, :, 1], b @ sp[:, :, 2], b @ sp[:, :, 3])
