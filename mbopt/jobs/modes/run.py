"""Natural frequencies of the free-free beam (the ``mbopt modes`` job)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from mbopt.jobs.modes.scenario import ModesScenario
from mbopt.jobs.report import ShortRepr

__all__ = ["ModesResult", "run_modes"]


@dataclass(frozen=True, repr=False)
class ModesResult(ShortRepr):
    """Outcome of :func:`run_modes`.

    Parameters
    ----------
    scenario : ModesScenario
        What was computed.
    omega : tuple of float
        Elastic natural frequencies, ascending.
    symmetric : tuple of bool
        Whether each elastic mode is symmetric about ``x = 1/2``.
    roots : tuple of dict
        Every root found (rigid-like and elastic) with ``omega``, ``symmetric``,
        ``rigid_share`` and ``kind`` (filled when ``show_all`` is set).
    """

    scenario: ModesScenario
    omega: tuple[float, ...]
    symmetric: tuple[bool, ...]
    roots: tuple[dict[str, Any], ...] = field(default_factory=tuple)

    def to_dict(self) -> dict[str, Any]:
        """The ``mbopt modes --json`` fields.

        Returns
        -------
        dict
            ``omega``, ``symmetric``, the groups, and ``roots`` with ``--all``.
        """
        sc = self.scenario
        d: dict[str, Any] = {"omega": list(self.omega), "symmetric": list(self.symmetric),
                             "alpha1": sc.alpha1, "alpha2": sc.alpha2, "alpha3": sc.alpha3}
        if sc.show_all:
            d["roots"] = [dict(r) for r in self.roots]
        return d


def run_modes(scenario: ModesScenario) -> ModesResult:
    """Solve the free-free boundary-value problem for the scenario's modes.

    Parameters
    ----------
    scenario : ModesScenario
        Groups and mode count.

    Returns
    -------
    ModesResult
        Frequencies and symmetry.
    """
    from mbopt.beam.modes import ModalBasis

    basis = ModalBasis(alpha1=scenario.alpha1, alpha2=scenario.alpha2,
                       alpha3=scenario.alpha3, n=scenario.n)
    el = ~basis.is_rigid
    om = tuple(float(w) for w in basis.elastic())
    sym = tuple(bool(s) for s in basis.symmetric[el])
    roots: tuple[dict[str, Any], ...] = ()
    if scenario.show_all:
        sp = basis.spectrum()
        roots = tuple({"omega": float(w), "symmetric": bool(s), "rigid_share": float(r),
                       "kind": str(k)}
                      for w, s, r, k in zip(sp.omega, sp.symmetric, sp.rigid_share, sp.kind,
                                            strict=True))
    return ModesResult(scenario, om, sym, roots)
