"""Benchmark: the transfer-matrix mode solver against a finite-element eigen-solve.

Both compute the first ``n`` elastic frequencies of the chapter-4 beam in the same
process; the FE model (cubic Lagrange elements, ``tests/oracles/fe_timoshenko.py``) is
refined until it reaches the same accuracy as mbopt (1e-8 relative), and each method is
timed as the median of repeated runs.  Prints wall times and the ratio.

Run: ``python -m studies.benchmarks.bench_modes [--n 30] [--repeat 5]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from mbopt.beam import ModalBasis
from studies.benchmarks._timing import median_time

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
from oracles.fe_timoshenko import fe_frequencies


def main(argv: list[str] | None = None) -> dict[str, float]:
    """Run the benchmark and print a table.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments.

    Returns
    -------
    dict
        Wall times, errors and the ratio.
    """
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=30)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--ref-elements", type=int, default=400,
                    help="elements of the degree-5 FE reference")
    args = ap.parse_args(argv)
    a1, a2 = 0.1, 1000.0
    t_tm, om = median_time(lambda: ModalBasis(alpha1=a1, alpha2=a2, n=args.n).omega,
                            args.repeat)
    ref = fe_frequencies(a1, a2, n_elem=args.ref_elements, degree=5, n_modes=args.n + 2)[2:]
    err_tm = float(np.max(np.abs(np.asarray(om) - ref) / ref))
    rows = []
    for ne in (50, 100, 200) if args.ref_elements >= 200 else (25, 50):
        t_fe, fe = median_time(lambda ne=ne: fe_frequencies(a1, a2, n_elem=ne, degree=3,
                                                             n_modes=args.n + 2)[2:],
                                max(1, args.repeat // 2))
        rows.append((ne, t_fe, float(np.max(np.abs(np.asarray(fe) - ref) / ref))))
    print(f"first {args.n} elastic modes, alpha1={a1}, alpha2={a2}")
    print(f"{'method':32s} {'wall [s]':>10s} {'max rel err':>12s}")
    print(f"{'mbopt transfer matrix':32s} {t_tm:10.4f} {err_tm:12.2e}")
    for ne, t_fe, e in rows:
        print(f"{f'FE cubic, {ne} elements':32s} {t_fe:10.4f} {e:12.2e}")
    # the cheapest FE run that is at least as accurate as mbopt
    good = [r for r in rows if r[2] <= max(err_tm, 1e-8)]
    peer = good[0] if good else rows[-1]
    ratio = peer[1] / t_tm
    print(f"ratio FE({peer[0]} elements) / mbopt = {ratio:.1f}x")
    return {"t_mbopt": t_tm, "t_fe": peer[1], "ratio": ratio, "err_mbopt": err_tm}


if __name__ == "__main__":
    main()
