"""Time simulation of the reduced-order models."""

from mbopt.sim.result import SimulationResult
from mbopt.sim.simulate import simulate

__all__ = ["SimulationResult", "simulate"]
