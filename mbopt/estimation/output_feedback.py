"""State estimation of the linear model-A MPC loop: output feedback.

Instead of the modal state, the loop (:func:`~mbopt.mpc.closed_loop.run_closed_loop`)
may measure the plant's deflection ``w`` and rotation ``psi`` at sensor points (model
C's sensor layout, :func:`~mbopt.estimation.kalman.sensor_matrix`) with Gaussian noise
(:class:`LinearOutputFeedback`: sensors, noise and the estimator's tuning), and an
estimator on the controller's model (:class:`ModalEstimator`: a Kalman filter or the
closed-form linear MHE :class:`~mbopt.estimation.mhe_linear.LinearMhe`, built by
:func:`modal_estimator`) gives the controller its modal state. The reference's
exosystem state ``sigma`` is not estimated: it is the reference generator's own state,
known to the controller, and enters the estimator's model as a known input next to the
applied input. :func:`state_scale` gives the modal states' scale on which the
estimator's process noise is set.

(The nonlinear MPC's output feedback is :class:`mbopt.mpc.rti.OutputFeedback`, a
different class.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import choice, count, nonnegative, positive
from mbopt.errors import ConfigError
from mbopt.estimation.kalman import KalmanFilter, sensor_matrix
from mbopt.estimation.mhe_linear import LinearMhe
from mbopt.mpc.plant import DiscretePlant, ModelAPlant

__all__ = ["ESTIMATORS", "LinearOutputFeedback", "ModalEstimator", "modal_estimator",
           "state_scale"]

#: Estimator kinds of the loop (``"state"``: the plant's state itself).
ESTIMATORS = ("state", "kalman", "mhe")


@dataclass(frozen=True)
class LinearOutputFeedback:
    """Sensors, measurement noise and the estimator's tuning of the linear loop.

    Parameters
    ----------
    kind : {"kalman", "mhe"}
        Time-varying Kalman filter, or the closed-form linear MHE
        (:class:`~mbopt.estimation.mhe_linear.LinearMhe`).
    sensors : tuple of float
        Sensor positions in ``[0, 1]``; ``w`` and ``psi`` are measured at each.
    noise_std : float
        Standard deviation of the Gaussian noise added to each measurement (``>= 0``).
    process_std : float
        The estimator's process noise relative to the modal states' scale
        (:func:`state_scale`): ``Q = diag((process_std * s)^2)``; it also sets the
        prior covariance ``P0 = Q`` of the initial state (the plant starts at rest, the
        estimator from zero). It is what covers the modes a smaller model lacks.
    window : int
        MHE window ``N`` (measurements ``N + 1``).
    seed : int
        Noise seed.
    filter_noise_std : float, optional
        The estimator's measurement-noise standard deviation, ``R = filter_noise_std^2
        I`` (default ``noise_std``; required when ``noise_std = 0``).
    """

    kind: str = "kalman"
    sensors: tuple[float, ...] = (0.1, 0.3, 0.5, 0.7, 0.9)
    noise_std: float = 1e-4
    process_std: float = 0.05
    window: int = 10
    seed: int = 0
    filter_noise_std: float | None = None

    def __post_init__(self) -> None:
        choice("kind", self.kind, ESTIMATORS[1:])
        pos = tuple(float(x) for x in np.atleast_1d(np.asarray(self.sensors, dtype=float)))
        if not pos or any(not 0.0 <= x <= 1.0 for x in pos):
            raise ConfigError(f"sensors must be a non-empty list of positions in [0, 1], "
                              f"got {list(pos)}")
        object.__setattr__(self, "sensors", pos)
        nonnegative("noise_std", self.noise_std)
        positive("process_std", self.process_std)
        count("window", self.window, minimum=1, maximum=1000)
        count("seed", self.seed, minimum=0)
        r = self.noise_std if self.filter_noise_std is None else self.filter_noise_std
        if not r > 0:
            raise ConfigError(f"the estimator's measurement noise must be > 0: give "
                              f"filter_noise_std > 0 when noise_std = 0, got "
                              f"filter_noise_std = {self.filter_noise_std!r}, noise_std = "
                              f"{self.noise_std!r}")

    @property
    def r_std(self) -> float:
        """The estimator's measurement-noise standard deviation."""
        return float(self.noise_std if self.filter_noise_std is None
                     else self.filter_noise_std)


def state_scale(model: ModelAPlant) -> NDArray[np.float64]:
    """Scale of the modal states: RMS of the quasi-static response to the reference.

    The quasi-static state ``x = -A^+ A_sigma sigma(t)`` (zero acceleration under the
    reference's load) over one period of the reference gives the scale of the
    displacements, its time derivative that of the velocities (as the nonlinear MPC's
    state scaling); entries are floored at ``1e-3`` of the largest.

    Parameters
    ----------
    model : ModelAPlant
        The controller's model.

    Returns
    -------
    ndarray, shape (nx,)
        Positive scales of ``(a, b, a', b')``.
    """
    nx, nq = model.nx, model.model.nq
    A, As, S = model.Ac[:nx, :nx], model.Ac[:nx, nx:], model.Ac[nx:, nx:]
    ref = model.reference
    w = ref.frequency
    ts = (np.linspace(0.0, 2 * np.pi / w, 65)[:-1] if ref.temporal == "sin" and w > 0
          else np.zeros(1))
    sig = np.array([ref.sigma0(float(t)) for t in ts]).T
    X = -np.linalg.lstsq(A, As @ sig, rcond=None)[0]
    Xd = -np.linalg.lstsq(A, As @ S @ sig, rcond=None)[0]
    rms = np.sqrt(np.mean(np.r_[X[:nq], Xd[:nq]] ** 2, axis=1))
    top = float(rms.max())
    return np.maximum(rms, 1e-3 * top if top > 0 else 1.0)


