"""Discrete Kalman filter for ``x+ = A x + B u + w``, ``y = C x + v`` (stationary, time-varying).

The outputs are the beam's deflection ``w`` and rotation ``psi`` at sensor points,
as in model C's sensor layout (:meth:`mbopt.models.sensing.SensingModel.output_matrices`):
``y = C x`` with ``C`` sampling the mode shapes ``W_i(x_s)`` and ``Psi_i(x_s)``
(:func:`sensor_matrix` builds it for model A). The filter is written as pure
functions of ``(x, P)`` (:meth:`KalmanFilter.predict`, :meth:`KalmanFilter.update`),
so a time-varying model (model A with the leg stiffnesses as inputs is linear in the
state for the applied gains, ``x+ = Phi(alpha_k) x + b_k``) passes its matrices per
step. :meth:`KalmanFilter.steady_state` is the stationary filter from the discrete
algebraic Riccati equation (:func:`scipy.linalg.solve_discrete_are`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import solve_discrete_are

from mbopt._validate import float_array
from mbopt.errors import ConfigError

__all__ = ["KalmanFilter", "KalmanRun", "SteadyStateKalman", "sensor_matrix"]


def _mat(name: str, value: ArrayLike, shape: tuple[int, int]) -> NDArray[np.float64]:
    a = np.array(float_array(name, value), dtype=float, ndmin=2)
    if a.shape != shape or not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} must be a finite {shape[0]}x{shape[1]} matrix, got "
                          f"shape {a.shape}")
    return a


def _covariance(name: str, value: ArrayLike, n: int, *, definite: bool) -> NDArray[np.float64]:
    a = _mat(name, value, (n, n))
    if not np.allclose(a, a.T, rtol=0.0, atol=1e-12 * max(1.0, float(np.abs(a).max()))):
        raise ConfigError(f"{name} must be symmetric")
    lam = float(np.linalg.eigvalsh(a).min())
    if lam < 0 or (definite and lam <= 0):
        raise ConfigError(f"{name} must be positive {'definite' if definite else 'semidefinite'}"
                          f", got smallest eigenvalue {lam:.3g}")
    return 0.5 * (a + a.T)


def sensor_matrix(model: Any, positions: ArrayLike, *, quantities: tuple[str, ...] = ("w", "psi")
                  ) -> NDArray[np.float64]:
    """Rows of ``C`` sampling ``w`` and/or ``psi`` of model A at sensor positions.

    Parameters
    ----------
    model : ShapeTrackingModel
        Model A (state ``(a, b, a', b')``).
    positions : array_like
        Sensor positions in ``[0, 1]``.
    quantities : tuple of {"w", "psi"}
        Which fields are measured (each gives ``len(positions)`` rows, in this order).

    Returns
    -------
    ndarray, shape (len(quantities) * len(positions), nx)
        ``y = C x``: ``W_i(x_s) a`` and ``Psi_i(x_s) b``; velocities are not measured.
    """
    xs = np.atleast_1d(np.asarray(positions, dtype=float))
    if xs.ndim != 1 or xs.size == 0 or np.any(xs < 0) or np.any(xs > 1):
        raise ConfigError(f"sensor positions must be a non-empty list in [0, 1], got {xs}")
    bad = set(quantities) - {"w", "psi"}
    if bad or not quantities:
        raise ConfigError(f"quantities must be some of ('w', 'psi'), got {quantities}")
    nq = model.nq
    w, _, psi, _ = model.fields(np.eye(nq), xs)  # (nq, ns): column j is mode j at x_s
    rows = {"w": w.T, "psi": psi.T}
    C = np.vstack([rows[q] for q in quantities])
    return np.hstack([C, np.zeros((C.shape[0], model.nx - nq))])


@dataclass(frozen=True)
class SteadyStateKalman:
    """Stationary Kalman filter.

    Parameters
    ----------
    P_pred : ndarray
        Predicted (a priori) covariance, the DARE's solution.
    P_filt : ndarray
        Filtered (a posteriori) covariance.
    gain : ndarray
        Kalman gain ``K = P_pred C' (C P_pred C' + R)^-1``.
    """

    P_pred: NDArray[np.float64]
    P_filt: NDArray[np.float64]
    gain: NDArray[np.float64]


@dataclass(frozen=True)
class KalmanRun:
    """A filtered sequence.

    Parameters
    ----------
    x : ndarray, shape (T, nx)
        Filtered estimates ``x_{k|k}``.
    P : ndarray, shape (T, nx, nx)
        Their covariances.
    innovations : ndarray, shape (T, ny)
        ``y_k - C x_{k|k-1}``.
    """

    x: NDArray[np.float64]
    P: NDArray[np.float64]
    innovations: NDArray[np.float64]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary.

        Returns
        -------
        dict
            ``x`` (list of lists) and the covariance traces.
        """
        return {"x": self.x.tolist(), "trace_P": np.trace(self.P, axis1=1, axis2=2).tolist()}


