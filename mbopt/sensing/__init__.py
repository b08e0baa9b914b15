"""Model C used as a sensor: experiments, measurements, and parameter identification."""

from mbopt.sensing.data import Measurements, read_measurements, simulate_measurements
from mbopt.sensing.experiment import Experiment, load_experiment
from mbopt.sensing.identify import IdentificationResult, identify

__all__ = [
    "Experiment",
    "IdentificationResult",
    "Measurements",
    "identify",
    "load_experiment",
    "read_measurements",
    "simulate_measurements",
]
