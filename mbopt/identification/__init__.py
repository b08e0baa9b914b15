"""Identification of the substrate from model C's measured deflections: data, the NLP, estimates."""

from mbopt.identification.data import Measurements, read_measurements, simulate_measurements
from mbopt.identification.experiment import Experiment
from mbopt.identification.identify import IdentificationResult, identify

__all__ = [
    "Experiment",
    "IdentificationResult",
    "Measurements",
    "identify",
    "read_measurements",
    "simulate_measurements",
]
