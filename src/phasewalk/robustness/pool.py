r"""Where a sweep's jobs run: spawned processes on this machine, or an existing cluster.

:class:`Pool` takes :class:`~phasewalk.robustness.runs.RunSpec` jobs and returns a
``concurrent.futures.Future`` per job whose result is its
:class:`~phasewalk.robustness.runs.RunRecord`. The jobs run on a backend: by default
``workers`` spawned processes on this machine (``concurrent.futures.ProcessPoolExecutor``);
with ``cluster=ADDRESS`` on an existing Dask cluster (:mod:`phasewalk.robustness.cluster`,
the optional extra ``phasewalk[cluster]``). A job's record does not depend on where it ran:
the worker is the same :func:`~phasewalk.robustness.runs.run_one` on the same pickled spec.

Worker failure. A job whose worker process dies (killed, out of memory, a crashed C
extension) is re-run, up to ``retries`` times, on a fresh pool (local) or on another worker
(cluster); after that its record is a *lost* job (``RunRecord.lost``), which the
:class:`~phasewalk.robustness.runs.RunStore` keeps apart so that the next run of the same
sweep tries it again. A job is never silently dropped. Errors that are not a worker's death
(a bug) propagate.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, CancelledError, Future, wait
from concurrent.futures.process import BrokenProcessPool, ProcessPoolExecutor
from typing import Protocol

from phasewalk.robustness.runs import RunRecord, RunSpec, RunStore, run_one

__all__ = ["Backend", "LocalBackend", "Pool", "execute", "stream"]


class Backend(Protocol):
    """What :class:`Pool` needs of an engine."""

    name: str
    """How progress lines name it (e.g. ``"2 local processes"``)."""

    def submit(self, spec: RunSpec) -> Future[RunRecord]:
        """Start ``run_one(spec)``."""

    def died(self, error: BaseException) -> bool:
        """Whether ``error`` means the job's worker died (re-run it), not a bug."""

    def close(self) -> None:
        """Stop (local workers) or disconnect (cluster)."""


class LocalBackend:
    """``workers`` spawned processes on this machine; a pool broken by a dead worker is
    replaced by a fresh one on the next submission.

    Args:
        workers: Processes (≥ 2; the :class:`Pool` runs a single worker in-process).
    """

    __slots__ = ("_closed", "_exec", "_lock", "name", "workers")

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.name = f"{workers} local processes"
        self._exec: ProcessPoolExecutor | None = None
        self._lock = threading.Lock()
        self._closed = False

    def submit(self, spec: RunSpec) -> Future[RunRecord]:
        """Start a job on the pool (starting or replacing the pool when needed)."""
        with self._lock:
            if self._closed:
                raise RuntimeError("the local pool is closed")
            for _ in range(2):
                if self._exec is None:
                    self._exec = ProcessPoolExecutor(
                        self.workers, mp_context=multiprocessing.get_context("spawn"))
                try:
                    return self._exec.submit(run_one, spec)
                except (BrokenProcessPool, RuntimeError):  # a worker died: start a new pool
                    self._exec.shutdown(wait=False, cancel_futures=True)
                    self._exec = None
            raise BrokenProcessPool("could not start a process pool")

    def died(self, error: BaseException) -> bool:
        """A worker's death breaks the whole local pool: every job on it gets this error."""
        return isinstance(error, BrokenProcessPool)

    def close(self) -> None:
        """Stop the workers (cancelling queued jobs)."""
        with self._lock:  # not held while waiting: a dying pool's callbacks take it
            executor, self._exec, self._closed = self._exec, None, True
        if executor is not None:
            executor.shutdown(wait=True, cancel_futures=True)


class _InProcess:
    """One worker: jobs run in this process when submitted."""

    name = "this process"

    def submit(self, spec: RunSpec) -> Future[RunRecord]:
        f: Future[RunRecord] = Future()
        f.set_result(run_one(spec))
        return f

    def died(self, error: BaseException) -> bool:
        return False

    def close(self) -> None:
        return None


