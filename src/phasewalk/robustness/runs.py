r"""One simulation per job, run in worker processes, with results kept in a resumable JSON file.

A sweep is a set of :class:`RunSpec` jobs, each naming a problem (as the TOML-shaped dict of
:func:`~phasewalk.problem.problem_to_dict`, so nothing CasADi is pickled), whether re-planning
is on and how long to simulate. :func:`run_one` — the worker — rebuilds the problem, calls
:func:`~phasewalk.sim.walk.run_walk` and condenses the walk into a :class:`RunRecord`: the
outcome, the solver statuses of failed re-plans and failed torque QPs, and the tracking errors
of :func:`~phasewalk.sim.summary.summarize`. A failure inside the run (a fall, an infeasible
QP, an infeasible re-plan, even a plan that cannot be built) is a record, never an exception.

:class:`RunStore` is the sweep's memory: every finished record is written to the JSON file at
once (temporary file + ``os.replace``), so an interrupted sweep loses no finished run, and a
job whose key is already in the file is not run again.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from phasewalk.atomic import write_text_atomic
from phasewalk.exceptions import PhasewalkError, SolverError
from phasewalk.problem import problem_from_dict
from phasewalk.sim.result import EventKind

__all__ = ["Pool", "RunRecord", "RunSpec", "RunStore", "execute", "run_one", "stream", "write_json"]

_LOG = logging.getLogger(__name__)

_BIPEDS: dict[str, Any] = {}
"""Per-process cache of loaded robots, keyed by URDF path ('' for the bundled one)."""


@dataclass(frozen=True, slots=True)
class RunSpec:
    """One simulation to run.

    Attributes:
        key: Unique name of the job within its sweep (the key of its record in the JSON file).
        problem: The problem as a TOML-shaped dict (``problem_to_dict``).
        base_dir: Folder against which the problem's relative paths resolve.
        replan: Re-planning on or off.
        duration: Simulated time from the plan's start [s]; None until the last landing.
    """

    key: str
    problem: dict[str, Any]
    base_dir: str = "."
    replan: bool = False
    duration: float | None = None


@dataclass(frozen=True, slots=True)
class RunRecord:
    """What one simulation ended with.

    Attributes:
        key: The job's key.
        survived: True when the run reached its duration (or its last landing) without failing.
        reason: Empty on success, else the failure (e.g. ``"solver failure: PROXQP_..."``,
            ``"planning failed: ..."``).
        end_time: Simulated time at which the run ended [s].
        steps_taken: Number of touchdowns.
        replans: Number of successful re-plans.
        replan_failures: Solver statuses of failed re-plans (e.g. ``"Infeasible_Problem_Detected"``).
        solver_failures: Statuses of failed torque QPs (e.g. ``"PROXQP_MAX_ITER_REACHED"``).
        rms: RMS of ‖y‖ after the first touchdown per output group (hip [m], trunk [rad],
            swing [m]); empty when nothing was simulated.
        final: ‖y‖ per output group at the last tick (same units); empty likewise.
        max_foothold_error: Largest landed-ankle distance from its planned foothold [m]
            (NaN without landings).
        wall_time: Wall-clock time of the job [s].
    """

    key: str
    survived: bool
    reason: str
    end_time: float
    steps_taken: int
    replans: int = 0
    replan_failures: tuple[str, ...] = ()
    solver_failures: tuple[str, ...] = ()
    rms: tuple[float, ...] = ()
    final: tuple[float, ...] = ()
    max_foothold_error: float = float("nan")
    wall_time: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (tuples become lists)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunRecord:
        """Inverse of :meth:`to_dict`."""
        d = dict(data)
        for name in ("replan_failures", "solver_failures", "rms", "final"):
            d[name] = tuple(d.get(name, ()))
        return cls(**d)


def _status(text: str) -> str:
    """The solver status quoted in a :class:`~phasewalk.exceptions.SolverError` message."""
    head, sep, rest = text.partition("status '")
    return rest.split("'", 1)[0] if sep else text


def run_one(spec: RunSpec) -> RunRecord:
    """Simulate one job (the worker; safe to call in-process too).

    Args:
        spec: The job.

    Returns:
        Its record. Planning, trajectory-generation and solver failures become records with
        ``survived = False``; no :class:`~phasewalk.exceptions.PhasewalkError` escapes.
    """
    from phasewalk.model.biped import load_biped  # heavy imports happen in the worker
    from phasewalk.sim.summary import summarize
    from phasewalk.sim.walk import run_walk

    t0 = time.perf_counter()
    try:
        problem = problem_from_dict(spec.problem, spec.base_dir)
        urdf = problem.urdf_path()
        cache_key = str(urdf) if urdf is not None else ""
        if cache_key not in _BIPEDS:
            _BIPEDS[cache_key] = load_biped(urdf)
        walk = run_walk(problem, replan_on=spec.replan, biped=_BIPEDS[cache_key],
                        duration=spec.duration)
    except SolverError as e:
        return RunRecord(spec.key, False, f"planning failed: {e.solver} {e.status}", 0.0, 0,
                         wall_time=time.perf_counter() - t0)
    except PhasewalkError as e:
        return RunRecord(spec.key, False, f"planning failed: {type(e).__name__}", 0.0, 0,
                         wall_time=time.perf_counter() - t0)
    res = walk.result
    events = res.events
    replan_failures = tuple(_status(e.text) for e in events if e.kind is EventKind.REPLAN_FAILED)
    solver_failures = tuple(_status(e.text) for e in events if e.kind is EventKind.SOLVER_FAILURE)
    rms: tuple[float, ...] = ()
    final: tuple[float, ...] = ()
    foothold = float("nan")
    if len(res.t):
        s = summarize(walk, stability=False)
        rms, final = tuple(map(float, s.rms_settled)), tuple(map(float, s.final))
        if s.landings:
            foothold = max(float(x.foothold_error) for x in s.landings)
    out = res.outcome
    return RunRecord(spec.key, bool(out.completed), out.reason, float(out.time),
                     int(out.steps_taken), len(walk.replans), replan_failures, solver_failures,
                     rms, final, foothold, time.perf_counter() - t0)


def write_json(path: str | os.PathLike[str], data: Any) -> None:
    """Write ``data`` as JSON atomically (temporary file in the same folder, then rename)."""
    write_text_atomic(path, json.dumps(data, indent=1, allow_nan=True), "results path")


@dataclass(slots=True)
class RunStore:
    """Finished records of a sweep, mirrored to a JSON file after every addition.

    Args:
        path: The JSON file (None keeps the records in memory only).
        meta: Sweep description written beside the records (``"meta"``); on resume it must
            match the file's, so a file is never resumed with other settings.
    """

    path: Path | None
    meta: dict[str, Any]
    records: dict[str, RunRecord] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def open(cls, path: str | os.PathLike[str] | None, meta: dict[str, Any]) -> RunStore:
        """Load the records of an earlier run of the same sweep from ``path`` if it exists.

        Raises:
            PhasewalkError: If the file holds a different sweep (other settings) or is not a
                sweep file.
        """
        store = cls(Path(path) if path is not None else None, meta)
        if store.path is None or not store.path.exists():
            return store
        try:
            data = json.loads(store.path.read_text(encoding="utf-8"))
            old_meta, runs = data["meta"], data["runs"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise PhasewalkError(f"{store.path} is not a sweep result file: {e}") from None
        if json.loads(json.dumps(meta)) != old_meta:
            raise PhasewalkError(f"{store.path} holds a sweep with other settings; give another "
                                 "--out file or delete it")
        store.records = {k: RunRecord.from_dict(v) for k, v in runs.items()}
        _LOG.info("resuming %s: %d finished runs", store.path, len(store.records))
        return store

    def add(self, record: RunRecord) -> None:
        """Keep a finished record and rewrite the file."""
        self.records[record.key] = record
        self.save()

    def save(self) -> None:
        """Write meta, summary and records to the file (atomically)."""
        if self.path is not None:
            write_json(self.path, {"meta": self.meta, "summary": self.summary,
                                   "runs": {k: r.to_dict() for k, r in self.records.items()}})


def execute(specs: Iterable[RunSpec], store: RunStore, *, workers: int | None = None,
            on_done: Callable[[RunRecord], None] | None = None) -> int:
    """Run the jobs not yet in ``store``, ``workers`` at a time; each record is stored at once.

    Args:
        specs: The jobs.
        store: Finished records (skipped) and where new ones go.
        workers: Processes (default ``os.cpu_count()``); 1 runs in this process.
        on_done: Called after each newly finished record.

    Returns:
        The number of simulations run by this call.
    """
    todo = [s for s in specs if s.key not in store.records]
    for record in stream(todo, workers=workers):
        store.add(record)
        if on_done is not None:
            on_done(record)
    return len(todo)


def stream(specs: Iterable[RunSpec], *, workers: int | None = None) -> Iterator[RunRecord]:
    """Records of the jobs in completion order (``workers`` processes, spawn context)."""
    todo = list(specs)
    n = min(workers or os.cpu_count() or 1, max(len(todo), 1))
    if n <= 1:
        for s in todo:
            yield run_one(s)
        return
    with ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn")) as pool:
        pending: set[Future[RunRecord]] = {pool.submit(run_one, s) for s in todo}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                yield f.result()


class Pool:
    """A lazily started process pool for adaptive sweeps (jobs submitted as results arrive).

    Args:
        workers: Processes (default ``os.cpu_count()``); 1 runs jobs in this process at
            :meth:`submit` time.
    """

    __slots__ = ("_exec", "_workers")

    def __init__(self, workers: int | None = None) -> None:
        self._workers = workers or os.cpu_count() or 1
        self._exec: ProcessPoolExecutor | None = None

    def submit(self, spec: RunSpec) -> Future[RunRecord]:
        """Start a job; its future yields the record."""
        if self._workers <= 1:
            f: Future[RunRecord] = Future()
            f.set_result(run_one(spec))
            return f
        if self._exec is None:
            self._exec = ProcessPoolExecutor(self._workers,
                                             mp_context=multiprocessing.get_context("spawn"))
        return self._exec.submit(run_one, spec)

    def close(self) -> None:
        """Stop the workers (cancelling queued jobs)."""
        if self._exec is not None:
            self._exec.shutdown(wait=True, cancel_futures=True)
            self._exec = None

    def __enter__(self) -> Pool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
