"""Run a study (the ``mbopt study run`` job): every point not yet in the table, in-process,
on a local process pool or on a Dask cluster, each row appended as its point finishes.

A point's work is :func:`run_point`, a plain function of picklable arguments (the
resolved problem document, not a path), so the same function runs in this process,
in a :class:`concurrent.futures.ProcessPoolExecutor` or on ``dask.distributed``
workers. A point that fails (a solver error, a bad value found by the loader, any
exception of the job) becomes a row with ``status = "failed"`` and its message; it
does not stop the study. Ctrl-C stops it with the rows written so far kept.

On a Dask cluster a point can also fail without an answer: its worker died (Dask
reruns the lost worker's tasks elsewhere, and gives up on a task with
``KilledWorker`` when the workers running it died too often), or the scheduler
cancelled it. Such a point is submitted again, up to ``retries`` times; one that
still has no row is left out of the table (and counted as ``lost``) so that the
next run computes it, never written as a made-up row. A row is appended once per
point: a second row for a point already in the table is dropped.

CasADi is not safe to call from several threads of one process. :func:`run_point`
holds a process-wide lock while a point runs, so a worker process with several
threads runs its points one at a time; a Dask worker with ``nthreads > 1`` is
reported with a warning (start workers with ``--nthreads 1 --nworkers N``).
"""

from __future__ import annotations

import contextlib
import inspect
import logging
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mbopt.errors import ConfigError, SolverError
from mbopt.jobs.report import ShortRepr
from mbopt.jobs.study._pool import local_pool
from mbopt.jobs.study._toml import to_toml
from mbopt.jobs.study.scenario import Point, Study, digest
from mbopt.jobs.study.table import META_COLUMNS, ResultsTable

__all__ = ["DASK_RETRIES", "StudyOutcome", "columns", "run_point", "run_study", "to_toml"]

log = logging.getLogger(__name__)

#: Times a point whose Dask task failed without an answer (a lost worker,
#: ``KilledWorker``, a cancellation) is submitted again before it is left for the next run.
DASK_RETRIES = 2

# One point at a time per process: CasADi is not thread-safe.
_POINT_LOCK = threading.Lock()


def columns(study: Study) -> tuple[str, ...]:
    """The results table's columns.

    Parameters
    ----------
    study : Study
        The study.

    Returns
    -------
    tuple of str
        ``point``, the varied parameters, the recorded fields, :data:`META_COLUMNS`.
    """
    return ("point", *study.parameters, *study.record, *META_COLUMNS)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text[:500] + (" ..." if len(text) > 500 else "")


def _field(d: dict[str, Any], name: str) -> Any:
    cur: Any = d
    for part in name.split("."):
        if not isinstance(cur, dict) or part not in cur:
            raise ConfigError(f"study.record: the {name!r} field is not in the job's result; "
                              f"it has {sorted(d)}")
        cur = cur[part]
    return cur


def _run_job(job: str, problem: dict[str, Any], options: dict[str, Any],
             data: Any, simulate: dict[str, Any] | None, seed: int | None,
             name: str, base: str | Path = ".") -> dict[str, Any]:
    """The job's constructor and runner (:mod:`mbopt.jobs.registry`) on one resolved
    problem; its ``to_dict()``."""
    from mbopt.jobs.registry import job as registry_job

    spec = registry_job(job)
    scenario = spec.from_dict(problem, name=name, base=base)
    extra: dict[str, Any] = {}
    if spec.replicates and simulate is not None:  # simulated data
        from mbopt.identification.data import simulate_measurements
        from mbopt.jobs.simulate_sensor.scenario import SensorSimulation

        sim = SensorSimulation(**simulate, seed=0 if seed is None else seed)
        data = simulate_measurements(scenario, beta1=sim.beta1, beta2=sim.beta2,
                                     beta_mu=sim.beta_mu, t_end=sim.t_end, rate=sim.rate,
                                     sensors=sim.sensors, noise=sim.noise, seed=sim.seed,
                                     with_psi=sim.with_psi)
    if data is not None:
        extra["data"] = data
    result: dict[str, Any] = spec.run(scenario, **options, **extra).to_dict()
    return result


