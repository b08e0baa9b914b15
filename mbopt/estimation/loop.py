"""Output feedback of the nonlinear MPC loop: the feedback settings and the state estimators.

:class:`OutputFeedback` says what is measured (``w`` and ``psi`` at sensors, with noise)
and which estimator reconstructs the controller's state from it: the time-varying
Kalman filter (:class:`KalmanLoopEstimator`, :mod:`mbopt.estimation.kalman`) or the
moving-horizon estimator (:class:`MheLoopEstimator`,
:class:`mbopt.estimation.mhe_linear.TimeVaryingMhe`), both behind :class:`LoopEstimator` and
built by :func:`loop_estimator`. They use the model ``x+ = Phi(alpha_k) x + b_k``, the
controller model's exact interval for the applied gains and the reference's loads.
The loop itself is :mod:`mbopt.mpc.nonlinear_loop`, which re-exports these names.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import choice, count, positive
from mbopt.errors import ConfigError
from mbopt.estimation.kalman import KalmanFilter, sensor_matrix
from mbopt.estimation.mhe_linear import TimeVaryingMhe
from mbopt.mpc.nmpc import HorizonNlp

__all__ = ["LOOP_ESTIMATORS", "KalmanLoopEstimator", "LoopEstimator", "MheLoopEstimator",
           "OutputFeedback", "loop_estimator"]

#: Estimators of the output-feedback loop.
LOOP_ESTIMATORS = ("kalman", "mhe")


@dataclass(frozen=True)
class OutputFeedback:
    """Output feedback: sensors, noise and the estimator's tuning.

    Parameters
    ----------
    positions : tuple of float
        Sensor positions (``w`` and ``psi`` measured at each).
    noise_std : float
        Standard deviation of the measurement noise (also the estimator's ``R``).
    process_std : float
        The estimator's process noise, relative to the states' scale
        (:attr:`HorizonNlp.x_scale`): it covers the modes the controller lacks; also
        the prior covariance ``P0 = Q`` of the initial state (zero).
    seed : int
        Noise seed.
    kind : {"kalman", "mhe"}
        Time-varying Kalman filter or moving-horizon estimator (:func:`loop_estimator`).
    window : int
        MHE window ``N`` (``N + 1`` measurements).
    """

    positions: tuple[float, ...] = (0.1, 0.3, 0.5, 0.7, 0.9)
    noise_std: float = 1e-4
    process_std: float = 0.05
    seed: int = 0
    kind: str = "kalman"
    window: int = 10

    def __post_init__(self) -> None:
        pos = tuple(float(x) for x in self.positions)
        if not pos or any(not 0.0 <= x <= 1.0 for x in pos):
            raise ConfigError(f"positions must be a non-empty list in [0, 1], got {pos}")
        object.__setattr__(self, "positions", pos)
        positive("noise_std", self.noise_std)
        positive("process_std", self.process_std)
        choice("kind", self.kind, LOOP_ESTIMATORS)
        count("window", self.window, minimum=1, maximum=1000)


class LoopEstimator(Protocol):
    """What :func:`simulate_closed_loop` needs of an estimator of the controller's state.

    Each step: :meth:`update` with the step's measurement gives the estimate handed to
    the controller, then :meth:`predict` with the applied interval's affine model.
    """

    kind: str

    def reset(self) -> None:
        """Start again from the prior (zero state, covariance ``P0``)."""

    def update(self, y: ArrayLike) -> NDArray[np.float64]:
        """Take the step's measurement.

        Parameters
        ----------
        y : array_like, shape (ny,)
            Measurement.

        Returns
        -------
        ndarray, shape (nx,)
            The filtered estimate ``x_{k|k}`` (a new array).
        """

    def predict(self, A: ArrayLike, offset: ArrayLike) -> None:
        """Take the transition to the next measurement, ``x+ = A x + offset``.

        Parameters
        ----------
        A : array_like, shape (nx, nx)
            ``Phi(alpha_k)``.
        offset : array_like, shape (nx,)
            ``b_k``.
        """


class KalmanLoopEstimator:
    """The time-varying Kalman filter behind :class:`LoopEstimator`.

    Parameters
    ----------
    C : array_like, shape (ny, nx)
        Output matrix.
    Q, R, P0 : array_like
        Process-noise, measurement-noise and initial covariances (matrices).
    """

    kind = "kalman"

    def __init__(self, *, C: ArrayLike, Q: ArrayLike, R: ArrayLike, P0: ArrayLike) -> None:
        Cm = np.array(C, dtype=float, ndmin=2)
        nx = Cm.shape[1]
        self.kf = KalmanFilter(A=np.eye(nx), B=np.zeros((nx, 1)), C=Cm, Q=Q, R=R)
        self.P0 = np.array(P0, dtype=float, ndmin=2)
        if self.P0.shape != (nx, nx):
            raise ConfigError(f"P0 must be {nx}x{nx}, got {self.P0.shape}")
        self.reset()

    def reset(self) -> None:
        """Start again from the prior (zero state, covariance ``P0``)."""
        self._x, self._P = np.zeros(self.kf.nx), self.P0.copy()

    def update(self, y: ArrayLike) -> NDArray[np.float64]:
        """Measurement update.

        Parameters
        ----------
        y : array_like, shape (ny,)
            Measurement.

        Returns
        -------
        ndarray, shape (nx,)
            The filtered estimate (a new array).
        """
        self._x, self._P, _ = self.kf.update(self._x, self._P, y)
        return self._x.copy()

    def predict(self, A: ArrayLike, offset: ArrayLike) -> None:
        """Time update ``x+ = A x + offset``, ``P+ = A P A' + Q``.

        Parameters
        ----------
        A : array_like, shape (nx, nx)
            ``Phi(alpha_k)``.
        offset : array_like, shape (nx,)
            ``b_k``.
        """
        self._x, self._P = self.kf.predict(self._x, self._P, A=A, offset=offset)


class MheLoopEstimator:
    """The moving-horizon estimator behind :class:`LoopEstimator`.

    :class:`mbopt.estimation.mhe_linear.TimeVaryingMhe`: the window's least-squares problem on
    ``x+ = Phi(alpha_k) x + b_k`` solved in closed form (the model is affine in the
    state for the known gains and loads, so the window is a linear least-squares
    problem: exact in one banded solve, where Ipopt would iterate to the same point).
    Built once; the transitions are kept in the window.

    Parameters
    ----------
    C : array_like, shape (ny, nx)
        Output matrix.
    Q, R, P0 : array_like
        Process-noise, measurement-noise and initial covariances.
    window : int
        ``N``.
    """

    kind = "mhe"

    def __init__(self, *, C: ArrayLike, Q: ArrayLike, R: ArrayLike, P0: ArrayLike,
                 window: int) -> None:
        self.mhe = TimeVaryingMhe(C=C, window=window, Q=Q, R=R, P0=P0)
        self.reset()

    def reset(self) -> None:
        """Start again from the prior (zero state, covariance ``P0``)."""
        self.mhe.reset(x=np.zeros(self.mhe.nx))
        self._pending: tuple[Any, Any] = (None, None)

    def update(self, y: ArrayLike) -> NDArray[np.float64]:
        """Add the measurement (and the last transition) to the window and solve it.

        Parameters
        ----------
        y : array_like, shape (ny,)
            Measurement.

        Returns
        -------
        ndarray, shape (nx,)
            The window's estimate of the current state (a new array).
        """
        A, b = self._pending
        return self.mhe.step(y, A=A, offset=b).x

    def predict(self, A: ArrayLike, offset: ArrayLike) -> None:
        """Keep the transition for the next measurement.

        Parameters
        ----------
        A : array_like, shape (nx, nx)
            ``Phi(alpha_k)``.
        offset : array_like, shape (nx,)
            ``b_k``.
        """
        self._pending = (np.array(A, dtype=float), np.asarray(offset, dtype=float).ravel())


def loop_estimator(feedback: OutputFeedback, nlp: HorizonNlp, *,
                   C: ArrayLike | None = None) -> KalmanLoopEstimator | MheLoopEstimator:
    """The estimator of the controller model's state for an output-feedback setting.

    Parameters
    ----------
    feedback : OutputFeedback
        Sensors, noise and tuning (``kind`` picks the estimator).
    nlp : HorizonNlp
        The controller's NLP (its model and state scale).
    C : array_like, optional
        The estimator's output matrix (default :func:`~mbopt.estimation.kalman.sensor_matrix`
        of the controller's model at the sensors).

    Returns
    -------
    KalmanLoopEstimator or MheLoopEstimator
        With ``Q = P0 = diag((process_std * x_scale)^2)``, ``R = noise_std^2 I``.
    """
    model = nlp.problem.model
    Cm = (sensor_matrix(model, feedback.positions) if C is None
          else np.array(C, dtype=float, ndmin=2))
    Q = np.diag((feedback.process_std * nlp.x_scale) ** 2)
    R = feedback.noise_std ** 2 * np.eye(Cm.shape[0])
    if feedback.kind == "mhe":
        return MheLoopEstimator(C=Cm, Q=Q, R=R, P0=Q, window=feedback.window)
    return KalmanLoopEstimator(C=Cm, Q=Q, R=R, P0=Q)


