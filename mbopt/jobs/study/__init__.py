"""``mbopt study run``: one problem, one job, many points, on a local pool or a Dask cluster."""

from mbopt.jobs.study.run import StudyOutcome, run_point, run_study
from mbopt.jobs.study.scenario import Study, expand_points, load_study
from mbopt.jobs.study.table import ResultsTable, read_results

__all__ = ["ResultsTable", "Study", "StudyOutcome", "expand_points", "load_study",
           "read_results", "run_point", "run_study"]
