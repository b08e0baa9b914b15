"""``mbopt design-experiment``: optimal sensor positions (and input) for identifying the
substrate of model C, with predicted standard errors against the thesis's layout."""

from mbopt.jobs.design_experiment.run import (
    DesignResult,
    designed_experiment,
    experiment_toml,
    run_design_experiment,
    write_designed_experiment,
)
from mbopt.jobs.design_experiment.scenario import DesignSettings

__all__ = ["DesignResult", "DesignSettings", "designed_experiment", "experiment_toml",
           "run_design_experiment", "write_designed_experiment"]
