"""``mbopt modes``: natural frequencies of the free-free Timoshenko beam."""

from mbopt.jobs.modes.run import ModesResult, run_modes
from mbopt.jobs.modes.scenario import ModesScenario

__all__ = ["ModesResult", "ModesScenario", "run_modes"]
