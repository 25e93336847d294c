"""Benchmark rows of the control tick in the loop.

The controller's and the supervisor's time per tick over the Section 7.3 walk with its
re-plan, the default controller beside generated 24-variable QP data + ProxSuite, and the
machine's share (the walk's first tick call replayed after every tick, :class:`_ReplayedTick`)
(:func:`phasewalk.bench.replan.suite` calls :func:`loop_rows`)."""

from __future__ import annotations

import resource
import time
from collections.abc import Callable

import numpy as np

from phasewalk.bench.core import Row, Timing
from phasewalk.control import Controller, QPSolution
from phasewalk.model import Biped
from phasewalk.planner import plan
from phasewalk.problem import Problem, Stance
from phasewalk.sim import simulate
from phasewalk.sim.result import SimResult
from phasewalk.sim.walk import Replanner, Solvers, collector_paused, prepared_controller
from phasewalk.trajectory import generate

__all__ = ["loop_rows"]


class _TimedPolicy:
    """The controller, timed per tick in wall and thread CPU time: the call the loop makes
    (``tick_at``, references evaluated in the same native call, or the policy call) plus
    the load-transfer call before it, as the loop's own ``solve_time`` counts them."""

    def __init__(self, inner: Controller) -> None:
        self.inner, self.wall, self.cpu = inner, [], []
        self.qp = inner.qp
        self._lead = (0.0, 0.0)  # the load-transfer call's (wall, cpu) of this tick

    def load_transfer(self, stance: Stance, since: float) -> None:
        w0, c0 = time.perf_counter(), time.thread_time()
        self.inner.load_transfer(stance, since)
        self._lead = (time.perf_counter() - w0, time.thread_time() - c0)

    def _timed(self, call: Callable[..., object], *args: object) -> object:
        w0, c0 = time.perf_counter(), time.thread_time()
        try:
            return call(*args)
        finally:
            self.cpu.append(time.thread_time() - c0 + self._lead[1])
            self.wall.append(time.perf_counter() - w0 + self._lead[0])
            self._lead = (0.0, 0.0)

    def __call__(self, *args: np.ndarray) -> QPSolution:
        return self._timed(self.inner, *args)  # type: ignore[return-value]

    def tick_at(self, *args: object) -> object:
        return self._timed(self.inner.tick_at, *args)


class _ReplayedTick(_TimedPolicy):
    """The controller as the loop calls it, untimed, and after each tick the walk's first tick
    call of the same kind again (``tick_at``, or the policy call on the simulator's fallback
    path: a QP without ``solve_at``, a step without parameters; the same inputs and support
    scale every time: a fixed computation), timed in wall and thread CPU time with whether the
    OS switched the thread out involuntarily during it (``preempted``,
    ``getrusage(RUSAGE_THREAD)``; one entry per tick, as ``cpu`` and ``wall``): what the
    machine adds to a fixed computation in the same loop. The replay changes nothing the walk
    sees (every tick sets its own inputs and support scale; the outputs are copies)."""

    def __init__(self, inner: Controller) -> None:
        super().__init__(inner)
        self._first: dict[str, tuple[object, ...]] = {}  # by kind: "tick_at", "call"
        self.preempted: list[bool] = []

    def load_transfer(self, stance: Stance, since: float) -> None:
        self.inner.load_transfer(stance, since)

    def __call__(self, *args: np.ndarray) -> QPSolution:
        out = self.inner(*args)
        self._replay("call", self.inner, args)
        return out

    def tick_at(self, *args: object) -> object:
        out = self.inner.tick_at(*args)
        self._replay("tick_at", self.inner.tick_at, args)
        return out

    def _replay(self, kind: str, call: Callable[..., object], args: tuple[object, ...]) -> None:
        """Call ``call`` again, timed, on the first arguments of its ``kind``."""
        first = self._first.setdefault(
            kind, tuple(a.copy() if isinstance(a, np.ndarray) else a for a in args))
        self.inner.load_transfer(first[0], np.inf)  # type: ignore[arg-type]  # the first tick's
        before = resource.getrusage(resource.RUSAGE_THREAD).ru_nivcsw
        self._timed(call, *first)
        self.preempted.append(resource.getrusage(resource.RUSAGE_THREAD).ru_nivcsw != before)


