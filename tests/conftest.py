"""Shared test configuration: one BLAS thread, Agg backend, thesis constants."""

import math
import os

# One BLAS thread per process, set before numpy is first imported (and inherited by the
# CLI subprocesses and Dask workers the tests start): on the 2-core test machine,
# OpenBLAS's own threads contend with the other test process (pytest -n 2) and with
# each other; SciPy's SLSQP on the 276-variable OCP of studies/benchmarks/bench_ocp.py
# spends 0.32 s per iteration in its dense solves with the default threads and 0.015 s
# with one. Results are unaffected beyond rounding. A value set outside is kept.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
# No progress display in the suite's CLI subprocesses (a slow machine would add plain
# progress lines to stderr that the contract tests count); tests of the display set it.
os.environ["MBOPT_PROGRESS"] = "off"

import matplotlib  # noqa: E402

matplotlib.use("Agg")

#: The beam used throughout the thesis (chapter-4 convention).
ALPHA1 = 0.1
ALPHA2 = 1000.0


def truncated_match(value: float, printed: float, decimals: int) -> bool:
    """Whether ``printed`` is ``value`` truncated (or rounded) to ``decimals``.

    The thesis's printed digits are sometimes truncated rather than rounded
    (F_w = -6.01e-3 for -6.0169e-3; 0.25e-3 for 0.2567e-3), so a printed
    number ``p`` is reproduced when the value lies in the last-digit interval
    that either rule maps to ``p``: ``[p - u/2, p + u)`` in magnitude, with
    ``u = 10**-decimals``.
    """
    u = 10.0 ** (-decimals)
    v, p = abs(value), abs(printed)
    return math.copysign(1, value) == math.copysign(1, printed) and p - u / 2 <= v < p + u



def pytest_terminal_summary(terminalreporter, exitstatus, config):  # type: ignore[no-untyped-def]
    """The releases the suite ran on, in every log (also under ``-q``): CI's log shows
    what pip resolved, so a failure on another machine can be traced to a release."""
    from importlib.metadata import PackageNotFoundError, version

    names = ("numpy", "scipy", "casadi", "cvxpy", "osqp", "matplotlib", "click", "rich",
             "pytest")
    found = []
    for n in names:
        try:
            found.append(f"{n} {version(n)}")
        except PackageNotFoundError:
            found.append(f"{n} missing")
    import platform

    terminalreporter.write_line(f"ran on: Python {platform.python_version()}, "
                                f"{platform.machine()}, " + ", ".join(found))
