"""``mbopt reconstruct``: the substrate profile from the body's measured shape (model A)."""

from mbopt.jobs.reconstruct.run import ReconstructOutcome, plot_reconstruction, run_reconstruct
from mbopt.jobs.reconstruct.scenario import ReconstructScenario, load_reconstruct

__all__ = ["ReconstructOutcome", "ReconstructScenario", "load_reconstruct",
           "plot_reconstruction", "run_reconstruct"]
