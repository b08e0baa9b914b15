"""The ``mbopt codesign --plot`` figure of a distributed design: what a designer reads.

Panels: the designed ``alpha3(x)`` and ``alpha4(x)`` along the body against the bounds
and the uniform design of the thesis grid, with the coefficients on a bound marked;
the Pareto front of tracking cost against the stiffness measure (when the result has
one, :func:`mbopt.design.front.pareto_front`); the derivative of the optimal objective
with respect to each coefficient's active bound (:meth:`DesignResult.sensitivity`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mbopt.design.problem import DesignProblem
from mbopt.design.result import DesignResult
from mbopt.errors import ConfigError
from mbopt.io.atomic import FIGURE_SUFFIXES, save_figure

__all__ = ["plot_design"]

_FIELDS = (("alpha3", "tab:blue"), ("alpha4", "tab:orange"), ("alpha_w", "tab:purple"),
           ("alpha_psi", "tab:brown"))


def _peaks(problem: DesignProblem, xs: NDArray[np.float64]) -> NDArray[np.float64]:
    """Where each basis function peaks (a segment's middle for piecewise constant)."""
    d = problem.design
    if d.parametrisation == "constant":
        return (np.arange(d.segments) + 0.5) / d.segments
    return np.asarray(xs[np.argmax(d.basis(xs), axis=1)])


def plot_design(problem: DesignProblem, result: DesignResult, path: str | Path, *,
                points: int = 801, dpi: int = 100) -> Path:
    """Draw a solved distributed design, its front and its bound sensitivities.

    Parameters
    ----------
    problem : DesignProblem
        The problem.
    result : DesignResult
        Its solution (:func:`mbopt.design.run.run_design`), with or without a front.
    path : str or Path
        Figure to write (``.png``, ``.pdf`` or ``.svg``), atomically.
    points : int
        Positions along the body at which the fields are drawn.
    dpi : int
        Resolution of a ``.png``.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ConfigError
        If the suffix is not a figure's, or ``result`` has another design size.
    """
    out = Path(path)
    if out.suffix.lower() not in FIGURE_SUFFIXES:
        raise ConfigError(f"the figure must end in {', '.join(FIGURE_SUFFIXES)}, got "
                          f"{str(out)!r}")
    if result.x.size != problem.design.size:
        raise ConfigError(f"the result has {result.x.size} design variables, the problem "
                          f"{problem.design.size}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    front = result.pareto
    rows = 1 + len(problem.design.field_names) // 2
    fig = plt.figure(figsize=(11, 3.75 * rows), layout="constrained")
    try:
        gs = fig.add_gridspec(rows, 2)
        axes = tuple(fig.add_subplot(gs[j // 2, j % 2])
                     for j in range(len(problem.design.field_names)))
        if front:
            axf, axs = fig.add_subplot(gs[-1, 0]), fig.add_subplot(gs[-1, 1])
            _front_panel(axf, front, result, problem.price_measure(result.x),
                         "int alpha3^2 + alpha4^2 dx" if problem.design.price_form ==
                         "quadratic" else "int alpha3 + alpha4 dx")
        else:
            axs = fig.add_subplot(gs[-1, :])
        _field_panels(problem, result, axes, points)
        _sensitivity_panel(axs, result)
        k = problem.design.segments
        fig.suptitle(f"{k} segment{'s' if k > 1 else ''} ({problem.design.parametrisation}):"
                     f" objective {result.objective:.5g}, tracking {result.tracking_cost:.5g},"
                     f" spectral abscissa {result.spectral_abscissa:.4g}"
                     f"{' (certified)' if result.certified else ' (NOT certified)'}",
                     fontsize=10)
        save_figure(fig, out, dpi=dpi)
    finally:
        plt.close(fig)
    return out


def _field_panels(problem: DesignProblem, result: DesignResult, axes: tuple[Any, ...],
                  points: int) -> None:
    d = problem.design
    xs = np.linspace(0.0, 1.0, max(int(points), 2))
    k = d.segments
    fields = result.fields()
    ob = result.on_bound()
    peaks = _peaks(problem, xs)
    grid = result.grid_best
    for j, (ax, (name, colour)) in enumerate(zip(axes, _FIELDS, strict=False)):
        lo, hi = d.lower[j * k:(j + 1) * k], d.upper[j * k:(j + 1) * k]
        ax.plot(xs, d.field_values(fields[name], xs), color=colour, lw=2,
                label=f"designed {name}(x)")
        ax.plot(xs, d.field_values(lo, xs), "k--", lw=0.8, label="bounds")
        ax.plot(xs, d.field_values(hi, xs), "k--", lw=0.8)
        if grid is not None and name in grid["design"]:
            ax.axhline(float(grid["design"][name]), color="gray", ls=":", lw=1.5,
                       label=f"uniform grid best ({float(grid['design'][name]):g})")
        for side, bound, mark in (("lower", lo, "v"), ("upper", hi, "^")):
            idx = ob.get(name, {}).get(side, [])
            if idx:
                ax.plot(peaks[idx], bound[idx], mark, color="red", ms=6,
                        label=f"on the {side} bound ({len(idx)})")
        ax.set(xlabel="position along the body x", ylabel=name, title=f"{name}(x)")
        ax.legend(fontsize=7, loc="best")


def _front_panel(ax: Any, front: list[dict[str, Any]], result: DesignResult,
                 measure: float, what: str) -> None:
    s = np.array([p["stiffness_measure"] for p in front], dtype=float)
    j = np.array([p["tracking_cost"] for p in front], dtype=float)
    ok = np.array([bool(p["certified"]) for p in front])
    ax.plot(s, j, "-", color="tab:green", lw=1)
    ax.plot(s[ok], j[ok], "o", color="tab:green", label="front (certified)")
    if not ok.all():
        ax.plot(s[~ok], j[~ok], "x", color="red", label="not certified")
    for p in front:
        ax.annotate(f"{p['price_weight']:.0e}", (p["stiffness_measure"], p["tracking_cost"]),
                    fontsize=7, textcoords="offset points", xytext=(4, 4))
    ax.plot([measure], [result.tracking_cost], "*", ms=12, color="black",
            label="the design")
    ax.set(xscale="log", yscale="log", xlabel=f"stiffness measure S = {what}",
           ylabel="tracking cost", title="Pareto front (labels: price weight rho_s)")
    ax.legend(fontsize=7)


def _sensitivity_panel(ax: Any, result: DesignResult) -> None:
    k = result.segments
    der = -np.asarray(result.multipliers, dtype=float) if result.multipliers.size else \
        np.zeros(result.x.size)
    active = np.zeros(result.x.size, dtype=bool)
    nf = len(result.field_names)
    for j, (name, _) in enumerate(_FIELDS[:nf]):
        for side in ("lower", "upper"):
            active[[j * k + i for i in result.on_bound().get(name, {}).get(side, [])]] = True
    der = np.where(active, der, 0.0)
    pos = np.arange(k)
    width = 0.8 / nf
    for j, (name, colour) in enumerate(_FIELDS[:nf]):
        ax.bar(pos + (j - (nf - 1) / 2) * width, der[j * k:(j + 1) * k], width,
               color=colour, label=name)
    ax.axhline(0.0, color="black", lw=0.6)
    ax.set_xticks(pos if k <= 16 else pos[::max(k // 8, 1)])
    ax.set(xlabel="segment (coefficient index)", ylabel="d objective* / d bound",
           title=f"bound sensitivities ({int(active.sum())} active "
                 f"bound{'s' if int(active.sum()) != 1 else ''})")
    m = result.margin
    tight = m is not None and result.spectral_abscissa >= -m - 1e-6 * max(1.0, m)
    ax.text(0.01, 0.97, f"d objective* / d margin = {result.margin_sensitivity:.4g}" if tight
            else "margin not active", transform=ax.transAxes, va="top", fontsize=8)
    ax.legend(fontsize=7, loc="upper center")
