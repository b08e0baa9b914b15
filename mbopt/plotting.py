"""Figures for the CLI and the studies (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

if TYPE_CHECKING:
    from mbopt.identification.problem import SensorProblem
    from mbopt.identification.result import IdentificationResult
    from mbopt.jobs.schedule.run import ScheduleResult
    from mbopt.jobs.track.run import TrackingOutcome

__all__ = ["plot_follow", "plot_identification", "plot_schedule", "plot_tracking"]


def _save(fig: Any, out: Path) -> None:
    """Lay out, write atomically in the suffix's format (PNG, PDF, SVG) and close."""
    from mbopt.io.atomic import save_figure

    try:
        fig.tight_layout()
        save_figure(fig, out, dpi=110)
    finally:
        plt.close(fig)


def plot_tracking(outcome: TrackingOutcome, path: str | Path) -> Path:
    """Tracking errors over time and the final deformed shape against the profile.

    Parameters
    ----------
    outcome : TrackingOutcome
        Result of :func:`mbopt.jobs.track.run.run_tracking`.
    path : str or Path
        PNG file to write.

    Returns
    -------
    Path
        The file written.
    """
    out = Path(path)
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    r = outcome.result
    if r is None:
        for ax in axes:
            ax.text(0.5, 0.5, "unstable: no result", ha="center", va="center")
            ax.set_axis_off()
    else:
        axes[0].plot(r.t, r.eps_w)
        axes[0].set(xlabel="t", ylabel=r"$\|F_w - M_1 a\|$", title="deflection error")
        axes[1].plot(r.t, r.eps_psi)
        axes[1].set(xlabel="t", ylabel=r"$\|F_\psi - K_3 b\|$", title="curvature error")
        xs = np.linspace(0.0, 1.0, 201)
        w = r.fields(xs)[0][-1]
        eta = outcome.scenario.profile().eta(xs, float(r.t[-1]))
        axes[2].plot(xs, eta, "k--", label=r"substrate $\eta$")
        axes[2].plot(xs, w, label="body $w$")
        axes[2].set(xlabel="x", ylabel="w", title=f"shape at t = {r.t[-1]:g}")
        axes[2].legend()
    _save(fig, out)
    return out


def plot_identification(problem: SensorProblem, result: IdentificationResult,
                        path: str | Path) -> Path:
    """Measurements (dots) against the fitted model (lines), per sensor and quantity.

    Parameters
    ----------
    problem : SensorProblem
        The identification problem (data, grid, model).
    result : IdentificationResult
        The estimate.
    path : str or Path
        PNG file to write.

    Returns
    -------
    Path
        The file written.
    """
    out = Path(path)
    data = problem.data
    X = problem.states(result.theta)
    t = problem.grid.nodes
    panels = 3 if data.psi is not None else 2
    fig, axes = plt.subplots(1, panels, figsize=(4.6 * panels, 3.8))
    for j, xs in enumerate(data.sensors):
        sel = data.x == xs
        axes[0].plot(data.t[sel], data.w[sel], ".", color=f"C{j}", ms=3)
        axes[0].plot(t, X @ problem.Cw[j], color=f"C{j}", label=f"x = {xs:g}")
        if data.psi is not None:
            axes[1].plot(data.t[sel], data.psi[sel], ".", color=f"C{j}", ms=3)
            axes[1].plot(t, X @ problem.Cp[j], color=f"C{j}")
    axes[0].set(xlabel="t", ylabel="w", title="deflection")
    axes[0].legend(fontsize=8)
    if data.psi is not None:
        axes[1].set(xlabel="t", ylabel=r"$\psi$", title="rotation")
    Ce_mid = problem.model.output_matrices([0.5])[2][0]  # type: ignore[union-attr]
    eta_mid = X @ Ce_mid
    axes[-1].plot(t, eta_mid, "k")
    axes[-1].set(xlabel="t", ylabel=r"$\eta(1/2, t)$", title="substrate at x = 1/2")
    est = ", ".join(f"{k} = {v:.3g}" for k, v in result.estimates.items())
    fig.suptitle(f"{result.method}: {est}", fontsize=10)
    _save(fig, out)
    return out


def plot_follow(controller: Any, result: Any, path: str | Path, *,
                baseline: Any = None) -> Path:
    """Path, head trajectory and errors of a path-following run.

    Parameters
    ----------
    controller : PathFollowing
        The closed loop.
    result : PathFollowingResult
        Its simulation.
    path : str or Path
        PNG file to write.
    baseline : PathFollowingResult, optional
        A second run drawn for comparison (the passivity law under optimal forces).

    Returns
    -------
    Path
        The file written.
    """
    out = Path(path)
    fig, axes = plt.subplots(1, 3, figsize=(16, 4))
    c = controller.curve
    s = np.linspace(c.s_min, c.s_max, 400)
    P = c.point(s)
    axes[0].plot(P[:, 0], P[:, 1], "k--", label="substrate")
    axes[0].plot(result.xi[:, 0], result.xi[:, 1], label="head (rigid)")
    axes[0].set(xlabel="X", ylabel="Z", title="path")
    axes[0].legend()
    axes[1].semilogy(result.t, np.maximum(result.head_error, 1e-12), label="head error")
    axes[1].semilogy(result.t, np.maximum(np.abs(result.orientation_error), 1e-12),
                     label="orientation error")
    if baseline is not None:
        axes[0].plot(baseline.xi[:, 0], baseline.xi[:, 1], ":",
                     label=f"head (rigid), {baseline.controller}")
        axes[1].semilogy(baseline.t, np.maximum(baseline.head_error, 1e-12), ":",
                         label=f"head error, {baseline.controller}")
        axes[0].legend()
    # morphing snapshots: deflection against the substrate's offset, in the body frame
    for k in np.linspace(0, len(result.t) - 1, 5).astype(int)[1:]:
        snap = controller.snapshot(result.xi[k])
        line = axes[2].plot(snap["X1"], snap["w"], label=f"w, t = {result.t[k]:.0f}")
        axes[2].plot(snap["X1"], snap["w_desired"], "--", color=line[0].get_color())
    axes[2].set(xlabel="X1", ylabel="deflection", title="snapshots: w (solid), substrate "
                "offset (dashed)")
    axes[2].legend(fontsize=7)
    axes[1].set(xlabel="t", title=f"tracking errors ({result.controller})")
    axes[1].legend()
    _save(fig, out)
    return out


def plot_schedule(result: ScheduleResult, path: str | Path) -> Path:
    """Optimised leg-stiffness schedules against the best constant gains.

    Parameters
    ----------
    result : ScheduleResult
        Output of :func:`mbopt.jobs.schedule.run.solve_schedule`.
    path : str or Path
        Figure to write (``.png``, ``.pdf`` or ``.svg``).

    Returns
    -------
    Path
        The file written.
    """
    out = Path(path)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    t = result.t
    for ax, name, base in ((axes[0], "alpha3", result.baseline_gains[0]),
                           (axes[1], "alpha4", result.baseline_gains[1])):
        vals = getattr(result, name)
        ax.step(t, np.r_[vals, vals[-1]], where="post", label="schedule")
        ax.axhline(base, color="k", ls="--", label="best constant")
        ax.set(xlabel="t", ylabel=name, title=f"{name}(t)")
        ax.legend(fontsize=8)
    fig.suptitle(f"tracking cost {result.tracking_cost:.4g} against "
                 f"{result.baseline_tracking_cost:.4g} (constant)", fontsize=10)
    _save(fig, out)
    return out
