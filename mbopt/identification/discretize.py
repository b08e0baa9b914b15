"""Exact discretisation of model C on a time grid, numeric and symbolic.

The load is piecewise constant (on in ``[t_on, t_off)``), so on every grid
interval of length ``h`` the state maps exactly as ``x+ = Phi x + g`` with
``[Phi g; 0 1] = expm([A h, B u h; 0 0])``.  The symbolic version
(:class:`StepExponentials`) writes the matrix exponentials as scaling and squaring of a
Taylor polynomial in CasADi operations (:func:`mbopt.numerics.expm.expm_taylor`), so
Ipopt gets exact derivatives of the exact discretisation with respect to the
parameters.  Step lengths that differ only slightly (time stamps with jitter) share
one such exponential: the others follow from it by an exact Taylor shift in the small
difference, applied to the states at the cost of a few matrix-vector products instead
of a new exponential.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from mbopt.errors import ConfigError
from mbopt.numerics.expm import TAYLOR_DEGREE, expm_taylor, squarings_for

__all__ = ["BaseGrid", "StepExponentials", "TimeGrid", "augmented", "group_steps",
           "simulate_loaded", "simulate_states"]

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


def simulate_states(A: NDArray[np.float64], B: NDArray[np.float64], u0: ArrayLike,
                    grid: TimeGrid | BaseGrid) -> NDArray[np.float64]:
    """States at every node, from rest at ``t = 0`` (numeric, scipy's expm).

    Parameters
    ----------
    A, B : ndarray
        State-space matrices.
    u0 : array_like
        Load while on.
    grid : TimeGrid or BaseGrid
        Nodes and load intervals.

    Returns
    -------
    ndarray, shape (len(nodes), nx)
        States.
    """
    nx = A.shape[0]
    Bu = B @ np.asarray(u0, dtype=float)
    maps: dict[tuple[float, bool], tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
    for h, on in grid.kinds():
        Z = np.zeros((nx + 1, nx + 1))
        Z[:nx, :nx] = A * h
        if on:
            Z[:nx, nx] = Bu * h
        E = sla.expm(Z)
        maps[(h, on)] = (E[:nx, :nx], E[:nx, nx])
    X = np.zeros((len(grid.nodes), nx))
    for k, (h, on) in enumerate(zip(grid.steps, grid.on, strict=True)):
        Phi, g = maps[(float(h), bool(on))]
        X[k + 1] = Phi @ X[k] + g
    return X


def simulate_loaded(A: NDArray[np.float64], B: NDArray[np.float64],
                    shapes: NDArray[np.float64], sigma: NDArray[np.float64],
                    rho: NDArray[np.float64] | None, nodes: NDArray[np.float64],
                    x0: ArrayLike | None = None) -> NDArray[np.float64]:
    """States at every node for loads ``shapes @ (sigma_k + rho_k (t - n_k))`` on each
    interval (numeric, scipy's expm of the augmented matrix, exact).

    Parameters
    ----------
    A, B : ndarray
        State-space matrices.
    shapes : ndarray, shape (nu, nc)
        Projected load of each component.
    sigma, rho : ndarray, shape (len(nodes) - 1, nc)
        Signal at the start of each interval and its slope (``None``: held).
    nodes : ndarray
        Node times, from 0.
    x0 : array_like, optional
        State at ``nodes[0]`` (default: at rest).

    Returns
    -------
    ndarray, shape (len(nodes), nx)
        States.
    """
    nx = A.shape[0]
    Z = augmented(A, B @ shapes, linear=rho is not None)
    steps = np.round(np.diff(np.asarray(nodes, dtype=float)), 12)
    maps: dict[float, NDArray[np.float64]] = {}
    X = np.zeros((len(nodes), nx))
    if x0 is not None:
        X[0] = np.asarray(x0, dtype=float)
    for k, h in enumerate(steps.tolist()):
        if h not in maps:
            maps[h] = sla.expm(Z * h)[:nx]
        aug = np.concatenate([X[k], sigma[k]] + ([] if rho is None else [rho[k]]))
        X[k + 1] = maps[h] @ aug
    return X


def augmented(A: Any, Bs: Any, *, linear: bool) -> Any:
    """``[A, B S, 0; 0, 0, I; 0, 0, 0]`` (``linear``) or ``[A, B S; 0, 0]``.

    The state ``(x, s, s')`` of a load that is linear in time on a step (or ``(x, s)``
    of a held one) evolves with this matrix, so one exponential maps a whole step
    exactly.

    Parameters
    ----------
    A : ndarray or casadi.MX
        State matrix.
    Bs : ndarray or casadi.MX, shape (nx, nc)
        Input matrix times the load shapes.
    linear : bool
        Whether the slopes are states too.

    Returns
    -------
    ndarray or casadi.MX
        The augmented matrix (numeric if ``A`` is).
    """
    nx, nc = int(A.shape[0]), int(Bs.shape[1])
    n = nx + nc * (2 if linear else 1)
    if isinstance(A, np.ndarray):
        Z = np.zeros((n, n))
        Z[:nx, :nx] = A
        Z[:nx, nx:nx + nc] = Bs
        if linear:
            Z[nx:nx + nc, nx + nc:] = np.eye(nc)
        return Z
    top = [A, Bs] + ([ca.MX.zeros(nx, nc)] if linear else [])
    rows = [ca.horzcat(*top)]
    if linear:
        rows.append(ca.horzcat(ca.MX.zeros(nc, nx + nc), ca.MX.eye(nc)))
        rows.append(ca.MX.zeros(nc, n))
    else:
        rows.append(ca.MX.zeros(nc, n))
    return ca.vertcat(*rows)


def group_steps(steps: Sequence[float], radius: float) -> list[tuple[float, list[float]]]:
    """Cluster step lengths around base steps no further than ``radius`` from them.

    The most frequent step not yet grouped becomes a base and takes every remaining
    step within ``radius`` of it; repeat.  So the steps that occur most often are bases
    themselves and need no shift.

    Parameters
    ----------
    steps : sequence of float
        Step lengths, with repeats (their counts decide the bases).
    radius : float
        Largest ``|h - base|`` within a group (> 0).

    Returns
    -------
    list of (base, members)
        Groups sorted by base; ``members`` are the distinct steps of the group, sorted.
    """
    counts: dict[float, int] = {}
    for h in steps:
        counts[float(h)] = counts.get(float(h), 0) + 1
    left = sorted(counts)
    groups: list[tuple[float, list[float]]] = []
    while left:
        base = max(left, key=lambda h: (counts[h], -h))
        members = [h for h in left if abs(h - base) <= radius]
        groups.append((base, members))
        left = [h for h in left if abs(h - base) > radius]
    return sorted(groups)


class StepExponentials:
    """``expm(Z h)`` for a set of step lengths ``h``, symbolic in what ``Z`` depends on.

    Steps are grouped (:func:`group_steps`) with radius ``1 / (2 norm)``.  Each group
    costs one scaling-and-squaring exponential ``E = expm(Z h_b)`` at its base step;
    every member ``h = h_b + d`` then follows exactly from the identity
    ``expm(Z h) = E expm(Z d)``, with ``expm(Z d)`` the degree-``degree`` Taylor
    polynomial ``sum_j (norm d)^j / j! (Z / norm)^j``.  The powers of ``Z / norm`` are
    shared by all groups and all steps, and :meth:`advance` applies them to the state
    vectors instead of forming one matrix per step: time stamps with jitter (every
    step a little different) then cost a few matrix-vector products per step more than
    a uniform grid, not a matrix exponential each.  Since ``||Z d|| <= 1/2``, the
    polynomial of degree ``degree`` has a truncation error below ``0.5^17 / 17! ~ 2e-20``
    relative; the shifts use the smallest degree whose remainder for the largest offset
    is below the unit roundoff 2^-53 (:meth:`degree_for`: 13 for offsets of a tenth of
    the radius' double, so jittered time stamps cost fewer products).

    Parameters
    ----------
    Z : casadi.MX
        Square matrix expression (e.g. ``[A, B u; 0, 0]``).
    steps : sequence of float
        Step lengths (> 0).
    norm : float
        Upper bound of ``||Z||_1`` over every value ``Z`` takes.
    degree : int
        Taylor degree of the base exponentials and of the shifts.

    Attributes
    ----------
    groups : list of (float, list of float)
        The groups, as :func:`group_steps` returns them.
    """

    def __init__(self, Z: ca.MX, steps: Sequence[float], norm: float,
                 degree: int = TAYLOR_DEGREE) -> None:
        if not (math.isfinite(norm) and norm > 0):
            raise ConfigError(f"norm must be finite and > 0, got {norm!r}")
        self.n = int(Z.shape[0])
        self.norm = float(norm)
        self.degree = int(degree)
        self.groups = group_steps(steps, 0.5 / norm)
        self._where: dict[float, tuple[int, float]] = {}
        self._E: list[ca.MX] = []
        for g, (base, members) in enumerate(self.groups):
            self._E.append(expm_taylor(Z * base, squarings_for(norm * base + 1.0), degree))
            for h in members:
                self._where[h] = (g, h - base)
        self._Z = Z
        self._powers: ca.MX | None = None  # vertcat((Z / norm)^j, j = 0..degree)

    def _power_stack(self) -> ca.MX:
        if self._powers is None:
            W = self._Z / self.norm
            P = ca.MX.eye(self.n)
            blocks = [P]
            for _ in range(self.degree):
                P = ca.mtimes(W, P)
                blocks.append(P)
            self._powers = ca.vertcat(*blocks)
        return self._powers

    def degree_for(self, d: Sequence[float] | NDArray[np.float64]) -> int:
        """Smallest Taylor degree whose remainder is below the unit roundoff for the
        offsets ``d``: ``x^(J+1) / (J+1)! / (1 - x / (J+2)) <= 2^-53`` with
        ``x = norm max |d|`` (at most :attr:`degree`).

        Parameters
        ----------
        d : sequence of float
            Offsets.

        Returns
        -------
        int
            The degree ``J``.
        """
        x = self.norm * float(np.max(np.abs(np.asarray(d, dtype=float)), initial=0.0))
        for J in range(1, self.degree):
            if x ** (J + 1) / math.factorial(J + 1) / max(1e-300, 1 - x / (J + 2)) <= 2.0**-53:
                return J
        return self.degree

    def _coefficients(self, d: NDArray[np.float64], degree: int | None = None
                      ) -> NDArray[np.float64]:
        x = self.norm * np.asarray(d, dtype=float)
        J = self.degree if degree is None else degree
        return np.array([x**j / math.factorial(j) for j in range(J + 1)])

    def shift(self, X: ca.MX, d: Sequence[float] | NDArray[np.float64]) -> ca.MX:
        """``expm(Z d_k) X[:, k]`` for every column, by the Taylor polynomial in ``Z d_k``.

        Parameters
        ----------
        X : casadi.MX, shape (n, K)
            Columns to shift.
        d : sequence of float
            Offsets, each with ``|d_k| norm <= 1/2`` (positive or negative).

        Returns
        -------
        casadi.MX, shape (n, K)
            The shifted columns.
        """
        da = np.asarray(d, dtype=float).ravel()
        if da.size != X.shape[1]:
            raise ConfigError(f"{da.size} offsets for {X.shape[1]} columns")
        if np.any(np.abs(da) * self.norm > 0.5 + 1e-12):
            raise ConfigError("an offset exceeds the radius of the exact Taylor shift")
        if not np.any(da != 0):
            return X
        n = self.n
        J = self.degree_for(da)
        C = self._coefficients(da, J)  # (J + 1, K)
        # rows j n .. (j+1) n - 1: (Z / norm)^j X
        V = ca.mtimes(self._power_stack()[:(J + 1) * n, :], X)
        if X.shape[1] == 1:
            return ca.mtimes(ca.reshape(V, n, J + 1), ca.DM(C[:, 0]))
        return self._contract(V, C, n)

    def shifted_outputs(self, C: NDArray[np.float64], X: ca.MX,
                        d: Sequence[float] | NDArray[np.float64]) -> ca.MX:
        """``C expm(Z d_k) X[:, k]`` for every column: :meth:`shift` followed by the
        output rows ``C``, at a fraction of its cost when ``C`` has few rows (the
        polynomial is applied to the rows, ``C (Z / norm)^j``, not to the states).

        Parameters
        ----------
        C : ndarray, shape (R, m)
            Output rows acting on the first ``m <= n`` entries.
        X : casadi.MX, shape (n, K)
            Columns to shift.
        d : sequence of float
            Offsets, each with ``|d_k| norm <= 1/2``.

        Returns
        -------
        casadi.MX, shape (R, K)
            The outputs at the shifted columns.
        """
        da = np.asarray(d, dtype=float).ravel()
        if da.size != X.shape[1]:
            raise ConfigError(f"{da.size} offsets for {X.shape[1]} columns")
        if np.any(np.abs(da) * self.norm > 0.5 + 1e-12):
            raise ConfigError("an offset exceeds the radius of the exact Taylor shift")
        Cn = np.zeros((C.shape[0], self.n))
        Cn[:, :C.shape[1]] = C
        R = C.shape[0]
        W = self._Z / self.norm
        J = self.degree_for(da)
        rows = [ca.MX(ca.DM(Cn))]
        for _ in range(J):
            rows.append(ca.mtimes(rows[-1], W))
        G = ca.mtimes(ca.vertcat(*rows), X)  # rows j R .. (j+1) R - 1: C (Z / norm)^j X
        return self._contract(G, self._coefficients(da, J), R)

    def _contract(self, G: ca.MX, coef: NDArray[np.float64], R: int) -> ca.MX:
        """``sum_j coef[j, k] G[j R + r, k]``: weights, then a block sum, as two products
        (few graph nodes, which is what the derivatives pay for)."""
        m = coef.shape[0]
        weights = ca.DM(np.repeat(coef, R, axis=0))  # (m R, K)
        block_sum = ca.DM(np.kron(np.ones((1, m)), np.eye(R)))  # (R, m R)
        return ca.mtimes(block_sum, G * weights)

    def _advance_group(self, g: int, X: ca.MX, d: NDArray[np.float64]) -> ca.MX:
        return ca.mtimes(self._E[g], self.shift(X, d))

    def advance(self, X: ca.MX, steps: Sequence[float]) -> ca.MX:
        """``expm(Z h_k) X[:, k]`` for every column ``k`` of ``X``.

        Parameters
        ----------
        X : casadi.MX, shape (n, K)
            Columns to advance.
        steps : sequence of float
            ``h_k`` of each column; every one must be a step given at construction.

        Returns
        -------
        casadi.MX, shape (n, K)
            The advanced columns, in the order of ``X``.
        """
        hs = [float(h) for h in steps]
        if len(hs) != X.shape[1]:
            raise ConfigError(f"{len(hs)} steps for {X.shape[1]} columns")
        cols: dict[int, list[int]] = {}
        for k, h in enumerate(hs):
            cols.setdefault(self._where[h][0], []).append(k)
        if len(cols) == 1:
            (g, idx), = cols.items()
            return self._advance_group(g, X, np.array([self._where[hs[k]][1] for k in idx]))
        parts, order = [], []
        for g, idx in cols.items():
            d = np.array([self._where[hs[k]][1] for k in idx])
            parts.append(self._advance_group(g, X[:, idx], d))
            order += idx
        inverse = np.argsort(order).tolist()
        return ca.horzcat(*parts)[:, inverse]

    def matrix(self, h: float) -> ca.MX:
        """The explicit ``expm(Z h)`` of one step (for checks; :meth:`advance` is what
        the problem uses).

        Parameters
        ----------
        h : float
            A step given at construction.

        Returns
        -------
        casadi.MX
            ``expm(Z h)``.
        """
        g, d = self._where[float(h)]
        return self._advance_group(g, ca.MX.eye(self.n), np.full(self.n, d))