def run_point(task: dict[str, Any]) -> dict[str, Any]:
    """Run one point and return its row (never raises for the job's own failures).

    Parameters
    ----------
    task : dict
        ``job``, ``problem`` (the resolved document), ``options``, ``data``,
        ``simulate``, ``seed``, ``replicate``, ``record``, ``row`` (the point's key and
        varied values) and ``name``.

    Returns
    -------
    dict
        The row: the varied values, the recorded fields, ``status`` (``ok`` or
        ``failed``), ``error``, ``wall_s``, ``seed``, versions and ``problem_hash``.
    """
    import casadi

    from mbopt import __version__

    row = dict(task["row"])
    row.update(seed=task["seed"], replicate=task["replicate"], mbopt_version=__version__,
               casadi_version=getattr(casadi, "__version__", None),
               problem_hash=digest(task["problem"]))
    t0 = time.perf_counter()
    try:
        with _POINT_LOCK:
            t0 = time.perf_counter()  # the point's own time, not the wait for the lock
            d = _run_job(task["job"], task["problem"], task["options"], task["data"],
                         task["simulate"], task["seed"], task["name"],
                         task.get("base", "."))
        for name in task["record"]:
            row[name] = _field(d, name)
        row.update(status="ok", error=None)
    except (KeyboardInterrupt, SystemExit):
        raise
    except SolverError as exc:
        from mbopt._interrupts import is_interrupt

        if is_interrupt(exc):  # Ctrl-C swallowed by the solver: not the point's answer
            raise KeyboardInterrupt from None
        row.update(status="failed", error=f"solver failed (status {exc.status}): "
                                          f"{_one_line(exc)}")
    except ConfigError as exc:
        row.update(status="failed", error=_one_line(exc))
    except Exception as exc:
        row.update(status="failed", error=f"{type(exc).__name__}: {_one_line(exc)}")
    row["wall_s"] = time.perf_counter() - t0
    return row


@dataclass(frozen=True, repr=False)
class StudyOutcome(ShortRepr):
    """Outcome of :func:`run_study`.

    Parameters
    ----------
    study : Study
        What was run.
    folder : Path
        The output folder.
    points : int
        Points in the study.
    skipped : int
        Points already in the table when the run started.
    ran : int
        Points run now.
    counts : dict
        Rows per status, over the whole table.
    recovered : int
        Unreadable or torn lines dropped from the table when it was opened.
    wall_s : float
        Wall time of this run.
    executor : str
        ``"in-process"``, ``"pool"`` or ``"dask"``.
    workers : int
        Workers used.
    rows : list of dict
        The whole table, in the study's point order.
    retried : int
        Dask tasks submitted again after failing without an answer (a lost worker).
    lost : int
        Points left without a row after :data:`DASK_RETRIES` retries: the next run
        computes them.
    """

    study: Study
    folder: Path
    points: int
    skipped: int
    ran: int
    counts: dict[str, int]
    recovered: int
    wall_s: float
    executor: str
    workers: int
    rows: list[dict[str, Any]] = field(default_factory=list)
    retried: int = 0
    lost: int = 0

    def to_dict(self) -> dict[str, Any]:
        """The ``mbopt study run --json`` fields.

        Returns
        -------
        dict
            ``study``, ``job``, ``out``, ``results``, ``points``, ``skipped``, ``ran``,
            ``ok``, ``failed``, ``recovered``, ``wall_s``, ``points_per_s``,
            ``executor``, ``workers``, ``definition_hash``, ``retried``, ``lost``.
        """
        return {"study": self.study.name, "job": self.study.job, "out": str(self.folder),
                "results": str(self.folder / "results.csv"), "points": self.points,
                "skipped": self.skipped, "ran": self.ran,
                "ok": self.counts.get("ok", 0), "failed": self.counts.get("failed", 0),
                "recovered": self.recovered, "wall_s": self.wall_s,
                "points_per_s": self.ran / self.wall_s if self.wall_s > 0 else None,
                "executor": self.executor, "workers": self.workers,
                "definition_hash": self.study.definition_hash(),
                "retried": self.retried, "lost": self.lost}


def _tasks(study: Study, pending: list[Point]) -> list[dict[str, Any]]:
    data = None
    if study.data_path is not None:
        from mbopt.identification.data import read_measurements

        data = read_measurements(study.data_path)  # shipped to the workers, not a path
    tasks = []
    for p in pending:
        tasks.append({"job": study.job, "problem": study.resolved(p),
                      "options": study.options, "data": data,
                      "simulate": study.simulation(p),
                      "seed": p.seed, "replicate": p.replicate, "record": study.record,
                      "row": {"point": p.key, **p.overrides}, "name": study.problem_path.stem,
                      "base": str(study.problem_path.parent)})
    return tasks


