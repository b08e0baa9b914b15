"""``mbopt track``: shape tracking of a substrate profile by model A (chapter 4)."""

from mbopt.jobs.track.run import TrackingOutcome, run_tracking
from mbopt.jobs.track.scenario import TrackScenario, load_scenario

__all__ = ["TrackScenario", "TrackingOutcome", "load_scenario", "run_tracking"]
