r"""The framework of Fig. 2 end to end: plan → trajectory generator → tracking → re-planning.

:func:`run_walk` plans a problem (Algorithm 1), completes the nominal outputs p(t) (Algorithm 2),
builds everything the loop uses (the controller's QPs for both stances, the re-planning NLP,
the Algorithm 2 solvers, the reference Function) and simulates the full-order biped tracking
them with the re-planning supervisor (:class:`~phasewalk.sim.supervisor.Replanner`) in the
loop.
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import logging
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from phasewalk.control import Controller
from phasewalk.model.biped import Biped, load_biped
from phasewalk.planner.keyframes import Plan
from phasewalk.problem import LatencyModel, Problem, ReplanStrategy, Stance
from phasewalk.sim.reference import Retarget, StepReference, TickState
from phasewalk.sim.result import EventKind, SimResult
from phasewalk.sim.simulator import make_engine, simulate
from phasewalk.sim.supervisor import FIRST_STEPS, JudgeRecord, ReplanRecord, Replanner, Solvers
from phasewalk.trajectory import NominalTrajectory, generate
from phasewalk.trajectory.reach import terrain_plan

__all__ = ["FIRST_STEPS", "JudgeRecord", "ReplanRecord", "Replanner", "Solvers", "Walk",
           "collector_paused", "prepared_controller", "run_walk"]

_LOG = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class Walk:
    """An end-to-end run.

    Attributes:
        problem: The problem.
        biped: The robot.
        plan: The nominal plan (Algorithm 1).
        nominal: Its nominal outputs (Algorithm 2).
        result: The simulated run, with the supervisor's events merged and the bundle region
            of every tick in ``result.bundle``.
        replans: The re-planning events, in order (dropped ones with ``applied`` False).
        replanning: Whether re-planning was on.
        latency_model: The latency model used (``problem.replanning.latency_model``).
        latency: Its fixed latency [s] (``problem.replanning.latency``; ignored when measured).
        supervisor_time: Wall time of the supervisor per tick (classification, detection,
            hand-over; a re-plan's own computation is its ``wall_first``/``wall_rest``, a
            judged jump's prediction its ``judges`` record's ``wall``) [s].
        judges: The supervisor's judged jumps (the plan in effect predicted at a detection
            inside R, ``replanning.adoption = "predicted"``), in order.
    """

    problem: Problem
    biped: Biped
    plan: Plan
    nominal: NominalTrajectory
    result: SimResult
    replans: tuple[ReplanRecord, ...]
    replanning: bool
    latency_model: LatencyModel = LatencyModel.FIXED
    latency: float = 0.0
    supervisor_time: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    judges: tuple[JudgeRecord, ...] = ()


def run_walk(problem: Problem, *, replan_on: bool | None = None, biped: Biped | None = None,
             duration: float | None = None,
             progress: Callable[[float, float], None] | None = None,
             solvers: Solvers | None = None, generated_tick: bool | None = None,
             generated_steps: bool | None = None) -> Walk:
    """Plan, generate and simulate a problem with re-planning in the loop.

    Args:
        problem: The problem.
        replan_on: Re-planning on or off; default ``problem.simulation.replan`` and a strategy
            other than ``none``.
        biped: The robot; default the problem's.
        duration: Simulated time [s]; default until the last landing.
        progress: Called now and then with (simulated time, planned duration) [s].
        solvers: Replacement solvers (e.g. generated twins); default IPOPT, and the
            controller of ``generated_tick``.
        generated_tick: The controller's tick when ``solvers.qp_data`` is None (see
            :func:`prepared_controller`): default the one-call generated tick where a C
            compiler exists, else the symbolic condensed QP + ProxSuite.
        generated_steps: The Pinocchio engine's RK4 sub-steps (see
            :func:`~phasewalk.sim.engine.make_engine`): default the generated sub-step where
            a C compiler exists, else Pinocchio's RK4 from Python.

    Raises:
        PhasewalkError: If planning or trajectory generation fails (bad problem), or the initial
            state is unreachable.
    """
    biped = biped if biped is not None else load_biped(problem.urdf_path())
    solvers = solvers if solvers is not None else Solvers()
    nominal_plan = terrain_plan(problem, biped).plan
    nominal = generate(nominal_plan, biped, problem.trajectory, solver=solvers.algorithm2)
    on = (problem.simulation.replan and problem.replanning.strategy is not ReplanStrategy.NONE
          if replan_on is None else replan_on)
    sup = Replanner(problem, biped, nominal_plan, nominal, enabled=on, solvers=solvers)
    controller = prepared_controller(biped, problem, nominal, solvers.qp_data, generated_tick)
    engine = make_engine(problem, biped, nominal_plan, generated_steps)
    watched = sup if progress is None else _Progress(sup, progress, nominal_plan.t_end)
    with collector_paused():
        result = simulate(problem, nominal, plan=nominal_plan, biped=biped, supervisor=watched,
                          duration=duration, controller=controller, engine=engine)
    bundle = _align(result.t, np.asarray(sup.times), np.asarray(sup.regions))
    # A re-plan's second hand-over (the rest of its horizon) is not a new re-plan: its time is
    # the record's rest_time.
    kept = [e for e in result.events
            if not (e.kind is EventKind.REPLAN and e.data.get("completion", 0.0) == 1.0)]
    events = tuple(sorted((*kept, *sup.events), key=lambda e: e.time))
    result = dataclasses.replace(result, bundle=bundle, events=events)
    r = problem.replanning
    return Walk(problem, biped, nominal_plan, nominal, result, tuple(sup.replans), on,
                r.latency_model, r.latency, np.asarray(sup.tick_times), tuple(sup.judges))


def prepared_controller(biped: Biped, problem: Problem, nominal: NominalTrajectory,
                        qp_data: Mapping[Stance, ca.Function] | None = None,
                        generated_tick: bool | None = None) -> Controller:
    """The tracking controller with both stances' QPs built and initialized (one solve each
    at a pre-impact state of the nominal), so that no tick of the loop builds one.

    Args:
        biped: The robot.
        problem: Its control settings.
        nominal: The nominal outputs (the warm-up states).
        qp_data: Replacement Functions per stance (``Controller``'s ``qp_data``); when given,
            ``generated_tick`` is ignored.
        generated_tick: Without ``qp_data``: True for the one-call generated tick
            (:func:`~phasewalk.tickgen.generated_ticks`: references, condensed QP data and
            its Goldfarb-Idnani solve in one C call), False for the symbolic condensed QP +
            ProxSuite; None (default) for the generated tick where a C compiler exists and
            the symbolic one, logged, where it does not or compiling fails.

    Raises:
        ControlError: If such a solve fails.
        CodegenError: If ``generated_tick`` is True and the tick cannot be compiled.
    """
    if qp_data is None and generated_tick is not False:
        qp_data = _generated_ticks(biped, problem, required=generated_tick is True)
    controller = Controller(biped, problem.control, qp_data=qp_data)
    reference = StepReference(nominal, nominal.plan)
    for stance in Stance:
        rec = next((r for r in nominal.steps if r.stance is stance), nominal.steps[0])
        step = next(s for s in nominal.plan.steps if s.index == rec.index)
        p, dp, ddp = reference(step, rec.t_end - 1e-3)
        controller.qp(stance).solve(rec.q, rec.v_minus, p, dp, ddp)
    return controller


def _generated_ticks(biped: Biped, problem: Problem, required: bool
                     ) -> Mapping[Stance, ca.Function] | None:
    """The one-call ticks for ``problem.control`` (compiled once, cached by source digest), or
    None (logged) when there is no C compiler or compiling fails and ``required`` is False."""
    from phasewalk.codegen import compiled_or_fallback
    from phasewalk.tickgen import generated_ticks

    return compiled_or_fallback(lambda: generated_ticks(biped, problem.control),
                                required=required, what="the generated tick",
                                fallback="the controller runs the symbolic condensed QP + "
                                         "ProxSuite", log=_LOG)


@contextlib.contextmanager
def collector_paused() -> Iterator[None]:
    """Python's cyclic garbage collector off while a control loop runs (on again after it).

    Objects without reference cycles are freed as before; a collection pass landing inside a
    tick cost that tick 40–180 µs (generation 0) or 1.6 ms (generation 1), measured in the
    Section 7.3 walk, where the tick budget is 200 µs. A loop creates little cyclic garbage,
    which the first collection after it frees.
    """
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def _align(t: np.ndarray, times: np.ndarray, regions: np.ndarray) -> np.ndarray:
    """The supervisor's region at each logged tick (it runs once per tick, before logging)."""
    if len(times) == 0:
        return np.full(len(t), -1)
    idx = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 1)
    return regions[idx].astype(int)


@dataclass(slots=True)
class _Progress:
    """Wraps a supervisor to report progress about once per simulated 0.25 s."""

    inner: Replanner
    report: Callable[[float, float], None]
    total: float
    _next: float = 0.0

    def __call__(self, state: TickState) -> Retarget | None:
        if state.t >= self._next:
            self.report(state.t, self.total)
            self._next = state.t + 0.25
        return self.inner(state)
