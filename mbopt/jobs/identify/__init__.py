"""``mbopt identify``: the substrate's parameters from model C's measured deflections."""

from mbopt.jobs.identify.run import IdentifyOutcome, run_identify
from mbopt.jobs.identify.scenario import experiment_from_dict, load_experiment

__all__ = ["IdentifyOutcome", "experiment_from_dict", "load_experiment", "run_identify"]
