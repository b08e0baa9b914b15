"""The MPC of :mod:`mbopt.mpc.qp` on any linear model, not only model A.

:class:`~mbopt.mpc.qp.ModelAMpc` plans on a :class:`~mbopt.mpc.plant.DiscretePlant`
``z+ = A z + B u`` with the cost ``z' Q z + u' R u``. :func:`zoh_plant` makes one from a
continuous model ``x' = Ac x + Bc u`` by the exact zero-order hold
(:func:`mbopt.numerics.lti.zoh_step`). A reference to track, ``r_k = C sigma_k`` with
``sigma+ = S sigma``, is a known exosystem (a constant, a ramp, a sinusoid): the
controller's state becomes ``z = (x, sigma)`` and the tracking cost
``(x - C sigma)' Q (x - C sigma)`` a quadratic form in ``z`` (:func:`track`), which is how
model A's MPC previews its reference (:mod:`mbopt.mpc.plant`).

Examples
--------
>>> import numpy as np
>>> from mbopt.mpc.qp import ModelAMpc, MpcSettings
>>> pl = zoh_plant([[0, 1], [0, 0]], [[0], [1]], dt=0.1)
>>> mpc = ModelAMpc(pl, np.eye(2), [[0.1]], MpcSettings(horizon=20, u_lower=-1, u_upper=1),
...                 formulation="sparse", solver="osqp", eps=1e-8)
>>> p = mpc.plan([1.0, 0.0])
>>> p.ok, bool(abs(p.u[0, 0]) <= 1 + 1e-6)
(True, True)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import float_array, positive
from mbopt.errors import ConfigError
from mbopt.mpc.plant import DiscretePlant
from mbopt.numerics.lti import zoh_step

__all__ = ["track", "zoh_plant"]


def zoh_plant(Ac: ArrayLike, Bc: ArrayLike, *, dt: float) -> DiscretePlant:
    """The exact zero-order-hold discretisation of ``x' = Ac x + Bc u``.

    Parameters
    ----------
    Ac, Bc : array_like
        Continuous-time model, ``(nx, nx)`` and ``(nx, nu)``.
    dt : float
        Sampling time.

    Returns
    -------
    DiscretePlant
        ``x+ = A x + B u`` (no exosystem: ``nx = nz``).

    Raises
    ------
    ConfigError
        For shapes that do not fit or non-finite entries.
    """
    positive("dt", dt)
    A = float_array("Ac", Ac)
    B = float_array("Bc", Bc)
    if A.ndim != 2 or B.ndim != 2 or A.shape[0] != A.shape[1] or B.shape[0] != A.shape[0]:
        raise ConfigError(f"Ac must be square and Bc have as many rows, got {A.shape}, "
                          f"{B.shape}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise ConfigError("Ac and Bc must be finite")
    Phi, Gamma = zoh_step(A, B, float(dt))
    return DiscretePlant(A=Phi, B=Gamma, dt=float(dt), nx=A.shape[0])


def track(plant: DiscretePlant, Q: ArrayLike, *, S: ArrayLike, C: ArrayLike
          ) -> tuple[DiscretePlant, NDArray[np.float64]]:
    """The plant augmented with a reference's exosystem, and the tracking weight.

    Parameters
    ----------
    plant : DiscretePlant
        ``x+ = A x + B u`` (without an exosystem).
    Q : array_like, shape (nx, nx)
        Weight of the tracking error ``x - r``.
    S : array_like, shape (ns, ns)
        One step of the exosystem, ``sigma+ = S sigma`` (for a ramp ``r = v t`` sampled
        every ``dt``: ``[[1, dt], [0, 1]]`` on ``sigma = (v t, v)``).
    C : array_like, shape (nx, ns)
        The reference ``r = C sigma``.

    Returns
    -------
    plant : DiscretePlant
        On ``z = (x, sigma)``, ``nx`` the model's part.
    Qz : ndarray, shape (nx + ns, nx + ns)
        ``[[Q, -Q C], [-C' Q, C' Q C]]``: ``z' Qz z = (x - C sigma)' Q (x - C sigma)``.

    Raises
    ------
    ConfigError
        For shapes that do not fit.
    """
    nx, nu = plant.nz, plant.nu
    W = float_array("Q", Q)
    Sm = float_array("S", S)
    Cm = float_array("C", C)
    ns = Sm.shape[0] if Sm.ndim == 2 else -1
    if W.shape != (nx, nx) or Sm.shape != (ns, ns) or Cm.shape != (nx, ns):
        raise ConfigError(f"Q must be {nx}x{nx}, S square (ns x ns) and C {nx}x ns, got "
                          f"{W.shape}, {Sm.shape}, {Cm.shape}")
    A = np.block([[plant.A, np.zeros((nx, ns))], [np.zeros((ns, nx)), Sm]])
    B = np.vstack([plant.B, np.zeros((ns, nu))])
    QC = W @ Cm
    Qz = np.block([[W, -QC], [-QC.T, Cm.T @ QC]])
    return DiscretePlant(A=A, B=B, dt=plant.dt, nx=nx), 0.5 * (Qz + Qz.T)
