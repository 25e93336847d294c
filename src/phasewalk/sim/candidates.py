r"""The re-plans the supervisor weighs at a disturbance (Section 4.2: keyframe, CoM surface,
switching instant, horizon, and the lateral footholds).

At a detected disturbance the supervisor (:mod:`phasewalk.sim.supervisor`) computes candidate
re-plans and, with ``replanning.adoption = "predicted"`` or ``strategy = "auto"``, adopts the
one predicted best on the full-order robot (:mod:`phasewalk.sim.prospects`) if it beats the
plan in effect. The candidates, in order:

* each configured NLP (strategy, H) from the disturbed state, its lateral feet by Algorithm 1's
  synchronization (the paper's re-plan; with ``adoption = "always"`` only the first is used);
* when judged, the same NLP from the sagittal part of the state, its lateral feet re-placed from
  the disturbed lateral state over the rest of the walk
  (:func:`~phasewalk.planner.recapture.recapture_lateral`, "lateral capture");
* when judged, the plan in effect's footholds and keyframes through the disturbed sagittal state
  (its switching instants re-timed) with lateral capture: the candidate that needs no NLP, and
  the one left when the NLP finds no re-plan.
* when judged, quicker steps: foot k+1 moved so that it lands after :data:`SWITCH_FRACTIONS`
  of the time left to the plan in effect's landing, on the terrain patch it lands on
  (:func:`~phasewalk.planner.recapture.advanced_keyframes`), with lateral capture.

* when judged, the same built about step k's pivot moved on the sole laterally
  (:func:`~phasewalk.planner.sole.sole_pivot`), and, for a mostly sagittal disturbance, along
  its length toward the toe or the heel (:func:`~phasewalk.planner.sole.sagittal_pivot`),
  with the heel's own candidates of :mod:`phasewalk.sim.sagittal_candidates` (step k+1's
  apex velocity scaled, step k flowed to the switch on :data:`FLOWED_HEEL_FRACTIONS` of the
  heel shift; the lateral pendulum re-timed).

A candidate that cannot be built is an entry of ``errors`` (the supervisor's event text).

Building a candidate costs an NLP or Algorithm 1 (a few ms); the supervisor ranks them before
checking them on the full-order robot (:mod:`phasewalk.sim.candidate_ranking`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np

from phasewalk.exceptions import PhasewalkError
from phasewalk.planner.keyframes import Plan
from phasewalk.planner.recapture import capture_replan
from phasewalk.planner.replan import ReplanSolver
from phasewalk.planner.sole import divergent_error, on_sole, sagittal_pivot, sole_pivot
from phasewalk.problem import Planner, Replanning, ReplanStrategy
from phasewalk.sim.sagittal_candidates import apex_candidates, flowed_candidates

__all__ = ["COP_FRACTION", "FLOWED_HEEL_FRACTIONS", "MIN_SWING_LEFT", "RISER_MARGIN",
           "SAGITTAL_COP_FRACTION", "SAGITTAL_DOMINANCE", "SWITCH_FRACTIONS", "WIDTH_CAPS",
           "Candidate", "CandidateKind", "candidates", "point_foot_candidates"]

WIDTH_CAPS = (0.5, 0.4, 0.3)
"""Largest step widths the lateral-capture candidates place with [m] (capped by
``replanning.step_width_max``): wider catches more of a push, narrower keeps the hip roll
(±0.6 rad on the bundled robot) and the leg's reach; the prediction chooses."""

