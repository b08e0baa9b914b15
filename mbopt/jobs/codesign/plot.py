"""The ``mbopt codesign --plot`` figure: the simulated cost over the design box and,
with ``--pareto``, the front with the thesis's nine grid designs."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from mbopt.jobs.codesign.grid import GRID_ALPHA3, GRID_ALPHA4, grid_costs, grid_designs
from mbopt.jobs.codesign.result import CodesignResult
from mbopt.jobs.codesign.scenario import CodesignProblem

__all__ = ["plot_codesign"]


def plot_codesign(problem: CodesignProblem, result: CodesignResult, path: str | Path, *,
                  points: int = 11) -> Path:
    """Simulated cost on a grid over the bounds, the thesis's grid and the optimum.

    If the result carries a Pareto front, a second panel draws it (tracking cost
    against the stiffness measure, both simulated) with the nine grid designs. With
    designed damping the surface is drawn at the optimum's damping; with several
    scenarios it is their aggregate (:func:`mbopt.jobs.codesign.grid.grid_costs`).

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
    if problem.design_damping and result.alpha_w is not None and result.alpha_psi is not None:
        # the cost surface over (alpha3, alpha4) at the designed damping
        problem = replace(problem, alpha_w=result.alpha_w, alpha_psi=result.alpha_psi)
    a3 = np.linspace(*problem.alpha3_bounds, points)
    a4 = np.linspace(*problem.alpha4_bounds, points)
    J = grid_costs(problem, a3, a4)
    front = result.pareto
    if front:
        fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.5))
    else:
        fig, ax = plt.subplots(figsize=(6, 4.5))
    try:
        if front:
            bx.plot([p["stiffness"] for p in front], [p["tracking_cost"] for p in front],
                    "r.-", label="Pareto front (epsilon-constraint)")
            grid = [g for g in grid_designs(problem) if np.isfinite(g["tracking_cost"])]
            ok = [g for g in grid if g["feasible"]]
            bad = [g for g in grid if not g["feasible"]]
            bx.plot([g["stiffness"] for g in ok], [g["tracking_cost"] for g in ok], "kx",
                    label="thesis grid")
            if bad:
                bx.plot([g["stiffness"] for g in bad], [g["tracking_cost"] for g in bad],
                        "o", mfc="none", color="gray", label="thesis grid, below margin")
            for g in grid:
                bx.annotate(f"({g['design']['alpha3']:g}, {g['design']['alpha4']:g})",
                            (g["stiffness"], g["tracking_cost"]), fontsize=7)
            bx.set(xlabel="stiffness measure S", ylabel="tracking cost (simulated)",
                   yscale="log")
            bx.legend(fontsize=8)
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
