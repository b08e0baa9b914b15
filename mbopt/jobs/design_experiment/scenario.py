"""What ``mbopt design-experiment`` designs: sensors, criterion, sampling, noise, prior."""

from __future__ import annotations

from dataclasses import dataclass

from mbopt._validate import choice, count, real
from mbopt.errors import ConfigError
from mbopt.identification.design import CRITERIA
from mbopt.identification.experiment_design import CHANNELS

__all__ = ["INPUT_MODES", "PH76", "DesignSettings"]

#: The thesis's specimen PH76 (beta1, beta2, beta_mu): the default nominal point.
PH76 = (0.80, 0.19, 3.76)
#: ``baseline``: keep the experiment's input; ``pulse``: also choose the length of a
#: full-amplitude pulse from t = 0 (written back as ``t_off``); ``profile``: a free
#: piecewise-constant input in [-amplitude, amplitude] (reported, not writable as an
#: experiment file).
INPUT_MODES = ("baseline", "pulse", "profile")


@dataclass(frozen=True)
class DesignSettings:
    """Validated settings of one experiment design.

    Parameters
    ----------
    sensors : int
        Number of sensors to place (1 to 20).
    criterion : str
        ``"D"``, ``"A"`` or ``"E"`` (on the relative information).
    channels : tuple of str
        Measured quantities (``w``, ``psi``), for the baseline and the design.
    rate : float
        Samples per time unit (the thesis: 1).
    t_end : float
        Duration (the thesis: 100).
    noise : float
        Relative noise of the baseline (the thesis: 0.04); converted once to an
        absolute standard deviation per channel at the nominal point, which the
        design keeps (a sensor's noise floor).
    nominal : tuple of float
        ``(beta1, beta2, beta_mu)`` where the information is taken.
    prior_spread : float
        Half-width factor of a log-uniform prior box around ``nominal``
        (1: a locally optimal design).
    prior_points : int
        Points of the prior box averaged (1 with ``prior_spread = 1``).
    min_spacing : float
        Least distance between sensors.
    input : str
        One of :data:`INPUT_MODES`.
    input_step : float
        Input interval for ``pulse`` and ``profile`` (a multiple of ``1 / rate``).
    candidates : int
        Candidate positions of the convex relaxation (evenly spaced on [0, 1]).
    baseline_sensors : tuple of float
        The baseline's sensors (the thesis: 0.5, 0.75).
    """

    sensors: int = 2
    criterion: str = "D"
    channels: tuple[str, ...] = CHANNELS
    rate: float = 1.0
    t_end: float = 100.0
    noise: float = 0.04
    nominal: tuple[float, float, float] = PH76
    prior_spread: float = 1.0
    prior_points: int = 1
    min_spacing: float = 0.05
    input: str = "baseline"
    input_step: float = 1.0
    candidates: int = 41
    baseline_sensors: tuple[float, ...] = (0.5, 0.75)

    def __post_init__(self) -> None:
        count("sensors", self.sensors, minimum=1, maximum=20)
        choice("criterion", self.criterion, CRITERIA)
        ch = tuple(self.channels)
        if not ch or len(set(ch)) != len(ch):
            raise ConfigError(f"channels must be distinct names of {list(CHANNELS)}, got "
                              f"{list(ch)}")
        for c in ch:
            choice("channels entry", c, CHANNELS)
        object.__setattr__(self, "channels", ch)
        real("rate", self.rate, minimum=0.0, strict=True)
        real("t_end", self.t_end, minimum=0.0, strict=True)
        if round(self.t_end * self.rate) < 1 or self.t_end * self.rate > 10_000:
            raise ConfigError(f"t_end * rate must give 1 to 10000 samples, got "
                              f"{self.t_end * self.rate:g}")
        real("noise", self.noise, minimum=0.0, strict=True)
        nom = tuple(real(f"nominal.{k}", v, minimum=0.0, strict=True)
                    for k, v in zip(("beta1", "beta2", "beta_mu"), self.nominal, strict=False))
        if len(nom) != 3 or len(self.nominal) != 3:
            raise ConfigError(f"nominal must be 3 values (beta1, beta2, beta_mu), got "
                              f"{list(self.nominal)}")
        object.__setattr__(self, "nominal", nom)
        real("prior_spread", self.prior_spread, minimum=1.0)
        count("prior_points", self.prior_points, minimum=1, maximum=64)
        if self.prior_spread == 1.0 and self.prior_points != 1:
            raise ConfigError(f"prior_points must be 1 when prior_spread = 1 (a point prior), "
                              f"got {self.prior_points}")
        real("min_spacing", self.min_spacing, minimum=0.0)
        if self.sensors > 1 and self.min_spacing * (self.sensors - 1) > 1.0:
            raise ConfigError(f"min_spacing must be <= 1/(sensors - 1) = "
                              f"{1.0 / (self.sensors - 1):g} for {self.sensors} sensors, got "
                              f"{self.min_spacing:g}")
        choice("input", self.input, INPUT_MODES)
        real("input_step", self.input_step, minimum=0.0, strict=True)
        count("candidates", self.candidates, minimum=2, maximum=1001)
        if self.candidates < self.sensors:
            raise ConfigError(f"candidates must be >= sensors = {self.sensors}, got "
                              f"{self.candidates}")
        bs = tuple(real("baseline_sensors entry", v) for v in self.baseline_sensors)
        if not bs or any(not 0 <= v <= 1 for v in bs) or len(set(bs)) != len(bs):
            raise ConfigError(f"baseline_sensors must be distinct positions in [0, 1], got "
                              f"{list(bs)}")
        object.__setattr__(self, "baseline_sensors", bs)