SWITCH_FRACTIONS = (0.7, 0.5, 0.35)
"""The quicker steps weighed: foot k+1 lands after these fractions of the time left to the
plan in effect's landing [-] (:func:`~phasewalk.planner.recapture.advanced_keyframes`). The
lateral CoM diverges like sinh ωτ over the time τ left to the landing (ωτ ≈ 1–3 here), so a
lateral push early in a step is caught only by a foot that lands sooner."""
COP_FRACTION = (0.0, 0.7)
"""Fractions (sagittal, lateral) of the enforced sole (its half sizes less
``control.cop_margin``) the sole-pivot candidates plan their centre of pressure with; the rest
is left to the controller's tracking; (0, 0): no sole-pivot candidates. Lateral only: the falls
they are for are lateral (the CoM ends the step sideways of the feet the legs can reach), and
with a sagittal pivot as well (0.7 or 0.5 of the sole, or 0.35 sagittally) the seed-0 random
pushes lost a walk that survives without (a follow-up re-plan in the walk's last step,
u_x = −34 mm; README, *Re-plans on the sole*)."""
SAGITTAL_COP_FRACTION = (0.7, 0.9)
"""Fractions (toe, heel) of the enforced sole's half length (less ``control.cop_margin``) the
sagittal sole-pivot candidates (:func:`~phasewalk.planner.sole.sagittal_pivot`, besides the
lateral ones of :data:`COP_FRACTION`) plan their centre of pressure with; (0, 0): none."""
FLOWED_HEEL_FRACTIONS = (1.0, 0.7, 0.5)
"""Fractions of step k's heel pivot shift (:func:`~phasewalk.planner.sole.sagittal_pivot`'s,
at most the heel reach) the flowed candidates (:func:`~phasewalk.sim.sagittal_candidates.
flowed_candidates`) are built with [-]: the whole shift stops the CoM least and lengthens
step k most; a smaller one keeps the stance leg farther from its joint limits and the score
off the sole's edge (the push map's −x cell at 69 % of step 3: at 0.48 m/s the flowed step
on the whole 81 mm heel is vetoed with a joint 0.035 rad from its limit, on 57 mm it is
adopted and the walk completes, ``tests/test_flowed_fractions.py``; the cell's walks at
0.47–0.65 m/s: README, *Pushes R admits, re-planned for on the prediction*)."""
SAGITTAL_DOMINANCE = 2.0
"""The sagittal sole candidates are built when the disturbance's sagittal divergent error is
at least this many times its lateral one [-]."""
MIN_SWING_LEFT = 0.1
"""Least time an advanced landing leaves the swing foot after the re-plan takes effect [s]."""
RISER_MARGIN = 0.02
"""How far the sole of a moved foot keeps from a terrain riser, beyond half its length [m]."""


class CandidateKind(Enum):
    """What a candidate re-designs (the module docstring's list; a candidate planned about a
    pivot moved on the sole keeps the kind it was built as about the ankle)."""

    NLP = "nlp"
    """A configured NLP's re-plan, its lateral feet by Algorithm 1's synchronization (with
    ``strategy = "auto"`` the strategies' own re-plans, checked first)."""
    NLP_LATERAL_CAPTURE = "nlp + lateral capture"
    """The same NLP from the sagittal part of the state, its lateral feet re-placed."""
    RETIMED = "footholds kept, switches re-timed + lateral capture"
    """The plan in effect's footholds and keyframes, its switching instants re-timed."""
    QUICKER_STEP = "quicker step + lateral capture"
    """Foot k+1 moved to land sooner (:data:`SWITCH_FRACTIONS`)."""
    APEX_SCALED = "apex velocity scaled"
    """Step k+1's apex velocity scaled (:func:`~phasewalk.sim.sagittal_candidates.
    apex_candidates`)."""
    FLOWED = "flowed to the switch"
    """Step k flowed to the switch on the heel (:func:`~phasewalk.sim.sagittal_candidates.
    flowed_candidates`)."""


@dataclass(frozen=True, slots=True)
class Candidate:
    """One candidate re-plan.

    Attributes:
        name: What it re-designs, e.g. ``"keyframe (H = 1) + lateral capture"``.
        plan: The new plan.
        cost: The re-planning NLP's optimal cost (0 without the NLP) [-].
        strategy: The NLP's strategy (the problem's for the candidate without NLP).
        horizon: The NLP's H (0 without the NLP).
        kind: What it re-designs.
        on_sole: Planned about step k's pivot moved on the sole (``StepPlan.cop``).
        sagittal: One of the sagittal sole candidates (toe or heel; the adoption rule's
            ``sagittal_score_ratio`` applies).
    """

    name: str
    plan: Plan
    cost: float
    strategy: ReplanStrategy
    horizon: int
    kind: CandidateKind
    on_sole: bool = False
    sagittal: bool = False


def candidates(solvers: Mapping[tuple[ReplanStrategy, int], ReplanSolver], plan: Plan,
               planner: Planner, replanning: Replanning, t: float, start: Sequence[float],
               step: int, swing_foot: Sequence[float], judged: bool, errors: list[str], *,
               ground: np.ndarray | None = None, sole_length: float = 0.0,
               cop_reach: Sequence[float] | None = None,
               sagittal_reach: Sequence[float] | None = None) -> Iterator[Candidate]:
    """The candidate re-plans at a disturbance (module docstring), lazily: those of
    :func:`point_foot_candidates`, then, when judged and ``cop_reach`` is given, the same
    built about step k's pivot moved on the sole against the push
    (:func:`~phasewalk.planner.sole.sole_pivot`, named "... on the sole (u = ...)"), then,
    when judged and ``sagittal_reach`` is given, the same about the pivot moved along the sole
    only, toward the toe or the heel (:func:`~phasewalk.planner.sole.sagittal_pivot`).

    Args: as :func:`point_foot_candidates`, and
        cop_reach: The centre of pressure's reach from the ankle the sole-pivot candidates
            plan with (sagittal, lateral) [m]; None: none of them.
        sagittal_reach: The sagittal pivot's reach (toe, heel) [m]; None: none of those.
    """
    args = (solvers, plan, planner, replanning, t, start, step, swing_foot, judged, errors)
    yield from point_foot_candidates(*args, ground=ground, sole_length=sole_length)
    if not judged:
        return
    if cop_reach is not None:
        yield from _about_pivot(sole_pivot(plan, step, t, start, cop_reach), *args,
                                ground=ground, sole_length=sole_length)
    if sagittal_reach is not None and _sagittal_push(plan, step, t, start):
        for cand in _sagittal(plan, planner, replanning, t, start, step, swing_foot, errors,
                              args, ground, sole_length, cop_reach, sagittal_reach):
            yield dataclasses.replace(cand, sagittal=True)