def _loop_walk(problem: Problem, biped: Biped, solvers: Solvers, qp_data: object,
               replay: bool = False) -> tuple[SimResult, Replanner, _TimedPolicy, list[float]]:
    """The Section 7.3 walk (one re-plan) with ``solvers`` and the controller of
    ``prepared_controller(..., qp_data)``, each tick's controller and supervisor timed
    (``replay``: instead of the ticks, the first tick's call replayed after each,
    :class:`_ReplayedTick`)."""
    p = plan(problem)
    nominal = generate(p, biped, problem.trajectory, solver=solvers.algorithm2)
    sup = Replanner(problem, biped, p, nominal, solvers=solvers)
    controller = prepared_controller(biped, problem, nominal, qp_data)  # type: ignore[arg-type]
    policy = (_ReplayedTick if replay else _TimedPolicy)(controller)
    cpu_sup: list[float] = []

    def supervisor(state: object) -> object:
        c0, judged = time.thread_time(), len(sup.judges)
        out = sup(state)  # type: ignore[arg-type]
        if sup.compute_time == 0.0:  # a tick that computed a re-plan is the re-plan's time
            # a judged jump's prediction is the re-planning path's too (as in tick_times)
            judge = sum(j.cpu for j in sup.judges[judged:])
            cpu_sup.append(max(time.thread_time() - c0 - judge, 0.0))
        return out

    with collector_paused():  # as run_walk
        res = simulate(problem, nominal, plan=p, biped=biped, supervisor=supervisor,
                       controller=policy)
    return res, sup, policy, cpu_sup


def loop_rows(problem: Problem, biped: Biped, solvers: Solvers) -> list[Row]:
    """The control tick in the loop: the Section 7.3 walk (one re-plan) with ``solvers`` and
    the default controller (``prepared_controller``: the one-call generated tick where a C
    compiler exists), beside the same walk with the generated 24-variable QP data + warm
    ProxSuite (``solvers.qp_data``), in the same run."""
    res, sup, policy, cpu_sup = _loop_walk(problem, biped, solvers, None)
    _, _, before, _ = _loop_walk(problem, biped, solvers, solvers.qp_data)
    _, _, replayed, _ = _loop_walk(problem, biped, solvers, None, replay=True)
    slow = np.asarray(replayed.cpu) > 100e-6
    switched = int(np.sum(slow & np.asarray(replayed.preempted)))  # type: ignore[attr-defined]
    kind = ("one generated call: references, condensed QP data, Goldfarb-Idnani"
            if hasattr(policy.inner.qp(Stance.LEFT), "solve_at")
            else "symbolic condensed QP + ProxSuite (no C compiler)")
    what = f"{len(res.t)} ticks, {'completed' if res.outcome.completed else 'FAILED'}, " \
           f"{len(sup.replans)} re-plan"
    wall, cpu = Timing.of(policy.wall), Timing.of(policy.cpu)
    old_cpu = Timing.of(before.cpu)
    target = dict(target="p99 and max <= 200 us", target_s=200e-6, target_p99_s=200e-6,
                  target_max_s=200e-6)
    return [
        Row(f"control tick in the loop, wall time (push walk: {what}; default controller: "
            f"{kind})", wall, "same ticks, thread CPU time", cpu, **target),
        Row("control tick in the loop, thread CPU time (same walk)", cpu,
            "before: generated 24-variable QP data + warm ProxSuite, same walk, thread CPU "
            f"(p99 {old_cpu.p99 * 1e6:.0f} us, max {(old_cpu.max or 0) * 1e6:.0f} us)",
            old_cpu, **target),
        Row("supervisor per tick in the loop (classification, detection, hand-over), wall",
            Timing.of(sup.tick_times), "same, thread CPU time", Timing.of(cpu_sup), **target),
        Row("the machine's share: a fixed computation in the same loop (the walk's first tick "
            "call replayed after every tick, same inputs), thread CPU; "
            f"{int(np.sum(slow))} replays over 100 us, {switched} of them switched out by the "
            "OS (involuntary context switch)", Timing.of(replayed.cpu),
            "control tick in the loop, thread CPU", cpu),
    ]
