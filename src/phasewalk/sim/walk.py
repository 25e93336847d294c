r"""The framework of Fig. 2 end to end: plan → trajectory generator → tracking → re-planning.

:func:`run_walk` plans a problem (Algorithm 1), completes the nominal outputs p(t) (Algorithm 2),
and simulates the full-order biped tracking them. At every control tick the
:class:`Replanner` supervisor classifies the measured CoM state — the hip position and
velocity, as in the paper, shifted by the robot's CoM offset δ that the hip references were
built with (``NominalTrajectory.com_state``) — with the hybrid automaton H_PSP against B(ε)
and R of the current step, and records the region.

When it re-plans. The paper sends measured states to the planner "when a disturbance is
detected". Tracking transients (the Section 7 initial errors, the velocity jumps of every
impact, which Algorithm 2 only minimizes) are the controller's business: the plan is not
re-designed for them. An impulsive disturbance is detected as a jump of the hip velocity between
control ticks that the previous ticks do not explain: with Δv_i = v_H(t_i) − v_H(t_{i−1}),

    ‖Δv_i − Δv_{i−1}‖ > detection_threshold

within one step (a push of 0.2 m/s gives 0.2 m/s; smooth tracking at K_P = 400, K_D = 40
gives a few mm/s). The tick of a detected jump does not become the trend the next tick is
compared with (a velocity step would otherwise be read as +J and then as −J). After a detection, a state outside R triggers the problem's re-planning
strategy (:func:`~phasewalk.planner.replan`). The re-plan starts from the nominal CoM state at
that instant plus the detected velocity jump — the disturbance, as the pushed state of
Section 7.3 is defined — and not from the raw measurement: the tracking error present before
the push (large laterally under the ``enforced`` contact model, where the sole's centre of
pressure saturates) remains the controller's to remove, and is not written into new footholds.
The new plan passes through that state,
Algorithm 2 regenerates the affected steps from the current nominal outputs (so p stays C¹ and
the commanded torque changes only by what the new reference requires), and the simulator
switches to the new references at once. The latency from detection to new references is
measured per event. A failed re-plan keeps the previous plan and is recorded as an event.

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
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from phasewalk.exceptions import PhasewalkError
from phasewalk.model.biped import Biped, load_biped
from phasewalk.planner.automaton import Automaton, Region
from phasewalk.planner.keyframes import Plan
from phasewalk.planner.replan import replan, replan_solver
from phasewalk.problem import Problem, ReplanStrategy
from phasewalk.sim.reference import Retarget, TickState
from phasewalk.sim.result import Event, EventKind, SimResult
from phasewalk.sim.simulator import simulate
from phasewalk.trajectory import NominalTrajectory, generate, regenerate
from phasewalk.trajectory.reach import terrain_plan

__all__ = ["ReplanRecord", "Replanner", "Walk", "run_walk"]

_LOG = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class ReplanRecord:
    """One re-planning event.

    Attributes:
        time: When the disturbance was found outside R [s].
        step: Step index k at that time.
        latency: Wall time from detection to new references (NLP + Algorithm 2) [s].
        cost: Optimal cost of the re-planning NLP.
        plan: The new plan.
    """

    time: float
    step: int
    latency: float
    cost: float
    plan: Plan


@dataclass(slots=True)
class Replanner:
    """The run-time supervisor of Fig. 2 (module docstring): classify, detect, re-plan.

    Args:
        problem: Robustness and re-planning settings.
        biped: The robot.
        plan: The plan in effect.
        nominal: Its nominal outputs.
        enabled: Whether to re-plan (classification is recorded either way).
    """

    problem: Problem
    biped: Biped
    plan: Plan
    nominal: NominalTrajectory
    enabled: bool = True
    automaton: Automaton = field(init=False)
    times: list[float] = field(default_factory=list)
    regions: list[int] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    replans: list[ReplanRecord] = field(default_factory=list)
    _prev_v: np.ndarray | None = None
    _prev_dv: np.ndarray | None = None
    _prev_step: int = -1
    _jump: np.ndarray | None = None
    _resting: bool = False

    def __post_init__(self) -> None:
        self.automaton = Automaton.from_plan(self.plan, self.problem.robustness)
        r = self.problem.replanning
        if self.enabled:  # build the NLP now, so the latency measures solving only
            replan_solver(r.horizon, r.strategy, self.problem.planner.gravity, "ipopt")

    def __call__(self, state: TickState) -> Retarget | None:
        """Classify the measured CoM state; re-plan after a disturbance that left R."""
        q, v = state.q, state.v
        c = self.automaton.classify(state.t, self.nominal.com_state(q, v))
        self.times.append(state.t)
        self.regions.append(c.region.value)
        self._detect(state, v[0:3])
        if not (self.enabled and self._jump is not None and c.region is Region.OUTSIDE
                and not c.finished):
            return None
        t0 = time.perf_counter()
        p_nom, v_nom, _ = self.plan.com_at(state.t)
        start = np.r_[p_nom, np.asarray(v_nom) + self._jump]
        self._jump = None
        swing_foot = self.nominal.at(state.t)[0][6:9]
        try:
            result = replan(self.plan, self.problem.planner, self.problem.replanning, state.t,
                            start, step=state.step, swing_foot=swing_foot)
            nominal = regenerate(self.nominal, result.plan, self.biped, from_step=state.step)
        except PhasewalkError as e:
            self.events.append(Event(state.t, EventKind.REPLAN_FAILED,
                                     f"re-plan failed, keeping the previous plan: {e}",
                                     state.step))
            _LOG.info("re-plan at t = %.4f s failed: %s", state.t, e)
            return None
        latency = time.perf_counter() - t0
        # The new reference changes the commanded acceleration at once, and the controller may
        # saturate while it takes it up: the detector rests until the next touchdown, so that
        # neither is taken for a new disturbance.
        self._prev_v = self._prev_dv = None
        self._resting = True
        self.plan, self.nominal = result.plan, nominal
        self.automaton = Automaton.from_plan(result.plan, self.problem.robustness)
        self.replans.append(ReplanRecord(state.t, state.step, latency, result.cost,
                                         result.plan))
        text = (f"{result.strategy.value} re-plan (H = {result.horizon}) at step {state.step}: "
                f"σ = {c.sigma:.4g} m²/s², ρ = {c.rho:.4g}; latency {1e3 * latency:.2f} ms")
        return Retarget(result.plan, nominal, text, {"latency": latency, "cost": result.cost,
                                                     "sigma": c.sigma, "rho": c.rho})

    def _detect(self, state: TickState, v_hip: np.ndarray) -> None:
        """The impulsive-disturbance detector (module docstring); keeps the estimated jump."""
        if state.step != self._prev_step:
            self._prev_v, self._prev_dv, self._prev_step = None, None, state.step
            self._jump, self._resting = None, False
        if self._resting:
            return
        if self._prev_v is not None:
            dv = v_hip - self._prev_v
            if self._prev_dv is not None:
                jump = dv - self._prev_dv
                if np.linalg.norm(jump) > self.problem.replanning.detection_threshold:
                    self._jump = jump if self._jump is None else self._jump + jump
                    # The jump is not part of the smooth trend: the next tick's change is
                    # compared with the trend before it, else a step in velocity would read
                    # as +J and then as a spurious −J one tick later.
                    dv = self._prev_dv
            self._prev_dv = dv
        self._prev_v = v_hip.copy()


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
        replans: The re-planning events, in order.
        replanning: Whether re-planning was on.
    """

    problem: Problem
    biped: Biped
    plan: Plan
    nominal: NominalTrajectory
    result: SimResult
    replans: tuple[ReplanRecord, ...]
    replanning: bool