def _sagittal(plan: Plan, planner: Planner, replanning: Replanning, t: float,
              start: Sequence[float], step: int, swing_foot: Sequence[float],
              errors: list[str], args: tuple, ground: np.ndarray | None, sole_length: float,
              cop_reach: Sequence[float] | None, sagittal_reach: Sequence[float]
              ) -> Iterator[Candidate]:
    """The sagittal sole candidates (:func:`candidates`, :mod:`phasewalk.sim.
    sagittal_candidates`)."""
    lateral = 0.0 if cop_reach is None else cop_reach[1]
    moved = sagittal_pivot(plan, step, t, start, *sagittal_reach)
    yield from _about_pivot(moved, *args, ground=ground, sole_length=sole_length)
    if moved is not None:
        for name, new in apex_candidates(plan, *moved, planner, replanning, t, start, step,
                                         swing_foot, errors, WIDTH_CAPS, lateral):
            yield Candidate(name, new, 0.0, replanning.strategy, 0, CandidateKind.APEX_SCALED,
                            on_sole=True)
    heel_moved = sagittal_pivot(plan, step, t, start, 0.0, sagittal_reach[1])
    if heel_moved is not None:  # a backward push: step k flowed to the switch
        u_heel = heel_moved[1][0]
        for frac in FLOWED_HEEL_FRACTIONS:
            for name, new in flowed_candidates(plan, (frac * u_heel, 0.0), planner, replanning,
                                               t, start, step, swing_foot, errors, WIDTH_CAPS,
                                               lateral, sagittal_reach[1], MIN_SWING_LEFT):
                yield Candidate(name, new, 0.0, ReplanStrategy.SWITCHING_INSTANT, 0,
                                CandidateKind.FLOWED, on_sole=True)


def _sagittal_push(plan: Plan, step: int, t: float, start: Sequence[float]) -> bool:
    """Whether the sagittal sole candidates are built: the disturbance's divergent error is
    mostly sagittal (|e_x| ≥ :data:`SAGITTAL_DOMINANCE` |e_y|), and step k is not the plan's
    last (measured on the seed-0 random pushes: a toe-pivot follow-up re-plan of a mostly
    lateral push and an apex-scaled one in the walk's last step each lost a walk that
    survives without re-planning; with |e_x| ≥ |e_y| a heel re-plan of push 12,
    (−0.43, +0.35) m/s, took the save of the lateral sole candidates)."""
    e = divergent_error(plan, step, t, start)
    if e is None or plan.steps[-1].index == step:
        return False
    return abs(e[0]) >= SAGITTAL_DOMINANCE * abs(e[1])


def _about_pivot(moved: tuple[Plan, tuple[float, float]] | None,
                 solvers: Mapping[tuple[ReplanStrategy, int], ReplanSolver], plan: Plan,
                 planner: Planner, replanning: Replanning, t: float, start: Sequence[float],
                 step: int, swing_foot: Sequence[float], judged: bool, errors: list[str], *,
                 ground: np.ndarray | None, sole_length: float) -> Iterator[Candidate]:
    """The point-foot candidates built about a moved pivot (``moved``: the plan with step k's
    foot at it and its offset u from the ankle; None: none), the ankle put back under them."""
    if moved is None:
        return
    shifted, u = moved
    ankle = next(s.foot for s in plan.steps if s.index == step)
    tag = f" on the sole (u = {1e3 * u[0]:+.0f}, {1e3 * u[1]:+.0f} mm)"
    inner: list[str] = []
    for cand in point_foot_candidates(solvers, shifted, planner, replanning, t, start, step,
                                      swing_foot, judged, inner, ground=ground,
                                      sole_length=sole_length):
        try:
            new = on_sole(cand.plan, step, ankle, u)
        except PhasewalkError as e:
            errors.append(f"{cand.name}{tag}: {e}")
            continue
        yield dataclasses.replace(cand, name=cand.name + tag, plan=new, on_sole=True)
    errors.extend(f"{e.split(': ', 1)[0]}{tag}: {e.split(': ', 1)[-1]}" for e in inner)


