"""Write synthetic sensor data (the ``mbopt simulate-sensor`` job)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mbopt.identification.data import Measurements, simulate_measurements
from mbopt.identification.experiment import Experiment
from mbopt.jobs.simulate_sensor.scenario import SensorSimulation

__all__ = ["SensorDataOutcome", "run_simulate_sensor"]


@dataclass(frozen=True)
class SensorDataOutcome:
    """Outcome of :func:`run_simulate_sensor`.

    Parameters
    ----------
    data : Measurements
        The synthetic measurements.
    path : Path or None
        Where they were written.
    """

    data: Measurements
    path: Path | None

    def to_dict(self) -> dict[str, Any]:
        """The ``mbopt simulate-sensor --json`` fields.

        Returns
        -------
        dict
            ``rows``, ``path``, ``sensors``.
        """
        return {"rows": int(self.data.t.size), "path": None if self.path is None else
                str(self.path), "sensors": self.data.sensors.tolist()}


def run_simulate_sensor(experiment: Experiment, sim: SensorSimulation, *,
                        output: str | Path | None = None) -> SensorDataOutcome:
    """Simulate measurements and write them atomically.

    Parameters
    ----------
    experiment : Experiment
        Beam, legs and load.
    sim : SensorSimulation
        True parameters, sampling and noise.
    output : str or Path, optional
        CSV file to write.

    Returns
    -------
    SensorDataOutcome
        The data and the file.
    """
    meas = simulate_measurements(experiment, beta1=sim.beta1, beta2=sim.beta2,
                                 beta_mu=sim.beta_mu, t_end=sim.t_end, rate=sim.rate,
                                 sensors=sim.sensors, noise=sim.noise, seed=sim.seed,
                                 with_psi=sim.with_psi)
    path = meas.write_csv(output) if output is not None else None
    return SensorDataOutcome(meas, path)
