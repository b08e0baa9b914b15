"""``mbopt schedule``: leg-stiffness schedules alpha3(t), alpha4(t) for model A (Ipopt)."""

from mbopt.jobs.schedule.run import ScheduleResult, as_ocp, solve_schedule
from mbopt.jobs.schedule.scenario import ScheduleProblem, load_schedule

__all__ = ["ScheduleProblem", "ScheduleResult", "as_ocp", "load_schedule", "solve_schedule"]
