"""Fisher information of the substrate parameters for a candidate sensing experiment.

A candidate experiment (:class:`ExperimentDesign`) fixes what model C's
identification measures: sensor positions, channels (``w`` and/or ``psi``),
sampling rate and duration, the input's kind, amplitude and piecewise-constant time
profile, and the noise.  For ``theta = (beta1, beta2, beta_mu)`` the information is

    F = sum_q J_q^T J_q / sigma_q^2,   J_q = d y_q / d theta,

with ``y_q`` the stacked predicted measurements of channel ``q`` (every sensor,
every sample time).  The Jacobian is exact: :class:`FisherModel` writes the exact
discretisation of model C on the sample grid (``[Phi g; 0 1] = expm([A h, B u0 h;
0 0])`` by the CasADi Taylor exponential of
:func:`mbopt.numerics.lti.zoh_step_mx`, as the identification problem does), rolls
it out symbolically and differentiates with ``casadi.jacobian``.  The response is
linear in the input levels, so the sensitivities of every unit input pulse are
computed once per ``theta``; an experiment's information is then a contraction of
them with the output rows of its sensors and its input levels, and the output rows
are smooth functions of the position (Chebyshev fits of the mode shapes,
:class:`ShapeFit`), which lets Ipopt move the sensors
(:mod:`mbopt.identification.design`).

Noise: ``sigma_q`` is either absolute (given, the model of a sensor with a fixed
noise floor) or, as in :func:`mbopt.identification.data.simulate_measurements`,
``noise`` times the largest ``|y_q|`` of the noise-free signal of the experiment
itself.  With ``sigma_q`` equal to ``scale_q * sigma_hat`` of an identification, ``F``
is the inverse of the Gauss-Newton covariance that :func:`mbopt.identification.identify`
reports (the same ``J``).
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import replace
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt.errors import ConfigError
from mbopt.identification.experiment import Experiment
from mbopt.identification.experiment_design import THETA, ExperimentDesign
from mbopt.identification.shape_fit import ShapeFit
from mbopt.numerics.lti import zoh_step_mx

__all__ = ["FisherModel", "predicted_stderr", "prior_points"]

log = logging.getLogger(__name__)


def prior_points(nominal: ArrayLike, *, spread: float = 2.0, count: int = 8,
                 seed: int = 0) -> NDArray[np.float64]:
    """Points of a prior box ``[nominal / spread, nominal * spread]`` (log-uniform).

    Scrambled Sobol points in the log of the box (seeded), the nominal point first.

    Parameters
    ----------
    nominal : array_like, shape (3,)
        Centre (geometric) of the box.
    spread : float
        Factor of the box's half-width (> 1).
    count : int
        Number of points including the nominal one (>= 1).
    seed : int
        Seed of the scrambling.

    Returns
    -------
    ndarray, shape (count, 3)
        The points.
    """
    from scipy.stats import qmc

    th = np.asarray(nominal, dtype=float).ravel()
    if th.shape != (3,) or np.any(th <= 0):
        raise ConfigError(f"nominal must be 3 positive values {THETA}, got {th.tolist()}")
    if not spread > 1.0:
        raise ConfigError(f"prior spread must be > 1, got {spread}")
    if count < 1:
        raise ConfigError(f"prior count must be >= 1, got {count}")
    if count == 1:
        return th[None, :].copy()
    m = max(0, math.ceil(math.log2(count - 1)))  # the first 2^m points keep the balance
    u = qmc.Sobol(3, scramble=True, seed=seed).random_base2(m)[:count - 1]
    pts = th * spread ** (2.0 * u - 1.0)
    return np.vstack([th, pts])


def predicted_stderr(F: ArrayLike) -> NDArray[np.float64]:
    """Predicted standard errors ``sqrt(diag(F^-1))`` (NaN where ``F`` is singular).

    Parameters
    ----------
    F : array_like, shape (k, k)
        Fisher information.

    Returns
    -------
    ndarray, shape (k,)
        Standard errors.
    """
    Fa = np.asarray(F, dtype=float)
    try:
        if np.linalg.cond(Fa) > 1e15:
            raise np.linalg.LinAlgError
        return np.asarray(np.sqrt(np.maximum(np.diag(np.linalg.inv(Fa)), 0.0)))
    except np.linalg.LinAlgError:
        return np.full(Fa.shape[0], np.nan)


class FisherModel:
    """Exact output sensitivities of one experiment's model on one sampling grid.

    Built once (the CasADi graph) per mechanical experiment (beam, legs, damping,
    substrate depth), input kind, sample rate, duration and input step; evaluated
    at any ``theta`` inside the experiment's bounds.

    Parameters
    ----------
    experiment : Experiment
        Beam, legs, damping, bounds of ``theta``; its input is not used.
    design : ExperimentDesign
        Supplies ``input_kind``, ``rate``, ``t_end`` and ``input_step``.

    Attributes
    ----------
    nq : int
        Modal coordinates that enter the outputs.
    n_levels : int
        Input intervals.
    shapes : ShapeFit
        The output rows as functions of the position.
    """

    def __init__(self, experiment: Experiment, design: ExperimentDesign) -> None:
        if getattr(experiment, "loads", ()):
            raise ConfigError("input: experiment design supports the single step load "
                              "(input.kind, amplitude, t_on, t_off), not a list of loads")
        ex = replace(experiment, input_kind=design.input_kind, amplitude=1.0,
                     unknowns=THETA)
        self.experiment = ex
        self.key = self.grid_key(design)
        m = ex.model()
        self.model = m
        self.shapes = ShapeFit(m)
        self.nq = self.shapes.nq
        self.nw = self.shapes.nw
        nx = m.nx
        self.u0 = ex.load_vector(m)
        self.lower = np.array([ex.bounds[k][0] for k in THETA])
        self.upper = np.array([ex.bounds[k][1] for k in THETA])
        h = 1.0 / design.rate
        N = design.samples
        per = round(design.input_step * design.rate)
        self.n_levels = math.ceil(N / per)
        norm = 2.0 * self._worst_norm(h)
        theta = ca.MX.sym("theta", 3)
        fixed = m.parameters(**ex.parameter_dict(beta1=1.0, beta2=1.0, beta_mu=1.0))
        p = ca.vertcat(theta, ca.DM(fixed[3:]))
        A, B = m.jacobian_function(p)
        Bu = ca.mtimes(B, ca.DM(self.u0))
        Phi, g = zoh_step_mx(A, Bu, h, norm=norm)
        # the system is time-invariant and starts at rest, so the response to the unit
        # pulse on interval j is that to the pulse on interval 0 delayed by j intervals:
        # one roll-out and one Jacobian give every pulse
        x = ca.MX.zeros(nx, 1)
        cols = []
        for k in range(N):
            x = ca.mtimes(Phi, x) + (g if k < per else 0.0)
            cols.append(x[:self.nq])
        Y = ca.vec(ca.horzcat(*cols))  # (nq * N): coordinate fastest, then time
        self._basis = ca.Function("fisher_pulse", [theta], [Y, ca.jacobian(Y, theta)],
                                  ["theta"], ["response", "sensitivity"])
        self._per = per
        self._N = N
        self._cache: dict[tuple[float, ...],
                          tuple[NDArray[np.float64], NDArray[np.float64]]] = {}

    @staticmethod
    def grid_key(design: ExperimentDesign) -> tuple[Any, ...]:
        """What a model depends on in a design (equal keys share one model).

        Parameters
        ----------
        design : ExperimentDesign
            A design.

        Returns
        -------
        tuple
            ``(input_kind, rate, t_end, input_step)``.
        """
        return (design.input_kind, float(design.rate), float(design.samples),
                float(design.input_step))

    def _worst_norm(self, h: float) -> float:
        worst = 0.0
        fixed = self.model.parameters(**self.experiment.parameter_dict(
            beta1=1.0, beta2=1.0, beta_mu=1.0))
        for corner in itertools.product(*zip(self.lower, self.upper, strict=True)):
            pv = fixed.copy()
            pv[:3] = corner
            A, B = self.model.state_space(pv)
            worst = max(worst, h * float(np.abs(A).sum(axis=0).max()),
                        h * float(np.abs(B @ self.u0).sum()))
        return worst

    def _check_theta(self, theta: ArrayLike) -> NDArray[np.float64]:
        th = np.asarray(theta, dtype=float).ravel()
        if th.shape != (3,) or not np.all(np.isfinite(th)):
            raise ConfigError(f"theta must be 3 finite values {THETA}, got {th.tolist()}")
        if np.any(th < self.lower) or np.any(th > self.upper):
            raise ConfigError(f"theta = {th.tolist()} is outside the identify.bounds box "
                              f"{self.lower.tolist()} .. {self.upper.tolist()}")
        return th

    def basis(self, theta: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Responses and sensitivities to unit input pulses (cached per ``theta``).

        Parameters
        ----------
        theta : array_like, shape (3,)
            ``(beta1, beta2, beta_mu)``.

        Returns
        -------
        R : ndarray, shape (N, nq, n_levels)
            Modal coordinates at the sample times per unit level.
        S : ndarray, shape (N, nq, 3, n_levels)
            Their derivatives with respect to ``theta``.
        """
        th = self._check_theta(theta)
        key = tuple(th.tolist())
        if key not in self._cache:
            Y0, J0 = self._basis(th)
            N, nq, nl, per = self._N, self.nq, self.n_levels, self._per
            y0 = np.asarray(Y0).reshape(N, nq)
            s0 = np.asarray(J0).reshape(N, nq, 3)
            R = np.zeros((N, nq, nl))
            S = np.zeros((N, nq, 3, nl))
            for j in range(nl):
                d = j * per
                R[d:, :, j] = y0[:N - d]
                S[d:, :, :, j] = s0[:N - d]
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[key] = (R, S)
        return self._cache[key]

    def _check(self, design: ExperimentDesign) -> None:
        if self.grid_key(design) != self.key:
            raise ConfigError(f"design (input kind, rate, samples, input step) = "
                              f"{self.grid_key(design)} does not match this model's {self.key}")

    def channel_rows(self, design: ExperimentDesign) -> dict[str, NDArray[np.float64]]:
        """Output rows of the design's sensors per channel.

        Parameters
        ----------
        design : ExperimentDesign
            The design.

        Returns
        -------
        dict
            ``channel -> (sensors, nq)`` rows (zero outside the channel's coordinates).
        """
        rows = self.shapes.rows(design.sensors)
        out = {}
        for c in design.channels:
            r = np.zeros_like(rows)
            sl = slice(0, self.nw) if c == "w" else slice(self.nw, self.nq)
            r[:, sl] = rows[:, sl]
            out[c] = r
        return out

    def predictions(self, design: ExperimentDesign,
                    theta: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """Noise-free measurements ``(samples, sensors)`` per channel.

        Parameters
        ----------
        design : ExperimentDesign
            The design.
        theta : array_like
            Parameters.

        Returns
        -------
        dict
            ``channel -> array``.
        """
        self._check(design)
        R, _ = self.basis(theta)
        u = design.amplitude * np.asarray(design.levels)
        Y = R @ u  # (N, nq)
        return {c: Y @ r.T for c, r in self.channel_rows(design).items()}

    def sigmas(self, design: ExperimentDesign, theta: ArrayLike) -> dict[str, float]:
        """Noise standard deviation per channel (absolute, or relative to the signal).

        Parameters
        ----------
        design : ExperimentDesign
            The design.
        theta : array_like
            Parameters at which a relative noise level is converted.

        Returns
        -------
        dict
            ``channel -> sigma``.
        """
        if design.sigma is not None:
            sg = dict(design.sigma)
            return {c: float(sg[c]) for c in design.channels}
        pred = self.predictions(design, theta)
        return {c: design.noise * float(np.abs(y).max()) for c, y in pred.items()}

    def jacobians(self, design: ExperimentDesign,
                  theta: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """``d y_q / d theta`` of the stacked measurements of each channel.

        Parameters
        ----------
        design : ExperimentDesign
            The design.
        theta : array_like
            Parameters.

        Returns
        -------
        dict
            ``channel -> (samples * sensors, 3)``, rows ordered by time then sensor
            (the order of :func:`mbopt.identification.data.simulate_measurements`).
        """
        self._check(design)
        _, S = self.basis(theta)
        u = design.amplitude * np.asarray(design.levels)
        Su = S @ u  # (N, nq, 3)
        return {c: np.einsum("sm,kmp->ksp", r, Su).reshape(-1, 3)
                for c, r in self.channel_rows(design).items()}

    def information(self, design: ExperimentDesign, theta: ArrayLike, *,
                    sigma_at: ArrayLike | None = None) -> NDArray[np.float64]:
        """Fisher information ``sum_q J_q^T J_q / sigma_q^2`` at one ``theta``.

        Parameters
        ----------
        design : ExperimentDesign
            The design.
        theta : array_like, shape (3,)
            Where the sensitivities are taken.
        sigma_at : array_like, optional
            Where a relative noise level is converted to ``sigma`` (default ``theta``).

        Returns
        -------
        ndarray, shape (3, 3)
            ``F``.
        """
        sig = self.sigmas(design, theta if sigma_at is None else sigma_at)
        F = np.zeros((3, 3))
        for c, J in self.jacobians(design, theta).items():
            F += J.T @ J / sig[c] ** 2
        return F

    def robust_information(self, design: ExperimentDesign,
                           thetas: ArrayLike) -> NDArray[np.float64]:
        """Average of :meth:`information` over prior points (the first one converts a
        relative noise level, so the noise is the same at every point).

        Parameters
        ----------
        design : ExperimentDesign
            The design.
        thetas : array_like, shape (P, 3)
            Prior points (:func:`prior_points`).

        Returns
        -------
        ndarray, shape (3, 3)
            Mean ``F``.
        """
        pts = np.atleast_2d(np.asarray(thetas, dtype=float))
        return np.mean([self.information(design, t, sigma_at=pts[0]) for t in pts], axis=0)

    def moment_tensor(self, design: ExperimentDesign, theta: ArrayLike,
                      *, with_input: bool) -> dict[str, NDArray[np.float64]]:
        """Per-channel tensors that give ``F`` as a quadratic form in the output rows.

        ``F = sum_q sum_s sum_mn c_m(x_s) c_n(x_s) M_q[m, n] / sigma_q^2`` with the
        design's input, or, with ``with_input``, ``M_q[m, n] = sum_jl u_j u_l
        K_q[j, l, m, n]``.

        Parameters
        ----------
        design : ExperimentDesign
            The design (its input unless ``with_input``).
        theta : array_like
            Parameters.
        with_input : bool
            Keep the input levels as free factors.

        Returns
        -------
        dict
            ``channel -> M (nq, nq, 3, 3)`` or ``K (n_levels, n_levels, nq, nq, 3, 3)``,
            including the amplitude squared.
        """
        self._check(design)
        _, S = self.basis(theta)
        S = design.amplitude * S
        out = {}
        for c in design.channels:
            sl = slice(0, self.nw) if c == "w" else slice(self.nw, self.nq)
            Sc = np.zeros_like(S)
            Sc[:, sl] = S[:, sl]
            if with_input:
                out[c] = np.einsum("kmpj,knrl->jlmnpr", Sc, Sc)
            else:
                Su = Sc @ np.asarray(design.levels)
                out[c] = np.einsum("kmp,knr->mnpr", Su, Su)
        return out
