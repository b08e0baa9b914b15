"""``mbopt codesign`` for model B (chapter 5, locomotion): the leg stiffness ``alpha3``
designed with the head forces or with the path-following gains.

The problem file (:mod:`mbopt.jobs.codesign_locomotion.scenario`), the two OCPs
(:mod:`mbopt.jobs.codesign_locomotion.problems`) and the job that solves them with its
evidence (:mod:`mbopt.jobs.codesign_locomotion.run`). Model A's co-design is
:mod:`mbopt.jobs.codesign`.
"""

from mbopt.jobs.codesign_locomotion.run import LocomotionCodesignResult, run_codesign_locomotion
from mbopt.jobs.codesign_locomotion.scenario import (
    LocomotionCodesign,
    load_codesign_locomotion,
    locomotion_from_dict,
)

__all__ = ["LocomotionCodesign", "LocomotionCodesignResult", "load_codesign_locomotion",
           "locomotion_from_dict", "run_codesign_locomotion"]
