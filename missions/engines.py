"""Where a batch of missions runs: the engines behind ``compare``, ``chaos`` and ``sweep``.

A batch is a list of :class:`Job` s, each a picklable top-level function with its arguments
and a key. Every run is a pure function of its arguments (scenario, seed, overrides), so the
results do not depend on the engine, on which worker ran what, or on the order runs finish:
:meth:`Engine.run` returns one :class:`Outcome` per job, in the jobs' order, never in
completion order.

Engines:

* ``local`` (the default): a :class:`concurrent.futures.ProcessPoolExecutor` of
  ``workers`` processes. Needs nothing beyond fieldsim.
* ``dask``: Dask distributed. With an ``address`` it connects a ``distributed.Client`` to a
  running scheduler (``dask scheduler`` + ``dask worker ADDR`` on each machine, fieldsim
  installed on every worker); without one it starts a ``LocalCluster`` of ``workers`` worker
  processes, one thread each, on this machine. An optional extra:
  ``pip install -e ".[cluster]"``.

A run that raises is an :class:`Outcome` with ``error`` set (``"Type: message"``) and its
traceback; a worker that dies is reported the same way for the runs it took with it. Neither
stops the batch.
"""

from __future__ import annotations

import sys
import time
import traceback
import uuid
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

CLUSTER_EXTRA_HINT = 'pip install -e ".[cluster]" (or pip install "dask[distributed]")'


class EngineError(ValueError):
    """An engine that cannot be used as asked (a missing extra, an unreachable cluster, a bad
    option); the message is one line naming what to do."""


@dataclass(frozen=True)
class Job:
    """One run: ``fn(*args)`` in a worker. ``fn`` must be importable by the workers (a
    module-level function); ``key`` names the run in progress lines and results."""

    key: tuple
    fn: Callable[..., Any]
    args: tuple = ()
    label: str = ""


@dataclass
class Outcome:
    """What became of one job: its ``value``, or the ``error`` it ended with."""

    key: tuple
    label: str
    value: Any = None
    error: str | None = None
    traceback: str | None = None
    wall_s: float | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


def call(fn: Callable[..., Any], args: tuple) -> tuple[Any, str | None, str | None, float]:
    """Run ``fn(*args)`` in a worker, catching what it raises: ``(value, error, traceback,
    wall_s)``. Every engine submits this, so no exception crosses the wire and a failed run is
    reported the same way on every engine."""
    t0 = time.perf_counter()
    try:
        value = fn(*args)
    except (Exception, SystemExit) as exc:  # a failed run is a result, not the batch's end
        first = str(exc).strip().splitlines()
        err = f"{type(exc).__name__}: {first[0] if first else ''}".rstrip(": ")
        return None, err, traceback.format_exc(limit=20), round(time.perf_counter() - t0, 2)
    return value, None, None, round(time.perf_counter() - t0, 2)


ProgressFn = Callable[[Outcome, int, int], None]


def progress_line(outcome: Outcome, done: int, total: int, *, summary: str = "") -> str:
    """The line printed on stderr for each finished run."""
    what = f"failed: {outcome.error}" if outcome.error else (summary or "ok")
    wall = "" if outcome.wall_s is None else f" ({outcome.wall_s:.0f} s wall)"
    return f"[{done}/{total}] {outcome.label or outcome.key}: {what}{wall}"


def stderr_progress(describe: Callable[[Any], str] | None = None) -> ProgressFn:
    """A progress callback printing one :func:`progress_line` per finished run on stderr."""

    def show(outcome: Outcome, done: int, total: int) -> None:
        summary = describe(outcome.value) if describe and outcome.ok else ""
        print(progress_line(outcome, done, total, summary=summary), file=sys.stderr, flush=True)

    return show


class Engine:
    """Runs a batch of jobs. Use as a context manager; :meth:`close` frees the workers."""

    name = "?"

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:  # pragma: no cover - trivial
        pass

    def describe(self) -> str:
        return self.name

    def run(self, jobs: Sequence[Job], progress: ProgressFn | None = None) -> list[Outcome]:
        """Run every job; return their outcomes in the jobs' order."""
        raise NotImplementedError

    @staticmethod
    def _finish(jobs: Sequence[Job], got: dict[int, Outcome]) -> list[Outcome]:
        return [got[i] for i in range(len(jobs))]


def _outcome(job: Job, result: tuple) -> Outcome:
    value, err, tb, wall = result
    return Outcome(job.key, job.label, value, err, tb, wall)


def _lost(job: Job, exc: BaseException) -> Outcome:
    """A job whose worker died or whose result could not come back."""
    text = str(exc).strip().splitlines()
    return Outcome(job.key, job.label, None,
                   f"worker lost: {type(exc).__name__}: {text[0] if text else ''}".rstrip(": "))


