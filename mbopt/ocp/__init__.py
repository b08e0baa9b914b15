"""Optimal control problems (Ipopt) on the reduced-order models."""

from mbopt.ocp.schedule import ScheduleProblem, ScheduleResult, solve_schedule

__all__ = ["ScheduleProblem", "ScheduleResult", "solve_schedule"]
