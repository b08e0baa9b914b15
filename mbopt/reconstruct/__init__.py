"""Substrate reconstruction: the profile ``eta(x)`` or ``eta(x, t)`` from the body's shape.

Model A's beam, pressed onto an unknown substrate by its legs, deforms in a way that is
linear in the profile. Measured deflections and rotations at sensor points therefore
give a linear inverse problem for the profile's coefficients in a smooth basis, solved
as a regularised (Bayesian) least-squares problem: :func:`reconstruct_static` for a
static profile, :func:`reconstruct_moving` for a profile that changes in time.

The ``mbopt reconstruct`` job is reachable here too: ``mbopt.reconstruct.load(path,
overrides=None)``, ``from_dict(data)`` and ``run(scenario, data=csv)``
(:mod:`mbopt.jobs.registry`).
"""

from typing import Any

from mbopt.reconstruct.basis import ProfileBasis
from mbopt.reconstruct.moving import reconstruct_moving
from mbopt.reconstruct.problem import Reconstruction
from mbopt.reconstruct.static import forward_map, reconstruct_static

__all__ = ["ProfileBasis", "Reconstruction", "forward_map", "from_dict", "job", "load",
           "reconstruct_moving", "reconstruct_static", "run"]


#: The ``mbopt reconstruct`` job's entry points, taken from the jobs registry when first
#: used (:class:`mbopt.jobs.job.Job`: ``load(path, overrides=None)``,
#: ``from_dict(data, overrides=None, name=...)``, ``run(scenario, **options)``; ``job``
#: is the entry itself). Imported lazily: the library does not load the jobs layer.
_JOB_NAMES = ("from_dict", "job", "load", "run")


def __getattr__(name: str) -> Any:
    if name in _JOB_NAMES:
        from mbopt.jobs.registry import job as _job

        entry = _job("reconstruct")
        return entry if name == "job" else getattr(entry, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
