"""The time grids of model C's exact discretisation: nodes, load intervals, offsets.

:class:`TimeGrid` puts a node at 0, at every load switch and at every measurement time;
:class:`BaseGrid` keeps a nominal grid (few distinct steps, so few matrix exponentials)
when the time stamps only jitter around one, and reaches each measurement time from its
node by an exact shift (:class:`mbopt.numerics.step_exponentials.StepExponentials`).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt.errors import ConfigError

__all__ = ["BaseGrid", "TimeGrid"]


class TimeGrid:
    """Simulation nodes: 0, the load switches and every measurement time.

    Parameters
    ----------
    times : array_like
        Measurement times (any order, repeats allowed), all >= 0.
    t_on, t_off : float
        Load interval.
    switches : sequence of float, optional
        Times that must be nodes (default ``(t_on, t_off)``).

    Attributes
    ----------
    nodes : ndarray
        Sorted unique node times, starting at 0.
    on : ndarray of bool
        Whether the load acts on interval ``[nodes[k], nodes[k+1])``.
    steps : ndarray
        Interval lengths, rounded to 1e-12 so that equal steps share a matrix.
    """

    def __init__(self, times: ArrayLike, t_on: float, t_off: float, *,
                 switches: Sequence[float] | None = None) -> None:
        ta = np.asarray(times, dtype=float).ravel()
        if ta.size == 0 or np.any(ta < 0) or not np.all(np.isfinite(ta)):
            raise ConfigError("measurement times must be finite and >= 0")
        pts = [0.0, *ta.tolist()]
        sw = (t_on, t_off) if switches is None else tuple(switches)
        pts += [t for t in sw if 0.0 <= t <= ta.max()]
        self.nodes = np.unique(np.round(np.asarray(pts), 12))
        mid = 0.5 * (self.nodes[:-1] + self.nodes[1:])
        self.on = (mid >= t_on) & (mid < t_off)
        self.steps = np.round(np.diff(self.nodes), 12)

    def index_of(self, times: ArrayLike) -> NDArray[np.int_]:
        """Node index of each time.

        Parameters
        ----------
        times : array_like
            Times that are nodes.

        Returns
        -------
        ndarray of int
            Indices into :attr:`nodes`.
        """
        ta = np.round(np.asarray(times, dtype=float), 12)
        idx = np.searchsorted(self.nodes, ta)
        return np.asarray(idx, dtype=int)

    def kinds(self) -> list[tuple[float, bool]]:
        """Distinct ``(step, on)`` pairs, one matrix exponential each.

        Returns
        -------
        list of (float, bool)
            Sorted pairs.
        """
        return sorted({(float(h), bool(o)) for h, o in zip(self.steps, self.on, strict=True)})


class BaseGrid:
    """Nodes of the symbolic discretisation, and every measurement time as a node plus a
    small offset.

    Time stamps with jitter (a nominal grid ``a + k h`` plus small deviations) make every
    step of :class:`TimeGrid` a different length.  Here the states are propagated on the
    nominal grid instead (a few distinct steps, so a few exponentials), and each
    measurement time ``t`` is reached from its node ``b`` by the exact shift
    ``expm(Z (t - b))`` (:meth:`StepExponentials.shift`), applied once per sample rather
    than compounded step after step.  The nominal grid is accepted only if every offset
    is at most ``radius`` (where the shift is exact to the Taylor bound) and it has
    fewer distinct steps than :class:`TimeGrid`; otherwise the nodes are the measurement
    times themselves and every offset is zero.

    Parameters
    ----------
    times : array_like
        Measurement times (>= 0).
    t_on, t_off : float
        Load interval (both are nodes when inside the horizon).
    radius : float
        Largest offset allowed (``1 / (2 ||Z||)`` for the exact shift).
    switches : sequence of float, optional
        Times that must be nodes (default ``(t_on, t_off)``).

    Attributes
    ----------
    nodes : ndarray
        Sorted node times, starting at 0.
    on : ndarray of bool
        Whether the load acts on ``[nodes[k], nodes[k+1])``.
    steps : ndarray
        Interval lengths; lattice steps are integer multiples of one float, so equal
        steps are bitwise equal.
    times : ndarray
        The distinct measurement times, sorted.
    node_of : ndarray of int
        Node index of each of :attr:`times`.
    offset : ndarray
        ``times - nodes[node_of]``.
    offset_on : ndarray of bool
        Whether the load acts between a time and its node.
    nominal : tuple of (float, float) or None
        ``(a, h)`` of the nominal grid, or ``None`` for the exact nodes.
    """

    def __init__(self, times: ArrayLike, t_on: float, t_off: float, radius: float, *,
                 switches: Sequence[float] | None = None) -> None:
        self._switches = (t_on, t_off) if switches is None else tuple(switches)
        exact = TimeGrid(times, t_on, t_off, switches=self._switches)
        self.times = np.unique(np.round(np.asarray(times, dtype=float).ravel(), 12))
        self.nominal: tuple[float, float] | None = None
        self._use(exact.nodes, exact.on, np.asarray(exact.steps, dtype=float))
        self.node_of = np.searchsorted(self.nodes, self.times)
        self.offset = np.zeros(self.times.size)
        n_exact = len({float(h) for h in exact.steps})
        if n_exact <= 2 or self.times.size < 3:
            return
        lattice = self._lattice(radius, t_on, t_off)
        if lattice is None:
            return
        nodes, steps, node_of, offset, a, h = lattice
        mid = 0.5 * (nodes[:-1] + nodes[1:])
        on = (mid >= t_on) & (mid < t_off)
        if len({float(x) for x in steps}) >= n_exact:
            return
        self.nominal = (a, h)
        self._use(nodes, on, steps)
        self.node_of, self.offset = node_of, offset
        self.offset_on = self._on_at(self.times - 0.5 * offset, t_on, t_off)

    def _use(self, nodes: NDArray[np.float64], on: NDArray[np.bool_],
             steps: NDArray[np.float64]) -> None:
        self.nodes, self.on, self.steps = nodes, on, steps
        self.offset_on = np.zeros(self.times.size, dtype=bool)

    @staticmethod
    def _on_at(t: NDArray[np.float64], t_on: float, t_off: float) -> NDArray[np.bool_]:
        return np.asarray((t >= t_on) & (t < t_off))

    def _lattice(self, radius: float, t_on: float, t_off: float) -> tuple[Any, ...] | None:
        """Nominal nodes ``a + k h`` (least-squares fit to the times), or None."""
        tu = self.times[self.times > 0]
        if tu.size < 3:
            return None
        h0 = float(np.median(np.diff(tu)))
        if not h0 > 2 * radius:
            return None
        k = np.round((tu - tu[0]) / h0)
        h, a = np.polyfit(k, tu, 1)
        off = tu - (a + k * h)
        switches = sorted({s for s in self._switches if 0.0 < s <= tu.max()})
        # a time within the radius of a switch is reached from the switch (so that no
        # switch lies inside a shift), every other one from its lattice point
        at_switch = np.full(tu.size, -1)
        for j, sw in enumerate(switches):
            near = np.abs(tu - sw) <= radius
            at_switch[near] = j
        if np.any(np.abs(off[at_switch < 0]) > radius):
            return None
        key: list[tuple[int, float]] = [(0, 0.0)]  # (kind, value): 0 = time 0, 1 = switch,
        key += [(1, float(sw)) for sw in switches]  # 2 = lattice index
        key += [(2, float(kk)) for kk in np.unique(k[at_switch < 0])]
        value = {q: (q[1] if q[0] < 2 else a + q[1] * h) for q in key}
        order = sorted(set(key), key=lambda q: (value[q], q[0]))
        # drop lattice points that coincide with 0 or a switch (to 1e-12)
        merged: list[tuple[int, float]] = []
        for q in order:
            if merged and abs(value[q] - value[merged[-1]]) <= 1e-12:
                if q[0] < merged[-1][0]:
                    merged[-1] = q
                continue
            merged.append(q)
        if value[merged[0]] < -1e-12:
            return None  # a lattice point before t = 0
        nodes = np.array([value[q] for q in merged])
        steps = np.empty(nodes.size - 1)
        for i, (q0, q1) in enumerate(itertools.pairwise(merged)):
            if q0[0] == 2 and q1[0] == 2:
                steps[i] = (q1[1] - q0[1]) * h  # bitwise equal for equal index gaps
            else:
                steps[i] = round(value[q1] - value[q0], 12)
        index = {q: i for i, q in enumerate(merged)}
        node_of = np.empty(self.times.size, dtype=int)
        offset = np.empty(self.times.size)
        for i, t in enumerate(self.times.tolist()):
            if t == 0.0:
                q = (0, 0.0)
            else:
                j = int(np.searchsorted(tu, t))
                q = (1, float(switches[at_switch[j]])) if at_switch[j] >= 0 else (2, float(k[j]))
            if q not in index:  # merged into a coinciding node
                q = min(merged, key=lambda m: abs(value[m] - value[q]))
            node_of[i] = index[q]
            offset[i] = t - value[q]
        if np.any(np.abs(offset) > radius) or np.any(steps <= 0):
            return None
        return nodes, steps, node_of, offset, float(a), float(h)

    def kinds(self) -> list[tuple[float, bool]]:
        """Distinct ``(step, on)`` pairs.

        Returns
        -------
        list of (float, bool)
            Sorted pairs.
        """
        return sorted({(float(h), bool(o)) for h, o in zip(self.steps, self.on, strict=True)})