def _results_pool(tasks: list[dict[str, Any]], workers: int) -> Iterator[dict[str, Any]]:
    with local_pool(workers) as ex:
        futures: set[Future[dict[str, Any]]] = {ex.submit(run_point, t) for t in tasks}
        while futures:
            done, futures = wait(futures, return_when=FIRST_COMPLETED)
            for f in done:
                yield f.result()


def _dask_client(scheduler: Any) -> tuple[Any, bool]:
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - depends on the install
        raise ConfigError("--scheduler needs dask.distributed: pip install "
                          "'mbopt[dask]'") from None
    if isinstance(scheduler, Client):
        return scheduler, False
    address = getattr(scheduler, "scheduler_address", scheduler)
    try:
        return Client(address, timeout="20s"), True
    except (OSError, TimeoutError, ValueError) as exc:
        raise ConfigError(f"cannot reach the Dask scheduler {address!r}: "
                          f"{_one_line(exc)}") from None


def _check_threads(client: Any) -> None:
    """Warn about Dask workers with more than one thread (CasADi is not thread-safe)."""
    workers = client.scheduler_info().get("workers", {})
    threaded = {addr: w.get("nthreads") for addr, w in workers.items()
                if (w.get("nthreads") or 1) > 1}
    if threaded:
        log.warning("Dask workers with more than one thread: %s. CasADi is not "
                    "thread-safe, so each worker process runs one point at a time and its "
                    "other threads idle; start the workers with --nthreads 1 --nworkers N",
                    ", ".join(f"{a} ({n} threads)" for a, n in sorted(threaded.items())))


def _results_dask(tasks: list[dict[str, Any]], client: Any, *,
                  stats: dict[str, int] | None = None, retries: int = DASK_RETRIES,
                  fn: Callable[[dict[str, Any]], dict[str, Any]] = run_point,
                  ) -> Iterator[dict[str, Any]]:
    """The rows of the tasks on a Dask cluster, in the order they finish.

    A task that ends without a row (its worker lost, ``KilledWorker``, cancelled) is
    submitted again up to ``retries`` times, then left out (``stats["lost"]``).
    """
    from distributed import as_completed

    stats = {} if stats is None else stats
    stats.setdefault("retried", 0)
    stats.setdefault("lost", 0)
    pending: dict[str, tuple[int, int, Any]] = {}  # key -> (task index, attempt, future)
    ac = as_completed()
    for i, t in enumerate(tasks):
        f = client.submit(fn, t, pure=False)
        pending[f.key] = (i, 0, f)
        ac.add(f)
    try:
        for fut in ac:
            i, attempt, _ = pending.pop(fut.key)
            row = None
            why = fut.status
            if fut.status == "finished":
                try:
                    row = fut.result()
                except Exception as exc:  # lost between finishing and fetching
                    why = f"{type(exc).__name__}: {_one_line(exc)}"
            elif fut.status == "error":
                err = fut.exception()
                why = f"{type(err).__name__}: {_one_line(err)}"
            fut.release()
            if row is not None:
                yield row
                continue
            point = tasks[i]["row"]["point"]
            if attempt < retries:
                stats["retried"] += 1
                log.warning("point %s failed on the cluster without an answer (%s); "
                            "submitting it again (%d of %d)", point, why, attempt + 1,
                            retries)
                nf = client.submit(fn, tasks[i], pure=False)
                pending[nf.key] = (i, attempt + 1, nf)
                ac.add(nf)
            else:
                stats["lost"] += 1
                log.warning("point %s failed on the cluster %d times without an answer "
                            "(%s); no row written, the next run computes it", point,
                            attempt + 1, why)
    except BaseException:
        client.cancel([f for _, _, f in pending.values()])
        raise


def _counts(rows: Iterable[dict[str, Any]]) -> dict[str, int]:
    out: dict[str, int] = {}
    for r in rows:
        out[r["status"]] = out.get(r["status"], 0) + 1
    return out


