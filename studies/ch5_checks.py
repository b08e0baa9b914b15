# Study runner: not converted. Each number checks one claim of Figs 5.5-5.12 from a
# closed-loop history (transients, quasi-static snapshots, the printed variant of eq
# 5.63), not a field of the follow job's result; the scenario sweep itself is
# studies/ch5_scenarios.toml. See docs/studies.md.
"""Chapter 5: what Figs 5.5-5.12 show, recomputed, with one number per claim.

Run ``python -m studies.ch5_checks [OUTDIR] [--figdir DIR] [--thesis-variant]``
(default ``out/ch5_checks``). Each closed-loop run is cached as JSON in OUTDIR
(temporary file, then rename), so a rerun resumes; the summary goes to
``ch5_checks.json`` and three PNG files. The default (consistent variant) takes about
a minute; ``--thesis-variant`` adds the four runs of eq 5.63 as printed, about 15 min
(the ``v = 0.005`` ones are slow: the printed target derivatives make the loop stiff).

Settings (section 5.7, as ``problems/locomotion/``): Table 5.1's beam
(``alpha1 = 10``, ``alpha2 = 1e-3`` in chapter 5's convention), one mode per field,
path eq 5.80 with the head from ``s = 0`` to 15, ``s*(t) = v t``,
``Lambda = I``, ``L = diag(4, 10, 20)``, initial offset ``(0.1, -0.2, 0.1)`` from the
target (the thesis gives no initial state; the offset makes the transient that
Fig 5.8 zooms on).

The errors are the thesis's: ``e_i . eta(s*) - d_i`` (the rigid frame's origin, which
for ``delta = 1`` is the undeformed head, against the target, in the body basis) and
``theta_eta - theta``. Figs 5.10-5.12 are quasi-static: the body placed on its target
and deformed by eq 5.76; the L2 error of eq 5.81 is evaluated on the 41 points of
:meth:`mbopt.control.PathFollowing.snapshot` (Simpson's rule).
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from scipy.integrate import simpson

from mbopt._progress import wrote
from mbopt.control import PathFollowing
from mbopt.geometry import PlanarCurve
from mbopt.io.atomic import atomic_write_text, save_figure
from mbopt.models.floating import FloatingFrameModel

#: Table 5.1 (chapter-5 convention).
ALPHA1, ALPHA2 = 10.0, 1e-3
OFFSET = np.array([0.1, -0.2, 0.1])
S_END = 15.0
SCENARIOS = ((20.0, 0.03), (20.0, 0.005), (0.5, 0.03), (0.5, 0.005))
#: Portions of the path (head arclength) over which the errors are summarised.
PORTIONS = {"start (s < 1.5)": (0.0, 1.5), "parabola (2 < s < 9.5)": (2.0, 9.5),
            "curvature jump (9.5 < s < 10.5)": (9.5, 10.5), "line (s > 10.5)": (10.5, 15.0)}


def controller(alpha3: float, speed: float, *, n: int = 1, variant: str = "consistent",
               s0: float = 0.0) -> PathFollowing:
    """The section 5.7 closed loop for one leg stiffness and speed.

    Parameters
    ----------
    alpha3 : float
        Leg stiffness (thesis: 20 or 0.5).
    speed : float
        ``v`` (thesis: 0.03 or 0.005).
    n : int
        Modes per field.
    variant : {"consistent", "thesis"}
        See :class:`mbopt.control.PathFollowing`.
    s0 : float
        Head's start on the path.

    Returns
    -------
    PathFollowing
        The controller.
    """
    frame = "fixed" if variant == "consistent" else "body"
    m = FloatingFrameModel(alpha1=ALPHA1, alpha2=ALPHA2, alpha3=alpha3, n=n, frame=frame)
    return PathFollowing(model=m, curve=PlanarCurve.thesis_path(s_max=S_END + 2.0),
                         speed=speed, alpha3=alpha3, s0=s0, variant=variant)


def component_errors(ctl: PathFollowing, t: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """``(e1 . eta - d1, e2 . eta - d2, theta_eta - theta)`` along a run.

    Parameters
    ----------
    ctl : PathFollowing
        The controller that produced the run.
    t : ndarray
        Times.
    xi : ndarray, shape (N, 3)
        Rigid coordinates in the controller's variant.

    Returns
    -------
    ndarray, shape (N, 3)
        The errors of Figs 5.5, 5.6, 5.8, 5.9.
    """
    out = np.empty((len(t), 3))
    for k, tk in enumerate(t):
        if ctl.variant == "thesis":  # xi and its target are already in the body basis
            out[k] = ctl.target(float(tk), float(xi[k, 2]))[0] - xi[k]
        else:
            xd = ctl.target(float(tk))[0]
            th = xi[k, 2]
            g = xd[:2] - xi[k, :2]
            out[k] = (np.cos(th) * g[0] + np.sin(th) * g[1],
                      -np.sin(th) * g[0] + np.cos(th) * g[1], xd[2] - th)
    out[:, 2] = (out[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return out


def run(alpha3: float, speed: float, variant: str = "consistent", *,
        samples: int = 1501, s_end: float = S_END, cache: Path | None = None
        ) -> dict[str, Any]:
    """One closed-loop run and its error summary (cached as JSON when ``cache`` is set).

    Parameters
    ----------
    alpha3, speed : float
        Scenario.
    variant : str
        Controller variant.
    samples : int
        Output times.
    s_end : float
        Last head position (the thesis: 15; Fig 5.8 plots ``s <= 1.5``).
    cache : Path, optional
        Folder of the run cache.

    Returns
    -------
    dict
        ``s`` (head arclength), ``errors`` (N x 3), ``head_error`` (deformed head),
        ``max`` (portion -> max |error| per component, and the deformed head's).
    """
    f = None if cache is None else \
        cache / f"run_{variant}_a3_{alpha3:g}_v{speed:g}_s{s_end:g}.json"
    if f is not None and f.exists():
        return json.loads(f.read_text(encoding="utf-8"))
    ctl = controller(alpha3, speed, variant=variant)
    t_end = s_end / speed
    t = np.linspace(0.0, t_end, samples)
    r = ctl.simulate(t_end, t_eval=t, xi0=ctl.target(0.0)[0] + OFFSET)
    E = component_errors(ctl, r.t, r.xi)
    s = speed * r.t
    summ = {}
    for name, (lo, hi) in PORTIONS.items():
        sel = (s >= lo) & (s <= hi)
        if not sel.any():
            continue
        summ[name] = [*np.abs(E[sel]).max(axis=0).tolist(), float(r.head_error[sel].max())]
    rec = {"alpha3": alpha3, "speed": speed, "variant": variant, "s": s.tolist(),
           "errors": E.tolist(), "head_error": r.head_error.tolist(), "max": summ}
    if f is not None:
        atomic_write_text(f, json.dumps(rec) + "\n")
    return rec


def snapshot(alpha3: float, s_head: float, n: int = 1) -> dict[str, np.ndarray]:
    """Quasi-static body shape with the body on its target, head at ``s_head``.

    Parameters
    ----------
    alpha3 : float
        Leg stiffness.
    s_head : float
        Head arclength.
    n : int
        Modes per field.

    Returns
    -------
    dict
        Output of :meth:`PathFollowing.snapshot` plus ``l2`` (eq 5.81).
    """
    ctl = controller(alpha3, 0.03, n=n, s0=s_head)
    snap = ctl.snapshot(ctl.target(0.0)[0])
    snap["l2"] = float(np.sqrt(simpson((snap["w_desired"] - snap["w"]) ** 2, x=snap["X1"])))
    return snap


def l2(a: np.ndarray, b: np.ndarray, x: np.ndarray) -> float:
    """``||a - b||_L2`` on the snapshot grid (Simpson's rule).

    Parameters
    ----------
    a, b : ndarray
        Samples.
    x : ndarray
        Positions.

    Returns
    -------
    float
        The norm.
    """
    return float(np.sqrt(simpson((a - b) ** 2, x=x)))


def convergence(s_heads: np.ndarray, modes: tuple[int, ...] = (1, 3, 5, 7),
                alpha3: float = 20.0) -> dict[str, Any]:
    """Fig 5.11: eq 5.81 along the path for several ``n``, and ``||w_n - w_{n-2}||``.

    Parameters
    ----------
    s_heads : ndarray
        Head positions.
    modes : tuple of int
        Odd mode counts, ascending.
    alpha3 : float
        Leg stiffness.

    Returns
    -------
    dict
        ``s``, ``error`` (n -> list), ``difference`` (n -> ``||w_n - w_{n-2}||``).
    """
    err: dict[int, list[float]] = {}
    fields: dict[int, list[np.ndarray]] = {}
    x = np.linspace(0.0, 1.0, 41)
    for n in modes:
        ctl = controller(alpha3, 0.03, n=n)
        snaps = [ctl.snapshot(ctl.target(float(s) / 0.03)[0]) for s in s_heads]
        err[n] = [l2(sn["w_desired"], sn["w"], sn["X1"]) for sn in snaps]
        fields[n] = [sn["w"] for sn in snaps]
        x = snaps[0]["X1"]
    diff = {b: [l2(p, q, x) for p, q in zip(fields[b], fields[a], strict=True)]
            for a, b in itertools.pairwise(modes)}
    return {"s": np.asarray(s_heads).tolist(), "error": err, "difference": diff}


def compute(cache: Path | None = None, *, thesis_variant: bool = False,
            s_heads: np.ndarray | None = None) -> dict[str, Any]:
    """Every number of this module.

    Parameters
    ----------
    cache : Path, optional
        Run cache folder.
    thesis_variant : bool
        Also run the thesis variant.
    s_heads : ndarray, optional
        Head positions of Fig 5.11 (default 0.5, 1.0, ..., 15).

    Returns
    -------
    dict
        ``runs`` (variant -> "alpha3,v" -> run), ``alpha3_effect`` (largest difference of
        the rigid errors between alpha3 = 20 and 0.5), ``snapshots`` (Figs 5.7, 5.10,
        5.12 at s = 10), ``convergence`` (Fig 5.11).
    """
    variants = ("consistent", "thesis") if thesis_variant else ("consistent",)
    runs = {v: {f"{a3:g},{sp:g}": run(a3, sp, v, cache=cache) for a3, sp in SCENARIOS}
            for v in variants}
    eff = {}
    for v, d in runs.items():
        for sp in (0.03, 0.005):
            a, b = np.array(d[f"20,{sp:g}"]["errors"]), np.array(d[f"0.5,{sp:g}"]["errors"])
            eff[f"{v},{sp:g}"] = np.abs(a - b).max(axis=0).tolist()
    snaps = {}
    for a3, n in ((20.0, 1), (20.0, 7), (0.5, 1)):
        sn = snapshot(a3, 10.0, n)
        snaps[f"{a3:g},{n}"] = {"l2": sn["l2"], "max_w": float(np.abs(sn["w"]).max()),
                                "max_w_desired": float(np.abs(sn["w_desired"]).max()),
                                "w": sn["w"].tolist(), "w_desired": sn["w_desired"].tolist(),
                                "X1": sn["X1"].tolist()}
    w1, w7 = np.array(snaps["20,1"]["w"]), np.array(snaps["20,7"]["w"])
    snaps["n1_vs_n7_max_difference"] = float(np.abs(w1 - w7).max())
    sh = np.arange(0.5, S_END + 1e-9, 0.5) if s_heads is None else np.asarray(s_heads)
    return {"runs": runs, "alpha3_effect": eff, "snapshots": snaps,
            "convergence": convergence(sh)}


def figures(res: dict[str, Any], figdir: Path) -> list[Path]:
    """Rigid errors along the path, snapshots at s = 10, and the Fig 5.11 norms.

    Parameters
    ----------
    res : dict
        Output of :func:`compute`.
    figdir : Path
        Destination.

    Returns
    -------
    list of Path
        Files written.
    """
    files = []
    names = ("|e1 . eta - d1|", "|e2 . eta - d2|", "|theta_eta - theta|")
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.6))
    for v, d in res["runs"].items():
        for key, rec in d.items():
            a3, sp = key.split(",")
            if a3 != "20":
                continue
            E = np.abs(np.array(rec["errors"]))
            for j in range(3):
                ax[j].semilogy(rec["s"], np.maximum(E[:, j], 1e-12),
                               ls="-" if v == "consistent" else "--",
                               label=f"{v}, v = {sp}")
    for j in range(3):
        ax[j].set(xlabel="s* (head arclength)", title=names[j], ylim=(1e-12, 2))
        ax[j].axvline(10.0, color="0.7", lw=0.6)
    ax[0].legend(fontsize=7)
    fig.suptitle("Figs 5.5, 5.6, 5.8, 5.9 (alpha3 = 20; alpha3 = 0.5 is the same)",
                 fontsize=10)
    fig.tight_layout()
    files.append(save_figure(fig, figdir / "fig_5_5_5_9_errors.png", dpi=75))
    plt.close(fig)
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.6))
    sn = res["snapshots"]
    x = np.array(sn["20,1"]["X1"])
    ax[0].plot(x, sn["20,1"]["w_desired"], "k-", label="substrate offset (eq 5.63)")
    ax[0].plot(x, sn["20,1"]["w"], "--", label="w*, alpha3 = 20, n = 1")
    ax[0].set(xlabel="X1", title="Fig 5.7(b): head at s = 10")
    ax[0].legend(fontsize=7)
    for key, ls, lab in (("20,1", "--", "alpha3 = 20, n = 1"), ("20,7", ":", "alpha3 = 20, n = 7"),
                         ("0.5,1", "-.", "alpha3 = 0.5, n = 1")):
        ax[1].plot(x, sn[key]["w"], ls=ls, label=lab)
    ax[1].set(xlabel="X1", ylabel="w*", title="Figs 5.10, 5.12: w* at s = 10")
    ax[1].legend(fontsize=7)
    c = res["convergence"]
    for n, vals in c["error"].items():
        ax[2].semilogy(c["s"], np.maximum(vals, 1e-12), label=f"||w*_{n} - eta.e2||")
    for n, vals in c["difference"].items():
        ax[2].semilogy(c["s"], np.maximum(vals, 1e-12), ls="--",
                       label=f"||w*_{n} - w*_{int(n) - 2}||")
    ax[2].set(xlabel="s* (head arclength)", title="Fig 5.11 (alpha3 = 20, body on target)",
              ylim=(1e-7, 0.1))
    ax[2].legend(fontsize=6)
    fig.tight_layout()
    files.append(save_figure(fig, figdir / "fig_5_10_5_12_morphing.png", dpi=75))
    plt.close(fig)
    return files


def summary(res: dict[str, Any]) -> dict[str, Any]:
    """JSON-ready numbers (no time series).

    Parameters
    ----------
    res : dict
        Output of :func:`compute`.

    Returns
    -------
    dict
        The reported numbers.
    """
    sn = {k: ({kk: vv for kk, vv in v.items() if kk in ("l2", "max_w", "max_w_desired")}
              if isinstance(v, dict) else v) for k, v in res["snapshots"].items()}
    c = res["convergence"]
    E = np.array(list(c["error"].values()))  # (modes, positions)
    on = E.max(axis=0) > 0
    spread = float(((E.max(axis=0) - E.min(axis=0))[on] / E.max(axis=0)[on]).max())
    conv = {"s": c["s"], "max_relative_spread": spread,
            "max_error": {str(n): max(v) for n, v in c["error"].items()},
            "max_difference": {str(n): max(v) for n, v in c["difference"].items()},
            "error_at": {str(s): {str(n): c["error"][n][i] for n in c["error"]}
                         for i, s in enumerate(c["s"]) if s in (2.0, 5.0, 8.0, 10.0)}}
    return {"max": {v: {k: r["max"] for k, r in d.items()} for v, d in res["runs"].items()},
            "alpha3_effect": res["alpha3_effect"], "snapshots": sn, "convergence": conv}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run (resumably), write ``ch5_checks.json`` and the figures.

    Parameters
    ----------
    argv : list of str, optional
        ``[OUTDIR] [--figdir DIR] [--thesis-variant]``.

    Returns
    -------
    dict
        Output of :func:`summary`, plus ``figures``.
    """
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("outdir", nargs="?", default="out/ch5_checks")
    ap.add_argument("--figdir", default=None, help="where the PNG files go (default OUTDIR)")
    ap.add_argument("--thesis-variant", action="store_true",
                    help="also run eq 5.63 as printed (about 15 min)")
    args = ap.parse_args(argv)
    out = Path(args.outdir)
    res = compute(out, thesis_variant=args.thesis_variant)
    summ = summary(res)
    atomic_write_text(out / "ch5_checks.json", json.dumps(summ, indent=1) + "\n")
    summ["figures"] = [str(p) for p in figures(res, Path(args.figdir or out))]
    wrote(out / "ch5_checks.json", *summ["figures"])
    return summ


if __name__ == "__main__":
    from mbopt._contract import run_main

    run_main(main)
