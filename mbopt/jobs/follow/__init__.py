"""``mbopt follow``: path following by model B, passivity law or optimal head forces."""

from mbopt.jobs.follow.run import FollowOutcome, run_follow
from mbopt.jobs.follow.scenario import FollowScenario, load_follow

__all__ = ["FollowOutcome", "FollowScenario", "load_follow", "run_follow"]