def _progress_hook(progress: Callable[..., None] | None
                   ) -> Callable[[int, dict[str, int]], None]:
    """Call ``progress(done)``, with a note of the rows ok and failed when it takes one
    (:func:`mbopt._progress.progress`'s plain lines do)."""
    if progress is None:
        return lambda done, counts: None
    try:
        params = inspect.signature(progress).parameters.values()
        takes_note = sum(p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)
                         for p in params) >= 2 or any(p.kind == p.VAR_POSITIONAL
                                                      for p in params)
    except (TypeError, ValueError):
        takes_note = False

    def hook(done: int, counts: dict[str, int]) -> None:
        if takes_note:
            note = f"{counts.get('ok', 0)} ok, {counts.get('failed', 0)} failed"
            progress(float(done), note)
        else:
            progress(float(done))

    return hook


def run_study(study: Study, out: str | Path, *, workers: int = 1, scheduler: Any = None,
              restart: bool = False,
              progress: Callable[[float], None] | None = None) -> StudyOutcome:
    """Run the points of a study that are not yet in its results table.

    Parameters
    ----------
    study : Study
        The study.
    out : str or Path
        Output folder: ``results.csv`` and ``study.json``.
    workers : int
        Local workers: 1 runs the points in this process, more uses a process pool
        (``spawn``). Ignored with ``scheduler``.
    scheduler : str or object, optional
        A Dask scheduler address (``tcp://host:8786``), a ``LocalCluster`` or a
        ``distributed.Client``: the points run on that cluster.
    restart : bool
        Discard rows written for another definition of the study.
    progress : callable, optional
        Called with the number of points done after each row (a progress bar's
        hook), and a note of the rows ok and failed so far when it takes a second
        argument.

    Returns
    -------
    StudyOutcome
        Counts and the table.

    Raises
    ------
    ConfigError
        If the folder holds another definition's rows (without ``restart``), is in
        use, or ``workers`` is out of range.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 1024:
        raise ConfigError(f"--workers must be an integer in [1, 1024], got {workers!r}")
    if not isinstance(restart, bool):
        raise ConfigError(f"restart must be true or false, got {restart!r}")
    folder = Path(out)
    cols = columns(study)
    t0 = time.perf_counter()
    meta = {"name": study.name, "job": study.job, "definition": study.definition(),
            "report": study.report}
    with contextlib.ExitStack() as stack:
        table = stack.enter_context(ResultsTable(folder, cols, study.definition_hash(),
                                                 restart=restart, meta=meta))
        keys = {p.key for p in study.points}
        stray = [k for k in table.rows if k not in keys]
        if stray:  # cannot happen for an unchanged definition; refuse rather than mix
            raise ConfigError(f"{str(table.path)!r} has rows of points not in the study "
                              f"({len(stray)}); rerun with --restart")
        pending = [p for p in study.points if not table.done(p.key)]
        skipped = len(study.points) - len(pending)
        tasks = _tasks(study, pending)
        stats: dict[str, int] = {"retried": 0, "lost": 0}
        if scheduler is not None:
            client, own = _dask_client(scheduler)
            if own:
                stack.callback(client.close)
            executor, n_workers = "dask", len(client.scheduler_info().get("workers", {}))
            _check_threads(client)
            results: Iterator[dict[str, Any]] = _results_dask(tasks, client, stats=stats)
        elif workers == 1 or len(tasks) <= 1:
            executor, n_workers = "in-process", 1
            results = (run_point(t) for t in tasks)
        else:
            executor, n_workers = "pool", min(workers, len(tasks))
            results = _results_pool(tasks, n_workers)
        # closed on the way out (Ctrl-C while a row is written): the pool ends with it
        stack.callback(getattr(results, "close", lambda: None))
        ran = 0
        report = _progress_hook(progress)
        counts = _counts(table.rows.values())
        report(skipped, counts)
        for row in results:
            if table.done(row["point"]):  # never two rows for one point
                log.warning("dropping a second row for point %s", row["point"])
                continue
            table.append(row)
            ran += 1
            counts[row["status"]] = counts.get(row["status"], 0) + 1
            report(skipped + ran, counts)
        order = {p.key: i for i, p in enumerate(study.points)}
        rows = sorted(table.rows.values(), key=lambda r: order[r["point"]])
        counts = _counts(rows)
        return StudyOutcome(study=study, folder=folder, points=len(study.points),
                            skipped=skipped, ran=ran, counts=counts,
                            recovered=table.recovered, wall_s=time.perf_counter() - t0,
                            executor=executor, workers=n_workers, rows=rows,
                            retried=stats["retried"], lost=stats["lost"])

