# Study runner: not converted. Tables 5.1 and 5.2 are a unit conversion and the
# frequencies of one beam (closed form against the modal basis), not a sweep over a
# problem file. See docs/studies.md.
"""Chapter 5: Table 5.1 (the beam's groups) and Table 5.2 (frequencies on springs).

Run ``python -m studies.ch5_tables [OUTDIR]`` (default ``out/ch5_tables``); it writes
``ch5_tables.json`` (temporary file, then rename) in well under a second.

* Table 5.1 prints chapter 5's groups ``alpha1 = E/(kG) = 10``,
  ``alpha1 alpha2 = 1e-2`` and ``alpha3 = 0.5``. They are converted to mbopt's
  (chapter 4) convention by :meth:`mbopt.beam.Groups.from_chapter5`, and the three
  frequencies the text derives from them below eq 5.59 (``omega_Delta = 0.707``,
  ``omega_gamma = 0.674``, ``omega_lambda = 0.707``) are recomputed from eqs 5.55-5.57.
* Table 5.2: the seven elastic frequencies of the free beam on springs ``alpha3 = 0.5``
  (:class:`mbopt.beam.ModalBasis`), the two rigid-body ones, and for comparison the
  first roots of the closed-form characteristic equation printed as eq 5.61.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import brentq

from mbopt._progress import wrote
from mbopt.beam import Groups, ModalBasis
from mbopt.io.atomic import atomic_write_text

#: Table 5.1 as printed (chapter-5 convention): alpha1, alpha1 alpha2, alpha3.
TABLE_5_1 = (10.0, 1e-2, 0.5)
#: The frequencies derived in the text below Table 5.1.
TEXT_5_1 = {"omega_delta": 0.707, "omega_gamma": 0.674, "omega_lambda": 0.707}
#: Table 5.2 as printed.
TABLE_5_2 = (2.184, 5.004, 8.351, 11.81, 15.28, 18.68, 22.02)


def _betas(omega: float, a1: float, a2: float, a3: float) -> tuple[float, float, float]:
    """``beta1, beta2, beta3`` of eq 5.55 (chapter-5 groups)."""
    return omega**2 - a3, (omega**2 - 1.0 / a2) / a1, 1.0 / (a1 * a2)


def table_5_1() -> dict[str, Any]:
    """Table 5.1 in both conventions and the text's derived frequencies.

    Returns
    -------
    dict
        ``chapter5`` (alpha1, alpha2, alpha3 as printed), ``mbopt`` (the same beam
        in mbopt's convention), ``omega_gamma`` (root of ``gamma = beta1 + beta2 +
        beta3``), ``omega_lambda`` (root of ``beta1 beta2``) and ``omega_delta``
        (root of ``Delta`` of eq 5.57 between the two).
    """
    a1, a1a2, a3 = TABLE_5_1
    a2 = a1a2 / a1
    g = Groups.from_chapter5(a1, a2, alpha3=a3)

    def gamma(w: float) -> float:
        return float(sum(_betas(w, a1, a2, a3)))

    def delta_num(w: float) -> float:  # Delta = 0  <=>  gamma^2 - 4 beta1 beta2 = 0
        b1, b2, _ = _betas(w, a1, a2, a3)
        return gamma(w) ** 2 - 4.0 * b1 * b2

    w_gamma = brentq(gamma, 1e-3, math.sqrt(a3), xtol=1e-14)
    w_lambda = math.sqrt(a3)  # beta1 = 0; beta2 = 0 only at omega^2 = 1/alpha2 = 1000
    w_delta = brentq(delta_num, 0.5 * (w_gamma + w_lambda), w_lambda * (1 - 1e-12),
                     xtol=1e-14)
    return {"chapter5": {"alpha1": a1, "alpha2": a2, "alpha1alpha2": a1 * a2, "alpha3": a3},
            "mbopt": {"alpha1": g.alpha1, "alpha2": g.alpha2, "alpha1alpha2":
                      g.alpha1 * g.alpha2, "alpha3": g.alpha3},
            "omega_gamma": w_gamma, "omega_delta": w_delta, "omega_lambda": w_lambda}


def eq_5_61_roots(count: int = 7, *, omega_max: float = 30.0) -> list[float]:
    """First roots of the characteristic equation as printed (eq 5.61), for comparison.

    Parameters
    ----------
    count : int
        Number of roots.
    omega_max : float
        End of the scan.

    Returns
    -------
    list of float
        Roots above ``omega_Delta`` (where eq 5.60 applies).
    """
    a1, a1a2, a3 = TABLE_5_1
    a2 = a1a2 / a1

    def f(w: float) -> float:
        b1, b2, b3 = _betas(w, a1, a2, a3)
        g = b1 + b2 + b3
        sd = math.sqrt(1.0 - 4.0 * b1 * b2 / g**2)
        n1, n2 = math.sqrt(g / 2 * (sd + 1)), math.sqrt(g / 2 * (sd - 1))
        val = (-math.cos(n1) * math.cosh(n2) + n1 * (n1**2 - b1) / (n2 * (n2**2 + b1))
               * math.sin(n1) * math.sinh(n2) + 1.0)
        return val / math.cosh(n2)  # same roots, bounded

    grid = np.linspace(math.sqrt(a3) + 1e-4, omega_max, 30001)
    vals = np.array([f(w) for w in grid])
    idx = np.nonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0]
    return [float(brentq(f, grid[i], grid[i + 1], xtol=1e-13)) for i in idx[:count]]


def table_5_2() -> dict[str, Any]:
    """Frequencies of the chapter-5 beam on springs ``alpha3 = 0.5``.

    Returns
    -------
    dict
        ``omega`` (seven elastic), ``rigid`` (rotation, translation), ``thesis``,
        ``eq_5_61`` (roots of the printed closed form).
    """
    g = Groups.from_chapter5(TABLE_5_1[0], TABLE_5_1[1] / TABLE_5_1[0], alpha3=TABLE_5_1[2])
    b = ModalBasis(alpha1=g.alpha1, alpha2=g.alpha2, alpha3=g.alpha3, n=7, rigid=True)
    return {"omega": b.omega[~b.is_rigid].tolist(), "rigid": b.omega[b.is_rigid].tolist(),
            "thesis": list(TABLE_5_2), "eq_5_61": eq_5_61_roots()}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Compute both tables and write ``ch5_tables.json``.

    Parameters
    ----------
    argv : list of str, optional
        ``[OUTDIR]``.

    Returns
    -------
    dict
        ``table_5_1`` and ``table_5_2``.
    """
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("outdir", nargs="?", default="out/ch5_tables")
    args = ap.parse_args(argv)
    res = {"table_5_1": table_5_1(), "table_5_2": table_5_2()}
    out = atomic_write_text(Path(args.outdir) / "ch5_tables.json",
                            json.dumps(res, indent=1) + "\n")
    wrote(out)
    return res


if __name__ == "__main__":
    from mbopt._contract import run_main

    run_main(main)
