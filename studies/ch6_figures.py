# Study runner: not converted. Table 6.1 and Figs 6.2 and 6.6-6.13 are drawn from
# measurement and state histories of a few runs (custom panels and snapshots); a study
# records scalar results per point. The identification sweep is studies/ch6_tables.toml.
# See docs/studies.md.
"""Chapter 6: Table 6.1, the relaxation curve of Fig 6.2(b), and Figs 6.6-6.13.

Run ``python -m studies.ch6_figures [OUTDIR] [--figdir DIR] [--no-identify]`` (default
``out/ch6_figures``). It writes ``ch6_figures.json`` and seven PNG files, each through
a temporary file and a rename, in about 10 s (most of it the two identifications).

The thesis's figures are not in the converted text, so what is computed here is what
their captions and the surrounding text describe, with the settings of section 6.5
(those of ``studies/ch6_tables.py``): ``alpha1 = 0.1``, ``alpha2 = 1000``, ``n = 2``,
``alpha3 = 10``, ``alpha_w = alpha_psi = 10``, ``omega* = omega_1``, ``d = 1``, sensors
at ``x = 0.5, 0.75``, 1 Hz samples on ``(0, 100]``, load on ``[0, 20)``, noise relative
to each quantity's largest ``|signal|``, truth PH76 unless stated.

* Table 6.1: the printed specimen parameters (input data), the interface's creep time
  ``tau_c = beta_mu (M3 + (beta1 + beta2) K3) / (beta1 (M3 + beta2 K3))`` of eq 6.17c
  and the substrate's own relaxation time ``beta_mu / beta1``.
* Fig 6.2(b): the stress relaxation of the standard linear solid eq 6.3 with
  ``kappa1 = 2 N/m``, ``kappa2 = 1.5 N/m``, ``mu = 20 N s/m`` after a unit strain step,
  in closed form (``sigma = kappa2 + kappa1 exp(-kappa1 t / mu)``) and integrated with
  :func:`mbopt.numerics.lti.simulate_foh`.
* Figs 6.6-6.13: measurements, displacements at the sensors, the substrate deflection
  ``eta(1/2, t)`` and snapshots, for the force (eq 6.24) and torque (eq 6.25, ``T = 5``)
  inputs, ``alpha4 = 1, 10, 20``, noise 6 % and 10 %, and the three specimens.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from mbopt._progress import wrote
from mbopt.identification import Experiment, identify, simulate_measurements
from mbopt.identification.discretize import simulate_states
from mbopt.identification.grid import TimeGrid
from mbopt.io.atomic import atomic_write_text, save_figure
from mbopt.numerics.lti import simulate_foh

#: Table 6.1 as printed: beta1, beta2, mu (nondimensional).
TABLE_6_1 = {"PH45": (0.68, 0.39, 2.14), "PH56": (0.56, 0.48, 5.54),
             "PH76": (0.80, 0.19, 3.76)}
#: Fig 6.2(b)'s caption: kappa1 [N/m], kappa2 [N/m], mu [N s/m].
FIG_6_2B = (2.0, 1.5, 20.0)
#: Thesis estimates drawn as solid lines (Table 6.2 row alpha4 = 10, Table 6.3 row 10).
THESIS_FIT = {"boundary_force": (0.79, 0.22, 3.72), "distributed_torque": (0.81, 0.19, 3.76)}
SNAPSHOTS = (16.0, 20.0, 100.0)
SENSORS = (0.5, 0.75)
AMPLITUDE = {"boundary_force": 1.0, "distributed_torque": 5.0}
_T = np.round(np.arange(0.0, 100.0 + 1e-9, 0.25), 12)
_X = np.linspace(0.0, 1.0, 41)


def _betas(spec: tuple[float, float, float]) -> dict[str, float]:
    return dict(zip(("beta1", "beta2", "beta_mu"), spec, strict=True))


def experiment(kind: str = "boundary_force", alpha4: float = 10.0) -> Experiment:
    """Section 6.5's experiment for one input and one ``alpha4``.

    Parameters
    ----------
    kind : {"boundary_force", "distributed_torque"}
        Eq 6.22 (``Q = 1``) or eq 6.23 (``T = 5``).
    alpha4 : float
        Rotational leg stiffness.

    Returns
    -------
    Experiment
        The experiment (every other setting the thesis default).
    """
    return replace(Experiment(), alpha4=alpha4, input_kind=kind, amplitude=AMPLITUDE[kind],
                   transcription="single_shooting")


def response(ex: Experiment, spec: tuple[float, float, float],
             model: Any = None) -> dict[str, np.ndarray]:
    """Noise-free response on a 0.25 time grid and the shapes at :data:`SNAPSHOTS`.

    Parameters
    ----------
    ex : Experiment
        The experiment.
    spec : tuple
        ``(beta1, beta2, beta_mu)``.
    model : SensingModel, optional
        Prebuilt ``ex.model()``.

    Returns
    -------
    dict
        ``t``; ``w``, ``psi`` at the sensors (shape (len(t), 2)); ``eta`` at ``x = 1/2``;
        ``x`` and ``w_snap``, ``eta_snap`` (shape (3, len(x))).
    """
    m = ex.model() if model is None else model
    p = m.parameters(**ex.parameter_dict(**_betas(spec)))
    A, B = m.state_space(p)
    grid = TimeGrid(_T[1:], ex.t_on, ex.t_off)
    X = simulate_states(A, B, ex.load_vector(m), grid)[grid.index_of(_T)]
    Cw, Cp, Ce = m.output_matrices(SENSORS)
    Fw, _, Fe = m.output_matrices(_X)
    snap = X[np.searchsorted(_T, SNAPSHOTS)]
    return {"t": _T, "w": X @ Cw.T, "psi": X @ Cp.T, "eta": X @ Ce[0], "x": _X,
            "w_snap": snap @ Fw.T, "eta_snap": snap @ Fe.T, "load": ex.load_vector(m)}


def at(r: dict[str, np.ndarray], key: str, t: float, col: int | None = None) -> float:
    """Value of a response series at a time of the grid.

    Parameters
    ----------
    r : dict
        Output of :func:`response`.
    key : str
        ``"w"``, ``"psi"`` or ``"eta"``.
    t : float
        Time (a multiple of 0.25).
    col : int, optional
        Sensor index for ``w`` and ``psi``.

    Returns
    -------
    float
        The value.
    """
    v = r[key][int(np.searchsorted(r["t"], t))]
    return float(v if col is None else v[col])


def table_6_1() -> dict[str, Any]:
    """Table 6.1 and the time scales it implies for model C (``d = 1``).

    Returns
    -------
    dict
        Per specimen: ``printed``, ``tau_creep_interface`` (eq 6.17c with the beam held
        fixed), ``tau_relax_substrate`` (``beta_mu / beta1``, eq 6.3 at fixed strain).
    """
    m = experiment().model()
    out: dict[str, Any] = {}
    for name, (b1, b2, bm) in TABLE_6_1.items():
        tau = bm * (m.M3 + (b1 + b2) * m.K3) / (b1 * (m.M3 + b2 * m.K3))
        out[name] = {"printed": [b1, b2, bm], "tau_creep_interface": float(tau),
                     "tau_relax_substrate": bm / b1}
    return out


def stress_relaxation(t: np.ndarray | None = None) -> dict[str, Any]:
    """Fig 6.2(b): ``sigma(t)`` of eq 6.3 after a unit strain step at ``t = 0``.

    With ``eps = 1`` for ``t > 0`` eq 6.3 is ``mu sigma' = -kappa1 sigma + kappa1
    kappa2`` from ``sigma(0+) = kappa1 + kappa2`` (the strain jump loads the Maxwell
    arm's spring instantly).

    Parameters
    ----------
    t : ndarray, optional
        Times in s (default 0..60 s).

    Returns
    -------
    dict
        ``t``, ``closed_form``, ``simulated`` (mbopt's exact first-order-hold
        integration), ``sigma0``, ``sigma_inf``, ``tau`` and the largest difference.
    """
    k1, k2, mu = FIG_6_2B
    ts = np.linspace(0.0, 60.0, 241) if t is None else np.asarray(t, dtype=float)
    closed = k2 + k1 * np.exp(-k1 * ts / mu)
    sim = simulate_foh(np.array([[-k1 / mu]]), np.array([[k1 * k2 / mu]]), ts,
                       np.ones((ts.size, 1)), x0=[k1 + k2])[:, 0]
    return {"t": ts, "closed_form": closed, "simulated": sim, "sigma0": k1 + k2,
            "sigma_inf": k2, "tau": mu / k1, "sigma_at_tau": k2 + k1 * np.exp(-1.0),
            "max_difference": float(np.abs(sim - closed).max())}


def _summary(r: dict[str, np.ndarray]) -> dict[str, Any]:
    """Peaks and creep measures of one response."""
    i = np.argmax(np.abs(r["eta"]))
    return {"peak_w": np.abs(r["w"]).max(axis=0).tolist(),
            "peak_psi": np.abs(r["psi"]).max(axis=0).tolist(),
            "peak_eta": float(np.abs(r["eta"]).max()), "t_peak_eta": float(r["t"][i]),
            "eta_t1": at(r, "eta", 1.0), "eta_t16": at(r, "eta", 16.0),
            "eta_t20": at(r, "eta", 20.0), "eta_t21": at(r, "eta", 21.0),
            "eta_t100": at(r, "eta", 100.0),
            "w_mid_t1": at(r, "w", 1.0, 0), "w_mid_t20": at(r, "w", 20.0, 0),
            "creep_fraction": float(1.0 - at(r, "eta", 1.0) / at(r, "eta", 20.0)),
            "load": np.asarray(r["load"]).tolist()}


def fits(kind: str, *, run_identify: bool = True) -> dict[str, Any]:
    """Figs 6.6 / 6.9: one noisy realisation (4 %, seed 1), mbopt's fit, the thesis's fit.

    Parameters
    ----------
    kind : str
        Input kind.
    run_identify : bool
        Identify the parameters (else only the thesis's estimate is drawn).

    Returns
    -------
    dict
        ``data`` (Measurements), ``estimate`` (mbopt's, or None), ``ci95``, and the
        largest distance between the thesis's fit and the truth in noise units.
    """
    ex = experiment(kind, 10.0)
    m = ex.model()
    truth = TABLE_6_1["PH76"]
    data = simulate_measurements(ex, **_betas(truth), noise=0.04, seed=1, model=m)
    out: dict[str, Any] = {"data": data, "estimate": None, "ci95": None}
    if run_identify:
        r = identify(ex, data)
        out["estimate"], out["ci95"] = r.theta.tolist(), r.ci95.tolist()
    rt, rf = response(ex, truth, m), response(ex, THESIS_FIT[kind], m)
    sw = 0.04 * np.abs(rt["w"][4::4]).max()
    sp = 0.04 * np.abs(rt["psi"][4::4]).max()
    out["thesis_fit_minus_truth_in_sigma"] = [float(np.abs(rf["w"] - rt["w"]).max() / sw),
                                             float(np.abs(rf["psi"] - rt["psi"]).max() / sp)]
    out["sigma"] = [float(sw), float(sp)]
    return out


def compute(run_identify: bool = True) -> dict[str, Any]:
    """All numbers of this module (figures use the same responses).

    Parameters
    ----------
    run_identify : bool
        Whether Figs 6.6 and 6.9 identify the parameters from the noisy data.

    Returns
    -------
    dict
        ``table_6_1``, ``fig_6_2b``, ``responses`` (kind -> alpha4 -> response),
        ``alpha3_sweep`` (alpha3 in 5, 10, 20 -> response, force input, alpha4 = 10:
        the text's claim below Table 6.2), ``specimens`` (name -> response), ``fits``
        (kind -> output of :func:`fits`), ``noise`` (level -> Measurements).
    """
    res: dict[str, Any] = {"table_6_1": table_6_1(), "fig_6_2b": stress_relaxation()}
    res["responses"] = {k: {a4: response(experiment(k, a4), TABLE_6_1["PH76"])
                            for a4 in (1.0, 10.0, 20.0)} for k in AMPLITUDE}
    res["alpha3_sweep"] = {a3: response(replace(experiment(), alpha3=a3), TABLE_6_1["PH76"])
                           for a3 in (5.0, 10.0, 20.0)}
    ex = experiment()
    m = ex.model()
    res["specimens"] = {name: response(ex, spec, m) for name, spec in TABLE_6_1.items()}
    res["fits"] = {k: fits(k, run_identify=run_identify) for k in AMPLITUDE}
    res["noise"] = {lev: simulate_measurements(ex, **_betas(TABLE_6_1["PH76"]), noise=lev,
                                               seed=1, model=m) for lev in (0.06, 0.10)}
    return res


def summary(res: dict[str, Any]) -> dict[str, Any]:
    """JSON-ready numbers of :func:`compute`.

    Parameters
    ----------
    res : dict
        Output of :func:`compute`.

    Returns
    -------
    dict
        Everything reported in docs/reproduction.md.
    """
    f = res["fig_6_2b"]
    out: dict[str, Any] = {
        "table_6_1": res["table_6_1"],
        "fig_6_2b": {k: f[k] for k in ("sigma0", "sigma_inf", "tau", "sigma_at_tau",
                                       "max_difference")},
        "responses": {k: {str(a4): _summary(r) for a4, r in d.items()}
                      for k, d in res["responses"].items()},
        "alpha3_sweep": {str(a3): _summary(r) for a3, r in res["alpha3_sweep"].items()},
        "specimens": {k: _summary(r) for k, r in res["specimens"].items()},
        "fits": {k: {kk: v for kk, v in d.items() if kk != "data"}
                 for k, d in res["fits"].items()},
    }
    rt = res["responses"]["boundary_force"][10.0]
    out["noise"] = {str(lev): {"sigma_w": lev * float(np.abs(rt["w"][4::4]).max()),
                               "sigma_psi": lev * float(np.abs(rt["psi"][4::4]).max())}
                    for lev in res["noise"]}
    return out


def _data_plot(ax: Any, data: Any, field: str, r: dict[str, np.ndarray],
               fit: dict[str, np.ndarray] | None, label: str) -> None:
    for j, xs in enumerate(SENSORS):
        sel = data.x == xs
        vals = data.w if field == "w" else data.psi
        ax.plot(data.t[sel], vals[sel], ".", ms=3, color=f"C{j}", alpha=0.6)
        ax.plot(r["t"], r[field][:, j], color=f"C{j}", lw=1.2, label=f"x = {xs:g}")
        if fit is not None:
            ax.plot(fit["t"], fit[field][:, j], color="k", lw=0.8, ls="--")
    ax.set(xlabel="t", ylabel=field, title=label)
    ax.legend(fontsize=7)


def _snap_plot(ax: Any, r: dict[str, np.ndarray], title: str) -> None:
    for k, ts in enumerate(SNAPSHOTS):
        ax.plot(r["x"], r["w_snap"][k], color=f"C{k}", label=f"w, t = {ts:g}")
        ax.plot(r["x"], r["eta_snap"][k], color=f"C{k}", ls="--", label=f"eta, t = {ts:g}")
    ax.set(xlabel="x", title=title)
    ax.legend(fontsize=6, ncol=2)


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    out = save_figure(fig, path, dpi=75)
    plt.close(fig)
    return out


def figures(res: dict[str, Any], figdir: Path) -> list[Path]:
    """Write the seven PNG files.

    Parameters
    ----------
    res : dict
        Output of :func:`compute`.
    figdir : Path
        Destination folder.

    Returns
    -------
    list of Path
        The files, in figure order.
    """
    files = []
    f = res["fig_6_2b"]
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot(f["t"], f["closed_form"], label="closed form")
    ax.plot(f["t"][::8], f["simulated"][::8], "o", ms=3, label="mbopt simulate_foh")
    ax.axhline(f["sigma_inf"], color="0.6", lw=0.6)
    ax.set(xlabel="t [s]", ylabel="stress per unit strain [N/m]",
           title="Fig 6.2(b): kappa1 = 2, kappa2 = 1.5, mu = 20")
    ax.legend(fontsize=8)
    files.append(_save(fig, figdir / "fig_6_2b.png"))
    names = {"boundary_force": ("6_6_6_7", "force (6.24)"),
             "distributed_torque": ("6_9_6_10", "torque (6.25), T = 5")}
    for kind, (tag, lab) in names.items():
        r = res["responses"][kind][10.0]
        ft = res["fits"][kind]
        fitr = (response(experiment(kind), tuple(ft["estimate"]))
                if ft["estimate"] is not None else None)
        fig, ax = plt.subplots(2, 2, figsize=(9, 6))
        _data_plot(ax[0, 0], ft["data"], "w", r, fitr, f"(a) {lab}, alpha4 = 10")
        _data_plot(ax[0, 1], ft["data"], "psi", r, fitr, "(b) rotation")
        ax[1, 0].plot(r["t"], r["eta"])
        ax[1, 0].set(xlabel="t", ylabel="eta(1/2, t)", title="substrate at x = 1/2")
        _snap_plot(ax[1, 1], r, "beam (solid) and substrate (dashed)")
        files.append(_save(fig, figdir / f"fig_{tag}.png"))
    fig, ax = plt.subplots(2, 2, figsize=(9, 6))
    for row, kind in enumerate(names):
        for a4, r in res["responses"][kind].items():
            ax[row, 0].plot(r["t"], r["eta"], label=f"alpha4 = {a4:g}")
            k20 = SNAPSHOTS.index(20.0)
            line, = ax[row, 1].plot(r["x"], r["w_snap"][k20], label=f"w, alpha4 = {a4:g}")
            ax[row, 1].plot(r["x"], r["eta_snap"][k20], ls="--", color=line.get_color())
        ax[row, 0].set(xlabel="t", ylabel="eta(1/2, t)",
                       title=f"Fig {'6.8' if row == 0 else '6.11'}(a): {names[kind][1]}")
        ax[row, 1].set(xlabel="x", title="t = 20: w (solid), eta (dashed)")
        ax[row, 0].legend(fontsize=7)
        ax[row, 1].legend(fontsize=7)
    files.append(_save(fig, figdir / "fig_6_8_6_11.png"))
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.4))
    r = res["responses"]["boundary_force"][10.0]
    for j, (lev, data) in enumerate(res["noise"].items()):
        _data_plot(ax[j], data, "w", r, None, f"Fig 6.12({'ab'[j]}): noise {lev:.0%}")
    files.append(_save(fig, figdir / "fig_6_12.png"))
    fig, ax = plt.subplots(figsize=(5, 3.2))
    for name, r in res["specimens"].items():
        ax.plot(r["t"], r["eta"], label=name)
    ax.set(xlabel="t", ylabel="eta(1/2, t)", title="Fig 6.13: specimens, force, alpha4 = 10")
    ax.legend(fontsize=8)
    files.append(_save(fig, figdir / "fig_6_13.png"))
    return files


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Compute, write ``ch6_figures.json`` and the figures.

    Parameters
    ----------
    argv : list of str, optional
        ``[OUTDIR] [--figdir DIR] [--no-identify]``.

    Returns
    -------
    dict
        Output of :func:`summary`, plus ``figures`` (paths).
    """
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("outdir", nargs="?", default="out/ch6_figures")
    ap.add_argument("--figdir", default=None, help="where the PNG files go (default OUTDIR)")
    ap.add_argument("--no-identify", action="store_true",
                    help="skip the identifications of Figs 6.6 and 6.9")
    args = ap.parse_args(argv)
    res = compute(run_identify=not args.no_identify)
    out = summary(res)
    atomic_write_text(Path(args.outdir) / "ch6_figures.json", json.dumps(out, indent=1) + "\n")
    out["figures"] = [str(p) for p in figures(res, Path(args.figdir or args.outdir))]
    wrote(Path(args.outdir) / "ch6_figures.json", *out["figures"])
    return out


if __name__ == "__main__":
    from mbopt._contract import run_main

    run_main(main)
