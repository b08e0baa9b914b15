"""``mbopt reconstruct``: the substrate profile from measured deflections and rotations.

The data file is the identification's ``t,x,w[,psi]`` CSV
(:func:`mbopt.identification.data.read_measurements`). A static reconstruction uses
every row as a repeated reading of the equilibrium at its sensor (every sensor must
have the same number of readings); a moving one needs every sensor at the same,
equally spaced times.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt.errors import ConfigError
from mbopt.identification.data import Measurements, read_measurements
from mbopt.jobs.reconstruct.scenario import ReconstructScenario
from mbopt.jobs.report import ShortRepr
from mbopt.reconstruct.moving import reconstruct_moving
from mbopt.reconstruct.problem import Reconstruction
from mbopt.reconstruct.static import reconstruct_static

__all__ = ["ReconstructOutcome", "plot_reconstruction", "run_reconstruct", "tabulate"]


@dataclass(frozen=True, repr=False)
class ReconstructOutcome(ShortRepr):
    """What ``mbopt reconstruct`` reports.

    Parameters
    ----------
    result : Reconstruction
        The estimate and its band.
    scenario : str
        Scenario name.
    modes : int
        Elastic modes of the model.
    rigid : bool
        Whether the rigid-body modes are in the model.
    """

    result: Reconstruction
    scenario: str
    modes: int
    rigid: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready result.

        Returns
        -------
        dict
            :meth:`Reconstruction.to_dict` plus the scenario's name and basis.
        """
        return {**self.result.to_dict(), "scenario": self.scenario, "modes": self.modes,
                "rigid": self.rigid}


def tabulate(data: Measurements) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                          NDArray[np.float64], NDArray[np.float64] | None]:
    """Arrange long-layout readings as ``(times, sensors, w[k, s], psi[k, s])``.

    Parameters
    ----------
    data : Measurements
        Readings.

    Returns
    -------
    t, sensors, w, psi : ndarray
        Sample times of the first sensor, sensor positions, and the readings with
        one row per sample (``psi`` is ``None`` when not measured).

    Raises
    ------
    ConfigError
        If the sensors were not read at the same times.
    """
    xs = data.sensors
    t0 = data.t[data.x == xs[0]]
    W = np.empty((t0.size, xs.size))
    P = None if data.psi is None else np.empty_like(W)
    for j, x in enumerate(xs):
        sel = data.x == x
        ts = data.t[sel]
        if ts.size != t0.size or not np.allclose(ts, t0, rtol=0, atol=1e-9):
            raise ConfigError(f"the sensor at x = {x:g} was read at other times than the "
                              f"sensor at x = {xs[0]:g} ({ts.size} vs {t0.size} readings); "
                              f"reconstruction needs the sensors read together")
        W[:, j] = data.w[sel]
        if P is not None and data.psi is not None:
            P[:, j] = data.psi[sel]
    return t0, xs, W, P


def run_reconstruct(data_path: str | Path, scenario: ReconstructScenario) -> ReconstructOutcome:
    """Reconstruct the substrate of ``scenario`` from the readings in ``data_path``.

    Parameters
    ----------
    data_path : str or Path
        ``t,x,w[,psi]`` CSV.
    scenario : ReconstructScenario
        Model, legs and inverse-problem settings.

    Returns
    -------
    ReconstructOutcome
        The reconstruction and the scenario's description.
    """
    data = read_measurements(data_path)
    t, xs, W, P = tabulate(data)
    s = scenario.settings
    model = scenario.model()
    p = model.parameters(scenario.gains)
    common: dict[str, Any] = {
        "sensors": xs, "w": W, "psi": P, "noise_w": s["noise_w"],
        "noise_psi": s["noise_psi"] if P is not None else None,
        "basis": scenario.basis(), "prior": scenario.prior(),
        "bounds": (s["lower"], s["upper"]), "level": s["level"], "grid": s["grid"]}
    res: Reconstruction
    if s["mode"] == "static":
        res = reconstruct_static(model, p, **common)
    else:
        res = reconstruct_moving(model, p, t=t, time_scale=s["time_scale"],
                                 initial=s["initial"], **common)
    return ReconstructOutcome(result=res, scenario=scenario.name, modes=model.n,
                              rigid=model.rigid)


def plot_reconstruction(res: Reconstruction, path: str | Path, *,
                        truth: NDArray[np.float64] | None = None) -> Path:
    """Draw the estimate with its band (a static profile, or snapshots of a moving one).

    Parameters
    ----------
    res : Reconstruction
        The result.
    path : str or Path
        Figure file (.png, .pdf, .svg), written atomically.
    truth : ndarray, optional
        The true profile on the same grid, drawn dashed.

    Returns
    -------
    Path
        The file written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mbopt.io.atomic import save_figure

    static = res.eta.shape[0] == 1
    rows = [0] if static else sorted({0, res.eta.shape[0] // 2, res.eta.shape[0] - 1})
    fig, axes = plt.subplots(1, len(rows), figsize=(4.2 * len(rows), 3.2), squeeze=False)
    for ax, k in zip(axes[0], rows, strict=True):
        ax.fill_between(res.x, res.eta[k] - res.band[k], res.eta[k] + res.band[k],
                        alpha=0.3, label=f"{100 * res.level:g} % band")
        ax.plot(res.x, res.eta[k], label="estimate")
        if truth is not None:
            ax.plot(res.x, np.asarray(truth).reshape(res.eta.shape)[k], "k--", label="truth")
        ax.set_xlabel("x")
        ax.set_ylabel("eta")
        if not static:
            ax.set_title(f"t = {res.t[k]:g}")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    out = save_figure(fig, path)
    plt.close(fig)
    return Path(out)
