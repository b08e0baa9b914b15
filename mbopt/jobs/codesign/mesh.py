"""The co-design's collocation mesh, refined where the valley step excites the body."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mbopt.jobs.codesign.scenario import CodesignProblem
from mbopt.ocp.problem import geometric_mesh

__all__ = ["codesign_mesh"]


def codesign_mesh(problem: CodesignProblem) -> NDArray[np.float64]:
    """The collocation mesh: steps of ``t_end / intervals``, refined at ``t = 0``.

    The valley step loads the body from rest at ``t = 0``; the fast transient it
    excites (closed-loop eigenvalues with ``|Im| ~ 30``) dominates the tracking cost,
    so the first step is ``min(dt, 0.01)`` and the steps grow by 1.2 up to ``dt``.

    Parameters
    ----------
    problem : CodesignProblem
        The problem.

    Returns
    -------
    ndarray
        Mesh times from 0 to ``t_end``.
    """
    dt = problem.t_end / problem.intervals
    return geometric_mesh(problem.t_end, dt_max=dt, dt_min=min(dt, 0.01), growth=1.2)