def point_foot_candidates(solvers: Mapping[tuple[ReplanStrategy, int], ReplanSolver],
                          plan: Plan, planner: Planner, replanning: Replanning, t: float,
                          start: Sequence[float], step: int, swing_foot: Sequence[float],
                          judged: bool, errors: list[str], *,
                          ground: np.ndarray | None = None, sole_length: float = 0.0
                          ) -> Iterator[Candidate]:
    """The candidates planned about the stance ankle (the point foot), lazily.

    Args:
        solvers: The prebuilt NLPs by (strategy, H).
        plan: The plan in effect.
        planner: Planner settings.
        replanning: Re-planning settings (bounds).
        t: Time of the disturbed state [s].
        start: The disturbed CoM state (x, y, z, ẋ, ẏ, ż) [m, m/s].
        step: Current step index k.
        swing_foot: The swing ankle's reference position now [m].
        judged: Whether the prediction chooses (adds the lateral-capture candidates).
        errors: Where the reasons of the candidates that could not be built go.
        ground: The terrain's footholds (x, z) [m] (N×2, ``NominalTrajectory.ground``): where
            a moved foot of the quicker steps lands; None: at its keyframe's height.
        sole_length: The sole's length [m] (a moved foot keeps half of it and
            :data:`RISER_MARGIN` from a riser).
    """
    for (strategy, h), solver in solvers.items():
        name = f"{strategy.value} (H = {h})"
        # the settings as given when they are the solver's (a replace re-validates them)
        settings = (replanning if (replanning.strategy, replanning.horizon) == (strategy, h)
                    else dataclasses.replace(replanning, strategy=strategy, horizon=h))
        try:
            result = solver.solve(plan, planner, settings, t, start, step=step,
                                  swing_foot=np.asarray(swing_foot))
        except PhasewalkError as e:
            errors.append(f"{name}: {e}" if judged else str(e))
        else:
            yield Candidate(name, result.plan, result.cost, strategy, h, CandidateKind.NLP)
    if not judged:
        return
    for (strategy, h), solver in solvers.items():
        name = f"{strategy.value} (H = {h}) + lateral capture"
        try:
            plans, cost = capture_replan(plan, planner, replanning, t, start, step,
                                         solver=solver, swing_foot=swing_foot,
                                         width_caps=WIDTH_CAPS)
        except PhasewalkError as e:
            errors.append(f"{name}: {e}")
        else:
            for cap, new in plans:
                yield Candidate(f"{name} (widths ≤ {cap:.2f} m)", new, cost, strategy, h,
                                CandidateKind.NLP_LATERAL_CAPTURE)
    name = "footholds kept, switches re-timed + lateral capture"
    try:
        plans, cost = capture_replan(plan, planner, replanning, t, start, step,
                                     swing_foot=swing_foot, width_caps=WIDTH_CAPS)
    except PhasewalkError as e:
        errors.append(f"{name}: {e}")
    else:
        for cap, new in plans:
            yield Candidate(f"{name} (widths ≤ {cap:.2f} m)", new, cost, replanning.strategy, 0,
                            CandidateKind.RETIMED)
    cur = next((s for s in plan.steps if s.index == step), None)
    if cur is None:
        return
    floor = replanning.latency + MIN_SWING_LEFT
    for frac in SWITCH_FRACTIONS:
        left = frac * (cur.t_end - t)
        if left < floor:
            continue
        name = f"foot {step + 1} landing in {1e3 * left:.0f} ms + lateral capture"
        try:
            plans, cost = capture_replan(plan, planner, replanning, t, start, step,
                                         swing_foot=swing_foot, width_caps=WIDTH_CAPS,
                                         switch_in=left, ground=ground,
                                         keep_off=0.5 * sole_length + RISER_MARGIN)
        except PhasewalkError as e:
            errors.append(f"{name}: {e}")
        else:
            for cap, new in plans:
                # Algorithm 1 lands it later when foot k+1 was clipped to the step-length
                # bounds (advanced_keyframes): the name says when it lands
                landing = next(s.t_end for s in new.steps if s.index == step) - t
                named = (name if abs(landing - left) < 5e-3 else
                         f"foot {step + 1} landing in {1e3 * landing:.0f} ms (asked "
                         f"{1e3 * left:.0f} ms) + lateral capture")
                yield Candidate(f"{named} (widths ≤ {cap:.2f} m)", new, cost,
                                ReplanStrategy.SWITCHING_INSTANT, 0, CandidateKind.QUICKER_STEP)
