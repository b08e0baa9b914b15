"""The exit-code contract of the command line and the study scripts (internal).

Exit 0 on success; 2 for bad input (one line on stderr, no traceback); 3 when a
solver fails (its status in the line); 130 on Ctrl-C; 1 for an internal error (a bug:
one line, the traceback at ``-vv``). Ctrl-C inside Ipopt reaches
Python as a solver status (``NonIpopt_Exception_Thrown``, ``User_Requested_Stop``)
rather than as :class:`KeyboardInterrupt`; the SIGINT handler installed here records
the interrupt, so such a failure is reported as the interrupt it is.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import signal
import sys
import tempfile
import threading
import warnings
from collections.abc import Callable, Iterator, Sequence
from types import FrameType, TracebackType
from typing import Any

import click

from mbopt._interrupts import Interrupts, is_interrupt
from mbopt.errors import ConfigError, SolverError

__all__ = ["JobContext", "is_interrupt", "run_cli", "run_main"]

log = logging.getLogger(__name__)

#: Seconds a run may take to unwind after Ctrl-C before the process is ended with 130
#: (compiled code can swallow the KeyboardInterrupt; files are written atomically and
#: the result logs survive a torn line, so ending the process loses nothing written).
INTERRUPT_GRACE_S = 10.0


def _force_exit() -> None:  # pragma: no cover - runs only when an interrupt was swallowed
    with contextlib.suppress(Exception):  # sys.stderr: fd 2 may be the native-warning sink
        sys.stderr.write("mbopt: error: interrupted\n")
        sys.stderr.flush()
    os._exit(130)


def _on_sigint(signum: int, frame: FrameType | None) -> None:
    if not Interrupts.seen:
        timer = threading.Timer(INTERRUPT_GRACE_S, _force_exit)
        timer.daemon = True
        timer.start()
    Interrupts.seen = True
    raise KeyboardInterrupt


def _fail(code: int, message: str) -> None:
    click.echo(f"mbopt: error: {message}", err=True)
    if code == 130 and Interrupts.seen:
        # A real Ctrl-C: end here. Unwinding through the interpreter's shutdown
        # sometimes ended the process by the signal instead (exit -2 in about one run of
        # four of tests/test_contract.py's study-script test; the cause inside the
        # compiled solvers was not pinned down). Everything is already written: files
        # atomically, result logs row by row.
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
        _flush_c_stdio()
        os._exit(130)
    sys.exit(code)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text[:500] + (" ..." if len(text) > 500 else "")


class JobContext:
    """Print the job's JSON, including on failure or interrupt, for ``--json`` runs.

    Parameters
    ----------
    command : str
        The CLI command.
    as_json : bool
        Whether stdout takes JSON.
    """

    def __init__(self, command: str, *, as_json: bool) -> None:
        self.command = command
        self.as_json = as_json
        self._accepted = False

    def __enter__(self) -> JobContext:
        return self

    def accepted(self) -> None:
        """Mark the input as valid: from here a failure still prints a JSON object."""
        self._accepted = True

    def emit(self, payload: dict[str, Any], *, solver_status: str | None = None) -> bool:
        """Print the result as JSON if asked.

        Parameters
        ----------
        payload : dict
            The result's fields.
        solver_status : str, optional
            The solver's own status (else ``payload["solver_status"]``).

        Returns
        -------
        bool
            Whether JSON was printed (the caller then prints nothing else).
        """
        if not self.as_json:
            return False
        from mbopt.jobs.report import envelope, to_json

        payload = dict(payload)
        status = payload.pop("solver_status", None) if solver_status is None else \
            solver_status
        payload.pop("solver_status", None)
        click.echo(to_json(envelope(self.command, payload, solver_status=status)))
        return True

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc is None or not (self.as_json and self._accepted):
            return
        from mbopt.jobs.report import failure, to_json

        if isinstance(exc, KeyboardInterrupt) or (
                isinstance(exc, SolverError) and is_interrupt(exc)):
            click.echo(to_json(failure(self.command, "interrupted", status="interrupted")))
        elif isinstance(exc, SolverError):
            click.echo(to_json(failure(self.command, _one_line(exc),
                                       solver_status=exc.status)))


def _contract(fn: Callable[[], Any]) -> Any:
    previous = signal.getsignal(signal.SIGINT)
    try:
        signal.signal(signal.SIGINT, _on_sigint)
    except ValueError:  # pragma: no cover - not the main thread
        previous = None
    Interrupts.seen = False
    logging.captureWarnings(True)  # numerical warnings go to the log (-v), not stderr
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            return fn()
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except click.exceptions.Abort:
        _fail(130, "interrupted")
    except click.ClickException as exc:
        _fail(2, " ".join(exc.format_message().split()))
    except KeyboardInterrupt:
        _fail(130, "interrupted")
    except ConfigError as exc:
        _fail(2, _one_line(exc))
    except SolverError as exc:
        if is_interrupt(exc):
            _fail(130, "interrupted")
        _fail(3, f"solver failed (status {exc.status}): {_one_line(exc)}")
    except RecursionError:
        _fail(2, "input nested too deeply")
    except MemoryError:
        _fail(2, "input too large: out of memory")
    except OSError as exc:
        where = getattr(exc, "filename", None)
        _fail(2, f"{exc.strerror or exc}" + (f": {where}" if where else ""))
    except RuntimeError as exc:  # CasADi may hand a Ctrl-C back as a RuntimeError
        if Interrupts.seen and "KeyboardInterrupt" in str(exc):
            _fail(130, "interrupted")
        log.debug("internal error", exc_info=True)
        _fail(1, f"internal error {type(exc).__name__}: {_one_line(exc)} (please report it; "
                 "-vv shows the traceback)")
    except Exception as exc:  # a bug in mbopt: one line, the traceback in the log
        log.debug("internal error", exc_info=True)
        _fail(1, f"internal error {type(exc).__name__}: {_one_line(exc)} (please report it; "
                 "-vv shows the traceback)")
    finally:
        logging.captureWarnings(False)
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _flush_c_stdio() -> None:
    """``fflush(NULL)``: write out what compiled code left in C's stdio buffers."""
    with contextlib.suppress(OSError, AttributeError, TypeError):
        ctypes.CDLL(None).fflush(None)


