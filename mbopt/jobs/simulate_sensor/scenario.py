"""What ``mbopt simulate-sensor`` simulates: true parameters, sampling, noise, sensors."""

from __future__ import annotations

from dataclasses import dataclass

from mbopt.errors import ConfigError
from mbopt.io.schema import Key, validate_value

__all__ = ["MAX_ROWS", "SensorSimulation"]

#: Most rows a synthetic data set may have.
MAX_ROWS = 1_000_000

_KEYS = {
    "beta1": Key("float", minimum=0.0, strict=True, maximum=1e3),
    "beta2": Key("float", minimum=0.0, strict=True, maximum=1e3),
    "beta_mu": Key("float", minimum=0.0, strict=True, maximum=1e4),
    "noise": Key("float", minimum=0.0, maximum=1.0),
    "seed": Key("int", minimum=0, maximum=2**32 - 1),
    "t_end": Key("float", minimum=0.0, strict=True, maximum=1e5),
    "rate": Key("float", minimum=0.0, strict=True, maximum=1e4),
    "sensors": Key("floats", minimum=0.0, maximum=1.0, length=tuple(range(1, 101))),
}


@dataclass(frozen=True)
class SensorSimulation:
    """A validated synthetic experiment.

    Parameters
    ----------
    beta1, beta2, beta_mu : float
        True substrate parameters (> 0).
    noise : float
        Relative noise level in [0, 1] (0.04 = 4 %).
    seed : int
        Random seed in [0, 2^32 - 1].
    t_end : float
        Last sample time (``t_end * rate >= 1``).
    rate : float
        Samples per unit time.
    sensors : tuple of float
        Distinct positions in [0, 1] (at most 100).
    with_psi : bool
        Whether ``psi`` is measured too.
    """

    beta1: float
    beta2: float
    beta_mu: float
    noise: float = 0.04
    seed: int = 1
    t_end: float = 100.0
    rate: float = 1.0
    sensors: tuple[float, ...] = (0.5, 0.75)
    with_psi: bool = True

    def __post_init__(self) -> None:
        for name, key in _KEYS.items():
            object.__setattr__(self, name, validate_value(name, getattr(self, name), key))
        if len(set(self.sensors)) != len(self.sensors):
            raise ConfigError(f"sensors must be distinct, got {list(self.sensors)}")
        samples = round(self.t_end * self.rate)
        if samples < 1:
            raise ConfigError(f"t_end * rate must be >= 1 sample, got {self.t_end * self.rate:g}")
        rows = samples * len(self.sensors)
        if rows > MAX_ROWS:
            raise ConfigError(f"t_end * rate * sensors = {rows:.3g} rows; at most {MAX_ROWS} "
                              "are written")
