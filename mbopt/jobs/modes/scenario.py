"""What ``mbopt modes`` computes: the beam's groups and the number of modes."""

from __future__ import annotations

from dataclasses import dataclass

from mbopt.io.schema import Key, validate_value

__all__ = ["ModesScenario"]

_KEYS = {
    "alpha1": Key("float", minimum=0.0, strict=True),
    "alpha2": Key("float", minimum=0.0, strict=True),
    "alpha3": Key("float", minimum=0.0),
    "n": Key("int", minimum=1, maximum=60),
}


@dataclass(frozen=True)
class ModesScenario:
    """A validated modes request (the physical ranges are checked by
    :class:`mbopt.beam.modes.ModalBasis`: alpha1 in [1e-3, 10], alpha2 in [10, 1e9],
    alpha3 in [0, 1e6], alpha1 alpha2 alpha3 <= 1e7).

    Parameters
    ----------
    alpha1 : float
        ``kG/E``.
    alpha2 : float
        ``A l^2 / I``.
    alpha3 : float
        Distributed spring stiffness.
    n : int
        Number of elastic modes.
    show_all : bool
        Also list the rigid-like roots with their rigid-body share.
    """

    alpha1: float = 0.1
    alpha2: float = 1000.0
    alpha3: float = 0.0
    n: int = 7
    show_all: bool = False

    def __post_init__(self) -> None:
        for name, key in _KEYS.items():
            object.__setattr__(self, name, validate_value(name, getattr(self, name), key))
