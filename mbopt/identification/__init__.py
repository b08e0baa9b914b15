"""Identification of the substrate from model C's measured deflections: data, the NLP, estimates."""

from mbopt.identification.data import Measurements, read_measurements, simulate_measurements
from mbopt.identification.experiment import Experiment
from mbopt.identification.identify import identify
from mbopt.identification.result import IdentificationResult

__all__ = [
    "Experiment",
    "IdentificationResult",
    "Measurements",
    "identify",
    "read_measurements",
    "simulate_measurements",
]