class LocalEngine(Engine):
    """A process pool on this machine (the default)."""

    name = "local"

    def __init__(self, workers: int = 2) -> None:
        self.workers = max(1, int(workers))

    def describe(self) -> str:
        return f"local process pool, {self.workers} worker(s)"

    def run(self, jobs: Sequence[Job], progress: ProgressFn | None = None) -> list[Outcome]:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        got: dict[int, Outcome] = {}
        if not jobs:
            return []
        pool = ProcessPoolExecutor(min(self.workers, len(jobs)))
        try:
            futs = {pool.submit(call, j.fn, j.args): i for i, j in enumerate(jobs)}
            for fut in as_completed(futs):
                i = futs[fut]
                try:
                    got[i] = _outcome(jobs[i], fut.result())
                except Exception as exc:  # BrokenProcessPool, an unpicklable result
                    got[i] = _lost(jobs[i], exc)
                if progress:
                    progress(got[i], len(got), len(jobs))
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        return self._finish(jobs, got)


class DaskEngine(Engine):
    """Dask distributed: a running scheduler at ``address``, or a local cluster of
    ``workers`` processes (one thread each: a run holds the GIL most of the time)."""

    name = "dask"

    def __init__(self, workers: int = 2, address: str | None = None) -> None:
        distributed = _import_distributed()
        self.address = address
        self.workers = max(1, int(workers))
        self.cluster = None
        try:
            if address:
                self.client = distributed.Client(address, timeout="10s")
            else:
                with warnings.catch_warnings():
                    # Its HTTP server moves to a free port when 8787 is taken (another
                    # cluster, another sweep): harmless, and no dashboard is served.
                    warnings.filterwarnings("ignore", message="Port .* is already in use")
                    self.cluster = distributed.LocalCluster(
                        n_workers=self.workers, threads_per_worker=1, processes=True,
                        dashboard_address=None, silence_logs=40,  # logging.ERROR
                    )
                self.client = distributed.Client(self.cluster)
        except (OSError, TimeoutError) as exc:
            self.close()
            where = f"the dask scheduler at {address}" if address else "a local dask cluster"
            raise EngineError(f"--engine dask: cannot reach {where} ({exc})") from None

    def describe(self) -> str:
        if self.address:
            n = len(self.client.scheduler_info().get("workers", {}))
            return f"dask cluster at {self.address}, {n} worker(s)"
        return f"dask local cluster, {self.workers} worker process(es)"

    def close(self) -> None:
        client = getattr(self, "client", None)
        if client is not None:
            client.close()
            self.client = None
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None

    def run(self, jobs: Sequence[Job], progress: ProgressFn | None = None) -> list[Outcome]:
        from distributed import as_completed

        got: dict[int, Outcome] = {}
        if not jobs:
            return []
        batch = uuid.uuid4().hex[:8]
        futs = {}
        for i, j in enumerate(jobs):
            f = self.client.submit(call, j.fn, j.args, key=f"fieldsim-{batch}-{i}", pure=False,
                                   retries=0)
            futs[f.key] = (i, f)
        try:
            for fut in as_completed([f for _, f in futs.values()]):
                i = futs[fut.key][0]
                try:
                    got[i] = _outcome(jobs[i], fut.result())
                except Exception as exc:  # KilledWorker, a lost connection
                    got[i] = _lost(jobs[i], exc)
                fut.release()
                if progress:
                    progress(got[i], len(got), len(jobs))
        finally:
            self.client.cancel([f for _, f in futs.values() if not f.done()])
        return self._finish(jobs, got)


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise EngineError(
            f"--engine dask needs Dask distributed, which is not installed: {CLUSTER_EXTRA_HINT}"
        ) from None
    return distributed


ENGINES: dict[str, type[Engine]] = {"local": LocalEngine, "dask": DaskEngine}


def engine_names() -> list[str]:
    return list(ENGINES)


def make_engine(name: str = "local", *, workers: int = 2, address: str | None = None) -> Engine:
    """The engine ``name`` (``local`` or ``dask``).

    Raises:
        EngineError: An unknown name, ``address`` given to the local engine, a missing extra,
            or a cluster that cannot be reached.
    """
    if name not in ENGINES:
        raise EngineError(f"--engine: unknown {name!r}; expected one of {', '.join(ENGINES)}")
    if workers < 1:
        raise EngineError(f"--workers: expected a whole number ≥ 1, got {workers}")
    if name == "local":
        if address:
            raise EngineError("--address is for a cluster engine (e.g. --engine dask), "
                              "not the local process pool")
        return LocalEngine(workers)
    return DaskEngine(workers, address)

