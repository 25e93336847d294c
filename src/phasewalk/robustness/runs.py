r"""One simulation per job, and the resumable JSON file that keeps the finished ones.

A sweep is a set of :class:`RunSpec` jobs, each naming a problem (as the TOML-shaped dict of
:func:`~phasewalk.problem.problem_to_dict`, so nothing CasADi is pickled), whether re-planning
is on and how long to simulate. :func:`run_one` — the worker — rebuilds the problem, calls
:func:`~phasewalk.sim.walk.run_walk` and condenses the walk into a :class:`RunRecord`: the
outcome, the step it failed in and the failure's full message, the solver statuses of failed
re-plans and failed torque QPs, the tracking errors of :func:`~phasewalk.sim.summary.summarize`
and the job's own inputs (e.g. a terrain sweep's random heights). A failure inside the run (a
fall, an infeasible QP, an infeasible re-plan, even a plan that cannot be built) is a record,
never an exception.

:class:`RunStore` is the sweep's memory: every finished record is written to the JSON file at
once (temporary file + ``os.replace``), so an interrupted sweep loses no finished run, and a
job whose key is already in the file is not run again. The file is strict JSON (no ``NaN``:
a number that is not finite is written as ``null``). Jobs whose worker died and could not be
re-run are kept apart (``"lost"``) and run again by the next call. Where the jobs run is
:mod:`phasewalk.robustness.pool`'s business.
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from phasewalk.atomic import write_text_atomic
from phasewalk.exceptions import PhasewalkError, SolverError
from phasewalk.problem import problem_from_dict
from phasewalk.sim.result import EventKind

__all__ = ["RunRecord", "RunSpec", "RunStore", "run_one", "strict_json", "write_json"]

_LOG = logging.getLogger(__name__)

LOST = "lost: "
"""Prefix of the reason of a job whose worker died (:meth:`RunRecord.lost`)."""


@dataclass(frozen=True, slots=True)
class RunSpec:
    """One simulation to run.

    Attributes:
        key: Unique name of the job within its sweep (the key of its record in the JSON file).
        problem: The problem as a TOML-shaped dict (``problem_to_dict``).
        base_dir: Folder against which the problem's relative paths resolve.
        replan: Re-planning on or off.
        duration: Simulated time from the plan's start [s]; None until the last landing.
        inputs: What this job varies, copied into its record (e.g. ``terrain_height`` [m] and
            ``apex_velocity`` [m/s] per step of a terrain-sweep run).
    """

    key: str
    problem: dict[str, Any]
    base_dir: str = "."
    replan: bool = False
    duration: float | None = None
    inputs: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class RunRecord:
    """What one simulation ended with.

    Attributes:
        key: The job's key.
        survived: True when the run reached its duration (or its last landing) without failing.
        reason: Empty on success, else the failure (e.g. ``"solver failure: PROXQP_..."``,
            ``"planning failed: UnreachableError: step 5: pre-impact pose ..."``, or
            ``"lost: ..."`` when the job's worker died).
        end_time: Simulated time at which the run ended [s].
        steps_taken: Number of touchdowns.
        replans: Number of successful re-plans.
        replan_failures: Solver statuses of failed re-plans (e.g. ``"Infeasible_Problem_Detected"``).
        solver_failures: Statuses of failed torque QPs (e.g. ``"PROXQP_MAX_ITER_REACHED"``).
        rms: RMS of ‖y‖ after the first touchdown per output group (hip [m], trunk [rad],
            swing [m]); empty when nothing was simulated.
        final: ‖y‖ per output group at the last tick (same units); empty likewise.
        max_foothold_error: Largest landed-ankle distance from its planned foothold [m]
            (NaN without landings; ``null`` in the JSON file).
        wall_time: Wall-clock time of the job [s].
        failure_step: Index k (counted from 1, as in the plan table) of the step the run failed
            in, or whose planning failed; None on success or when unknown.
        inputs: The job's :attr:`RunSpec.inputs`.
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
    failure_step: int | None = None
    inputs: dict[str, Any] = field(default_factory=dict)

    @property
    def lost(self) -> bool:
        """True when the job's worker died and it has no result."""
        return self.reason.startswith(LOST)

    @classmethod
    def lost_job(cls, spec: RunSpec, why: str) -> RunRecord:
        """The record of a job whose worker died (``why``: what the engine reported)."""
        return cls(spec.key, False, LOST + " ".join(why.split()), 0.0, 0, inputs=spec.inputs)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (tuples become lists; NaN stays NaN until :func:`strict_json`)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunRecord:
        """Inverse of :meth:`to_dict` (and of :func:`strict_json`'s ``null`` for NaN)."""
        d = dict(data)
        for name in ("replan_failures", "solver_failures", "rms", "final"):
            d[name] = tuple(math.nan if v is None else v for v in d.get(name, ()))
        if d.get("max_foothold_error") is None:
            d["max_foothold_error"] = math.nan
        return cls(**d)


def _status(text: str) -> str:
    """The solver status quoted in a :class:`~phasewalk.exceptions.SolverError` message."""
    head, sep, rest = text.partition("status '")
    return rest.split("'", 1)[0] if sep else text


_STEP = re.compile(r"\bsteps? (\d+)\b")


def _step_in(message: str) -> int | None:
    """The first step index named in an error message ("step 5: ...") or None."""
    m = _STEP.search(message)
    return int(m.group(1)) if m else None


def run_one(spec: RunSpec) -> RunRecord:
    """Simulate one job (the worker; safe to call in-process too).

    Args:
        spec: The job.

    Returns:
        Its record. Planning, trajectory-generation and solver failures become records with
        ``survived = False``, the error's message in ``reason`` and the step it names in
        ``failure_step``; no :class:`~phasewalk.exceptions.PhasewalkError` escapes.
    """
    from phasewalk.model.biped import load_biped  # heavy imports happen in the worker
    from phasewalk.sim.summary import summarize
    from phasewalk.sim.walk import run_walk

    t0 = time.perf_counter()
    try:
        problem = problem_from_dict(spec.problem, spec.base_dir)
        biped = load_biped(problem.urdf_path())  # the model layer keeps one per URDF
        walk = run_walk(problem, replan_on=spec.replan, biped=biped, duration=spec.duration)
    except PhasewalkError as e:
        message = " ".join(str(e).split())
        kind = f"{e.solver} {e.status}" if isinstance(e, SolverError) else type(e).__name__
        return RunRecord(spec.key, False, f"planning failed: {kind}: {message}", 0.0, 0,
                         wall_time=time.perf_counter() - t0, failure_step=_step_in(message),
                         inputs=spec.inputs)
    res = walk.result
    events = res.events
    replan_failures = tuple(_status(e.text) for e in events if e.kind is EventKind.REPLAN_FAILED)
    solver_failures = tuple(_status(e.text) for e in events if e.kind is EventKind.SOLVER_FAILURE)
    failed_in = [e.step for e in events if e.kind is EventKind.FAILURE]
    rms: tuple[float, ...] = ()
    final: tuple[float, ...] = ()
    foothold = float("nan")
    if len(res.t):
        s = summarize(walk)
        rms, final = tuple(map(float, s.rms_settled)), tuple(map(float, s.final))
        if s.landings:
            foothold = max(float(x.foothold_error) for x in s.landings)
    out = res.outcome
    return RunRecord(spec.key, bool(out.completed), out.reason, float(out.time),
                     int(out.steps_taken), len(walk.replans), replan_failures, solver_failures,
                     rms, final, foothold, time.perf_counter() - t0,
                     None if out.completed or not failed_in else int(failed_in[-1]), spec.inputs)


def strict_json(data: Any) -> Any:
    """``data`` with every float that is not finite replaced by None (JSON ``null``)."""
    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if isinstance(data, dict):
        return {k: strict_json(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [strict_json(v) for v in data]
    return data


def write_json(path: str | os.PathLike[str], data: Any) -> None:
    """Write ``data`` as strict JSON atomically (temporary file in the same folder, then
    rename); NaN and infinities become ``null``."""
    write_text_atomic(path, json.dumps(strict_json(data), indent=1, allow_nan=False),
                      "results path")


def _short(value: Any, width: int = 60) -> str:
    """A JSON value as text, cut to ``width`` characters."""
    text = json.dumps(value)
    return text if len(text) <= width else text[:width - 3] + "..."


def _difference(old: Any, new: Any, where: str = "") -> str | None:
    """The first setting that differs between two JSON values, in words, or None."""
    if isinstance(old, dict) and isinstance(new, dict):
        for key in (*new, *(k for k in old if k not in new)):
            here = f"{where}.{key}" if where else str(key)
            if key not in old:
                return f"{here} is not in the file (now {_short(new[key])})"
            if key not in new:
                return f"{here} is {_short(old[key])} in the file and not set now"
            d = _difference(old[key], new[key], here)
            if d is not None:
                return d
        return None
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        for i, (a, b) in enumerate(zip(old, new, strict=True)):
            index = f"k={i + 1}" if where.endswith("steps") else str(i)  # steps count from 1
            d = _difference(a, b, f"{where}[{index}]")
            if d is not None:
                return d
        return None
    if old != new:
        return f"{where or 'meta'} is {_short(old)} in the file, {_short(new)} now"
    return None


def _without(meta: dict[str, Any], paths: tuple[str, ...]) -> dict[str, Any]:
    """A copy of ``meta`` without the dotted ``paths`` (e.g. ``config.runs``)."""
    out = json.loads(json.dumps(meta))
    for path in paths:
        *head, last = path.split(".")
        node = out
        for part in head:
            node = node.get(part, {}) if isinstance(node, dict) else {}
        if isinstance(node, dict):
            node.pop(last, None)
    return out


@dataclass(slots=True)
class RunStore:
    """Finished records of a sweep, mirrored to a JSON file after every addition.

    Args:
        path: The JSON file (None keeps the records in memory only).
        meta: Sweep description written beside the records (``"meta"``); on resume it must
            match the file's, so a file is never resumed with other settings.
        growable: Dotted paths in ``meta`` that may differ on resume (a sweep grown to more
            runs, phases or strategies keeps every finished job and adds the new ones).
    """

    path: Path | None
    meta: dict[str, Any]
    growable: tuple[str, ...] = ()
    records: dict[str, RunRecord] = field(default_factory=dict)
    lost: dict[str, RunRecord] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def open(cls, path: str | os.PathLike[str] | None, meta: dict[str, Any],
             growable: tuple[str, ...] = ()) -> RunStore:
        """Load the records of an earlier run of the same sweep from ``path`` if it exists.

        Raises:
            PhasewalkError: If the file holds a different sweep (naming the first setting that
                differs) or is not a sweep file.
        """
        store = cls(Path(path) if path is not None else None, meta, growable)
        if store.path is None or not store.path.exists():
            return store
        try:
            data = json.loads(store.path.read_text(encoding="utf-8"))
            old_meta, runs = data["meta"], data["runs"]
            records = {k: RunRecord.from_dict(v) for k, v in runs.items()}
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
            raise PhasewalkError(f"{store.path} is not a sweep result file: {e}") from None
        diff = _difference(_without(old_meta, growable), _without(meta, growable))
        if diff is not None:
            raise PhasewalkError(f"{store.path} holds a sweep with other settings ({diff}); "
                                 "give another --out file or delete it")
        store.records = records
        _LOG.info("resuming %s: %d finished runs", store.path, len(store.records))
        return store

    def add(self, record: RunRecord) -> None:
        """Keep a finished record (or a lost job, apart) and rewrite the file."""
        if record.lost:
            self.lost[record.key] = record
        else:
            self.records[record.key] = record
            self.lost.pop(record.key, None)
        self.save()

    def save(self) -> None:
        """Write meta, summary, records and lost jobs to the file (atomically)."""
        if self.path is not None:
            write_json(self.path, {"meta": self.meta, "summary": self.summary,
                                   "runs": {k: r.to_dict() for k, r in self.records.items()},
                                   "lost": {k: r.reason for k, r in self.lost.items()}})
