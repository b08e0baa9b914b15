"""A candidate sensing experiment of model C: what is measured, when, under which input.

:class:`ExperimentDesign` is what :class:`mbopt.identification.fisher.FisherModel`
computes the information of and :mod:`mbopt.identification.design` optimises.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import choice, positive, real
from mbopt.errors import ConfigError
from mbopt.identification.experiment import Experiment

__all__ = ["CHANNELS", "THETA", "ExperimentDesign"]

#: The parameters whose information is computed, in order.
THETA = ("beta1", "beta2", "beta_mu")
#: Measurable channels.
CHANNELS = ("w", "psi")

@dataclass(frozen=True)
class ExperimentDesign:
    """A candidate experiment: what is measured, when, under which input and noise.

    Parameters
    ----------
    sensors : tuple of float
        Distinct sensor positions in ``[0, 1]``.
    channels : tuple of str
        Measured quantities, a subset of ``("w", "psi")``.
    rate : float
        Samples per time unit (first sample at ``1 / rate``).
    t_end : float
        Last sample time (``t_end * rate`` samples per sensor and channel).
    input_kind : str
        ``"boundary_force"`` or ``"distributed_torque"`` (as in :class:`Experiment`).
    amplitude : float
        Amplitude bound of the input (> 0).
    levels : tuple of float
        Piecewise-constant input profile: level ``j`` (in ``[-1, 1]``, times
        ``amplitude``) acts on ``[j input_step, (j + 1) input_step)``.  The thesis's
        step on ``[0, 20)`` with ``input_step = 1`` is 20 ones then zeros.
    input_step : float
        Length of one input interval, an integer multiple of ``1 / rate``.
    noise : float
        Relative noise level (0.04 = 4 %), used when ``sigma`` is not given.
    sigma : tuple of (str, float), optional
        Absolute noise standard deviation per channel, ``(("w", s_w), ("psi", s_p))``;
        ``None``: ``noise`` times the largest ``|signal|`` of this experiment
        (the model of :func:`mbopt.identification.data.simulate_measurements`).
    """

    sensors: tuple[float, ...] = (0.5, 0.75)
    channels: tuple[str, ...] = CHANNELS
    rate: float = 1.0
    t_end: float = 100.0
    input_kind: str = "boundary_force"
    amplitude: float = 1.0
    levels: tuple[float, ...] = (1.0,) * 20 + (0.0,) * 80
    input_step: float = 1.0
    noise: float = 0.04
    sigma: tuple[tuple[str, float], ...] | None = None

    def __post_init__(self) -> None:
        xs = tuple(real("design.sensors entry", v) for v in self.sensors)
        if not xs or any(not 0.0 <= v <= 1.0 for v in xs) or len(set(xs)) != len(xs):
            raise ConfigError(f"design.sensors must be distinct positions in [0, 1], got "
                              f"{list(xs)}")
        object.__setattr__(self, "sensors", xs)
        ch = tuple(self.channels)
        if not ch or len(set(ch)) != len(ch):
            raise ConfigError(f"design.channels must be distinct names of {list(CHANNELS)}, "
                              f"got {list(ch)}")
        for c in ch:
            choice("design.channels entry", c, CHANNELS)
        object.__setattr__(self, "channels", ch)
        positive("design.rate", self.rate)
        positive("design.t_end", self.t_end)
        if self.samples < 1:
            raise ConfigError(f"design.t_end * rate must give >= 1 sample, got "
                              f"{self.t_end * self.rate:g}")
        choice("design.input_kind", self.input_kind, ("boundary_force", "distributed_torque"))
        positive("design.amplitude", self.amplitude)
        positive("design.input_step", self.input_step)
        per = self.input_step * self.rate
        if abs(per - round(per)) > 1e-9 or round(per) < 1:
            raise ConfigError(f"design.input_step must be a multiple of 1/rate = "
                              f"{1 / self.rate:g}, got {self.input_step:g}")
        lv = tuple(real("design.levels entry", v) for v in self.levels)
        need = math.ceil(self.samples / round(per))
        if len(lv) != need:
            raise ConfigError(f"design.levels must have {need} entries (t_end / input_step), "
                              f"got {len(lv)}")
        if any(abs(v) > 1.0 + 1e-12 for v in lv):
            raise ConfigError(f"design.levels must lie in [-1, 1] (relative to the amplitude), "
                              f"got range [{min(lv):g}, {max(lv):g}]")
        if not any(v != 0 for v in lv):
            raise ConfigError("design.levels are all zero: the input excites nothing")
        object.__setattr__(self, "levels", lv)
        real("design.noise", self.noise, minimum=0.0, strict=True)
        if self.sigma is not None:
            sg = dict(self.sigma)
            missing = [c for c in ch if c not in sg]
            if missing:
                raise ConfigError(f"design.sigma lacks channel(s) {missing}")
            for c, v in sg.items():
                choice("design.sigma key", c, CHANNELS)
                positive(f"design.sigma.{c}", v)
            object.__setattr__(self, "sigma", tuple(sorted(sg.items())))

    @property
    def samples(self) -> int:
        """Sample times per sensor and channel."""
        return round(self.t_end * self.rate)

    @property
    def times(self) -> NDArray[np.float64]:
        """The sample times ``1/rate, 2/rate, ..., t_end``."""
        return np.arange(1, self.samples + 1) / self.rate

    def pulse(self) -> tuple[float, float, float] | None:
        """The profile as one pulse ``(t_on, t_off, signed amplitude)``, if it is one.

        Returns
        -------
        tuple or None
            ``None`` when the levels are not one block of equal nonzero values
            (such a profile has no :class:`Experiment` equivalent).
        """
        lv = np.asarray(self.levels)
        nz = np.flatnonzero(lv != 0)
        j0, j1 = int(nz[0]), int(nz[-1]) + 1
        if not np.all(lv[j0:j1] == lv[j0]):
            return None
        return (j0 * self.input_step, j1 * self.input_step, float(lv[j0]) * self.amplitude)

    @classmethod
    def from_experiment(cls, experiment: Experiment, *, sensors: ArrayLike = (0.5, 0.75),
                        channels: tuple[str, ...] = CHANNELS, rate: float = 1.0,
                        t_end: float = 100.0, input_step: float = 1.0,
                        noise: float = 0.04) -> ExperimentDesign:
        """The design of an :class:`Experiment` sampled as ``simulate-sensor`` samples it.

        Parameters
        ----------
        experiment : Experiment
            Its input (kind, amplitude, ``[t_on, t_off)``) is used.
        sensors, channels, rate, t_end, noise
            Sampling and noise (defaults: the thesis's).
        input_step : float
            Input interval; ``t_on`` and ``t_off`` must be multiples of it.

        Returns
        -------
        ExperimentDesign
            With relative noise.
        """
        n = math.ceil(round(t_end * rate) / round(input_step * rate))
        lv = []
        for j in range(n):
            mid = (j + 0.5) * input_step
            lv.append(1.0 if experiment.t_on <= mid < experiment.t_off else 0.0)
        for t in (experiment.t_on, experiment.t_off):
            q = t / input_step
            if t < n * input_step and abs(q - round(q)) > 1e-9:
                raise ConfigError(f"input.t_on/t_off = {t:g} is not a multiple of the input "
                                  f"step {input_step:g}")
        sign = 1.0 if experiment.amplitude >= 0 else -1.0
        return cls(sensors=tuple(float(v) for v in np.atleast_1d(sensors)),
                   channels=channels, rate=rate, t_end=t_end,
                   input_kind=experiment.input_kind, amplitude=abs(experiment.amplitude),
                   levels=tuple(sign * v for v in lv), input_step=input_step, noise=noise)
