"""The ``mbopt codesign --plot`` figure: the simulated cost over the design box."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mbopt.jobs.codesign.run import GRID_ALPHA3, GRID_ALPHA4, CodesignResult, grid_costs
from mbopt.jobs.codesign.scenario import CodesignProblem

__all__ = ["plot_codesign"]


def plot_codesign(problem: CodesignProblem, result: CodesignResult, path: str | Path, *,
                  points: int = 11) -> Path:
    """Simulated cost on a grid over the bounds, the thesis's grid and the optimum.

    Parameters
    ----------
    problem : CodesignProblem
        The problem.
    result : CodesignResult
        Output of :func:`mbopt.jobs.codesign.run.solve_codesign`.
    path : str or Path
        Figure to write (``.png``, ``.pdf`` or ``.svg``).
    points : int
        Grid points per axis (``points**2`` simulations).

    Returns
    -------
    Path
        The file written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mbopt.io.atomic import save_figure

    out = Path(path)
    a3 = np.linspace(*problem.alpha3_bounds, points)
    a4 = np.linspace(*problem.alpha4_bounds, points)
    J = grid_costs(problem, a3, a4)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    try:
        masked = np.ma.masked_invalid(np.log10(np.where(np.isfinite(J), J, np.nan)))
        cs = ax.contourf(a3, a4, masked.T, levels=20, cmap="viridis")
        fig.colorbar(cs, ax=ax, label="log10 cost (simulated)")
        g3, g4 = np.meshgrid(GRID_ALPHA3, GRID_ALPHA4)
        ax.plot(g3.ravel(), g4.ravel(), "wx", label="thesis grid")
        ax.plot([result.alpha3], [result.alpha4], "r*", ms=14, label="co-designed")
        ax.set(xlabel="alpha3", ylabel="alpha4",
               xlim=problem.alpha3_bounds, ylim=problem.alpha4_bounds,
               title=f"cost {result.cost:.4g}, spectral abscissa "
                     f"{result.spectral_abscissa:.3g}")
        ax.legend(fontsize=8, loc="upper right")
        fig.tight_layout()
        save_figure(fig, out, dpi=110)
    finally:
        plt.close(fig)
    return out
