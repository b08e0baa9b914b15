"""Loads of a sensing experiment: a spatial shape times a time signal.

A load is ``amplitude * s(t)`` times a shape, projected on the modes (eq 6.18):

* ``boundary_force``: end forces ``Q0 = Q1 = -1`` (eq 6.24);
* ``distributed_torque``: ``p_c = -(1 - 2 H(x - 1/2))`` (eq 6.23);
* ``point_force`` at ``x0``: ``p_b = delta(x - x0)``, so ``F_w,i = W_i(x0)``;
* ``point_torque`` at ``x0``: ``p_c = delta(x - x0)``, so ``F_psi,i = Psi_i(x0)``;
* ``distributed_force``: ``p_b = f(x)`` (an expression in ``x``, default 1).

The time signal ``s(t)`` is

* ``step``: 1 on ``[t_on, t_off)``, else 0 (the thesis's input);
* ``series``: a measured series (a column of the data file or of a second CSV file),
  interpolated piecewise linearly (``interpolation = "linear"``, the default) or held
  from each sample to the next (``"zoh"``, zero-order hold); before the first sample
  it holds the first value and after the last one the last value;
* ``expression``: a function of ``t`` (the whitelist parser of
  :mod:`mbopt.profiles.profile`), evaluated at the simulation nodes (the measurement
  times, and at least every ``sample_step`` if given), linear in between.

On the simulation nodes the load is exactly piecewise linear (or constant), so the
discretisation stays exact: the augmented state ``(x, s, s')`` with
``d/dt (x, s, s') = (A x + B b s, s', 0)`` is propagated by one matrix exponential
per step length (:mod:`mbopt.identification.grid`).  The series' sample times
are nodes, except on the nominal grid of jittered time stamps
(:class:`~mbopt.identification.grid.BaseGrid`), where the interpolant is read at
the nominal nodes (an error of at most the jitter times ``|s'|``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import choice, positive, real
from mbopt.errors import ConfigError

__all__ = ["KINDS", "SIGNALS", "Load", "Loading"]

KINDS = ("boundary_force", "distributed_torque", "point_force", "point_torque",
         "distributed_force")
SIGNALS = ("step", "series", "expression")


@dataclass(frozen=True)
class Load:
    """One load of an experiment (nondimensional; SI files are converted on reading).

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`.
    amplitude : float
        Factor on the signal.
    signal : str
        One of :data:`SIGNALS`.
    t_on, t_off : float
        The step's interval (``signal = "step"``).
    position : float or None
        ``x0`` in ``[0, 1]`` of a point load.
    distribution : str
        ``f(x)`` of a distributed force.
    column : str or None
        Name of the series' column (in the data file, or in ``series_t``'s file).
    series_t, series_v : tuple of float
        A series read from its own file (empty: take ``column`` from the data).
    interpolation : str
        ``"linear"`` or ``"zoh"``.
    expression : str or None
        ``s(t)`` for ``signal = "expression"``.
    time_scale : float
        The expression's ``t`` is ``time_scale`` times the model time (``tau`` in
        seconds for SI experiments, else 1).
    sample_step : float or None
        Largest node spacing at which the expression is evaluated (model time);
        ``None``: at the measurement times only (and the other loads' nodes).
    """

    kind: str = "boundary_force"
    amplitude: float = 1.0
    signal: str = "step"
    t_on: float = 0.0
    t_off: float = 20.0
    position: float | None = None
    distribution: str = "1"
    column: str | None = None
    series_t: tuple[float, ...] = ()
    series_v: tuple[float, ...] = ()
    interpolation: str = "linear"
    expression: str | None = None
    time_scale: float = 1.0
    sample_step: float | None = None
    _expr: Any = field(init=False, repr=False, compare=False, default=None)

    def __post_init__(self) -> None:
        choice("input.kind", self.kind, KINDS)
        choice("input.signal", self.signal, SIGNALS)
        choice("input.interpolation", self.interpolation, ("linear", "zoh"))
        real("input.amplitude", self.amplitude)
        positive("input.time_scale", self.time_scale)
        if self.sample_step is not None:
            positive("input.sample_step", self.sample_step)
        if self.kind.startswith("point_"):
            if self.position is None:
                raise ConfigError(f"input.position is required for a {self.kind}")
            x0 = real("input.position", self.position)
            if not 0.0 <= x0 <= 1.0:
                raise ConfigError(f"input.position must be in [0, 1] (of the length), got "
                                  f"{x0:g}")
        elif self.position is not None:
            raise ConfigError(f"input.position applies to point loads only, not to "
                              f"{self.kind!r}")
        if self.signal == "step":
            real("input.t_on", self.t_on, minimum=0.0)
            real("input.t_off", self.t_off)
            if not self.t_off > self.t_on:
                raise ConfigError(f"input.t_off must be > t_on = {self.t_on}, got {self.t_off}")
        elif self.signal == "series":
            if self.column is None and not self.series_t:
                raise ConfigError("input.signal = 'series' needs input.column (a column of "
                                  "the data file) or input.file")
            if self.series_t:
                self.check_series(np.asarray(self.series_t), np.asarray(self.series_v),
                                   "input.file")
        else:
            if self.expression is None:
                raise ConfigError("input.signal = 'expression' needs input.expression, a "
                                  "function of t")
            import casadi as ca

            from mbopt.profiles.profile import Profile, parse_expression

            ex = parse_expression(self.expression)
            free = {s.name() for s in ca.symvar(ex)}
            if not free <= {"t"}:
                raise ConfigError(f"input.expression may depend on t only, found "
                                  f"{sorted(free)}")
            object.__setattr__(self, "_expr", ca.Function("signal", [Profile.t], [ex]))
        if self.kind == "distributed_force":
            from mbopt.profiles.profile import Profile

            Profile(self.distribution, name="input.distribution")

    @staticmethod
    def check_series(t: NDArray[np.float64], v: NDArray[np.float64], what: str) -> None:
        """Check a measured load series: matching lengths, finite, increasing times.

        Parameters
        ----------
        t, v : ndarray
            Times and values.
        what : str
            Name used in the error message.

        Raises
        ------
        ConfigError
            Naming ``what`` and the offending values.
        """
        if t.size == 0 or t.size != v.size:
            raise ConfigError(f"{what}: the load series needs as many values as times "
                              f"({t.size} times, {v.size} values)")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise ConfigError(f"{what}: the load series has a non-finite value")
        if np.any(np.diff(t) <= 0):
            i = int(np.argmax(np.diff(t) <= 0))
            raise ConfigError(f"{what}: the load series' times must increase, got "
                              f"{t[i]:g} then {t[i + 1]:g}")

    # ------------------------------------------------------------------ numerics
    def shape(self, model: Any) -> NDArray[np.float64]:
        """The projected load ``(F_w, F_psi)`` of a unit signal, times ``amplitude``.

        Parameters
        ----------
        model : SensingModel
            The experiment's model.

        Returns
        -------
        ndarray, shape (nu,)
            The load vector.
        """
        A = float(self.amplitude)
        if self.kind == "boundary_force":
            return A * np.asarray(model.boundary_load(Q0=-1.0, Q1=-1.0))
        if self.kind == "distributed_torque":
            return A * np.asarray(model.distributed_load(
                p_c=lambda x: -(1.0 - 2.0 * (x > 0.5))))
        if self.kind == "distributed_force":
            from mbopt.profiles.profile import Profile

            prof = Profile(self.distribution, name="input.distribution")
            return A * np.asarray(model.distributed_load(p_b=lambda x: prof.eta(x, 0.0)))
        st = model.modes.state([float(self.position)])  # type: ignore[arg-type]
        out = np.zeros(model.nu)
        if self.kind == "point_force":
            out[:model.nw] = st[:, 0, 0]
        else:
            out[model.nw:] = st[model.rotation_modes, 0, 2]
        return A * out

    def series(self, data_series: Mapping[str, tuple[NDArray[np.float64],
                                                      NDArray[np.float64]]]
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The measured series ``(t, v)``: from the load's own file, or the data's column.

        Parameters
        ----------
        data_series : mapping
            Series read from the data file, by column name.

        Returns
        -------
        (ndarray, ndarray)
            Times and values.
        """
        if self.series_t:
            return np.asarray(self.series_t, dtype=float), np.asarray(self.series_v,
                                                                      dtype=float)
        if self.column not in data_series:
            raise ConfigError(f"input.column {self.column!r} is not a column of the data "
                              f"file (load columns found: {sorted(data_series) or 'none'})")
        t, v = data_series[self.column]  # type: ignore[index]
        return np.asarray(t, dtype=float), np.asarray(v, dtype=float)

    def evaluate(self, t: ArrayLike) -> NDArray[np.float64]:
        """The signal ``s(t)`` of an expression load.

        Parameters
        ----------
        t : array_like
            Model times.

        Returns
        -------
        ndarray
            ``s``.
        """
        ta = np.atleast_1d(np.asarray(t, dtype=float)) * self.time_scale
        out = np.asarray(self._expr.map(ta.size)(ta[None, :])).ravel() if ta.size else ta
        if not np.all(np.isfinite(out)):
            raise ConfigError(f"input.expression {self.expression!r} is not finite on the "
                              "horizon")
        return out


def _interp(t: NDArray[np.float64], ts: NDArray[np.float64], vs: NDArray[np.float64],
            zoh: bool) -> NDArray[np.float64]:
    if zoh:
        i = np.searchsorted(ts, t, side="right") - 1
        return np.asarray(vs[np.clip(i, 0, ts.size - 1)])
    return np.asarray(np.interp(t, ts, vs))


@dataclass
class Loading:
    """The numeric loads of one problem: shapes and the signals on a node grid.

    Parameters
    ----------
    loads : tuple of Load
        The experiment's loads.
    model : SensingModel
        The model (for the shapes).
    data_series : mapping
        Series read from the data file, by column.

    Attributes
    ----------
    shapes : ndarray, shape (nu, nc)
        Projected load of each component, scaled so that its signal's largest
        ``|s|`` on the horizon is 1 (which keeps the augmented matrix's norm bounded).
    linear : bool
        Whether some signal is piecewise linear (then the slopes are states too).
    """

    loads: tuple[Load, ...]
    model: Any
    data_series: Mapping[str, tuple[NDArray[np.float64], NDArray[np.float64]]] = \
        field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.loads:
            raise ConfigError("an experiment needs at least one load")
        self._series = {}
        for j, ld in enumerate(self.loads):
            if ld.signal == "series":
                t, v = ld.series(self.data_series)
                Load.check_series(t, v, f"input {ld.column or j}")
                self._series[j] = (t, v)
        self.linear = any(ld.signal == "expression" or (ld.signal == "series"
                                                         and ld.interpolation == "linear")
                          for ld in self.loads)
        self._unit_shapes = np.column_stack([ld.shape(self.model) for ld in self.loads])
        self._scale = np.ones(len(self.loads))
        self.shapes = self._unit_shapes.copy()

    @property
    def size(self) -> int:
        """Number of load components."""
        return len(self.loads)

    def switches(self) -> list[float]:
        """Times where a step switches (nodes of every grid).

        Returns
        -------
        list of float
            ``t_on`` and ``t_off`` of the step loads.
        """
        out: set[float] = set()
        for ld in self.loads:
            if ld.signal == "step":
                out.update((float(ld.t_on), float(ld.t_off)))
        return sorted(out)

    def sample_times(self, t_max: float) -> NDArray[np.float64]:
        """Times that should be nodes: the series' samples and the expressions' grid,
        within ``(0, t_max]``.

        Parameters
        ----------
        t_max : float
            Last measurement time.

        Returns
        -------
        ndarray
            Sorted times.
        """
        pts: list[NDArray[np.float64]] = [np.zeros(0)]
        for j, ld in enumerate(self.loads):
            if ld.signal == "series":
                pts.append(self._series[j][0])
            elif ld.signal == "expression" and ld.sample_step is not None:
                n = max(1, math.ceil(t_max / ld.sample_step - 1e-9))
                pts.append(np.arange(1, n + 1, dtype=float) * (t_max / n))
        t = np.unique(np.round(np.concatenate(pts), 12)).astype(float)
        return np.asarray(t[(t > 0) & (t <= t_max)], dtype=float)

    def values(self, t: ArrayLike, *, left: bool = False) -> NDArray[np.float64]:
        """Unit-shape signals ``s_j(t)`` (before the normalisation of :attr:`shapes`).

        Parameters
        ----------
        t : array_like
            Model times.
        left : bool
            Limit from the left (matters at a step's switch and a held sample).

        Returns
        -------
        ndarray, shape (len(t), nc)
            Signal values.
        """
        ta = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.zeros((ta.size, self.size))
        eps = 1e-12 if left else 0.0
        for j, ld in enumerate(self.loads):
            if ld.signal == "step":
                tt = ta - eps
                out[:, j] = ((tt >= ld.t_on) & (tt < ld.t_off)).astype(float)
            elif ld.signal == "series":
                ts, vs = self._series[j]
                out[:, j] = _interp(ta - eps, ts, vs, ld.interpolation == "zoh")
            else:
                out[:, j] = ld.evaluate(ta)
        return out

    def segments(self, nodes: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                             NDArray[np.float64]]:
        """Signals on the intervals of a node grid, normalised (see :attr:`shapes`).

        On ``[n_k, n_{k+1})`` component ``j`` is ``sigma[k, j] + rho[k, j] (t - n_k)``:
        a held value (steps, zero-order hold: the value at the interval's midpoint) or
        the line through the interpolant's values at the two nodes.  Also sets the
        normalisation of :attr:`shapes` from these values.

        Parameters
        ----------
        nodes : ndarray
            Sorted node times (from 0).

        Returns
        -------
        sigma, rho : ndarray, shape (len(nodes) - 1, nc)
            Start values and slopes (``rho`` is zero for held signals).
        """
        nodes = np.asarray(nodes, dtype=float)
        h = np.diff(nodes)
        mid = nodes[:-1] + 0.5 * h
        held = self.values(mid)
        at = self.values(nodes)
        sigma = held.copy()
        rho = np.zeros_like(held)
        for j, ld in enumerate(self.loads):
            if ld.signal == "expression" or (ld.signal == "series"
                                              and ld.interpolation == "linear"):
                sigma[:, j] = at[:-1, j]
                rho[:, j] = (at[1:, j] - at[:-1, j]) / h
        peak = np.maximum(np.abs(sigma).max(axis=0, initial=0.0),
                          np.abs(sigma + rho * h[:, None]).max(axis=0, initial=0.0))
        scale = np.where(peak > 0, peak, 1.0)
        self._scale = scale
        self.shapes = self._unit_shapes * scale[None, :]
        return sigma / scale, rho / scale

    def node_values(self, sigma: NDArray[np.float64], rho: NDArray[np.float64],
                    nodes: NDArray[np.float64], node_of: NDArray[np.int_],
                    offset: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                           NDArray[np.float64]]:
        """Augmented input at a node, continued towards a time ``node + offset``.

        A positive offset continues the interval that starts at the node, a negative
        one the interval that ends there (so the shift never crosses a node).

        Parameters
        ----------
        sigma, rho : ndarray
            From :meth:`segments`.
        nodes : ndarray
            The node times.
        node_of : ndarray of int
            Node of each time.
        offset : ndarray
            Offsets.

        Returns
        -------
        value, slope : ndarray, shape (len(node_of), nc)
            Signal and slope to start the shift from.
        """
        k = np.where(offset < 0, node_of - 1, node_of)
        k = np.clip(k, 0, sigma.shape[0] - 1)
        value = sigma[k] + rho[k] * (nodes[node_of] - nodes[k])[:, None]
        return value, rho[k]
