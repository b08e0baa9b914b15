"""Model A as a linear plant with inputs and the reference's exogenous load.

The state of the augmented system is ``z = (a, b, a', b', sigma)``: the modal state of
:class:`~mbopt.models.shape_tracking.ShapeTrackingModel` and the reference's
exosystem state (:class:`~mbopt.mpc.reference.Reference`). In continuous time::

    x'     = A x + B_u u + B_model (F_w^e, F_psi^e) s(sigma)
    sigma' = S sigma

where ``B_model`` maps the profile loads of eq 4.8 (``alpha3 F_w``, ``-alpha4 F_psi``,
the leg forces of the reference), ``F^e`` are the loads of the reference's shape and
``B_u`` the actuators' columns (:mod:`mbopt.mpc.actuators`). :meth:`ModelAPlant.discretise`
is exact (one matrix exponential) with the inputs held over a step; the reference's load
is integrated exactly because it is part of the state.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import positive
from mbopt.beam.quadrature import gauss_legendre
from mbopt.errors import ConfigError
from mbopt.models.shape_tracking import ShapeTrackingModel
from mbopt.mpc.actuators import Actuator, generalized_forces, rotation_index
from mbopt.mpc.reference import Reference
from mbopt.numerics.lti import zoh_step

__all__ = ["DiscretePlant", "ModelAPlant"]

#: Quadrature of the field integrals (as in :mod:`mbopt.analysis.norms`).
PANELS, ORDER = 64, 16


@dataclass(frozen=True)
class DiscretePlant:
    """``z_{k+1} = A z_k + B u_k`` for one sampling time.

    Parameters
    ----------
    A, B : ndarray
        Step matrices, ``(nz, nz)`` and ``(nz, nu)``.
    dt : float
        Sampling time.
    nx : int
        Size of the modal state (the rest of ``z`` is the exosystem).
    """

    A: NDArray[np.float64]
    B: NDArray[np.float64]
    dt: float
    nx: int

    @property
    def nz(self) -> int:
        """Size of the augmented state."""
        return int(self.A.shape[0])

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return int(self.B.shape[1])


@dataclass(frozen=True)
class ModelAPlant:
    """Model A with actuators and a reference, in state-space form.

    Parameters
    ----------
    model : ShapeTrackingModel
        The reduced-order model.
    p : array_like, shape (5,)
        Gains ``(alpha3, alpha4, alpha_w, alpha_psi, omega_star)``
        (:meth:`ShapeTrackingModel.parameters`).
    actuators : tuple of Actuator
        The inputs.
    reference : Reference
        The tracked profile.

    Examples
    --------
    >>> from mbopt.mpc.actuators import Actuator
    >>> m = ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=2)
    >>> pl = ModelAPlant(m, m.parameters(alpha3=100, alpha4=1, alpha_w=10, alpha_psi=10),
    ...                  (Actuator("force", position=0.5),), Reference())
    >>> pl.nz, pl.nu
    (10, 1)
    """

    model: ShapeTrackingModel
    p: Any
    actuators: tuple[Actuator, ...]
    reference: Reference
    Ac: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    Bc: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        m = self.model
        pv = m.check_gains(self.p)
        object.__setattr__(self, "p", pv)
        object.__setattr__(self, "actuators", tuple(self.actuators))
        A, Bm = m.state_space(pv)
        nx, nw, nq = m.nx, m.nw, m.nq
        ns = self.reference.ns
        # the reference's loads (eq 4.7c) for its shape, as u = (F_w, F_psi) of the model
        xq, wq = gauss_legendre(panels=PANELS, order=ORDER)
        st = m.basis.state(xq)
        ip = rotation_index(m)
        e, _, exx = self.reference.fields(xq)
        load = np.r_[st[:, :, 0] @ (wq * e), st[ip, :, 2] @ (wq * exx)]
        Fw, Fp = generalized_forces(m, self.actuators, panels=PANELS, order=ORDER)
        c = m.alpha1 if m.variant == "consistent" else 1.0
        Bu = np.zeros((nx, Fw.shape[1]))
        Bu[nq:nq + nw] = np.linalg.solve(m.matrices.M1, Fw)
        Bu[nq + nw:] = np.linalg.solve(m.matrices.M2, Fp) / c
        Ac = np.zeros((nx + ns, nx + ns))
        Ac[:nx, :nx] = A
        Ac[:nx, nx] = Bm @ load  # the load is e-shaped times s = sigma[0]
        Ac[nx:, nx:] = self.reference.exosystem()
        Bc = np.zeros((nx + ns, Bu.shape[1]))
        Bc[:nx] = Bu
        object.__setattr__(self, "Ac", Ac)
        object.__setattr__(self, "Bc", Bc)

    @property
    def nx(self) -> int:
        """Size of the modal state ``(a, b, a', b')``."""
        return self.model.nx

    @property
    def nz(self) -> int:
        """Size of the augmented state ``(x, sigma)``."""
        return self.model.nx + self.reference.ns

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return len(self.actuators)

    def discretise(self, dt: float) -> DiscretePlant:
        """Exact discretisation with the inputs held over each step.

        Parameters
        ----------
        dt : float
            Sampling time.

        Returns
        -------
        DiscretePlant
            ``expm`` of the augmented matrix ``[[Ac, Bc], [0, 0]] dt``.
        """
        h = positive("dt", dt)
        Phi, Gamma = zoh_step(self.Ac, self.Bc, h)
        return DiscretePlant(A=Phi, B=Gamma, dt=h, nx=self.nx)

    def initial_state(self, t0: float = 0.0, x0: ArrayLike | None = None) -> NDArray[np.float64]:
        """Augmented state at ``t0``: the modal state (default rest) and ``sigma(t0)``.

        Parameters
        ----------
        t0 : float
            Start time.
        x0 : array_like, optional
            Modal state ``(a, b, a', b')`` (default zero).

        Returns
        -------
        ndarray, shape (nz,)
            ``z(t0)``.
        """
        x = np.zeros(self.nx) if x0 is None else np.array(x0, dtype=float).ravel()
        if x.shape != (self.nx,):
            raise ConfigError(f"x0 must have {self.nx} entries, got {x.shape}")
        return np.r_[x, self.reference.sigma0(t0)]

    def projection_to(self, other: ModelAPlant) -> NDArray[np.float64]:
        """Matrix mapping this plant's state to ``other``'s coordinates (L2 projection).

        The deflection and rotation fields (and their rates) are projected on the
        other basis: ``a_o = M1_o^{-1} int W_o W^T a`` and the same for ``b`` with the
        rotation fields; the exosystem state is copied. For the same model it is the
        identity.

        Parameters
        ----------
        other : ModelAPlant
            The target (a controller's model).

        Returns
        -------
        ndarray, shape (other.nz, nz)
            ``z_other = T z``.
        """
        if other.reference.ns != self.reference.ns:
            raise ConfigError("the two plants' references have different exosystems")
        xq, wq = gauss_legendre(panels=PANELS, order=ORDER)
        sa, so = self.model.basis.state(xq), other.model.basis.state(xq)
        ia, io = rotation_index(self.model), rotation_index(other.model)
        Tw = np.linalg.solve(other.model.matrices.M1, (so[:, :, 0] * wq) @ sa[:, :, 0].T)
        Tp = np.linalg.solve(other.model.matrices.M2,
                             (so[io, :, 2] * wq) @ sa[ia, :, 2].T)
        Tq = sla.block_diag(Tw, Tp)
        return np.asarray(sla.block_diag(Tq, Tq, np.eye(self.reference.ns)))
