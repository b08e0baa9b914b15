"""The trajectory tables of an MPC run (``mbopt mpc --out``): the per-step records, the
inputs, the states (and outputs or estimates) over time, in long layout.

Used by :meth:`MpcResult.tables` and :meth:`NonlinearMpcResult.tables`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["linear_tables", "long_table", "nonlinear_tables"]

Tables = dict[str, dict[str, NDArray[Any]]]


def long_table(t: NDArray[np.float64], values: NDArray[Any], *, key: str,
               labels: Sequence[str] | None = None) -> dict[str, NDArray[Any]]:
    """A ``(len(t), n)`` array as a long table: one row per time and column.

    Parameters
    ----------
    t : ndarray, shape (K,)
        Times of the rows.
    values : ndarray, shape (K, n)
        The values.
    key : str
        Name of the column that names the entry (``"input"``, ``"state"``).
    labels : sequence of str, optional
        Names of the ``n`` entries (default: their indices from 0).

    Returns
    -------
    dict
        ``t, <key>, value``.
    """
    v = np.asarray(values)
    v = v[:, None] if v.ndim == 1 else v
    tt = np.asarray(t, dtype=float)[: v.shape[0]]
    n = v.shape[1]
    lab = np.arange(n) if labels is None else np.asarray(list(labels), dtype=str)
    return {"t": np.repeat(tt, n), key: np.tile(lab, tt.shape[0]), "value": v.ravel()}


def _per_step(values: NDArray[Any], k: int) -> NDArray[Any] | None:
    a = np.asarray(values)
    return a if a.shape[:1] == (k,) and a.ndim == 1 else None


def linear_tables(result: Any) -> Tables:
    """The tables of a linear MPC run.

    Parameters
    ----------
    result : MpcResult
        The run.

    Returns
    -------
    dict
        ``steps`` (one row per step: ``t, stage_cost, solve_time, iterations, ok,
        violation, status`` and ``estimator_time`` with an estimator), ``inputs``
        (``t, input, value``, by the actuators' labels), ``states`` (``t, state,
        value``, the plant's state) and ``outputs`` (``t, output, value``).
    """
    lp = result.loop
    k = int(lp.u.shape[0])
    steps: dict[str, NDArray[Any]] = {
        "t": np.asarray(lp.t, dtype=float)[:k], "stage_cost": lp.stage_cost,
        "solve_time": lp.solve_time, "iterations": np.asarray(lp.iterations, dtype=int),
        "ok": np.asarray(lp.ok, dtype=bool), "violation": lp.violation,
        "status": np.asarray(lp.status, dtype=str)}
    et = _per_step(lp.estimator_time, k)
    if et is not None:
        steps["estimator_time"] = et
    labels = [a.label for a in result.build.model.actuators]
    return {"steps": steps,
            "inputs": long_table(lp.t, lp.u, key="input", labels=labels),
            "states": long_table(lp.t, lp.z, key="state"),
            "outputs": long_table(lp.t, lp.outputs, key="output")}


def nonlinear_tables(result: Any) -> Tables:
    """The tables of an NMPC or RTI run.

    Parameters
    ----------
    result : NonlinearMpcResult
        The run.

    Returns
    -------
    dict
        ``steps`` (``t, stage_cost, solve_s, iterations, status, solver_status`` and
        ``estimator_s`` with an estimator), ``inputs`` (``t, input, value`` for
        ``alpha3, alpha4``), ``states`` (the plant's, ``t, state, value``) and
        ``estimates`` (the controller's, the same columns).
    """
    lp = result.loop
    k = len(lp.statuses)
    steps: dict[str, NDArray[Any]] = {
        "t": np.asarray(lp.t, dtype=float)[:k], "stage_cost": lp.stage_cost,
        "solve_s": lp.solve_s, "iterations": np.asarray(lp.iterations, dtype=int),
        "status": np.asarray(lp.statuses, dtype=str),
        "solver_status": np.asarray(lp.solver_statuses, dtype=str)}
    es = _per_step(lp.estimator_s, k)
    if es is not None:
        steps["estimator_s"] = es
    return {"steps": steps,
            "inputs": long_table(lp.t, lp.controls, key="input",
                                 labels=("alpha3", "alpha4")),
            "states": long_table(lp.t, lp.states, key="state"),
            "estimates": long_table(lp.t, lp.estimates, key="state")}