def run_walk(problem: Problem, *, replan_on: bool | None = None, biped: Biped | None = None,
             duration: float | None = None,
             progress: Callable[[float, float], None] | None = None) -> Walk:
    """Plan, generate and simulate a problem with re-planning in the loop.

    Args:
        problem: The problem.
        replan_on: Re-planning on or off; default ``problem.simulation.replan`` and a strategy
            other than ``none``.
        biped: The robot; default the problem's.
        duration: Simulated time [s]; default until the last landing.
        progress: Called now and then with (simulated time, planned duration) [s].

    Raises:
        PhasewalkError: If planning or trajectory generation fails (bad problem), or the initial
            state is unreachable.
    """
    biped = biped if biped is not None else load_biped(problem.urdf_path())
    nominal_plan = terrain_plan(problem, biped).plan
    nominal = generate(nominal_plan, biped, problem.trajectory)
    on = (problem.simulation.replan and problem.replanning.strategy is not ReplanStrategy.NONE
          if replan_on is None else replan_on)
    sup = Replanner(problem, biped, nominal_plan, nominal, enabled=on)
    watched = sup if progress is None else _Progress(sup, progress, nominal_plan.t_end)
    result = simulate(problem, nominal, plan=nominal_plan, biped=biped, supervisor=watched,
                      duration=duration)
    bundle = _align(result.t, np.asarray(sup.times), np.asarray(sup.regions))
    events = tuple(sorted((*result.events, *sup.events), key=lambda e: e.time))
    result = dataclasses.replace(result, bundle=bundle, events=events)
    return Walk(problem, biped, nominal_plan, nominal, result, tuple(sup.replans), on)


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
