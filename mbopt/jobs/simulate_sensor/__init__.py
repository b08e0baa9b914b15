"""``mbopt simulate-sensor``: synthetic measurements of a sensing experiment."""

from mbopt.jobs.simulate_sensor.run import SensorDataOutcome, run_simulate_sensor
from mbopt.jobs.simulate_sensor.scenario import SensorSimulation

__all__ = ["SensorDataOutcome", "SensorSimulation", "run_simulate_sensor"]
