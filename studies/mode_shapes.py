# Study runner: not converted. It compares normalisation rules of the modal basis
# (one of them a rescaling mbopt has no option for) on one beam, with the thesis's
# printed projections, and draws the modes: not a sweep over a problem file's keys.
# See docs/studies.md.
"""Figs 4.7 and 6.3: the first three free-beam modes under each normalisation rule.

Run ``python -m studies.mode_shapes [OUTDIR] [--figdir DIR]`` (default ``out/modes``);
it writes ``mode_shapes.json`` and ``fig_4_7_6_3_modes.png`` (temporary file, then
rename) in about a second.

Both figures show the same beam (``alpha1 = 0.1``, ``alpha2 = 1000``, free ends) and
their captions say "normalized with respect to the maximum value along the beam's
span"; mbopt reproduces the thesis's load projections with the midpoint rule
``W(1/2) = 1`` instead. The rules compared (``W`` and ``Psi`` always scaled by the
same factor, except in ``separate_max``):

``max``
    ``max |W| = 1`` over ``[0, 1]`` (the captions read literally;
    ``ModalBasis(normalization="max")``).
``midpoint``
    mbopt's default: ``W(1/2) = 1`` for the symmetric modes, ``W(1) = 1`` for the
    antisymmetric ones (``antisymmetric="end"``).
``interior``
    The largest interior stationary value of ``|W|`` is 1: chapter 5's wording
    "maximum amplitude for x in (0, 1) (boundaries not included)" read as the largest
    local extremum inside the span. For modes 1 and 3 this is ``W(1/2)``, so it
    coincides with ``midpoint``; for mode 2 it is the extremum at ``x = 0.3118``.
    mbopt has no such option; the study rescales the midpoint basis.
``separate_max``
    ``W`` and ``Psi`` each scaled to their own maximum (another reading of "the
    modes W and Psi normalized with respect to the maximum value"); then ``Psi`` is
    no longer the rotation field of the same eigenvector.

For each rule the thesis's printed projections are recomputed: chapter 4's
``F_w = int W eta`` and ``F_psi = int Psi eta_xx`` for ``eta = 0.1 (x^2 - x)``
(printed ``(-6.01e-3, 0)`` and ``(0, 0.55)``), chapter 6's end forces ``Q0 = Q1 = -1``
(eq 6.24, ``F_w = (-3.16233, 0)``) and distributed torque with ``T = 5`` (eq 6.25,
``F_psi = (14.04, 0)``). Tables 4.2 and 4.3 are recomputed with the ``interior``
rule as well (:func:`tables_4_2_4_3`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from scipy.optimize import brentq

from mbopt import ShapeTrackingModel
from mbopt._progress import wrote
from mbopt.beam import ModalBasis, project
from mbopt.io.atomic import atomic_write_text, save_figure
from mbopt.models.sensing import SensingModel
from mbopt.profiles import Profile

ALPHA1, ALPHA2 = 0.1, 1000.0
RULES = ("max", "midpoint", "interior", "separate_max")
#: The thesis's printed projections (first two modes).
THESIS = {"Fw_ch4": (-6.01e-3, 0.0), "Fpsi_ch4": (0.0, 0.55), "Fw_ch6": (-3.16233, 0.0),
          "Fpsi_ch6": (14.04, 0.0)}
_GRID = np.linspace(0.0, 1.0, 4001)


def interior_extrema(basis: ModalBasis) -> list[tuple[float, float]]:
    """Largest interior stationary value of ``|W_i|`` and where it sits, per mode.

    Parameters
    ----------
    basis : ModalBasis
        The modes.

    Returns
    -------
    list of (x, W_i(x))
        One entry per mode.
    """
    dW = basis.dW(_GRID)
    out = []
    for i in range(basis.size):
        s = np.nonzero(np.sign(dW[i, 1:-2]) != np.sign(dW[i, 2:-1]))[0] + 1
        best = (0.5, 0.0)
        for j in s:
            xj = brentq(lambda x, i=i: float(basis.dW([x])[i, 0]), _GRID[j], _GRID[j + 1],
                        xtol=1e-14)
            wj = float(basis.W([xj])[i, 0])
            if abs(wj) > abs(best[1]) + 1e-12:
                best = (float(xj), wj)
        out.append(best)
    return out


def _torque(x: np.ndarray) -> np.ndarray:
    """Eq 6.23 with T = 5: ``p_c = -5 (1 - 2 H(x - 1/2))``."""
    return -5.0 * (1.0 - 2.0 * (x > 0.5))


def compute(n: int = 3) -> dict[str, Any]:
    """Mode values and load projections under each rule.

    Parameters
    ----------
    n : int
        Number of modes (the figures show 3).

    Returns
    -------
    dict
        Per rule: ``W0, Wmid, W1, maxW, maxPsi`` (lists over modes), ``scale`` (the
        factor applied to the midpoint basis, W and Psi), and the projections
        ``Fw_ch4, Fpsi_ch4, Fw_ch6, Fpsi_ch6`` (first two modes); ``interior``
        also lists the extrema; ``thesis`` holds the printed projections.
    """
    mid = ModalBasis(alpha1=ALPHA1, alpha2=ALPHA2, n=n)
    W = mid.W(_GRID)
    P = mid.Psi(_GRID)
    ext = interior_extrema(mid)
    maxW, maxP = np.abs(W).max(axis=1), np.abs(P).max(axis=1)
    m2 = SensingModel(alpha1=ALPHA1, alpha2=ALPHA2, n=2)
    base = {
        "Fw_ch4": project(mid, lambda x: 0.1 * (x**2 - x), against="W")[:2],
        "Fpsi_ch4": project(mid, lambda x: 0.2 + 0.0 * x, against="Psi")[:2],
        "Fw_ch6": m2.boundary_load(Q0=-1.0, Q1=-1.0)[:2],
        "Fpsi_ch6": m2.distributed_load(p_c=_torque)[2:],
    }
    scales = {"max": (1.0 / maxW, 1.0 / maxW), "midpoint": (np.ones(n), np.ones(n)),
              "interior": (1.0 / np.abs([e[1] for e in ext]),) * 2,
              "separate_max": (1.0 / maxW, 1.0 / maxP)}
    out: dict[str, Any] = {"thesis": THESIS, "x_grid_points": int(_GRID.size)}
    for rule, (sw, sp) in scales.items():
        rec = {"scale_W": sw.tolist(), "scale_Psi": sp.tolist(),
               "W0": (W[:, 0] * sw).tolist(), "Wmid": (W[:, _GRID.size // 2] * sw).tolist(),
               "W1": (W[:, -1] * sw).tolist(), "maxW": (maxW * sw).tolist(),
               "maxPsi": (maxP * sp).tolist()}
        for key, val in base.items():
            s = sw if key.startswith("Fw") else sp
            rec[key] = (np.asarray(val) * s[:2]).tolist()
        out[rule] = rec
    out["interior"]["extrema"] = [list(e) for e in ext]
    # cross-check the "max" rule against the library's own normalisation
    mx = ModalBasis(alpha1=ALPHA1, alpha2=ALPHA2, n=n, normalization="max")
    out["max"]["library_check"] = float(np.abs(mx.W(_GRID) - W * (1.0 / maxW)[:, None]).max())
    return out


def tables_4_2_4_3(scale_mode2: float) -> dict[str, Any]:
    """Tables 4.2 and 4.3 (steady state, damping 10) with mode 2 rescaled.

    The tracking errors ``F - M1 a`` and ``F_psi - K3 b`` are projections on the test
    functions, so rescaling mode 2 (``W`` and ``Psi``) by ``s`` multiplies their second
    component by ``s`` while the fields, and so the first components, are unchanged.
    Steady states equal the thesis's ``t = 50`` values (docs/reproduction.md).

    Parameters
    ----------
    scale_mode2 : float
        Factor on mode 2 relative to the midpoint/end basis (1.344 for ``interior``).

    Returns
    -------
    dict
        ``eps_w`` (units 1e-3) and ``eps_psi`` (units 1e-2), rows alpha4 = 0, 20, 50,
        columns alpha3 = 1, 10, 100.
    """
    m = ShapeTrackingModel(alpha1=ALPHA1, alpha2=ALPHA2, n=2)
    u = m.loads(Profile.valley(amplitude=0.1), [0.0])[0]
    ew = np.zeros((3, 3))
    ep = np.zeros((3, 3))
    sc = np.array([1.0, scale_mode2])
    for i, a4 in enumerate((0.0, 20.0, 50.0)):
        for j, a3 in enumerate((1.0, 10.0, 100.0)):
            p = m.parameters(alpha3=a3, alpha4=a4, alpha_w=10.0, alpha_psi=10.0)
            q = m.steady_state(p, u)
            ew[i, j] = 1e3 * np.linalg.norm(sc * (u[:2] - m.matrices.M1 @ q[:2]))
            ep[i, j] = 1e2 * np.linalg.norm(sc * (u[2:] - m.matrices.K3 @ q[2:]))
    return {"eps_w": ew.tolist(), "eps_psi": ep.tolist(), "scale_mode2": scale_mode2}


def figure(res: dict[str, Any], path: Path) -> Path:
    """W and Psi of the first three modes under the max, midpoint and interior rules.

    Parameters
    ----------
    res : dict
        Output of :func:`compute`.
    path : Path
        PNG file.

    Returns
    -------
    Path
        The file written.
    """
    mid = ModalBasis(alpha1=ALPHA1, alpha2=ALPHA2, n=3)
    x = np.linspace(0.0, 1.0, 201)
    W, P = mid.W(x), mid.Psi(x)
    titles = {"max": "max |W| = 1 (captions)", "midpoint": "W(1/2) = 1, W2(1) = 1 (mbopt)",
              "interior": "largest interior extremum = 1"}
    fig, ax = plt.subplots(2, 3, figsize=(10, 5.2), sharex=True)
    for j, rule in enumerate(titles):
        sw = np.asarray(res[rule]["scale_W"])
        for i in range(3):
            ax[0, j].plot(x, sw[i] * W[i], label=f"mode {i + 1}")
            ax[1, j].plot(x, sw[i] * P[i])
        ax[0, j].set_title(titles[rule], fontsize=9)
        ax[1, j].set_xlabel("x")
        for a in ax[:, j]:
            a.axhline(0, color="0.7", lw=0.5)
            a.axvline(0.5, color="0.7", lw=0.5, ls=":")
    ax[0, 0].set_ylabel("W")
    ax[1, 0].set_ylabel("Psi")
    ax[0, 0].legend(fontsize=8)
    fig.suptitle("Figs 4.7 / 6.3: free beam alpha1 = 0.1, alpha2 = 1000", fontsize=10)
    fig.tight_layout()
    out = save_figure(fig, path, dpi=80)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Compute, write ``mode_shapes.json`` and the figure.

    Parameters
    ----------
    argv : list of str, optional
        ``[OUTDIR] [--figdir DIR]``.

    Returns
    -------
    dict
        Output of :func:`compute`, plus ``tables_4_2_4_3_interior`` and ``figure``
        (its path).
    """
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("outdir", nargs="?", default="out/modes")
    ap.add_argument("--figdir", default=None, help="where the PNG goes (default OUTDIR)")
    args = ap.parse_args(argv)
    res = compute()
    res["tables_4_2_4_3_interior"] = tables_4_2_4_3(res["interior"]["scale_W"][1])
    out = Path(args.outdir)
    atomic_write_text(out / "mode_shapes.json", json.dumps(res, indent=1) + "\n")
    res["figure"] = str(figure(res, Path(args.figdir or out) / "fig_4_7_6_3_modes.png"))
    wrote(out / "mode_shapes.json", res["figure"])
    return res


if __name__ == "__main__":
    from mbopt._contract import run_main

    run_main(main)