@dataclass(frozen=True)
class KalmanFilter:
    """Kalman filter for ``x+ = A x + B u + w``, ``y = C x + v``, ``w ~ N(0, Q)``, ``v ~ N(0, R)``.

    Parameters
    ----------
    A : array_like, shape (nx, nx)
        State matrix (a default: :meth:`predict` takes another per step).
    B : array_like, shape (nx, nu)
        Input matrix.
    C : array_like, shape (ny, nx)
        Output matrix.
    Q : array_like, shape (nx, nx)
        Process-noise covariance (positive semidefinite).
    R : array_like, shape (ny, ny)
        Measurement-noise covariance (positive definite).

    Examples
    --------
    >>> kf = KalmanFilter(A=[[0.9]], B=[[1.0]], C=[[1.0]], Q=[[1.0]], R=[[1.0]])
    >>> round(float(kf.steady_state().P_pred[0, 0]), 6)  # (0.81 + sqrt(4.6561)) / 2
    1.4839
    """

    A: Any
    B: Any
    C: Any
    Q: Any
    R: Any

    def __post_init__(self) -> None:
        A = np.array(float_array("A", self.A), dtype=float, ndmin=2)
        nx = A.shape[0]
        object.__setattr__(self, "A", _mat("A", A, (nx, nx)))
        B = np.array(float_array("B", self.B), dtype=float, ndmin=2)
        object.__setattr__(self, "B", _mat("B", B, (nx, B.shape[1])))
        C = np.array(float_array("C", self.C), dtype=float, ndmin=2)
        object.__setattr__(self, "C", _mat("C", C, (C.shape[0], nx)))
        object.__setattr__(self, "Q", _covariance("Q", self.Q, nx, definite=False))
        object.__setattr__(self, "R", _covariance("R", self.R, C.shape[0], definite=True))

    @property
    def nx(self) -> int:
        """Number of states."""
        return int(self.A.shape[0])

    def predict(self, x: ArrayLike, P: ArrayLike, u: ArrayLike | None = None, *,
                A: ArrayLike | None = None, B: ArrayLike | None = None,
                offset: ArrayLike | None = None) -> tuple[NDArray[np.float64],
                                                          NDArray[np.float64]]:
        """Time update ``x+ = A x + B u + offset``, ``P+ = A P A' + Q``.

        Parameters
        ----------
        x, P : array_like
            Filtered estimate and covariance.
        u : array_like, optional
            Input (default none).
        A, B : array_like, optional
            This step's matrices (default the filter's).
        offset : array_like, optional
            Known affine term (for example the load's response over the interval).

        Returns
        -------
        x, P : ndarray
            Predicted estimate and covariance (new arrays).
        """
        Ak = self.A if A is None else _mat("A", A, (self.nx, self.nx))
        xp = Ak @ np.asarray(x, dtype=float)
        if u is not None:
            Bk = self.B if B is None else np.asarray(B, dtype=float)
            xp = xp + Bk @ np.asarray(u, dtype=float)
        if offset is not None:
            xp = xp + np.asarray(offset, dtype=float)
        Pp = Ak @ np.asarray(P, dtype=float) @ Ak.T + self.Q
        return xp, 0.5 * (Pp + Pp.T)

    def update(self, x: ArrayLike, P: ArrayLike, y: ArrayLike
               ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Measurement update (Joseph form).

        Parameters
        ----------
        x, P : array_like
            Predicted estimate and covariance.
        y : array_like, shape (ny,)
            Measurement.

        Returns
        -------
        x, P, innovation : ndarray
            Filtered estimate, covariance and ``y - C x``.
        """
        xa, Pa = np.asarray(x, dtype=float), np.asarray(P, dtype=float)
        C = self.C
        e = np.asarray(y, dtype=float) - C @ xa
        S = C @ Pa @ C.T + self.R
        K = np.linalg.solve(S, C @ Pa).T
        IKC = np.eye(self.nx) - K @ C
        Pf = IKC @ Pa @ IKC.T + K @ self.R @ K.T
        return xa + K @ e, 0.5 * (Pf + Pf.T), e

    def steady_state(self) -> SteadyStateKalman:
        """Stationary covariance and gain from the discrete algebraic Riccati equation.

        Returns
        -------
        SteadyStateKalman
            ``P_pred`` solves ``P = A P A' - A P C' (C P C' + R)^-1 C P A' + Q``.
        """
        P = solve_discrete_are(self.A.T, self.C.T, self.Q, self.R)
        P = 0.5 * (P + P.T)
        C = self.C
        K = np.linalg.solve(C @ P @ C.T + self.R, C @ P).T
        Pf = (np.eye(self.nx) - K @ C) @ P
        return SteadyStateKalman(P_pred=P, P_filt=0.5 * (Pf + Pf.T), gain=K)

    def filter(self, y: ArrayLike, *, x0: ArrayLike, P0: ArrayLike,
               u: ArrayLike | None = None, steady: bool = False) -> KalmanRun:
        """Filter a measurement sequence (``x0, P0``: the prior of the first state).

        Parameters
        ----------
        y : array_like, shape (T, ny)
            Measurements ``y_0 .. y_{T-1}``.
        x0, P0 : array_like
            Prior mean and covariance of ``x_0``.
        u : array_like, shape (T, nu), optional
            Inputs (``u_k`` drives ``x_k -> x_{k+1}``).
        steady : bool
            Use the stationary gain (``P`` is then reported as ``P_filt``).

        Returns
        -------
        KalmanRun
            Filtered estimates, covariances and innovations.
        """
        Y = np.array(float_array("y", y), dtype=float, ndmin=2)
        T = Y.shape[0]
        Uarr = None if u is None else np.array(float_array("u", u), dtype=float, ndmin=2)
        x, P = np.asarray(x0, dtype=float).copy(), np.asarray(P0, dtype=float).copy()
        ss = self.steady_state() if steady else None
        xs, Ps, es = [], [], []
        for k in range(T):
            if k > 0:
                x, P = self.predict(x, P, None if Uarr is None else Uarr[k - 1])
            if ss is not None:
                e = Y[k] - self.C @ x
                x, P = x + ss.gain @ e, ss.P_filt
            else:
                x, P, e = self.update(x, P, Y[k])
            xs.append(x)
            Ps.append(P)
            es.append(e)
        return KalmanRun(x=np.array(xs), P=np.array(Ps), innovations=np.array(es))
