"""What ``mbopt simulate-sensor`` simulates: true parameters, sampling, noise, sensors."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mbopt.errors import ConfigError
from mbopt.io.schema import Key, validate_value

__all__ = ["MAX_ROWS", "SensorSimulation", "planned_simulation"]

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


def planned_simulation(measurement: dict[str, Any], *, beta1: float, beta2: float,
                       beta_mu: float, seed: int = 1, **given: Any) -> SensorSimulation:
    """The simulation of an experiment's planned sampling, with explicit overrides.

    Each of ``noise, t_end, rate, sensors, with_psi`` is, in this order of precedence,
    the value given here (not ``None``), the experiment file's ``[measurement]`` value,
    or the :class:`SensorSimulation` default (the thesis's x = 0.5, 0.75, rate 1,
    t_end 100, 4 % noise, w and psi).

    Parameters
    ----------
    measurement : dict
        :attr:`mbopt.identification.experiment.Experiment.measurement`.
    beta1, beta2, beta_mu : float
        True substrate parameters.
    seed : int
        Random seed.
    **given : Any
        ``noise, t_end, rate, sensors, with_psi`` (``None``: not given).

    Returns
    -------
    SensorSimulation
        The validated simulation.

    Raises
    ------
    ConfigError
        For an unknown key or an invalid value.
    """
    names = ("noise", "t_end", "rate", "sensors", "with_psi")
    unknown = sorted(set(given) - set(names))
    if unknown:
        raise ConfigError(f"unknown simulation settings {unknown}; expected some of "
                          f"{list(names)}")
    kw: dict[str, Any] = {}
    for name in names:
        v = given.get(name)
        if v is None:
            v = measurement.get(name)
        if v is not None:
            kw[name] = tuple(v) if name == "sensors" else v
    return SensorSimulation(beta1=beta1, beta2=beta2, beta_mu=beta_mu, seed=seed, **kw)
