"""What :func:`mbopt.ocp.ipopt.run_nlpsol` watches during a solve (internal): Ctrl-C and
Ipopt's iterations.

Ctrl-C: CasADi checks for interrupts while Ipopt runs; the Python handler then raises
``KeyboardInterrupt`` inside CasADi, which ends the solve with the status
``User_Requested_Stop`` (or ``NonIpopt_Exception_Thrown``, or a ``RuntimeError`` naming
``KeyboardInterrupt``) and does not re-raise it. :func:`sigint_seen` records the signal
and :func:`raise_if_interrupted` turns such an ending back into ``KeyboardInterrupt``.

Iterations: every solver built by :func:`mbopt.ocp.ipopt.make_nlpsol` carries an
:class:`IterationTap` as its ``iteration_callback``; it does nothing unless a solve
runs with a progress hook (:func:`watching`), and then hands the hook an
:class:`Iteration` per Ipopt iteration.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from mbopt.errors import ConfigError

__all__ = ["Iteration", "IterationTap", "ambient_hook", "current_stage", "raise_if_interrupted",
           "reporting", "sigint_seen", "stage", "watching"]


@dataclass(frozen=True)
class Iteration:
    """One Ipopt iteration, as the progress hook of a solve sees it.

    Parameters
    ----------
    iteration : int
        Ipopt's iteration number (0: the initial point).
    objective : float
        The objective at the iterate (unscaled).
    violation : float
        The largest violation of the constraint bounds ``lbg <= g <= ubg`` at the
        iterate (0 without constraints).
    elapsed_s : float
        Wall time since the solve started.
    """

    iteration: int
    objective: float
    violation: float
    elapsed_s: float

    def __post_init__(self) -> None:
        if self.iteration < 0 or self.elapsed_s < 0:
            raise ConfigError(f"iteration and elapsed_s must be >= 0, got "
                             f"{self.iteration!r}, {self.elapsed_s!r}")


class _Ambient(threading.local):
    hook: Callable[[Iteration], None] | None = None
    stage = ""


_AMBIENT = _Ambient()


def ambient_hook() -> Callable[[Iteration], None] | None:
    """The progress hook of the solves in this thread that name none (or None).

    Returns
    -------
    callable or None
        Set by :func:`reporting`.
    """
    return _AMBIENT.hook


def current_stage() -> str:
    """The stage label set by :func:`stage` ("" outside one).

    Returns
    -------
    str
        What is being solved.
    """
    return _AMBIENT.stage


@contextlib.contextmanager
def reporting(hook: Callable[[Iteration], None] | None) -> Iterator[None]:
    """Send the iterations of every solve in this thread (that names no hook) to
    ``hook`` for the duration.

    Parameters
    ----------
    hook : callable or None
        Takes an :class:`Iteration`.

    Yields
    ------
    None
    """
    saved, _AMBIENT.hook = _AMBIENT.hook, hook
    try:
        yield
    finally:
        _AMBIENT.hook = saved


@contextlib.contextmanager
def stage(name: str) -> Iterator[None]:
    """Label the solves inside (for the progress display).

    Parameters
    ----------
    name : str
        What is solved, e.g. ``"model B co-design"``.

    Yields
    ------
    None
    """
    saved, _AMBIENT.stage = _AMBIENT.stage, name
    try:
        yield
    finally:
        _AMBIENT.stage = saved


class _Active(threading.local):
    hook: Callable[[Iteration], None] | None = None
    lbg: Any = None
    ubg: Any = None
    t0 = 0.0
    count = 0


_ACTIVE = _Active()


@contextlib.contextmanager
def watching(hook: Callable[[Iteration], None] | None, lbg: Any, ubg: Any
             ) -> Iterator[None]:
    """Send this thread's Ipopt iterations to ``hook`` for the duration.

    Parameters
    ----------
    hook : callable or None
        Takes an :class:`Iteration`; None: nothing is reported.
    lbg, ubg : array_like or None
        The constraint bounds of the solve (for the violation).

    Yields
    ------
    None
    """
    saved = (_ACTIVE.hook, _ACTIVE.lbg, _ACTIVE.ubg, _ACTIVE.t0, _ACTIVE.count)
    _ACTIVE.hook = hook
    _ACTIVE.lbg = None if lbg is None else np.asarray(lbg, dtype=float).ravel()
    _ACTIVE.ubg = None if ubg is None else np.asarray(ubg, dtype=float).ravel()
    _ACTIVE.t0, _ACTIVE.count = time.perf_counter(), 0
    try:
        yield
    finally:
        _ACTIVE.hook, _ACTIVE.lbg, _ACTIVE.ubg, _ACTIVE.t0, _ACTIVE.count = saved


class IterationTap(ca.Callback):  # type: ignore[misc]
    """The ``iteration_callback`` of an Ipopt solver: forwards to the active hook.

    Parameters
    ----------
    nx, ng, np_ : int
        Numbers of variables, constraints and parameters of the NLP.
    """

    def __init__(self, nx: int, ng: int, np_: int) -> None:
        ca.Callback.__init__(self)
        self._sizes = (nx, 1, ng, nx, ng, np_)
        self.construct("iteration_tap", {})

    def get_n_in(self) -> int:
        """Inputs: those of ``nlpsol``'s outputs."""
        return int(ca.nlpsol_n_out())

    def get_n_out(self) -> int:
        """One output (0: go on)."""
        return 1

    def get_name_in(self, i: int) -> str:
        """Input names: ``nlpsol``'s output names."""
        return str(ca.nlpsol_out(i))

    def get_name_out(self, i: int) -> str:
        """The output's name."""
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        """Dense columns of the NLP's sizes."""
        return ca.Sparsity.dense(self._sizes[i], 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        """A scalar."""
        return ca.Sparsity.dense(1, 1)

    def eval(self, arg: Sequence[ca.DM]) -> list[Any]:
        """Report one iteration to the active hook (if any); ask Ipopt to stop on Ctrl-C.

        A SIGINT that arrives while Ipopt runs is handled at the next Python code,
        which is usually this callback: its ``KeyboardInterrupt`` is caught here (had it
        escaped into CasADi, CasADi would print a traceback and a warning on stderr) and
        the callback returns 1, so Ipopt stops with ``User_Requested_Stop``, which
        :func:`raise_if_interrupted` turns back into ``KeyboardInterrupt``.
        """
        try:
            return self._report(arg)
        except KeyboardInterrupt:
            return [1]

    def _report(self, arg: Sequence[ca.DM]) -> list[Any]:
        hook = _ACTIVE.hook
        if hook is None:
            return [0]
        _ACTIVE.count += 1
        viol = 0.0
        if self._sizes[2]:
            g = np.asarray(arg[2]).ravel()
            lo = _ACTIVE.lbg if _ACTIVE.lbg is not None else 0.0
            hi = _ACTIVE.ubg if _ACTIVE.ubg is not None else 0.0
            viol = float(np.max(np.maximum(lo - g, g - hi), initial=0.0))
        hook(Iteration(iteration=_ACTIVE.count - 1, objective=float(arg[1]), violation=viol,
                       elapsed_s=time.perf_counter() - _ACTIVE.t0))
        return [0]


@contextlib.contextmanager
def sigint_seen() -> Iterator[list[int] | None]:
    """Record a Ctrl-C (SIGINT) that arrives during a solve.

    Wraps the installed SIGINT handler (normally Python's own, or the CLI contract's)
    so that the interrupt is also recorded. Signal handlers exist only in the main
    thread: elsewhere it yields ``None`` and the status alone tells.

    Yields
    ------
    list of int or None
        The signals seen (empty: none).
    """
    if threading.current_thread() is not threading.main_thread():
        yield None
        return
    seen: list[int] = []
    previous = signal.getsignal(signal.SIGINT)

    def handler(signum: int, frame: Any) -> None:
        seen.append(signum)
        if callable(previous):
            previous(signum, frame)
        elif previous != signal.SIG_IGN:
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)
    try:
        yield seen
    finally:
        signal.signal(signal.SIGINT, previous)


def raise_if_interrupted(status: str, seen: list[int] | None) -> None:
    """Raise ``KeyboardInterrupt`` if the solve ended because of a Ctrl-C.

    A recorded SIGINT always counts. ``User_Requested_Stop`` can only come from the
    interrupt check (the :class:`IterationTap` never asks to stop), so it counts too.
    ``NonIpopt_Exception_Thrown`` is also what an exception inside an evaluation
    gives; it counts only with a recorded SIGINT. Outside the main thread Python runs
    no signal handlers, so CasADi's interrupt check never fires there.

    Parameters
    ----------
    status : str
        Ipopt's return status.
    seen : list of int or None
        What :func:`sigint_seen` recorded.

    Raises
    ------
    KeyboardInterrupt
        If the solve was interrupted.
    """
    if seen or status == "User_Requested_Stop":
        raise KeyboardInterrupt(f"interrupted during an Ipopt solve (status {status})")
