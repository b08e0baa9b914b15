"""Symbolic ``expm(Z h)`` for many step lengths at the cost of a few exponentials.

Step lengths that differ only slightly (time stamps with jitter) share one
scaling-and-squaring exponential (:func:`mbopt.numerics.expm.expm_taylor`): the others
follow from it by an exact Taylor shift in the small difference, applied to the state
vectors at the cost of a few matrix-vector products instead of a new exponential.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mbopt.errors import ConfigError
from mbopt.numerics.expm import TAYLOR_DEGREE, expm_taylor, squarings_for

__all__ = ["StepExponentials", "group_steps"]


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
