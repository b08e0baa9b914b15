"""The memory a job may use: ``MBOPT_MEMORY_LIMIT_GB``, else what the system reports.

Shared by the estimates that refuse a problem before it is built
(:mod:`mbopt.jobs.codesign.memory`, :mod:`mbopt.jobs.follow.memory`); kept free of
heavy imports so that a check costs nothing.
"""

from __future__ import annotations

import os

from mbopt.errors import ConfigError

__all__ = ["ENV_LIMIT", "available_gb"]

#: Environment variable that overrides the available memory (GB).
ENV_LIMIT = "MBOPT_MEMORY_LIMIT_GB"


def available_gb() -> tuple[float, str]:
    """The memory a job may use, and where the number comes from.

    Returns
    -------
    float, str
        GB, and ``"MBOPT_MEMORY_LIMIT_GB"``, ``"MemAvailable"`` (``/proc/meminfo``)
        or ``"available pages"`` (``os.sysconf``); ``inf`` when none is known.

    Raises
    ------
    ConfigError
        If ``MBOPT_MEMORY_LIMIT_GB`` is not a positive number.
    """
    env = os.environ.get(ENV_LIMIT)
    if env is not None and env.strip():
        try:
            value = float(env)
        except ValueError:
            value = float("nan")
        if not value > 0.0:
            raise ConfigError(f"{ENV_LIMIT} must be a positive number of GB, got {env!r}")
        return value, ENV_LIMIT
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) / 1024.0**2, "MemAvailable"
    except OSError:
        pass
    try:
        pages = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        return pages / 1024.0**3, "available pages"
    except (ValueError, OSError, AttributeError):
        return float("inf"), "unknown"
