r"""The run-time re-planning supervisor of Fig. 2: classify, detect, re-plan, adopt, hand over.

At every control tick the :class:`Replanner` supervisor classifies the measured CoM state —
the hip position and velocity, as in the paper, shifted by the robot's CoM offset δ that the
hip references were built with (``NominalTrajectory.com_state``) — with the hybrid automaton
H_PSP against B(ε)
and R of the current step, and records the region.

When it re-plans. The paper sends measured states to the planner "when a disturbance is
detected". Tracking transients (the Section 7 initial errors, the velocity jumps of every
impact, which Algorithm 2 only minimizes) are the controller's business: the plan is not
re-designed for them. An impulsive disturbance is detected as a jump of the hip velocity between
control ticks that the previous ticks do not explain: with Δv_i = v_H(t_i) − v_H(t_{i−1}),

    ‖Δv_i − Δv_{i−1}‖ > detection_threshold

within one step (a push of 0.2 m/s gives 0.2 m/s; smooth tracking at K_P = 400, K_D = 40
gives a few mm/s). The tick of a detected jump does not become the trend the next tick is
compared with (a velocity step would otherwise be read as +J and then as −J). After a
detection, a state outside R triggers the problem's re-planning
strategy (:func:`~phasewalk.planner.replan`). The re-plan starts from the nominal CoM state at
that instant plus the detected velocity jump — the disturbance, as the pushed state of
Section 7.3 is defined — and not from the raw measurement: the tracking error present before
the push (large laterally under the ``enforced`` contact model, where the sole's centre of
pressure saturates) remains the controller's to remove, and is not written into new footholds.
The new plan passes through that state,
Algorithm 2 regenerates the affected steps from the current nominal outputs of step k (so p
stays C¹ and the commanded torque changes only by what the new reference requires).

Hand-over and latency. The re-plan itself is computed on the re-planning path
(:mod:`phasewalk.sim.replan_path`: the NLP, the candidates and the adoption check, in two timed
parts). Nothing is built inside a tick: the NLP, the Algorithm 2 solvers, the controller's QPs
and the one reference Function (:func:`~phasewalk.trajectory.step_outputs`) exist before the
loop starts; a new reference is new numbers. The references take effect in simulated time
``replanning.latency`` after the
detection (``latency_model = "fixed"``, an assumed computer: the whole horizon at once) or after
the measured wall time of the first part (``"measured"``), the rest of the horizon when its
own wall time has passed too (at the latest when the walk enters a step it covers). Until
then the references in effect run, and under the fixed latency the re-plan's first step starts
at the instant it takes effect (on its own CoM flow, :mod:`phasewalk.sim.replan_path`): the
regenerated swing and trunk curves start from the references in effect then, so p has no jump at the
hand-over (started at the detection, the swing reference jumped 5 mm at a 10 ms latency and
`push_recovery`'s moved foot landed 14–16 mm off its foothold; issue 13). A re-plan whose step k
has already ended (its foot landed) when it would take effect is dropped: it would move a
foot that is down; the walk goes on with the plan in effect (a REPLAN_FAILED event says so,
with the numbers). Every re-plan (:class:`ReplanRecord`) keeps its detection time, the
latency used and both wall times. A failed re-plan keeps the previous plan and is recorded as
an event.

With ``replanning.adoption = "predicted"`` a detected jump whose state R still admits is
re-planned for as well when the plan in effect, predicted from the measured state
(:func:`~phasewalk.sim.prospects.predict`, once per jump), takes a hip or knee joint past its
limit before its CoM leaves the legs' reach (:func:`doomed`): R is the reduced model's, and
admits lateral pushes the robot does not survive (README, *R against the measured push map*);
waiting for the state to leave R re-plans 250–400 ms later or not before the next step. When
nothing is adopted then, the jump is kept for the re-plan when the state leaves R. The
prediction is on the re-planning path (detection → references), not the control tick's: each
is recorded in ``judges`` (:class:`~phasewalk.sim.replan_record.JudgeRecord`, its wall and
thread CPU time) and left out of ``tick_times``; when it triggers a re-plan its time is part of
that re-plan's computation (``compute_time``, the record's ``wall_first``). The
supervisor re-plans
again, from the measured CoM state, once in each of the :data:`FOLLOW_UP_STEPS` steps after a
disturbed one when the state is outside R (no new jump needed; its events say "follow-up").
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from phasewalk.model.biped import Biped
from phasewalk.planner.automaton import Automaton, Classification, Region
from phasewalk.planner.keyframes import Plan
from phasewalk.planner.replan import ReplanSolver
from phasewalk.problem import Adoption, Problem, ReplanStart, ReplanStrategy, ReplanTrigger
from phasewalk.sim import adoption
from phasewalk.sim.adoption import AdoptionRule
from phasewalk.sim.monitor import TickMonitor, TickView, monitor_function
from phasewalk.sim.prospects import Prospect, predict
from phasewalk.sim.reference import Retarget, StepReference, TickState
from phasewalk.sim.replan_path import AUTO_CANDIDATES, FIRST_STEPS, FULL_CHECKS, ReplanPath
from phasewalk.sim.replan_record import JudgeRecord, Pending, ReplanRecord, Solvers
from phasewalk.sim.result import Event, EventKind
from phasewalk.trajectory import NominalTrajectory

_OUTSIDE = Region.OUTSIDE.value

__all__ = ["AUTO_CANDIDATES", "FIRST_STEPS", "FOLLOW_UP_DELAY", "FOLLOW_UP_STEPS", "FULL_CHECKS",
           "JudgeRecord", "ReplanRecord", "Replanner", "Solvers", "doomed"]

FOLLOW_UP_STEPS = 3
"""Steps after a disturbed one in which the judged supervisor re-plans again, once per step,
from the measured CoM state when it leaves R (no new jump needed): a push that the re-plan
at its detection did not catch (none found, declined) drifts the CoM off the orbit over the
next steps and ends the walk 0.5–1.8 s later."""
FOLLOW_UP_DELAY = 0.05
"""Least time after a landing before a follow-up re-plan [s] (the measured state right after
an impact carries its transient)."""


def doomed(keep: Prospect) -> bool:
    """Whether the plan in effect's prospect from the measured state is a fall foretold: its
    predicted CoM leaves the legs' reach within the window, with a hip or knee joint past its
    limit before that (``joint_margin`` < 0)."""
    return bool(np.isfinite(keep.reach) and keep.joint_margin < 0.0)


@dataclass(slots=True)
class Replanner:
    """The run-time supervisor of Fig. 2 (module docstring): classify, detect, re-plan.

    Args:
        problem: Robustness, re-planning and latency settings.
        biped: The robot.
        plan: The plan in effect.
        nominal: Its nominal outputs.
        enabled: Whether to re-plan (classification is recorded either way).
        solvers: The re-planning NLP's and Algorithm 2's solvers (default IPOPT).
        rule: When a re-plan is adopted over the plan in effect (:mod:`phasewalk.sim.adoption`).

    Attributes:
        tick_times: Wall time of each tick call less the re-planning path's computation in
            it (a re-plan, ``compute_time``, and a judged jump's prediction) [s].
        compute_time: The last tick's re-plan computation [s] (0 without one; with the
            judged prediction that triggered it).
        judges: The judged jumps' predictions, in order (module docstring).
    """

    problem: Problem
    biped: Biped
    plan: Plan
    nominal: NominalTrajectory
    enabled: bool = True
    solvers: Solvers = field(default_factory=Solvers)
    automaton: Automaton = field(init=False)
    times: list[float] = field(default_factory=list)
    regions: list[int] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    replans: list[ReplanRecord] = field(default_factory=list)
    tick_times: list[float] = field(default_factory=list)
    compute_time: float = 0.0
    judges: list[JudgeRecord] = field(default_factory=list)
    rule: AdoptionRule = field(default_factory=lambda: adoption.DEFAULT_RULE)
    _path: ReplanPath = field(init=False)
    _pending: Pending | None = None
    _prev_v: np.ndarray | None = None
    _prev_dv: np.ndarray | None = None
    _prev_step: int = -1
    _jump: np.ndarray | None = None
    _resting: bool = False
    _monitor_fns: dict[int, ca.Function] = field(default_factory=dict)
    _monitor: TickMonitor | None = None
    _monitor_of: tuple[Automaton, NominalTrajectory] | None = None
    _disturbed: int = -1
    _followed: set[int] = field(default_factory=set)
    _entered: tuple[int, float] = (-1, 0.0)
    _judged: bool = False
    _judge_time: float = 0.0

    def __post_init__(self) -> None:
        self.automaton = Automaton.from_plan(self.plan, self.problem.robustness)
        # the per-tick classification and detection of every plan length a re-plan can have
        self._monitor_fns = {n: monitor_function(n) for n in range(1, len(self.plan.steps) + 1)}
        self._observer()
        self._path = ReplanPath(self.problem, self.biped, self.events, self.rule)
        if self.enabled:  # everything a re-plan solves with exists before the loop starts
            self._path.build(self.solvers)
            self._path.warm_up(self.plan, self.nominal)

    @property
    def last_prospects(self) -> tuple[Prospect, Prospect] | None:
        """The plan in effect's and the last weighed candidate's prospects (None before)."""
        return self._path.last_prospects

    @property
    def last_choice(self) -> str:
        """The text of the last adopted candidate's choice ("" before one)."""
        return self._path.last_choice

    @property
    def last_data(self) -> dict[str, float]:
        """The numbers of the last adopted candidate's choice (event data)."""
        return self._path.last_data

    @property
    def pending(self) -> Pending | None:
        """The adopted re-plan whose references are not yet handed over (its record, e.g.
        ``wall_first``), or None."""
        return self._pending

    @property
    def _solvers(self) -> dict[tuple[ReplanStrategy, int], ReplanSolver]:
        """The re-planning NLPs per (strategy, H) (empty when re-planning is off)."""
        return self._path.solvers

    def __call__(self, state: TickState) -> Retarget | None:
        """Classify the measured CoM state; re-plan after a disturbance that left R; hand
        over a computed re-plan once its latency has passed. The wall time of the call, less
        the re-planning path's computation (a re-plan's, a judged jump's prediction), is
        appended to ``tick_times``."""
        t0 = time.perf_counter()
        self.compute_time, self._judge_time = 0.0, 0.0
        reply = self._tick(state, t0)
        # a re-plan's compute_time holds the prediction that triggered it; without a re-plan
        # the prediction is still the re-planning path's, not the tick's
        path = self.compute_time if self.compute_time > 0.0 else self._judge_time
        self.tick_times.append(max(time.perf_counter() - t0 - path, 0.0))
        return reply

    def _tick(self, state: TickState, t0: float) -> Retarget | None:
        view = self._observe(state)
        self.times.append(state.t)
        self.regions.append(view.region)
        if self._pending is not None:
            return self._deliver(state)
        by_r = (view.region == _OUTSIDE
                or self.problem.replanning.trigger is ReplanTrigger.DETECTION)
        if self._jump is not None:
            self._disturbed = max(self._disturbed, state.step)
        if self._entered[0] != state.step:
            self._entered = (state.step, state.t)
        if not self.enabled or view.finished:
            return None
        go = ((by_r or self._doomed_jump(state)) if self._jump is not None
              else self._follow_up(state, view.region))
        if not go:
            return None
        assert self._monitor is not None
        c = self._monitor.classification(view)
        tc = time.perf_counter()
        judged = self._judge_time  # the prediction that triggered it, if any
        follow, n_events, jump = self._jump is None, len(self.events), self._jump
        self._pending = self._replan(state, c, t0)
        if self._pending is None and not follow and not by_r:
            # re-planned for on the prediction, nothing adopted: the jump stays, for the
            # re-plan when the state leaves R (seed-1 random push 18 is saved there)
            self._jump, self._judged = jump, True
        if follow:  # its events say so (FOLLOW_UP_STEPS)
            self.events[n_events:] = [dataclasses.replace(
                e, text=f"follow-up {e.text}", data={**e.data, "follow_up": 1.0})
                for e in self.events[n_events:]]
            if self._pending is not None:
                pend = self._pending
                pend.first, pend.full = (dataclasses.replace(
                    ret, text=f"follow-up {ret.text}",
                    data={**(ret.data or {}), "follow_up": 1.0})
                    for ret in (pend.first, pend.full))
        self.compute_time = time.perf_counter() - tc + judged
        return self._deliver(state) if self._pending is not None else None

    def _doomed_jump(self, state: TickState) -> bool:
        """Whether a detected jump inside R is re-planned for all the same (module docstring):
        judged adoption, once per jump, the plan in effect predicted :func:`doomed`. Called
        with a jump detected and re-planning on."""
        if self._judged or self.problem.replanning.adoption is not Adoption.PREDICTED:
            return False
        self._judged = True
        return self._judge(state)

    def _judge(self, state: TickState) -> bool:
        """The plan in effect predicted from the measured state, :func:`doomed`; timed into
        ``_judge_time`` and recorded in ``judges``."""
        tc, cc = time.perf_counter(), time.thread_time()
        h_max = max((h for _, h in self._solvers), default=self.problem.replanning.horizon)
        keep = predict(self.biped, self.problem.control, self.plan,
                       StepReference(self.nominal, self.plan), state.step, state.t, state.q,
                       state.v, h_max + 2, self.nominal.com_offset,
                       functions=self._path.prediction)
        self._judge_time, cpu = time.perf_counter() - tc, time.thread_time() - cc
        self._path.judged = (state.t, keep)  # the check's own prediction of it (the same call)
        verdict = doomed(keep)
        self.judges.append(JudgeRecord(float(state.t), state.step, self._judge_time, cpu,
                                       verdict))
        return verdict

    def _follow_up(self, state: TickState, region: int) -> bool:
        """Whether to re-plan again without a new jump (:data:`FOLLOW_UP_STEPS`): judged
        adoption, outside R, in one of the steps after a disturbed one, once per step, at
        least :data:`FOLLOW_UP_DELAY` after the step began."""
        r = self.problem.replanning
        return (r.adoption is Adoption.PREDICTED and region == _OUTSIDE
                and 0 < self._disturbed < state.step <= self._disturbed + FOLLOW_UP_STEPS
                and state.step not in self._followed
                and state.t >= self._entered[1] + FOLLOW_UP_DELAY)

    def _replan(self, state: TickState, c: Classification, t0: float) -> Pending | None:
        """Compute a re-plan now (timed); it takes effect when :meth:`_deliver` says so."""
        k, r = state.step, self.problem.replanning
        # The reference the simulator tracks in step k (extended outside its window after an
        # early or late landing): the nominal CoM there, plus the detected jump.
        p_ref, dp_ref, _ = self.nominal.step_reference(k, state.t)
        if self._jump is None:  # a follow-up re-plan (FOLLOW_UP_STEPS)
            self._followed.add(k)
            start = self.nominal.com_state(state.q, state.v)
        elif r.start is ReplanStart.MEASURED:
            start = self.nominal.com_state(state.q, state.v)
        else:
            start = np.r_[p_ref[0:3] + self.nominal.com_offset, dp_ref[0:3] + self._jump]
        follow_up, self._jump, self._judged = self._jump is None, None, False
        return self._path.replan(state, c, t0, self.plan, self.nominal, start, p_ref[6:9],
                                 follow_up=follow_up)

    def _deliver(self, state: TickState) -> Retarget | None:
        """The pending re-plan's references once their time has come (module docstring)."""
        pend = self._pending
        assert pend is not None
        rec = pend.record
        if not pend.delivered:
            if state.step != rec.step:  # step k ended before the re-plan took effect
                self._pending = None
                self.replans.append(dataclasses.replace(rec, applied=False))
                left = self.plan.step_at(rec.time).t_end - rec.time
                self.events.append(Event(
                    state.t, EventKind.REPLAN_FAILED,
                    f"re-plan of step {rec.step} dropped: its foot landed "
                    f"{1e3 * (state.t - rec.time):.1f} ms after the detection at t = "
                    f"{rec.time:.4f} s (planned: {1e3 * left:.1f} ms), before the latency of "
                    f"{1e3 * rec.latency:.2f} ms passed; the plan in effect continues", rec.step,
                    {"latency": rec.latency, "detected": rec.time, "landed": state.t,
                     "planned_time_left": left}))
                return None
            if state.t < pend.ready_first - 1e-12:
                return None
            pend.delivered = True
            # The new reference changes the commanded acceleration at once, and the controller
            # may saturate while it takes it up: the detector rests until the next touchdown,
            # so that neither is taken for a new disturbance.
            self._prev_v = self._prev_dv = None
            self._resting = True
            self.plan = rec.plan
            self.automaton = pend.automaton
            self.replans.append(rec)
            if state.t < pend.ready_full - 1e-12:
                self.nominal = pend.first_nominal
                return pend.first
            self._pending = None
            self.nominal = pend.full_nominal
            self.replans[-1] = dataclasses.replace(rec, rest_time=state.t)
            return pend.full
        if state.t < pend.ready_full - 1e-12 and pend.first.reference.has_step(state.step):
            return None
        self._pending = None
        self.nominal = pend.full_nominal
        self.replans[-1] = dataclasses.replace(rec, rest_time=state.t)
        return dataclasses.replace(pend.full, data={**(pend.full.data or {}), "completion": 1.0})

    def _observer(self) -> TickMonitor:
        """The monitor of the automaton and nominal in effect (a new one after a hand-over,
        with the detector's memory carried over)."""
        mon, now = self._monitor, (self.automaton, self.nominal)
        if mon is not None and self._monitor_of is not None and \
                self._monitor_of[0] is now[0] and self._monitor_of[1] is now[1]:
            return mon
        n = len(self.automaton.domains)
        fn = self._monitor_fns.get(n)
        if fn is None:  # a plan length not foreseen: built now, once
            fn = self._monitor_fns[n] = monitor_function(n)
        new = TickMonitor(fn, self.automaton, self.nominal.com_offset,
                          self.problem.replanning.detection_threshold)
        if mon is not None:
            new.carry(mon)
        self._monitor, self._monitor_of = new, now
        return new

    def _observe(self, state: TickState) -> TickView:
        """Classify the measured CoM state and run the impulsive-disturbance detector (module
        docstring) in one native call (:mod:`phasewalk.sim.monitor`); keeps the estimated
        jump."""
        mon = self._observer()
        if state.step != self._prev_step:
            self._prev_v, self._prev_dv, self._prev_step = None, None, state.step
            self._jump, self._resting, self._judged = None, False, False
        mon.forget(self._prev_v is None, self._prev_dv is None)
        view = mon(state.t, state.q, state.v, not self._resting)
        if not self._resting:
            self._prev_v, self._prev_dv = mon.previous
            if view.jumped:
                jump = np.array(view.jump)
                self._judged = False  # a new jump: judged again
                self._jump = jump if self._jump is None else self._jump + jump
        return view


