r"""The nominal output trajectories p(t) of Eq. 20 over a whole plan (Section 6).

:func:`generate` runs Algorithm 2 step by step: step k starts from the previous step's
post-impact swing and trunk velocities (constraint (iii)), its swing ankle lands on
p_foot,k+1 (iv), its trunk is upright after t_p (v), and its touchdown velocity minimizes the
post-impact hip-velocity mismatch (i). :class:`NominalTrajectory` holds the per-step records
and one casadi Function ``outputs``: [t] → [p, dp, ddp], 9-vectors in the order of Eq. 20
(hip xyz [m], trunk roll/pitch/yaw [rad], swing ankle xyz [m]) for the stance of the step
containing t; at exactly ζ_k it gives step k+1's values, like ``Plan.com``.

Hip and CoM. The plan is the CoM's; the hip output follows p_H(t) = p_CoM(t) − δ with δ the
trajectory's ``com_offset`` (``Trajectory.hip_reference``: the robot's CoM relative to its hip
in the nominal posture, :func:`phasewalk.model.posture.com_offset`, at the plan's mean apex
height; or zero, the paper's hip-as-CoM). δ is constant over a walk, so ṗ_H = ṗ_CoM and
Algorithm 2's velocity targets are the plan's; only positions shift (the pre-impact pose, the
reach samples). The measured CoM state the planner layer sees is p_H + δ, ṗ_H.

Swing clearance follows :mod:`phasewalk.trajectory.clearance` (the window's height over
uneven ground, and the rule for a swing re-generated from inside its step).

Step 1's swing foot lifts off from rest at the foothold behind step 1's foot, mirrored across
the walking line, at terrain height 0: (x_1 − (x_2 − x_1), 2 y_line − y_1, 0) with x_2 the
next foothold (``initial_swing_foot``). Outside the plan the first and last steps' curves
are extended (polynomials, so p, ṗ, p̈ stay consistent).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence

import casadi as ca
import numpy as np

from phasewalk.exceptions import (
    ProblemError,
    TrajectoryError,
    UnreachableError,
)
from phasewalk.model import Biped
from phasewalk.model.posture import com_offset as model_com_offset
from phasewalk.planner import Plan, StepPlan, pipm
from phasewalk.problem import HipReference, Stance, Trajectory
from phasewalk.trajectory.algorithm2_nlp import REACH_PHASES, SOLE_PHASES, parameter_entries
from phasewalk.trajectory.algorithm2_solver import (
    Algorithm2,
    SolverChoice,
    StepSolution,
    Touchdown,
    algorithm2,
)
from phasewalk.trajectory.clearance import (
    RISE_WINDOW_FRACTION,
    aware_window_height,
    partial_clearance,
    step_clearance,
)
from phasewalk.trajectory.output_functions import (
    STEP_REFERENCE,
    WINDOW_EDGE,
    com_samples,
    ik_check,
    sampled_outputs,
    step_curve_points,
    step_outputs,
    step_samples,
    unreachable_samples,
)
from phasewalk.trajectory.records import NominalTrajectory, StepRecord
from phasewalk.trajectory.sole import (
    SWING_SHAPES,
    SoleGround,
    peak_vertical_acceleration,
    solve_over_ground,
)

__all__ = ["RISE_WINDOW_FRACTION", "STEP_REFERENCE", "WINDOW_EDGE", "NominalTrajectory",
           "StepRecord", "aware_window_height", "generate", "hip_offset", "initial_swing_foot",
           "partial_clearance", "step_outputs"]

_LOG = logging.getLogger(__name__)
_REACH_SAMPLES = 11
_MARGIN_SAMPLES = 41
SHAPE_SEARCH = True
"""Whether a swing over uneven ground whose first solving shape plunges searches every shape
for the gentlest (see :func:`phasewalk.trajectory.sole.solve_over_ground`): on
``uneven_terrain`` it halves the enforced walk's hip error (29 → 12 mm)."""
SWING_JOINT_MARGIN = 0.0
"""[rad] In the shape search, a shape whose nominal comes nearer than this to a leg joint's
limit is kept only if no other solves. 0 (off): 0.2 rad was measured worse (±0.15 m sweep 77 %,
rough terrains 25 against 28 of the same 33 walks)."""


