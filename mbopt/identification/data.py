"""Sensor measurements: the ``t,x,w,psi`` CSV format, validation, synthetic data."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt.errors import ConfigError
from mbopt.identification.discretize import simulate_states
from mbopt.identification.experiment import Experiment
from mbopt.identification.grid import TimeGrid
from mbopt.models.sensing import SensingModel

__all__ = ["Measurements", "read_measurements", "simulate_measurements"]


#: Largest measurement time accepted (nondimensional; the thesis's runs end at 100).
MAX_TIME = 1e6
#: Largest |w| or |psi| accepted (the beam's deflection is nondimensional).
MAX_VALUE = 1e6


@dataclass(frozen=True)
class Measurements:
    """Samples of deflection ``w`` (and optionally rotation ``psi``) at sensors.

    Parameters
    ----------
    t : ndarray
        Sample times (>= 0).
    x : ndarray
        Sensor positions in ``[0, 1]``.
    w : ndarray
        Measured deflections.
    psi : ndarray or None
        Measured rotations (``None`` when not measured).
    w_mask, psi_mask : ndarray of bool or None
        Which rows measure ``w`` (``psi``); ``None``: every row.  Values of rows not
        measured are ignored (stored as 0).  Wide files where a sensor measures only
        one quantity, or skips samples, give masks.
    series : dict
        Load series read with the data (``column -> (t, values)``, model time).

    Raises
    ------
    ConfigError
        For NaN or inf, times not strictly increasing per sensor, duplicate
        ``(t, x)`` rows, sensors outside ``[0, 1]`` or negative times.
    """

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    w: NDArray[np.float64]
    psi: NDArray[np.float64] | None = None
    w_mask: NDArray[np.bool_] | None = None
    psi_mask: NDArray[np.bool_] | None = None
    series: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]] = field(
        default_factory=dict)

    def __post_init__(self) -> None:
        arrs = {"t": self.t, "x": self.x, "w": self.w}
        if self.psi is not None:
            arrs["psi"] = self.psi
        masks = {"w": self.w_mask, "psi": self.psi_mask if self.psi is not None else None}
        n = None
        for name, a in arrs.items():
            arr = np.array(a, dtype=float).ravel()
            if n is None:
                n = arr.size
            if arr.size != n:
                raise ConfigError(f"column {name} has {arr.size} values, expected {n}")
            mk = masks.get(name)
            if mk is not None:
                mask = np.array(mk, dtype=bool).ravel()
                if mask.size != n:
                    raise ConfigError(f"{name}_mask has {mask.size} values, expected {n}")
                arr = np.where(mask, arr, 0.0)
                mask.setflags(write=False)
                object.__setattr__(self, f"{name}_mask", mask)
            bad = ~np.isfinite(arr)
            if bad.any():
                raise ConfigError(f"column {name} has a non-finite value (NaN or inf) in data "
                                  f"row {int(np.argmax(bad)) + 1}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if self.psi is None:
            object.__setattr__(self, "psi_mask", None)
        if n == 0:
            raise ConfigError("no measurements")
        none = ~self.w_measured & (~self.psi_measured if self.psi is not None else True)
        if np.any(none):
            raise ConfigError(f"data row {int(np.argmax(none)) + 1} measures neither w nor "
                              "psi")
        if np.any(self.t < 0):
            raise ConfigError(f"times must be >= 0, got {self.t.min():g}")
        if np.any(self.t > MAX_TIME):
            i = int(np.argmax(self.t > MAX_TIME))
            raise ConfigError(f"times must be <= {MAX_TIME:g} (nondimensional), got t = "
                              f"{self.t[i]:g} in data row {i + 1}")
        big = {k: float(np.abs(getattr(self, k)).max()) for k in arrs if k in ("w", "psi")}
        for k, m in big.items():
            if m > MAX_VALUE:
                raise ConfigError(f"column {k} must stay within +-{MAX_VALUE:g}, got {m:g}")
        if np.any((self.x < 0) | (self.x > 1)):
            i = int(np.argmax((self.x < 0) | (self.x > 1)))
            raise ConfigError(f"sensor position must be in [0, 1], got x = {self.x[i]:g} in "
                              f"data row {i + 1}")
        seen: dict[tuple[float, float], int] = {}
        for i, key in enumerate(zip(self.t.tolist(), self.x.tolist(), strict=True)):
            if key in seen:
                raise ConfigError(f"duplicate row for t = {key[0]:g}, x = {key[1]:g} (data rows "
                                  f"{seen[key] + 1} and {i + 1})")
            seen[key] = i
        for xs in np.unique(self.x):
            ts = self.t[self.x == xs]
            if np.any(np.diff(ts) <= 0):
                raise ConfigError(f"times are not increasing for the sensor at x = {xs:g}")

    @property
    def w_measured(self) -> NDArray[np.bool_]:
        """Rows that measure ``w``."""
        return np.ones(self.w.size, dtype=bool) if self.w_mask is None else self.w_mask

    @property
    def psi_measured(self) -> NDArray[np.bool_]:
        """Rows that measure ``psi`` (none if ``psi`` is ``None``)."""
        if self.psi is None:
            return np.zeros(self.w.size, dtype=bool)
        return np.ones(self.w.size, dtype=bool) if self.psi_mask is None else self.psi_mask

    @property
    def size(self) -> int:
        """Number of scalar measurements (``w`` and ``psi`` counted separately)."""
        return int(self.w_measured.sum() + self.psi_measured.sum())

    @property
    def sensors(self) -> NDArray[np.float64]:
        """Distinct sensor positions."""
        return np.unique(self.x)

    def write_csv(self, path: str | Path) -> Path:
        """Write the ``t,x,w,psi`` CSV file.

        Parameters
        ----------
        path : str or Path
            Destination.

        Returns
        -------
        Path
            The file written.
        """
        from mbopt.io.atomic import atomic_open

        out = Path(path)
        with atomic_open(out, "w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(["t", "x", "w"] + ([] if self.psi is None else ["psi"]))
            wm, pm = self.w_measured, self.psi_measured
            for i in range(self.t.size):
                row = [repr(float(self.t[i])), repr(float(self.x[i])),
                       repr(float(self.w[i])) if wm[i] else ""]
                if self.psi is not None:
                    row.append(repr(float(self.psi[i])) if pm[i] else "")
                wr.writerow(row)
        return out


def read_measurements(path: str | Path, *, experiment: Experiment | None = None
                      ) -> Measurements:
    """Read and validate a data file: long (``t,x,w[,psi]``) or wide layout.

    The formats are those of :mod:`mbopt.identification.csv_layouts` (comments,
    ``,``/``;``/tab separators, long or wide layout).  With an ``experiment``, its
    ``[data]`` settings (column names, layout, units, time origin) apply, its load
    columns are read as series (:attr:`Measurements.series`), and data in SI units
    are converted to the model's (:class:`~mbopt.identification.units.PhysicalProperties`).

    Parameters
    ----------
    path : str or Path
        The file.
    experiment : Experiment, optional
        Supplies the ``[data]`` settings, load columns and physical properties.

    Returns
    -------
    Measurements
        The validated data, nondimensional.

    Raises
    ------
    ConfigError
        For a missing or unknown column, a value that is not a number, or any
        check of :class:`Measurements`.
    """
    from mbopt.identification.csv_layouts import (
        DataLayout,
        load_series,
        long_rows,
        parse_table,
        split_layout,
    )
    from mbopt.io.text import read_text

    p = Path(path)
    text = read_text(p, "data")  # UTF-8; a spreadsheet's byte-order mark is dropped
    layout = experiment.data_layout if experiment is not None else DataLayout()
    loads = experiment.load_specs() if experiment is not None else ()
    load_cols = [ld.column for ld in loads if ld.signal == "series" and not ld.series_t
                 and ld.column is not None]
    found: dict[str, Any] = {}

    def check(header: list[str], line: int) -> None:
        found["layout"] = split_layout(header, layout, load_columns=load_cols, name=str(p),
                                       header_line=line)

    table = parse_table(text, p.name, empty_ok=["*"], check_header=check)
    kind, sensors = found["layout"]
    if table.lines.size == 0:
        raise ConfigError("no measurements")
    if kind == "long":
        for col in ("t", "x"):
            bad = np.isnan(table.columns[col])
            if bad.any():
                raise ConfigError(f"{p.name} line {int(table.lines[np.argmax(bad)])}: {col} "
                                  "= '' is not a number")
    tcol = "t" if kind == "long" else layout.time
    rows = long_rows(table, kind, sensors, tcol)
    t = rows["t"] - layout.time_origin
    x, w, psi = rows["x"], rows["w"], rows.get("psi")
    physical = experiment.physical if experiment is not None else None
    if layout.units == "SI":
        if physical is None:
            raise ConfigError("[data] units = 'SI' needs the beam's [physical] properties")
        t, x, w, psi = physical.to_model(t=t, x=x, w=w, psi=psi)
    series = {}
    for col in load_cols:
        tl = table.columns[tcol] - layout.time_origin
        if layout.units == "SI" and physical is not None:
            tl = tl / physical.tau
        series[col] = load_series(table, col, tl, kind)
    w_mask = np.logical_not(np.asarray(rows["w_empty"], dtype=bool))
    psi_mask = None if psi is None else np.logical_not(np.asarray(rows["psi_empty"],
                                                                  dtype=bool))
    psi_v = None if psi is None or psi_mask is None else np.where(psi_mask, psi, 0.0)
    return Measurements(t=t, x=x, w=np.where(w_mask, w, 0.0),
                        w_mask=None if w_mask.all() else w_mask, psi=psi_v,
                        psi_mask=None if psi_mask is None or psi_mask.all() else psi_mask,
                        series=series)


def simulate_measurements(experiment: Experiment, *, beta1: float, beta2: float,
                          beta_mu: float, t_end: float = 100.0, rate: float = 1.0,
                          sensors: ArrayLike = (0.5, 0.75), noise: float = 0.04,
                          seed: int | None = 1, with_psi: bool = True,
                          model: SensingModel | None = None, x0: ArrayLike | None = None,
                          times: ArrayLike | None = None,
                          series: dict[str, tuple[ArrayLike, ArrayLike]] | None = None,
                          **others: float) -> Measurements:
    """Synthetic measurements of an experiment, with the thesis's noise model.

    The noise on each measured quantity (``w`` or ``psi``) is Gaussian with
    standard deviation ``noise`` times that quantity's largest ``|signal|`` over
    all sensors and times, so a sensor that reads zero still reads noise.

    Parameters
    ----------
    experiment : Experiment
        The experiment (beam, legs, load).
    beta1, beta2, beta_mu : float
        True substrate parameters.
    t_end : float
        Last sample time.
    rate : float
        Samples per unit time (the thesis: 1 Hz), first sample at ``1/rate``.
    sensors : array_like
        Sensor positions (the thesis: 0.5 and 0.75).
    noise : float
        Relative noise level (0.04 = 4 %).
    seed : int or None
        Random seed.
    with_psi : bool
        Whether ``psi`` is measured too.
    model : SensingModel, optional
        The experiment's model, if already built (replicate studies pass it so that
        the modes and the CasADi model are not rebuilt for every realisation).
    x0 : array_like, optional
        Initial state (default: at rest).
    times : array_like, optional
        Sample times (any increasing times, e.g. with jitter), instead of
        ``rate`` and ``t_end``.
    series : dict, optional
        Load series for loads read from a data column (``column -> (t, values)``);
        they are kept in the result's :attr:`Measurements.series`.
    **others : float
        Values of other model parameters (``alpha3``, ``alpha4``) to simulate with.

    Returns
    -------
    Measurements
        Rows ordered by time, then sensor.
    """
    if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
        raise ConfigError(f"rate must be > 0, got {rate!r}")
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and t_end >= 1 / rate):
        raise ConfigError(f"t_end must be >= 1/rate = {1 / rate:g}, got {t_end!r}")
    if not (isinstance(noise, (int, float)) and math.isfinite(noise) and noise >= 0):
        raise ConfigError(f"noise must be >= 0, got {noise!r}")
    xs = np.atleast_1d(np.asarray(sensors, dtype=float))
    if xs.size == 0 or np.any((xs < 0) | (xs > 1)) or len(np.unique(xs)) != xs.size:
        raise ConfigError(f"sensors must be distinct positions in [0, 1], got {xs.tolist()}")
    if model is None:
        model = experiment.model()
    p = model.parameters(**experiment.parameter_dict(beta1=beta1, beta2=beta2,
                                                     beta_mu=beta_mu, **others))
    A, B = model.state_space(p)
    if times is None:
        tt_ = np.arange(1, round(t_end * rate) + 1) / rate
    else:
        tt_ = np.asarray(times, dtype=float).ravel()
        if tt_.size == 0 or np.any(np.diff(tt_) <= 0) or np.any(tt_ < 0):
            raise ConfigError("times must be increasing and >= 0")
    sers = {k: (np.asarray(a, dtype=float), np.asarray(b, dtype=float))
            for k, (a, b) in (series or {}).items()}
    if not experiment.loads and x0 is None:  # the thesis's step (bitwise as before)
        grid = TimeGrid(tt_, experiment.t_on, experiment.t_off)
        X = simulate_states(A, B, experiment.load_vector(model), grid)[grid.index_of(tt_)]
    else:
        from mbopt.identification.discretize import simulate_loaded
        from mbopt.identification.inputs import Loading

        loading = Loading(experiment.load_specs(), model, sers)
        grid = TimeGrid(np.union1d(tt_, loading.sample_times(float(tt_.max()))),
                        experiment.t_on, experiment.t_off, switches=loading.switches())
        sigma, rho = loading.segments(grid.nodes)
        X = simulate_loaded(A, B, loading.shapes, sigma, rho if loading.linear else None,
                            grid.nodes, x0)[grid.index_of(tt_)]
    Cw, Cp, _ = model.output_matrices(xs)
    W = X @ Cw.T  # (times, sensors)
    P = X @ Cp.T
    rng = np.random.default_rng(seed)
    W = W + noise * np.abs(W).max() * rng.standard_normal(W.shape)
    P = P + noise * np.abs(P).max() * rng.standard_normal(P.shape)
    tt = np.repeat(tt_, xs.size)
    xx = np.tile(xs, tt_.size)
    return Measurements(t=tt, x=xx, w=W.ravel(), psi=P.ravel() if with_psi else None,
                        series=sers)
