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

Latency. A re-plan is computed in two parts, each timed on the wall clock: first the NLP,
the plan and Algorithm 2 for the re-planned step and the next (what the robot needs before
its second landing), then Algorithm 2 for the rest of the horizon. Nothing is built inside a
tick: the NLP, the Algorithm 2 solvers, the controller's QPs and the one reference Function
(:func:`~phasewalk.trajectory.step_outputs`) exist before the loop starts; a new reference is
new numbers. The references take effect in simulated time ``replanning.latency`` after the
detection (``latency_model = "fixed"``, an assumed computer: the whole horizon at once) or after
the measured wall time of the first part (``"measured"``), the rest of the horizon when its
own wall time has passed too (at the latest when the walk enters a step it covers). Until
then the references in effect run, and under the fixed latency the re-plan's first step starts
at the instant it takes effect (on its own CoM flow, :func:`_from_adoption`): the regenerated
swing and trunk curves start from the references in effect then, so p has no jump at the
hand-over (started at the detection, the swing reference jumped 5 mm at a 10 ms latency and
`push_recovery`'s moved foot landed 14–16 mm off its foothold; issue 13). A re-plan whose step k
has already ended (its foot landed) when it would take effect is dropped: it would move a
foot that is down; the walk goes on with the plan in effect (a REPLAN_FAILED event says so,
with the numbers). Every re-plan (:class:`ReplanRecord`) keeps its detection time, the
latency used and both wall times. A failed re-plan keeps the previous plan and is recorded as
an event.

Adoption (``replanning.adoption``). With ``"predicted"`` (the default) a computed re-plan is
adopted only when it is predicted to do better on the full-order robot than the plan in effect
(:mod:`phasewalk.sim.prospects`, from the measured state, over the steps it changes and the
next two; the rule is :mod:`phasewalk.sim.adoption`'s); a declined re-plan is an event with
both predictions. The candidates weighed (:mod:`phasewalk.sim.candidates`) are the configured
NLPs' re-plans, and, when judged, the same with their lateral feet re-placed from the disturbed
lateral state (:mod:`phasewalk.planner.recapture`) and the plan in effect's footholds re-timed
through the disturbed state with lateral capture. All are built (an NLP or Algorithm 1 each);
those whose pre-impact poses are out of reach are dropped, the rest ranked by the reduced
model (:func:`~phasewalk.sim.candidates.capture_residual`: how far the measured CoM's PIPM flow
about their feet ends from the plan's orbit) and checked best first, at most
:data:`FULL_CHECKS` of them (Algorithm 2 and two predictions each); the first that passes is
adopted (``strategy = "auto"``: the strategies' own re-plans are all checked first, the best
adopted if it passes). ``"always"`` adopts every
re-plan (the paper's supervisor). The re-plan starts from the nominal CoM plus the detected
jump, or from the measured CoM state (``replanning.start = "measured"``). With ``"predicted"`` the supervisor re-plans
again, from the measured CoM state, once in each of the :data:`FOLLOW_UP_STEPS` steps after a
disturbed one when the state is outside R (no new jump needed; its events say "follow-up").

Where in the step the push lands decides what a re-plan can do: the current swing-ankle
position (nominal, like the CoM start) goes to the NLP, whose swing-reach constraint limits
the move of foot k+1 and the advance of the landing by the swing time left
(``replanning.swing_speed_max``, or the speed the nominal swing needs if that is more). Early
in a step the strategy re-designs foot k+1 and the switch; late in a swing foot k+1 and the
landing stay (nearly) put and the quantities of step k+1 absorb the push (its apex velocity,
and its surface for COM_SURFACE), or, if they cannot within their bounds, the re-plan is
infeasible and the walk keeps its plan. The Section 7.3 push at x = 0.7 m lands 86 % through
step 3, 75 ms before the landing, with the swing ankle 0.21 m from its foothold: the late
case.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from phasewalk.exceptions import PhasewalkError
from phasewalk.model.biped import Biped
from phasewalk.planner.automaton import Automaton, Classification, Region
from phasewalk.planner.keyframes import Plan
from phasewalk.planner.replan import ReplanSolver
from phasewalk.problem import (
    Adoption,
    LatencyModel,
    Problem,
    ReplanStart,
    ReplanStrategy,
    ReplanTrigger,
    Stance,
)
from phasewalk.sim import adoption
from phasewalk.sim.adoption import AdoptionRule
from phasewalk.sim.candidates import (Candidate, candidates, capture_residual,
                                      unreachable_landing)
from phasewalk.sim.monitor import TickMonitor, TickView, monitor_function
from phasewalk.sim.prospects import Prospect, predict
from phasewalk.sim.reference import Retarget, StepReference, TickState
from phasewalk.sim.result import Event, EventKind
from phasewalk.trajectory import NominalTrajectory, algorithm2, complete, regenerate
from phasewalk.trajectory.algorithm2 import Algorithm2

_OUTSIDE = Region.OUTSIDE.value

__all__ = ["AUTO_CANDIDATES", "FIRST_STEPS", "FOLLOW_UP_DELAY", "FOLLOW_UP_STEPS", "FULL_CHECKS",
           "ReplanRecord", "Replanner", "Solvers"]

_LOG = logging.getLogger(__name__)
AUTO_CANDIDATES = ((ReplanStrategy.KEYFRAME, 1), (ReplanStrategy.COM_SURFACE, 1),
                   (ReplanStrategy.COM_SURFACE, 2))
"""(strategy, H) the supervisor chooses among under ``replanning.strategy = "auto"``."""
FULL_CHECKS = 2
"""Candidates (the reduced model's best first) taken through Algorithm 2 and the full-order
check at a re-plan, besides ``strategy = "auto"``'s own NLPs (each costs Algorithm 2 over
H + 3 steps, more when its swing fails, and two predictions)."""
FOLLOW_UP_STEPS = 3
"""Steps after a disturbed one in which the judged supervisor re-plans again, once per step,
from the measured CoM state when it leaves R (no new jump needed): a push that the re-plan
at its detection did not catch (none found, declined) drifts the CoM off the orbit over the
next steps and ends the walk 0.5–1.8 s later."""
FOLLOW_UP_DELAY = 0.05
"""Least time after a landing before a follow-up re-plan [s] (the measured state right after
an impact carries its transient)."""
FIRST_STEPS = 2
"""Steps regenerated before a re-plan's first references are ready: the re-planned one and
the next."""


@dataclass(frozen=True, slots=True)
class Solvers:
    """Replacement solvers of the loop (e.g. generated twins, ``phasewalk.codegen.Pipeline``).

    Attributes:
        replan: The re-planning NLP's solver Function for the problem's H and strategy, or a
            plugin name.
        algorithm2: Algorithm 2's solver Function per stance, or a plugin name.
        qp_data: The controller's QP data per stance, or None for ``run_walk``'s default
            (the one-call generated tick where a C compiler exists, else the symbolic
            condensed QP; ``sim.walk.prepared_controller``).
    """

    replan: str | ca.Function = "ipopt"
    algorithm2: str | Mapping[Stance, ca.Function] = "ipopt"
    qp_data: Mapping[Stance, ca.Function] | None = None


@dataclass(frozen=True, slots=True)
class ReplanRecord:
    """One re-planning event.

    Attributes:
        time: When the disturbance was detected outside R [s].
        step: Step index k at that time.
        latency: Simulated time from detection to the first references taking effect (the
            latency used) [s].
        wall_first: Wall time from detection to the references of the re-planned step and the
            next (NLP, plan, Algorithm 2 for both) [s].
        wall_rest: Wall time of Algorithm 2 for the rest of the horizon [s].
        cost: Optimal cost of the re-planning NLP.
        plan: The new plan.
        applied: Whether it took effect (False: step k ended before its latency passed).
        rest_time: When the rest of the horizon's references took effect [s] (NaN if never).
    """

    time: float
    step: int
    latency: float
    wall_first: float
    wall_rest: float
    cost: float
    plan: Plan
    applied: bool = True
    rest_time: float = float("nan")


@dataclass(slots=True)
class _Pending:
    """A computed re-plan waiting for its latency to pass."""

    record: ReplanRecord
    first: Retarget
    full: Retarget
    first_nominal: NominalTrajectory
    full_nominal: NominalTrajectory
    automaton: Automaton
    ready_first: float
    ready_full: float
    delivered: bool = False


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
    _solvers: dict[tuple[ReplanStrategy, int], ReplanSolver] = field(default_factory=dict)
    _algorithm2: dict[Stance, Algorithm2] = field(default_factory=dict)
    compute_time: float = 0.0
    last_prospects: tuple[Prospect, Prospect] | None = None
    last_choice: str = ""
    last_data: dict[str, float] = field(default_factory=dict)
    rule: AdoptionRule = field(default_factory=lambda: adoption.DEFAULT_RULE)
    _pending: _Pending | None = None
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

    def __post_init__(self) -> None:
        self.automaton = Automaton.from_plan(self.plan, self.problem.robustness)
        # the per-tick classification and detection of every plan length a re-plan can have
        self._monitor_fns = {n: monitor_function(n) for n in range(1, len(self.plan.steps) + 1)}
        self._observer()
        r = self.problem.replanning
        if self.enabled:  # everything a re-plan solves with exists before the loop starts
            g = self.problem.planner.gravity
            if r.strategy is ReplanStrategy.AUTO:
                self._solvers = {(st, h): ReplanSolver(h, st, g) for st, h in AUTO_CANDIDATES}
            else:
                self._solvers = {(r.strategy, r.horizon): ReplanSolver(
                    r.horizon, r.strategy, g, self.solvers.replan)}
            self._algorithm2 = {stance: algorithm2(self.biped, stance, self.solvers.algorithm2)
                                for stance in Stance}
            self._warm_up()

    def _warm_up(self) -> None:
        """One dry re-plan of the undisturbed nominal in the middle of its second step, on
        the path :meth:`_replan` takes (NLP, plan, Algorithm 2, references, the adoption
        check's predictions, the rest of the horizon): every Function those build on first
        use exists, and every solver (a generated twin's code and work memory) has run once,
        before the loop starts (measured: the first call of a generated re-planning NLP took
        66 ms, later ones 1 ms). The solvers' warm starts are dropped after it, so the walk's
        first re-plan starts as without it; a failing warm-up is only logged."""
        nominal, r = self.nominal, self.problem.replanning
        rec = nominal.steps[min(1, len(nominal.steps) - 1)]
        t = 0.5 * (rec.t_start + rec.t_end)
        p, dp, _ = nominal.step_reference(rec.index, t)
        start = nominal.com_state(p[0:3], dp[0:3])
        judged = r.strategy is ReplanStrategy.AUTO or r.adoption is Adoption.PREDICTED
        h_max = max(h for _, h in self._solvers)
        n_first = max(FIRST_STEPS, h_max + 3 if judged else 0)
        adopt = t + (r.latency if r.latency_model is LatencyModel.FIXED else 0.0)
        a2 = self._algorithm2
        for (strategy, h), solver in self._solvers.items():
            settings = dataclasses.replace(r, strategy=strategy, horizon=h)
            try:
                result = solver.solve(self.plan, self.problem.planner, settings, t, start,
                                      step=rec.index, swing_foot=p[6:9])
                result = dataclasses.replace(result, plan=_from_adoption(result.plan, adopt))
                first = regenerate(nominal, result.plan, self.biped, from_step=rec.index,
                                   solver=a2, steps=n_first)
                ref = StepReference(first, result.plan)
                if judged:
                    q, v = self.biped.solve_inverse_kinematics(rec.stance, p, dp,
                                                               rec.stance_ankle)
                    args = (rec.index, t, q, v, h_max + 2, nominal.com_offset)
                    for pl, rf in ((self.plan, StepReference(nominal, self.plan)),
                                   (result.plan, ref)):
                        predict(self.biped, self.problem.control, pl, rf, *args)
                        predict(self.biped, self.problem.control, pl, rf, *args,
                                rollout=False, error=False)
                complete(first, self.biped, solver=a2, previous=nominal)
            except PhasewalkError as e:
                _LOG.debug("warm-up re-plan (%s, H = %d) failed: %s", strategy.value, h, e)
            finally:
                solver.forget()

    def __call__(self, state: TickState) -> Retarget | None:
        """Classify the measured CoM state; re-plan after a disturbance that left R; hand
        over a computed re-plan once its latency has passed. The wall time of the call, less
        a re-plan's own computation, is appended to ``tick_times``."""
        t0 = time.perf_counter()
        self.compute_time = 0.0
        reply = self._tick(state, t0)
        self.tick_times.append(max(time.perf_counter() - t0 - self.compute_time, 0.0))
        return reply

    def _tick(self, state: TickState, t0: float) -> Retarget | None:
        view = self._observe(state)
        self.times.append(state.t)
        self.regions.append(view.region)
        if self._pending is not None:
            return self._deliver(state)
        trigger = (view.region == _OUTSIDE
                   or self.problem.replanning.trigger is ReplanTrigger.DETECTION)
        if self._jump is not None:
            self._disturbed = max(self._disturbed, state.step)
        if self._entered[0] != state.step:
            self._entered = (state.step, state.t)
        if not (self.enabled and trigger and not view.finished
                and (self._jump is not None or self._follow_up(state, view.region))):
            return None
        assert self._monitor is not None
        c = self._monitor.classification(view)
        tc = time.perf_counter()
        follow, n_events = self._jump is None, len(self.events)
        self._pending = self._replan(state, c, t0)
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
        self.compute_time = time.perf_counter() - tc
        return self._deliver(state) if self._pending is not None else None

    def _follow_up(self, state: TickState, region: int) -> bool:
        """Whether to re-plan again without a new jump (:data:`FOLLOW_UP_STEPS`): judged
        adoption, outside R, in one of the steps after a disturbed one, once per step, at
        least :data:`FOLLOW_UP_DELAY` after the step began."""
        r = self.problem.replanning
        return (r.adoption is Adoption.PREDICTED and region == _OUTSIDE
                and 0 < self._disturbed < state.step <= self._disturbed + FOLLOW_UP_STEPS
                and state.step not in self._followed
                and state.t >= self._entered[1] + FOLLOW_UP_DELAY)

    def _replan(self, state: TickState, c: Classification, t0: float) -> _Pending | None:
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
        self._jump = None
        # The references in effect run until the re-plan takes effect (fixed latency): its
        # outputs start there, from them (module docstring).
        adopt = state.t + (r.latency if r.latency_model is LatencyModel.FIXED else 0.0)
        a2 = self._algorithm2
        auto = r.strategy is ReplanStrategy.AUTO
        judged = auto or r.adoption is Adoption.PREDICTED
        # what the robot needs before its second landing, and what the adoption check looks
        # at (the steps a re-plan changes and the next two)
        h_max = max(h for _, h in self._solvers)
        n_first = max(FIRST_STEPS, h_max + 3 if judged else 0)
        errors: list[str] = []
        built = candidates(self._solvers, self.plan, self.problem.planner, r, state.t, start, k,
                           p_ref[6:9], judged, errors,
                           ground=self.nominal.ground if len(self.nominal.ground) else None,
                           sole_length=self.biped.foot.length)
        chosen: tuple[Candidate, NominalTrajectory, StepReference] | None = None
        if judged:  # every candidate built (cheap), then checked best first (module docstring)
            com = self.nominal.com_state(state.q, state.v)
            ranked = []
            for i, cand in enumerate(built):
                why = unreachable_landing(self.biped, cand.plan, k, n_first,
                                          self.nominal.com_offset,
                                          self.problem.trajectory.min_touchdown_speed)
                if why is not None:
                    errors.append(f"{cand.name}: {why}")
                    continue
                ranked.append((self._residual(cand, k, state.t, com, h_max + 2), i, cand))
            ranked.sort(key=lambda x: x[:2])
            if ranked:
                chosen, tried = self._adopt(state, ranked, h_max, n_first, adopt, errors)
                if chosen is None and tried:
                    return None  # declined (an event)
        else:  # the configured NLP's re-plan (the paper's supervisor)
            for cand in built:
                try:
                    chosen = self._references(cand, k, n_first, adopt)
                except PhasewalkError as e:
                    errors.append(str(e))
                    continue
                break
        if chosen is None:
            self.events.append(Event(state.t, EventKind.REPLAN_FAILED,
                                     "re-plan failed, keeping the previous plan: "
                                     + "; ".join(errors), k))
            _LOG.info("re-plan at t = %.4f s failed: %s", state.t, errors)
            return None
        result, first, first_ref = chosen
        wall_first = time.perf_counter() - t0
        t1 = time.perf_counter()
        try:
            full = complete(first, self.biped, solver=a2, previous=self.nominal)
        except PhasewalkError as e:
            self.events.append(Event(state.t, EventKind.REPLAN_FAILED,
                                     f"re-plan failed, keeping the previous plan: {e}", k))
            return None
        full_ref = StepReference(full, result.plan)
        wall_rest = time.perf_counter() - t1
        if r.latency_model is LatencyModel.FIXED:  # an assumed computer: all of it at once
            latency = ready = r.latency
        else:  # this machine: the first steps, then the rest after its own wall time
            latency, ready = wall_first, wall_first + wall_rest
        ready_full = state.t + ready
        record = ReplanRecord(state.t, k, latency, wall_first, wall_rest, result.cost,
                              result.plan)
        what = (f"{result.strategy.value} re-plan (H = {result.horizon})" if result.horizon
                else f"re-plan moving foot {k + 1} (a quicker step)"
                if result.strategy is ReplanStrategy.SWITCHING_INSTANT
                else "re-plan keeping the footholds")
        text = (f"{what} of step {k} detected "
                f"at t = {state.t:.4f} s: σ = {c.sigma:.4g} m²/s², ρ = {c.rho:.4g}; latency "
                f"{1e3 * latency:.2f} ms ({r.latency_model.value}); wall time "
                f"{1e3 * wall_first:.2f} ms to steps {k}-{first.steps[-1].index}, "
                f"{1e3 * wall_rest:.2f} ms for the rest")
        if judged and self.last_choice:
            text += f"; chosen: {self.last_choice}"
        data = {"latency": latency, "wall_first": wall_first, "wall_rest": wall_rest,
                "detected": state.t, "cost": result.cost, "sigma": c.sigma, "rho": c.rho,
                **(self.last_data if judged else {})}
        return _Pending(record, Retarget(result.plan, first_ref, text, data),
                        Retarget(result.plan, full_ref, text, data), first, full,
                        Automaton.from_plan(result.plan, self.problem.robustness),
                        state.t + latency, ready_full)

    def _chosen(self, found: tuple[Candidate, NominalTrajectory, StepReference], new: Prospect,
                keep: Prospect, reasons: list[str], rest: list[str], tried: int,
                total: int) -> tuple[Candidate, NominalTrajectory, StepReference]:
        """Record the adopted candidate's choice text and numbers; return it."""
        self.last_prospects = (keep, new)
        self.last_choice = (f"{found[0].name}, {new.text()} (the plan in effect: {keep.text()})"
                            + (f"; not {'; '.join(reasons)}" if reasons else "")
                            + (f"; not checked: {', '.join(rest)}" if rest else ""))
        self.last_data = {**_prospect_data(new, keep), "checked": float(tried),
                          "candidates": float(total)}
        return found

    def _residual(self, cand: Candidate, step: int, t: float, com: np.ndarray,
                  horizon: int) -> float:
        """The reduced model's ranking of a candidate (:func:`~phasewalk.sim.candidates.
        capture_residual` against the plan in effect; inf if it cannot be evaluated) [m]."""
        try:
            return capture_residual(cand.plan, self.plan, step, t, com, horizon)
        except PhasewalkError:
            return float("inf")

    def _references(self, cand: Candidate, step: int, n_first: int, adopt: float
                    ) -> tuple[Candidate, NominalTrajectory, StepReference]:
        """A candidate starting at its adoption instant, with its references over the first
        ``n_first`` steps (Algorithm 2)."""
        cand = dataclasses.replace(cand, plan=_from_adoption(cand.plan, adopt))
        first = regenerate(self.nominal, cand.plan, self.biped, from_step=step,
                           solver=self._algorithm2, steps=n_first)
        return cand, first, StepReference(first, cand.plan)

    def _adopt(self, state: TickState, ranked: list[tuple[float, int, Candidate]],
               horizon: int, n_first: int, adopt: float, errors: list[str]
               ) -> tuple[tuple[Candidate, NominalTrajectory, StepReference] | None, int]:
        """The re-plan to adopt with its first references, or None, and how many candidates
        were checked (``replanning.adoption = "predicted"``, and ``strategy = "auto"``).

        The plan in effect's prospects from the measured state (:mod:`phasewalk.sim.
        prospects`) over the steps the re-plans change and the next two (where they rejoin
        the plan, and where a disturbance the feet did not catch shows); then the candidates
        in the order of the reduced model's ranking (``ranked``: residual, build order,
        candidate), each with its references (Algorithm 2) and prospects: the first that
        :attr:`rule` neither vetoes nor finds no better than the plan in effect
        (:mod:`phasewalk.sim.adoption`) is adopted, and the others are not checked (the
        check's cost is Algorithm 2 and two predictions per candidate); at most
        :data:`FULL_CHECKS` candidates are checked. With ``strategy =
        "auto"`` the strategies' own re-plans are checked first, all of them, and the best
        that passes is adopted if it beats the plan in effect (the strategy chosen by the
        predicted margin, Section 4.2); the lateral-capture candidates follow as above. A declined re-plan is
        an event with both predictions; an adopted one's numbers go into its event."""
        args = (state.step, state.t, state.q, state.v, horizon + 2, self.nominal.com_offset)
        ctl, old_ref = self.problem.control, StepReference(self.nominal, self.plan)
        keep = predict(self.biped, ctl, self.plan, old_ref, *args)
        keep_d = predict(self.biped, ctl, self.plan, old_ref, *args, rollout=False, error=False)
        best: tuple[Candidate, Prospect] | None = None
        reasons, rule, tried, new = [], self.rule, 0, keep
        stages = ([[c for _, _, c in ranked if c.horizon and "capture" not in c.name],
                   [c for _, _, c in ranked if not c.horizon or "capture" in c.name]]
                  if self.problem.replanning.strategy is ReplanStrategy.AUTO
                  else [[], [c for _, _, c in ranked]])
        for exhaustive, stage in zip((True, False), stages, strict=True):
            stage_best: tuple[Candidate, Prospect, tuple] | None = None
            for n, cand in enumerate(stage):
                if not exhaustive and n >= FULL_CHECKS:
                    reasons.append(f"not checked: {', '.join(c.name for c in stage[n:])}")
                    break
                try:
                    found = self._references(cand, state.step, n_first, adopt)
                except PhasewalkError as e:
                    errors.append(f"{cand.name}: {e}")
                    continue
                tried += 1
                ref = found[2]
                new = predict(self.biped, ctl, found[0].plan, ref, *args)
                new_d = predict(self.biped, ctl, found[0].plan, ref, *args, rollout=False,
                                error=False)
                why = rule.veto(new, new_d, keep, keep_d)
                if why is not None:
                    reasons.append(f"{cand.name}: {why}")
                    continue
                if best is None or new.better_than(best[1]):
                    best = (cand, new)
                if exhaustive:
                    if stage_best is None or new.better_than(stage_best[1]):
                        if stage_best is not None:
                            reasons.append(f"{stage_best[0].name}: predicted "
                                           f"{stage_best[1].text()}")
                        stage_best = (cand, new, found)
                    else:
                        reasons.append(f"{cand.name}: predicted {new.text()}")
                    continue
                if rule.adopt(new, keep):
                    rest = [c.name for c in stage[n + 1:]]
                    return self._chosen(found, new, keep, reasons, rest, tried,
                                        len(ranked)), tried
                reasons.append(f"{cand.name}: predicted {new.text()}")
            if stage_best is not None:
                if rule.adopt(stage_best[1], keep):
                    rest = [c.name for c in stages[1]]
                    return self._chosen(stage_best[2], stage_best[1], keep, reasons, rest,
                                        tried, len(ranked)), tried
                reasons.append(f"{stage_best[0].name}: predicted {stage_best[1].text()}")
        if not tried:
            return None, 0
        new = best[1] if best is not None else new
        self.last_prospects = (keep, new)
        if best is not None:
            reasons.insert(0, f"best {best[0].name}: predicted {new.text()} against "
                              f"{keep.text()} for the plan in effect")
        self.events.append(Event(state.t, EventKind.REPLAN_FAILED,
                                 f"re-plan of step {state.step} declined: {'; '.join(reasons)}",
                                 state.step, {"declined": 1.0, **_prospect_data(new, keep),
                                              "checked": float(tried),
                                              "candidates": float(len(ranked))}))
        return None, tried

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
            self._jump, self._resting = None, False
        mon.forget(self._prev_v is None, self._prev_dv is None)
        view = mon(state.t, state.q, state.v, not self._resting)
        if not self._resting:
            self._prev_v, self._prev_dv = mon.previous
            if view.jumped:
                jump = np.array(view.jump)
                self._jump = jump if self._jump is None else self._jump + jump
        return view


def _from_adoption(plan: Plan, t: float) -> Plan:
    """``plan`` with its first step starting at t [s] (the instant its references take
    effect), on its own CoM flow: the CoM plan is unchanged, and the trajectory regenerated
    from it starts the swing and trunk curves from the references in effect at t, so p has no
    jump when they take over. A t outside the first step's window leaves the plan as it is."""
    first = plan.steps[0]
    if not first.t_start < t < first.t_end:
        return plan
    p, v, _ = plan.com_at(t)
    steps = (dataclasses.replace(first, t_start=t, start_state=tuple(float(x) for x in
                                                                     np.r_[p, v])),
             *plan.steps[1:])
    return dataclasses.replace(plan, steps=steps)


def _prospect_data(new: Prospect, keep: Prospect) -> dict[str, float]:
    """The numbers of an adoption decision (event data)."""
    return {"score_new": new.score, "score_keep": keep.score, "reach_new": new.reach,
            "reach_keep": keep.reach, "joint_new": new.joint_margin,
            "joint_keep": keep.joint_margin}
