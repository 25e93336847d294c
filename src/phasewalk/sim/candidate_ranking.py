"""The candidates ranked and pruned before the adoption check (:mod:`phasewalk.sim.candidates`).

Building a candidate costs an NLP or Algorithm 1 (a few ms); checking it on the full-order
robot costs Algorithm 2 over the steps it changes and two predictions (tens of ms, issue 15's
budget is 10 ms). :func:`capture_residual` ranks the candidates first by the reduced model
alone, so that the supervisor checks them best first and stops at the first that passes, and
:func:`unreachable_landing` drops those whose pre-impact poses the legs cannot reach (what
Algorithm 2's regeneration would find only after solving the steps before).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from phasewalk.exceptions import PhasewalkError
from phasewalk.model import Biped
from phasewalk.planner.keyframes import Plan
from phasewalk.trajectory.output_functions import unreachable_samples

__all__ = ["LANDING_BATCH", "capture_residual", "unreachable_landing", "unreachable_landings"]

LANDING_BATCH = 16
"""Pre-impact poses checked per call by :func:`unreachable_landings` (one prebuilt Function of
this many samples per stance; a call of 16 costs about what two single ones do)."""


def capture_residual(plan: Plan, reference: Plan, step: int, t: float, com: Sequence[float],
                     horizon: int) -> float:
    r"""How far the measured CoM, flowing by the PIPM (Eq. 4) about ``plan``'s feet, ends from
    ``reference``'s orbit at the switches of steps k .. k + horizon (the reduced model's
    prediction of whether the feet catch the disturbance; the cheap ranking of the
    candidates).

    At each switch of a step j that ``reference`` also has, the CoM state relative to the
    step's own foot is compared with the reference's, (Δ(x − f_x), Δẋ/ω, Δ(y − f_y), Δẏ/ω),
    and the root mean square over the switches is returned [m].

    Args:
        plan: The candidate (its steps from k: feet, ω, landing instants).
        reference: The plan whose orbit is the target (the plan in effect).
        step: Current step index k.
        t: Time of the measured state [s] (in step k).
        com: The measured CoM state (x, y, z, ẋ, ẏ, ż) [m, m/s].
        horizon: Steps after k to include.

    Raises:
        PhasewalkError: If step k is not in ``plan``.
    """
    c = np.asarray(com, float)
    x = np.array([c[0], c[1], c[3], c[4]])
    ref = {s.index: s for s in reference.steps}
    t0, sq, n = t, 0.0, 0
    steps = [s for s in plan.steps if step <= s.index <= step + horizon]
    if not steps or steps[0].index != step:
        raise PhasewalkError(f"capture_residual: step {step} is not in the plan")
    for s in steps:
        w, f = s.omega, s.pivot
        ch, sh = np.cosh(w * (s.t_end - t0)), np.sinh(w * (s.t_end - t0))
        x = np.array([f[0] + (x[0] - f[0]) * ch + x[2] / w * sh,
                      f[1] + (x[1] - f[1]) * ch + x[3] / w * sh,
                      (x[0] - f[0]) * w * sh + x[2] * ch, (x[1] - f[1]) * w * sh + x[3] * ch])
        t0 = s.t_end
        r = ref.get(s.index)
        if r is None:
            continue
        e = np.array([(x[0] - f[0]) - (r.switch_state[0] - r.foot[0]),
                      (x[2] - r.switch_state[3]) / w,
                      (x[1] - f[1]) - (r.switch_state[1] - r.foot[1]),
                      (x[3] - r.switch_state[4]) / w])
        sq, n = sq + float(e @ e), n + 4
    return float(np.sqrt(sq / n)) if n else float("inf")


def unreachable_landing(biped: Biped, plan: Plan, step: int, steps: int,
                        com_offset: Sequence[float], touchdown_speed: float) -> str | None:
    """Why a candidate's pre-impact pose of one of steps k .. k + steps − 1 is out of the
    legs' reach (None: every one is reachable): the hip at the step's switch state (CoM − δ),
    its stance foot and the landing foot, touching down at ``touchdown_speed`` (the check
    Algorithm 2's regeneration makes before each step's NLP).

    Args:
        biped: The robot.
        plan: The candidate.
        step: Current step index k.
        steps: How many steps from k to check.
        com_offset: δ of the hip references [m] (3).
        touchdown_speed: ``trajectory.min_touchdown_speed`` [m/s].
    """
    delta = np.asarray(com_offset, float)
    idx = [i for i, s in enumerate(plan.steps) if step <= s.index < step + steps]
    for i in idx:
        s = plan.steps[i]
        landing = plan.steps[i + 1].foot if i + 1 < len(plan.steps) else plan.next_foot
        sw = np.asarray(s.switch_state, float)
        p = np.r_[sw[:3] - delta, np.zeros(3), landing]
        dp = np.r_[sw[3:6], np.zeros(3), 0.0, 0.0, -touchdown_speed]
        if unreachable_samples(biped, s.stance, p[:, None], dp[:, None],
                               np.asarray(s.foot, float)):
            return f"step {s.index}'s pre-impact pose is out of the legs' reach"
    return None


def _landing_samples(plan: Plan, step: int, steps: int, delta: np.ndarray,
                     touchdown_speed: float) -> list[tuple[int, object, np.ndarray, np.ndarray]]:
    """(step index, stance, p, ṗ) of the pre-impact poses of steps k .. k + steps − 1, each
    relative to its own stance ankle (the legs' kinematics do not change under a translation
    of the whole robot)."""
    out = []
    zero = np.zeros(3)
    tail = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -touchdown_speed])
    for i, s in enumerate(plan.steps):  # np.concatenate, not np.r_ (~10 µs of parsing each)
        if not step <= s.index < step + steps:
            continue
        landing = plan.steps[i + 1].foot if i + 1 < len(plan.steps) else plan.next_foot
        ankle = np.array(s.foot, float)
        sw = np.array(s.switch_state, float)
        p = np.concatenate((sw[:3] - delta - ankle, zero, np.array(landing, float) - ankle))
        out.append((s.index, s.stance, p, np.concatenate((sw[3:6], tail))))
    return out


def unreachable_landings(biped: Biped, plans: Sequence[Plan], step: int, steps: int,
                         com_offset: Sequence[float], touchdown_speed: float
                         ) -> list[str | None]:
    """:func:`unreachable_landing` of many candidates at once: every pre-impact pose of every
    candidate, relative to its stance ankle, in calls of :data:`LANDING_BATCH` samples per
    stance (padded), instead of one call per pose.

    Args:
        biped: The robot.
        plans: The candidates.
        step: Current step index k.
        steps: How many steps from k to check.
        com_offset: δ of the hip references [m] (3).
        touchdown_speed: ``trajectory.min_touchdown_speed`` [m/s].

    Returns:
        Per candidate, why (its first step whose pose is out of reach), or None.
    """
    delta = np.asarray(com_offset, float)
    by_stance: dict[object, list[tuple[int, int, np.ndarray, np.ndarray]]] = {}
    for c, pl in enumerate(plans):
        for index, stance, p, dp in _landing_samples(pl, step, steps, delta, touchdown_speed):
            by_stance.setdefault(stance, []).append((c, index, p, dp))
    first: dict[int, int] = {}
    origin = np.zeros(3)
    for stance, items in by_stance.items():
        for lo in range(0, len(items), LANDING_BATCH):
            chunk = items[lo:lo + LANDING_BATCH]
            pad = [chunk[0]] * (LANDING_BATCH - len(chunk))
            p = np.stack([x[2] for x in chunk + pad], axis=1)
            dp = np.stack([x[3] for x in chunk + pad], axis=1)
            for col in unreachable_samples(biped, stance, p, dp, origin):  # type: ignore[arg-type]
                if col < len(chunk):
                    c, index = chunk[col][0], chunk[col][1]
                    first[c] = min(first.get(c, index), index)
    return [None if c not in first else
            f"step {first[c]}'s pre-impact pose is out of the legs' reach"
            for c in range(len(plans))]