@contextlib.contextmanager
def _native_to_log(fd_expected: int, name: str) -> Iterator[None]:
    """Send what compiled code writes on file descriptor 1 or 2 to the log.

    Python's ``sys.stdout`` / ``sys.stderr`` keep the terminal (JSON, one-line errors,
    progress bars); what CasADi, Ipopt or qpOASES print from C (warnings, qpOASES's
    licence banner, which would break ``--json``) is logged at debug level (``-vv``) at
    the end.
    """
    stream = getattr(sys, name)
    try:
        fd = stream.fileno()
        stream.flush()
    except (AttributeError, OSError, ValueError):  # not a real file: leave it alone
        yield
        return
    if fd != fd_expected:
        yield
        return
    saved = os.dup(fd)
    sink = tempfile.TemporaryFile()  # noqa: SIM115 - closed in the finally below
    try:
        setattr(sys, name, os.fdopen(os.dup(saved), "w", buffering=1, encoding="utf-8",
                                     errors="replace"))
        os.dup2(sink.fileno(), fd)
        yield
    finally:
        replaced = getattr(sys, name)
        with contextlib.suppress(OSError, ValueError):
            replaced.flush()
        _flush_c_stdio()  # C's stdout is block-buffered on a pipe: empty it into the sink
        os.dup2(saved, fd)
        os.close(saved)
        with contextlib.suppress(OSError, ValueError):
            replaced.close()
        setattr(sys, name, stream)
        sink.seek(0)
        for line in sink.read().decode("utf-8", "replace").splitlines():
            log.debug("native %s: %s", name, line)
        sink.close()


class _CasadiToLog:
    """``sys.stderr`` with CasADi's report of a caught Ctrl-C taken out (to the log).

    CasADi writes its warnings through Python's ``sys.stderr``; on Ctrl-C inside
    Ipopt it warns ``KeyboardInterruptException`` before the solve returns, and the
    interrupt is then reported once by the contract. A line that starts like a CasADi
    message is held until it is complete; the interrupt warning goes to the log at
    debug level (``-vv``), everything else passes through unchanged.
    """

    PREFIX = "CasADi - "

    def __init__(self, stream: Any) -> None:
        self._stream = stream
        self._pending = ""

    def write(self, text: str) -> int:
        """Write, holding a possible CasADi line until its end.

        The state is updated before anything is written, so that a Ctrl-C inside the
        write cannot make a later flush write text twice.
        """
        data, self._pending = self._pending + text, ""
        out: list[str] = []
        while data:
            end = data.find("\n")
            if data.startswith(self.PREFIX) or self.PREFIX.startswith(data[:len(self.PREFIX)]):
                if end < 0:
                    self._pending = data  # an incomplete line that may be CasADi's
                    break
                line, data = data[:end], data[end + 1:]
                if line.startswith(self.PREFIX) and "KeyboardInterrupt" in line:
                    log.debug("casadi: %s", line)
                else:
                    out.append(line + "\n")
            else:  # not CasADi's: pass it on up to its end (the next line may be)
                cut = len(data) if end < 0 else end + 1
                out.append(data[:cut])
                data = data[cut:]
        if out:
            self._stream.write("".join(out))
        return len(text)

    def flush(self) -> None:
        """Write out what is held, and flush."""
        held, self._pending = self._pending, ""
        if held:
            self._stream.write(held)
        self._stream.flush()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


@contextlib.contextmanager
def _casadi_interrupt_to_log() -> Iterator[None]:
    stream = sys.stderr
    sys.stderr = _CasadiToLog(stream)  # type: ignore[assignment]
    try:
        yield
    finally:
        with contextlib.suppress(OSError, ValueError):
            sys.stderr.flush()
        sys.stderr = stream


def run_cli(group: click.Group, argv: Sequence[str] | None) -> None:
    """Run a click group under the exit-code contract.

    Parameters
    ----------
    group : click.Group
        The CLI.
    argv : sequence of str, optional
        Arguments (default ``sys.argv[1:]``).
    """
    def go() -> Any:
        args = list(sys.argv[1:] if argv is None else argv)
        # not group.main: on Ctrl-C it prints a blank line before re-raising
        with _native_to_log(2, "stderr"), _native_to_log(1, "stdout"), \
                _casadi_interrupt_to_log(), group.make_context("mbopt", args) as ctx:
            return group.invoke(ctx)

    _contract(go)


def run_main(main: Callable[..., Any], argv: Sequence[str] | None = None) -> None:
    """Run a study script's ``main`` under the exit-code contract.

    Parameters
    ----------
    main : callable
        ``main(argv)`` of a script in ``studies/``.
    argv : sequence of str, optional
        Arguments (default ``sys.argv[1:]``).
    """
    args = list(sys.argv[1:] if argv is None else argv)
    def go() -> Any:
        with _casadi_interrupt_to_log():
            return main(args)

    _contract(go)