class ModalEstimator:
    """Estimator of the modal state from ``y = C x + v`` with known inputs.

    Model ``x+ = A x + B u + w`` with ``u`` the known inputs (the applied input and the
    exosystem state, :func:`modal_estimator`). Built once; :meth:`estimate` is called
    once per step.

    Parameters
    ----------
    kind : {"kalman", "mhe"}
        Time-varying Kalman filter (Joseph form), or :class:`~mbopt.estimation.mhe_linear.LinearMhe`
        whose sliding window's arrival covariance is the filter's stationary predicted
        covariance (the discrete Riccati equation's solution). In this linear-Gaussian,
        unconstrained setting the MHE is a least-squares problem solved in closed
        form (one matrix-vector product per step) rather than by Ipopt
        (:class:`~mbopt.estimation.mhe.MovingHorizonEstimator` reaches the same minimiser,
        ``tests/test_mpc_estimation.py``, at much higher cost).
    A, B, C : array_like
        Model matrices.
    Q, R, P0 : array_like
        Process-noise, measurement-noise and initial prior covariances.
    window : int
        MHE window.
    x0 : array_like, optional
        Prior mean of the first state (default zero).
    """

    def __init__(self, kind: str, *, A: ArrayLike, B: ArrayLike, C: ArrayLike,
                 Q: ArrayLike, R: ArrayLike, P0: ArrayLike, window: int = 10,
                 x0: ArrayLike | None = None) -> None:
        self.kind = choice("kind", kind, ESTIMATORS[1:])
        self.kf = KalmanFilter(A=A, B=B, C=C, Q=Q, R=R)
        self.P0 = np.array(P0, dtype=float, ndmin=2)
        if self.P0.shape != (self.kf.nx, self.kf.nx):
            raise ConfigError(f"P0 must be {self.kf.nx}x{self.kf.nx}, got {self.P0.shape}")
        self.mhe: LinearMhe | None = None
        if self.kind == "mhe":
            try:
                P_arr = self.kf.steady_state().P_pred
            except (np.linalg.LinAlgError, ValueError) as exc:
                raise ConfigError(f"the sensors do not make the model detectable (no "
                                  f"stationary Kalman filter): {exc}") from exc
            self.mhe = LinearMhe(A=self.kf.A, B=self.kf.B, C=self.kf.C, window=window,
                                 Q=self.kf.Q, R=self.kf.R, P0=self.P0, P_arrival=P_arr)
        self.reset(x0)

    @property
    def ny(self) -> int:
        """Number of measurements."""
        return int(self.kf.C.shape[0])

    def reset(self, x0: ArrayLike | None = None) -> None:
        """Start again from the prior ``(x0, P0)``.

        Parameters
        ----------
        x0 : array_like, optional
            Prior mean of the first state (default zero).
        """
        nx = self.kf.nx
        x = np.zeros(nx) if x0 is None else np.array(x0, dtype=float).ravel()
        if x.shape != (nx,):
            raise ConfigError(f"x0 must have {nx} entries, got {x.shape}")
        self._x, self._P, self._first = x, self.P0.copy(), True
        if self.mhe is not None:
            self.mhe.reset(x=x)

    def estimate(self, y: ArrayLike, u_prev: ArrayLike | None) -> NDArray[np.float64]:
        """The filtered estimate ``x_{k|k}`` after measuring ``y_k``.

        Parameters
        ----------
        y : array_like, shape (ny,)
            The measurement.
        u_prev : array_like, optional
            The known input from the previous measurement to this one (ignored at the
            first call).

        Returns
        -------
        ndarray, shape (nx,)
            The estimate (a new array).
        """
        first, self._first = self._first, False
        if self.mhe is not None:
            return self.mhe.step(y, None if first else u_prev).x
        if not first:
            self._x, self._P = self.kf.predict(self._x, self._P, u_prev)
        self._x, self._P, _ = self.kf.update(self._x, self._P, y)
        return self._x.copy()


def modal_estimator(feedback: LinearOutputFeedback, model: ModelAPlant, discrete: DiscretePlant
                    ) -> ModalEstimator:
    """The estimator of ``model``'s modal state for a sensor layout.

    Parameters
    ----------
    feedback : LinearOutputFeedback
        Sensors and tuning.
    model : ModelAPlant
        The controller's model.
    discrete : DiscretePlant
        Its discretisation (the controller's ``plant``).

    Returns
    -------
    ModalEstimator
        Model ``x+ = A_xx x + [B_x, A_xsigma] (u, sigma)``, ``y = C x`` with ``C``
        sampling ``w`` and ``psi`` at the sensors, ``Q`` and ``P0`` from
        ``process_std`` and :func:`state_scale`, ``R = r_std^2 I``.
    """
    nx = model.nx
    if discrete.nx != nx or discrete.nz != model.nz:
        raise ConfigError(f"discrete must be the model's discretisation (nz = {model.nz}), "
                          f"got nz = {discrete.nz}")
    A = discrete.A[:nx, :nx]
    B = np.hstack([discrete.B[:nx], discrete.A[:nx, nx:]])
    C = sensor_matrix(model.model, feedback.sensors)
    Q = np.diag((feedback.process_std * state_scale(model)) ** 2)
    R = feedback.r_std ** 2 * np.eye(C.shape[0])
    return ModalEstimator(feedback.kind, A=A, B=B, C=C, Q=Q, R=R, P0=Q,
                          window=feedback.window)
