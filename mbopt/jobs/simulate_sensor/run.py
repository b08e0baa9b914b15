"""Write synthetic sensor data (the ``mbopt simulate-sensor`` job).

For an experiment whose data are in SI units (``[data] units = "SI"``), the sampling
(``t_end`` [s], ``rate`` [Hz]) and the sensors [m] are in SI units too, and the file is
written in SI units (times shifted by ``[data] time_origin``), so that ``mbopt
identify`` with the same experiment file reads it back.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mbopt.errors import ConfigError
from mbopt.identification.data import Measurements, simulate_measurements
from mbopt.identification.experiment import Experiment
from mbopt.io.atomic import atomic_write_text
from mbopt.jobs.report import ShortRepr
from mbopt.jobs.simulate_sensor.scenario import SensorSimulation

__all__ = ["SensorDataOutcome", "run_simulate_sensor"]


@dataclass(frozen=True, repr=False)
class SensorDataOutcome(ShortRepr):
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
        CSV file to write (in SI units for an SI experiment).

    Returns
    -------
    SensorDataOutcome
        The data and the file.
    """
    phys = experiment.physical if experiment.data_layout.units == "SI" else None
    if phys is None:
        meas = simulate_measurements(experiment, beta1=sim.beta1, beta2=sim.beta2,
                                     beta_mu=sim.beta_mu, t_end=sim.t_end, rate=sim.rate,
                                     sensors=sim.sensors, noise=sim.noise, seed=sim.seed,
                                     with_psi=sim.with_psi)
        path = meas.write_csv(output) if output is not None else None
        return SensorDataOutcome(meas, path)
    times_s = np.arange(1, round(sim.t_end * sim.rate) + 1) / sim.rate
    xs = np.asarray(sim.sensors, dtype=float) / phys.length
    if np.any(xs > 1.0):
        raise ConfigError(f"sensors must lie on the beam, within [0, {phys.length:g}] m, got "
                          f"{list(sim.sensors)}")
    meas = simulate_measurements(experiment, beta1=sim.beta1, beta2=sim.beta2,
                                 beta_mu=sim.beta_mu, times=times_s / phys.tau, sensors=xs,
                                 noise=sim.noise, seed=sim.seed, with_psi=sim.with_psi)
    path = None
    if output is not None:
        origin = experiment.data_layout.time_origin
        lines = ["# SI units: t [s], x [m], w [m], psi [rad]",
                 "t,x,w" + (",psi" if meas.psi is not None else "")]
        for i in range(meas.t.size):
            row = [repr(float(meas.t[i] * phys.tau + origin)),
                   repr(float(meas.x[i] * phys.length)), repr(float(meas.w[i] * phys.length))]
            if meas.psi is not None:
                row.append(repr(float(meas.psi[i])))
            lines.append(",".join(row))
        path = atomic_write_text(Path(output), "\n".join(lines) + "\n")
    return SensorDataOutcome(meas, path)