class Pool:
    """Runs jobs on a backend, re-running those whose worker died (module docstring).

    Args:
        workers: Local processes (default ``os.cpu_count()``); 1 runs each job in this
            process when it is submitted. Ignored with ``cluster``.
        cluster: Address of an existing Dask scheduler (``tcp://host:8786``); None for the
            local pool.
        retries: Re-runs of a job whose worker died before it is recorded as lost.
        timeout: How long to wait for the cluster's scheduler and a first worker [s].

    Raises:
        PhasewalkError: If the cluster extra is not installed or the scheduler cannot be
            reached (raised here, before any job).
    """

    __slots__ = ("_backend", "retries")

    def __init__(self, workers: int | None = None, cluster: str | None = None,
                 retries: int = 2, timeout: float = 10.0) -> None:
        if cluster is not None:
            from phasewalk.robustness.cluster import DaskBackend

            self._backend: Backend = DaskBackend(cluster, timeout)
        else:
            n = workers or os.cpu_count() or 1
            self._backend = _InProcess() if n <= 1 else LocalBackend(n)
        self.retries = retries

    @property
    def name(self) -> str:
        """Where the jobs run, in words."""
        return self._backend.name

    def submit(self, spec: RunSpec) -> Future[RunRecord]:
        """Start a job; its future yields the record (a lost record if its worker kept dying)."""
        outer: Future[RunRecord] = Future()
        self._start(spec, outer, 0)
        return outer

    def _start(self, spec: RunSpec, outer: Future[RunRecord], attempt: int) -> None:
        try:
            inner = self._backend.submit(spec)
        except Exception as e:  # noqa: BLE001 - the engine refused the job
            self._settle(spec, outer, attempt, e)
            return
        inner.add_done_callback(lambda f: self._finished(f, spec, outer, attempt))

    def _finished(self, inner: Future[RunRecord], spec: RunSpec, outer: Future[RunRecord],
                  attempt: int) -> None:
        try:
            outer.set_result(inner.result())
        except BaseException as e:  # noqa: BLE001 - sorted out by _settle
            self._settle(spec, outer, attempt, e)

    def _settle(self, spec: RunSpec, outer: Future[RunRecord], attempt: int,
                error: BaseException) -> None:
        if not self._backend.died(error):
            if isinstance(error, CancelledError):
                outer.cancel()
            else:
                outer.set_exception(error)
        elif attempt < self.retries:
            self._start(spec, outer, attempt + 1)
        else:
            outer.set_result(RunRecord.lost_job(
                spec, f"its worker died {attempt + 1} times ({type(error).__name__}: {error})"))

    def close(self) -> None:
        """Stop local workers or disconnect from the cluster."""
        self._backend.close()

    def __enter__(self) -> Pool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def stream(specs: Iterable[RunSpec], pool: Pool) -> Iterator[RunRecord]:
    """Records of the jobs in completion order."""
    pending: set[Future[RunRecord]] = {pool.submit(s) for s in specs}
    while pending:
        done, pending = wait(pending, return_when=FIRST_COMPLETED)
        for f in done:
            yield f.result()


def execute(specs: Iterable[RunSpec], store: RunStore, *, workers: int | None = None,
            cluster: str | None = None, pool: Pool | None = None,
            on_done: Callable[[RunRecord], None] | None = None) -> int:
    """Run the jobs not yet in ``store``; each record is stored as soon as it arrives.

    Args:
        specs: The jobs.
        store: Finished records (skipped) and where new ones go (lost jobs apart).
        workers: Local processes (default ``os.cpu_count()``); 1 runs in this process.
        cluster: Address of a Dask scheduler to run the jobs on instead.
        pool: An open pool to use instead of ``workers`` and ``cluster`` (left open).
        on_done: Called after each newly finished (or lost) record.

    Returns:
        The number of jobs this call ran.
    """
    todo = [s for s in specs if s.key not in store.records]
    if not todo:
        return 0
    own = pool is None
    run_on = pool if pool is not None else Pool(min(workers or os.cpu_count() or 1, len(todo)),
                                                cluster)
    try:
        for record in stream(todo, run_on):
            store.add(record)
            if on_done is not None:
                on_done(record)
    finally:
        if own:
            run_on.close()
    return len(todo)
