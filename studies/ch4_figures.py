# Study runner: not converted. The figures are drawn from the time histories and
# deformed shapes of a few runs (custom panels, the substrate drawn under the beam); a
# study records scalar results per point. The underlying grid is studies/ch4_grid.toml.
# See docs/studies.md.
"""Chapter 4: Figures 4.9-4.13 regenerated as PNG files.

Run ``python -m studies.ch4_figures [OUTDIR]`` (default ``out/ch4``).

* 4.9 / 4.11: eps_w(t), eps_psi(t) for the first row (alpha4 = 0, alpha3 in
  {1, 10, 100}) and last column (alpha3 = 100, alpha4 in {0, 20, 50}) of the
  gain grid, with alpha_w = alpha_psi = 10 (4.9) and 3 (4.11; unstable
  combinations are drawn as a note, not as curves).
* 4.10: deformed shapes against the substrate, (a) alpha3 = 1, 10, 100 with
  alpha4 = 0; (b) alpha3 = 100 with alpha4 = 0, 20, 50.
* 4.12: deformed shapes with 1, 2 and 3 basis functions (alpha3 = 100, alpha4 = 1).
* 4.13: snapshots of the time-varying profile eq 4.14 (alpha3 = 100, alpha4 = 1,
  omega* = 1/2).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from mbopt.io.atomic import save_figure
from mbopt.models import ShapeTrackingModel
from mbopt.profiles import Profile
from mbopt.sim import simulate

XS = np.linspace(0.0, 1.0, 201)
VALLEY = Profile.valley(amplitude=0.1)
COMBOS = [(1.0, 0.0), (10.0, 0.0), (100.0, 0.0), (100.0, 20.0), (100.0, 50.0)]


def _model(n: int = 2) -> ShapeTrackingModel:
    return ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=n)


def error_histories(damping: float, t_end: float = 50.0) -> dict[tuple[float, float], object]:
    """Simulations behind Figures 4.9 (damping 10) and 4.11 (damping 3).

    Parameters
    ----------
    damping : float
        alpha_w = alpha_psi.
    t_end : float
        Horizon.

    Returns
    -------
    dict
        ``(alpha3, alpha4) -> SimulationResult``, or the largest eigenvalue real part
        (a float) for unstable gains.
    """
    m = _model()
    t = np.linspace(0.0, t_end, int(t_end / 0.05) + 1)
    out: dict[tuple[float, float], object] = {}
    for a3, a4 in COMBOS:
        p = m.parameters(alpha3=a3, alpha4=a4, alpha_w=damping, alpha_psi=damping)
        out[(a3, a4)] = (simulate(m, VALLEY, t, p=p) if m.is_stable(p)
                         else float(m.eigenvalues(p)[0].real))
    return out


def _fig_errors(hist: dict[tuple[float, float], object], title: str, path: Path) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    notes = []
    for (a3, a4), r in hist.items():
        if isinstance(r, float):
            notes.append(f"alpha3={a3:g}, alpha4={a4:g}: unstable (Re = {r:+.3f})")
            continue
        lab = rf"$\alpha_3$={a3:g}, $\alpha_4$={a4:g}"
        axes[0].plot(r.t, r.eps_w, label=lab)  # type: ignore[attr-defined]
        axes[1].plot(r.t, r.eps_psi, label=lab)  # type: ignore[attr-defined]
    axes[0].set(xlabel="t", ylabel=r"$\|F_w - M_1 a\|$", title="(a)")
    axes[1].set(xlabel="t", ylabel=r"$\|F_\psi - K_3 b\|$", title="(b)")
    axes[0].legend(fontsize=8)
    if notes:
        axes[1].text(0.02, 0.98, "\n".join(notes), transform=axes[1].transAxes, va="top",
                     fontsize=8, color="C3")
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def steady_shapes(combos: list[tuple[float, float]], n: int = 2) -> dict[tuple[float, float],
                                                                          np.ndarray]:
    """Equilibrium deflection w(x) for each ``(alpha3, alpha4)`` (damping 10).

    Parameters
    ----------
    combos : list of (float, float)
        Gains.
    n : int
        Number of modes.

    Returns
    -------
    dict
        ``(alpha3, alpha4) -> w`` on ``XS``.
    """
    m = _model(n)
    u = m.loads(VALLEY, [0.0])[0]
    out = {}
    for a3, a4 in combos:
        p = m.parameters(alpha3=a3, alpha4=a4, alpha_w=10.0, alpha_psi=10.0)
        out[(a3, a4)] = m.fields(m.steady_state(p, u), XS)[0]
    return out


def main(outdir: str | Path = "out/ch4") -> list[Path]:
    """Write Figures 4.9-4.13.

    Parameters
    ----------
    outdir : str or Path
        Output folder.

    Returns
    -------
    list of Path
        The PNG files written.
    """
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for fig_no, damping in (("4_9", 10.0), ("4_11", 3.0)):
        path = out / f"fig_{fig_no}.png"
        _fig_errors(error_histories(damping),
                    rf"Tracking errors, $\alpha_w=\alpha_\psi={damping:g}$ (Fig. "
                    rf"{fig_no.replace('_', '.')})", path)
        files.append(path)
    eta = VALLEY.eta(XS, 0.0)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, combos in zip(axes, ([(1.0, 0.0), (10.0, 0.0), (100.0, 0.0)],
                                 [(100.0, 0.0), (100.0, 20.0), (100.0, 50.0)]), strict=True):
        ax.plot(XS, eta, "k--", label=r"substrate $\eta$")
        for (a3, a4), w in steady_shapes(combos).items():
            ax.plot(XS, w, label=rf"$\alpha_3$={a3:g}, $\alpha_4$={a4:g}")
        ax.set(xlabel="x", ylabel="w")
        ax.legend(fontsize=8)
    axes[0].set_title("(a)")
    axes[1].set_title("(b)")
    fig.suptitle("Deformed shapes, alpha_w = alpha_psi = 10 (Fig. 4.10)")
    fig.tight_layout()
    files.append(out / "fig_4_10.png")
    save_figure(fig, files[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(XS, eta, "k--", label=r"substrate $\eta$")
    for n in (1, 2, 3):
        w = steady_shapes([(100.0, 1.0)], n=n)[(100.0, 1.0)]
        ax.plot(XS, w, label=f"n = {n}", lw=2.5 - 0.6 * n)
    ax.set(xlabel="x", ylabel="w", title="Basis size, alpha3=100, alpha4=1 (Fig. 4.12)")
    ax.legend()
    fig.tight_layout()
    files.append(out / "fig_4_12.png")
    save_figure(fig, files[-1], dpi=110)
    plt.close(fig)

    m = _model()
    prof = Profile.valley_sin(amplitude=0.1, frequency=0.5)
    p = m.parameters(alpha3=100.0, alpha4=1.0, alpha_w=10.0, alpha_psi=10.0, omega_star=0.5)
    r = simulate(m, prof, np.linspace(0.0, 4 * np.pi, 801), p=p)
    fig, ax = plt.subplots(figsize=(7, 4))
    for k, tk in enumerate(np.linspace(np.pi / 2, 4 * np.pi, 6)):
        i = int(np.argmin(np.abs(r.t - tk)))
        ax.plot(XS, prof.eta(XS, float(r.t[i])), "--", color=f"C{k}", lw=1)
        ax.plot(XS, r.fields(XS)[0][i], color=f"C{k}", label=f"t = {r.t[i]:.2f}")
    ax.set(xlabel="x", ylabel="w (solid), eta (dashed)",
           title="Time-varying profile eq. 4.14 (Fig. 4.13)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    files.append(out / "fig_4_13.png")
    save_figure(fig, files[-1], dpi=110)
    plt.close(fig)
    return files


if __name__ == "__main__":
    from mbopt._contract import run_main

    run_main(lambda argv: main(*argv))