_ADVANCE, _SLOPE = parameter_entries("swing_advance"), parameter_entries("touchdown_slope")


def initial_swing_foot(plan: Plan) -> np.ndarray:
    """Where step 1's swing foot rests at t_start (see the module docstring) [m]."""
    first = plan.steps[0]
    nxt = plan.steps[1].foot if len(plan.steps) > 1 else plan.next_foot
    x, y, _ = first.foot
    return np.array([x - (nxt[0] - x), 2 * plan.y_line - y, 0.0])


def _landing_foot(plan: Plan, i: int) -> np.ndarray:
    return np.array(plan.steps[i + 1].foot if i + 1 < len(plan.steps) else plan.next_foot)


def _next_com_velocity(plan: Plan, i: int) -> np.ndarray:
    """ṗ_CoM,k+1(ζ_k): the next surface's velocity just after the switch."""
    s = plan.steps[i]
    if i + 1 < len(plan.steps):
        return np.array(plan.steps[i + 1].start_state[3:6])
    a, b, _ = plan.next_surface
    xd, yd = s.switch_state[3], s.switch_state[4]
    return np.array([xd, yd, a * xd + b * yd])


def _step_curves(biped: Biped, s_start: float, s_end: float, lam: float, lift: np.ndarray,
                 lift_v: np.ndarray, trunk0: np.ndarray, trunk_v: np.ndarray, landing: np.ndarray,
                 sol: StepSolution, advance: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    dur = s_end - s_start
    swing, trunk = step_curve_points(biped, lift, lift_v, landing, sol.touchdown_velocity,
                                     sol.heights, dur, trunk0, trunk_v, lam * dur, advance)
    return swing, trunk, s_start + lam * dur


def _check_reach(biped: Biped, rec: StepRecord) -> None:
    """IK along the step (``_REACH_SAMPLES`` samples): every sampled configuration must be
    reachable, within the joint limits and not singular — the checks of
    ``Biped.solve_inverse_kinematics``, on all samples in one evaluation; a failing sample is
    re-checked by it for its message."""
    ts = np.linspace(rec.t_start, rec.t_end, _REACH_SAMPLES)
    p, dp, _ = sampled_outputs(biped, ts, rec.reference)
    for i in unreachable_samples(biped, rec.stance, p, dp, rec.stance_ankle):
        t = float(ts[i])
        try:
            biped.solve_inverse_kinematics(rec.stance, p[:, i], dp[:, i], rec.stance_ankle)
        except UnreachableError as e:
            raise UnreachableError(f"step {rec.index} at t = {t:.4f} s (ζ_{rec.index - 1} = "
                                   f"{rec.t_start:.4f}, ζ_{rec.index} = {rec.t_end:.4f} s): "
                                   f"{e}") from None


def _joint_margin(biped: Biped, rec: StepRecord) -> float:
    """Smallest distance of a leg joint from its limits along the step (``_MARGIN_SAMPLES``
    samples of the nominal's IK) [rad or m]."""
    ts = np.linspace(rec.t_start, rec.t_end, _MARGIN_SAMPLES)
    p, dp, _ = (np.asarray(o) for o in step_samples(_MARGIN_SAMPLES)(ts[None, :],
                                                                     rec.reference))
    out = np.asarray(ik_check(biped, rec.stance, _MARGIN_SAMPLES)(p, dp, rec.stance_ankle))
    q = out.reshape(48, -1)[6:12]
    lo, hi = np.asarray(biped.joint_lower)[:, None], np.asarray(biped.joint_upper)[:, None]
    return float(np.min(np.minimum(q - lo, hi - q)))



def _run(plan: Plan, biped: Biped, settings: Trajectory, offset: np.ndarray, start: int,
         lift: np.ndarray, lift_v: np.ndarray, trunk0: np.ndarray, trunk_v: np.ndarray,
         touchdown: Touchdown,
         solver: SolverChoice, first_lift: tuple[float, float] | None = None,
         stop: int | None = None, guesses: dict[int, np.ndarray] | None = None,
         ground: np.ndarray | None = None, guess_velocities: int | None = None,
         guess_multipliers: Mapping[int, tuple[np.ndarray, np.ndarray]] | None = None
         ) -> list[StepRecord]:
    """Algorithm 2 for plan steps ``start`` ≤ i < ``stop`` (None: to the end); ``first_lift``
    = (ζ_{k−1} [s], lift-off terrain height [m]) when the first step starts mid-swing (see
    :func:`partial_clearance`); ``guesses``: start points x0 by step index (a re-plan's old
    solutions), else the last step of the same stance's solution, else the naive touchdown.
    A step with a guess starts its sole heights' fixed point from the guess's touchdown
    velocity, without the solve without the sole rows a cold step needs first: one solve
    when the heights do not change (the re-plan path; measured: the old solution is a start
    the generated SQP continues from, while its old multipliers, from a swing that started at
    lift-off, made it stall or take 100 ms). Only the first ``guess_velocities`` steps
    (None: all) start the solver at the guess; the later ones start it from the naive
    touchdown velocity with the guess's heights, the guess's touchdown velocity starting only
    the fixed point (a re-plan's steps after the re-planned one and the next: from their old
    touchdown velocity the generated SQP diverged on most pushes of the re-plan bench, from
    the naive one it reached IPOPT's optimum). ``guess_multipliers``: the old solutions'
    multipliers (lam_x, lam_g) by step index, which start the steps at their guess with an
    ``nlpsol`` solver (:func:`_start_multipliers`: IPOPT's primal-dual warm start)."""
    records: list[StepRecord] = []
    warm: dict[Stance, dict[str, np.ndarray]] = {}
    end = len(plan.steps) if stop is None else min(stop, len(plan.steps))
    for i in range(start, end):
        s = plan.steps[i]
        landing = _landing_foot(plan, i)
        sw = np.array(s.switch_state)
        sw[:3] -= offset  # the hip's pre-impact state
        target = _next_com_velocity(plan, i)
        partial = i == start and first_lift is not None
        clear, window = step_clearance(lift, s.foot[2], landing, s.t_start, s.t_end,
                                       settings.clearance, first_lift if partial else None)
        start_height = clear + 0.05  # the cold start's swing heights [m]
        aware = not partial  # a swing re-generated mid-step keeps partial_clearance's rule
        sole = SoleGround.of(_ground(plan) if ground is None else ground, biped.foot.length,
                             settings.sole_clearance, lift, lift_v, landing, s.duration,
                             settings.clearance, window if aware else None)
        if sole is not None and aware:  # terrain-aware: the rows hold the ankle (doc above)
            clear = (aware_window_height(float(lift[2]), float(landing[2]))
                     + settings.clearance)
        a2: Algorithm2 = algorithm2(biped, s.stance, solver)
        p = Algorithm2.parameters(com_position=sw[:3], com_velocity=sw[3:], next_com_velocity=target,
                                  stance_ankle=s.foot, landing=landing, lift_off=lift,
                                  lift_off_velocity=lift_v, duration=s.duration, clear_height=clear,
                                  hip_samples=com_samples(s, [s.t_start + ph * s.duration
                                                               for ph in REACH_PHASES]) - offset,
                                  clearance_window=window,
                                  touchdown_slope=settings.max_touchdown_slope)
        _precheck(biped, s.index, s.stance, sw, landing, s.foot, settings)
        prev = warm.get(s.stance)
        cold = np.r_[0.0, 0.0, -settings.min_touchdown_speed, np.full(3, start_height)]
        guess = None if guesses is None else guesses.get(s.index)
        if guess is not None:  # the old solution of the same step (a re-plan changes little)
            at_guess = guess_velocities is None or i - start < guess_velocities
            lam = (_start_multipliers(a2, guess_multipliers, s.index)
                   if at_guess and not partial else None)
            prev = {"x": guess if at_guess else np.r_[cold[:3], guess[3:]],
                    "lam_x": None if lam is None else lam[0],
                    "lam_g": None if lam is None else lam[1]}
        solved: dict[str, object] = {}
        search = SHAPE_SEARCH and guesses is None and settings.shaped_swings  # not in a re-plan

        def solve(heights: np.ndarray | None, a2: Algorithm2 = a2, p: np.ndarray = p,
                  prev: dict[str, np.ndarray] | None = prev, cold: np.ndarray = cold,
                  index: int = s.index) -> np.ndarray:
            if heights is not None:
                p[-len(SOLE_PHASES):] = heights
            start_x = solved["raw"]["x"] if "raw" in solved else None  # type: ignore[index]
            last = solved.get("raw", prev)
            try:  # warm start from the last solve or the last step of the same stance ...
                sol, raw = a2.solve(p, settings, cold if last is None else
                                    (start_x if start_x is not None else last["x"]),
                                    touchdown=touchdown, step=index,
                                    lam_x0=None if last is None else last["lam_x"],
                                    lam_g0=None if last is None else last["lam_g"])
            except TrajectoryError:
                if last is None:
                    raise
                # ... whose active set may not be this step's (an SQP can stall on it): cold
                sol, raw = a2.solve(p, settings, cold, touchdown=touchdown, step=index)
            solved["sol"], solved["raw"] = sol, raw
            return sol.touchdown_velocity

        def record(s: StepPlan = s, p: np.ndarray = p, lift: np.ndarray = lift,
                   lift_v: np.ndarray = lift_v, trunk0: np.ndarray = trunk0,
                   trunk_v: np.ndarray = trunk_v, landing: np.ndarray = landing,
                   target: np.ndarray = target, solved: dict[str, object] = solved
                   ) -> tuple[float, dict[str, object]]:
            """The step's record from the last solve, its swing's peak vertical acceleration
            [m/s²] and a snapshot; raises UnreachableError if a pose along it is out of the
            legs' reach or joint limits."""
            sol: StepSolution = solved["sol"]  # type: ignore[assignment]
            swing, trunk, tp = _step_curves(biped, s.t_start, s.t_end,
                                            settings.upright_fraction, lift, lift_v, trunk0,
                                            trunk_v, landing, sol, p[_ADVANCE])
            raw = solved["raw"]
            rec = StepRecord(s.index, s.stance, s.t_start, s.t_end, tp, np.array(s.foot),
                             landing, swing, trunk, sol.touchdown_velocity, target,
                             sol.post_velocity, sol.residual, sol.impulse, sol.q, sol.v_minus,
                             sol.v_plus, touchdown, sol.status, offset, p.copy(), s,
                             (raw["lam_x"], raw["lam_g"]))  # type: ignore[index]
            _check_reach(biped, rec)
            solved["rec"] = rec
            peak = peak_vertical_acceleration(swing, s.duration)
            if search and _joint_margin(biped, rec) < SWING_JOINT_MARGIN:  # off: see its doc
                peak += 1e3  # a swing near a joint limit only if no other shape solves
            return peak, dict(solved)

        if sole is None:
            solve(None)
            record()
        else:  # the even swing shape, else others (see phasewalk.trajectory.sole)
            def configure(advance: tuple[float, float, float], slope: float,
                          p: np.ndarray = p) -> None:
                p[_ADVANCE], p[_SLOPE] = advance, slope
                solved.pop("raw", None)  # warm start from the step's usual start
            solve_over_ground(sole, solve, configure, settings.max_touchdown_slope, cold[:3],
                              record, solved.update, search=search,
                              shapes=SWING_SHAPES if settings.shaped_swings else SWING_SHAPES[:1],
                              start=None if guess is None else guess[:3])
        rec: StepRecord = solved["rec"]  # type: ignore[assignment]
        sol = solved["sol"]  # type: ignore[assignment]
        warm[s.stance] = solved["raw"]  # type: ignore[assignment]
        _LOG.debug("step %d: residual %.3g m/s (%s, %d iterations)", s.index, sol.residual,
                   sol.status, sol.iterations)
        records.append(rec)
        lift, lift_v = np.array(s.foot), rec.post_swing_velocity.copy()
        trunk0, trunk_v = np.zeros(3), rec.post_trunk_rate.copy()
    return records


def _start_multipliers(a2: Algorithm2,
                       multipliers: Mapping[int, tuple[np.ndarray, np.ndarray]] | None,
                       index: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The old solution's multipliers of step ``index`` as the start of ``a2``'s solve, for an
    ``nlpsol`` solver only (IPOPT takes them with ``warm_start_init_point``, else ignores
    them: the same iterates bit for bit, measured); a generated SQP gets none (from a step's
    old multipliers it stalled or took 100 ms, measured: see :func:`_run`)."""
    if multipliers is None or a2.certificate is not None:
        return None
    return multipliers.get(index)


def _ground(plan: Plan) -> np.ndarray:
    """(x, z) of a plan's footholds and its final landing [m] (N×2)."""
    feet = [s.foot for s in plan.steps] + [plan.next_foot]
    return np.array([(f[0], f[2]) for f in feet], dtype=float)


def _precheck(biped: Biped, index: int, stance: Stance, switch: np.ndarray, landing: np.ndarray,
              foot: Sequence[float], settings: Trajectory) -> None:
    """The pre-impact pose must be reachable before the NLP sees it (else IK gives NaN)."""
    p = np.r_[switch[:3], np.zeros(3), landing]
    dp = np.r_[switch[3:6], np.zeros(3), 0.0, 0.0, -settings.min_touchdown_speed]
    ankle = np.asarray(foot, dtype=float)
    if not unreachable_samples(biped, stance, p[:, None], dp[:, None], ankle):
        return
    try:
        biped.solve_inverse_kinematics(stance, p, dp, ankle)
    except UnreachableError as e:
        raise UnreachableError(f"step {index}: pre-impact pose at ζ_{index} (hip "
                               f"{np.round(switch[:3], 4).tolist()} m, stance foot "
                               f"{list(foot)}, landing foot {landing.tolist()}): {e}") from None


def hip_offset(plan: Plan, biped: Biped, settings: Trajectory) -> np.ndarray:
    """δ of ``settings.hip_reference`` for a plan [m] (3): the robot's CoM offset from the hip
    in the nominal posture at the plan's mean apex CoM height (``com_offset``), or zero
    (``com``).

    Raises:
        UnreachableError: If no posture of the robot has its CoM that high.
    """
    if settings.hip_reference is HipReference.COM:
        return np.zeros(3)
    heights = [float(pipm.apex_height()(ca.DM(s.surface), ca.DM(s.foot))) for s in plan.steps]
    try:
        return model_com_offset(biped, float(np.mean(heights)))
    except UnreachableError as e:
        raise UnreachableError(f"steps {plan.steps[0].index}..{plan.steps[-1].index}: mean apex "
                               f"CoM height {np.mean(heights):.4g} m (steps[].com_height or "
                               f"surface) with trajectory.hip_reference = com_offset: {e}"
                               ) from None


def generate(plan: Plan, biped: Biped, settings: Trajectory, *,
             touchdown: Touchdown = Touchdown.OPTIMAL, solver: SolverChoice = "ipopt",
             com_offset: np.ndarray | None = None) -> NominalTrajectory:
    """Algorithm 2 over a whole plan.

    Args:
        plan: The nominal CoM plan (Algorithm 1).
        biped: The robot.
        settings: Trajectory-generator settings (clearance, speeds, λ).
        touchdown: ``OPTIMAL`` (Algorithm 2) or ``NAIVE`` (zero horizontal touchdown velocity
            at the minimum downward speed: the baseline).
        solver: ``nlpsol`` plugin, or solver Functions per stance (e.g. the generated twins
            of :class:`phasewalk.codegen.Pipeline`; see :func:`algorithm2`).
        com_offset: δ [m] (3) of the hip references p_CoM − δ; None for :func:`hip_offset`.

    Raises:
        UnreachableError: If a pose along a step is out of the legs' reach or joint limits.
        TrajectoryError: If a step's NLP fails (infeasible clearance or velocity bounds).
    """
    zero = np.zeros(3)
    if com_offset is None:
        offset = hip_offset(plan, biped, settings)
    else:
        offset = np.asarray(com_offset, dtype=float).ravel()
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise ProblemError("com_offset", np.asarray(com_offset).tolist(),
                               "must be 3 finite numbers [m]")
    records = _run(plan, biped, settings, offset, 0, initial_swing_foot(plan), zero, zero,
                   zero, touchdown, solver)
    return NominalTrajectory(plan, tuple(records), settings, offset, _ground(plan))
