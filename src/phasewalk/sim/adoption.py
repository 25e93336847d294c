r"""When a candidate re-plan is adopted over the plan in effect (``replanning.adoption =
"predicted"``), from both plans' predicted prospects (:mod:`phasewalk.sim.prospects`).

Two kinds of test, both on the prospects predicted from the measured state:

* vetoes (:meth:`AdoptionRule.veto`), each a reason with its numbers: in step k (the hand-over)
  the candidate's references alone ask the stance sole for more than it gives, leaving a CoM
  velocity error (``Prospect.contact_shortfall``) larger than the plan in effect's by more
  than the sole can still stop, ω (W/2 − m_y) (``Prospect.sole_capture``); they demand more
  than ``torque_veto`` times a hip/knee torque limit (and more than the plan in effect's); it
  takes a joint within ``joint_scale`` of its limit while the plan in effect
  does not come as close; its own predicted CoM leaves the legs' reach with a joint within
  ``joint_scale`` of its limit (no clean prospect to switch to); a candidate planned on the
  sole whose predicted centre of pressure leaves the sole more than ``cop_veto`` times as far
  as the plan in effect's (it plans a pivot the sole cannot hold); a sagittal sole candidate
  whose predicted score is below ``sagittal_score_ratio`` times the plan in effect's (or −1);
* the comparison (:meth:`AdoptionRule.adopt`): of the candidates that pass, the best (longer
  within reach, then the higher score) is adopted when its predicted CoM stays within the
  legs' reach at least ``reach_gain`` longer than the plan in effect's, or as long (both over the
  whole window) with a score higher by ``score_gain``.

The thresholds were calibrated on measured outcomes (README, *Adopting a re-plan only when it
is predicted to do better*): a seeded set of random pushes other than the one the README's
survival table is measured on, walked with re-planning off and with every best candidate
adopted (``AdoptionRule(compare=False)``), each adopted re-plan labelled by whether its walk
survived where the walk without re-planning did not, or the other way round.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from phasewalk.sim.prospects import COP_SCALE, JOINT_SCALE, Prospect

__all__ = ["DEFAULT_RULE", "AdoptionRule"]


@dataclass(frozen=True, slots=True)
class AdoptionRule:
    """Thresholds of the adoption check (module docstring).

    Attributes:
        torque_veto: Largest |τ| / τ_max of a hip/knee joint a candidate's references alone may
            demand (beyond the plan in effect's) [-].
        joint_scale: Joint-limit margin below which a candidate is vetoed [rad].
        reach_gain: How much longer the candidate's predicted CoM must stay within the legs'
            reach than the plan in effect's [s].
        score_gain: How much higher its score must be when both stay within reach [-].
        cop_veto: How many times farther outside the sole than the plan in effect's the
            predicted centre of pressure of a candidate planned on the sole may be [-]
            (a sagittal re-plan at the heel and the sole's lateral edge was predicted 16.7 m
            outside against 0.64 m and fell; README, *Sagittal re-plans on the sole*).
        sagittal_score_ratio: A sagittal sole candidate (toe or heel, ``Candidate.sagittal``)
            is out when its score is below this times the plan in effect's score (or −1,
            whichever is lower) [-] (the push map's −x cell at 31 % of step 3: a heel re-plan
            predicted −29.6 against −15.2, within reach longer, was adopted and fell where
            the walk without re-planning survives).
        compare: False: adopt the best candidate that passes the vetoes without comparing it
            with the plan in effect (for calibration only).
        contact_veto: Veto a candidate whose references leave more of the sole's shortfall
            than the plan in effect's by more than the sole can stop (module docstring;
            README, *What the sole cannot give*).
        sole_joint_margin: Veto a candidate planned on the sole that takes a joint closer to
            its limit than the plan in effect (measured, not the default; README, *Re-plans on
            the sole*: at their off limits the walks of three lateral push-map cells then reach
            the map's horizon, as without re-planning, but three seed-1 random walks that
            survive without re-planning fall).
    """

    torque_veto: float = 5.0
    cop_veto: float = 10.0
    sagittal_score_ratio: float = 1.5
    joint_scale: float = JOINT_SCALE
    reach_gain: float = 0.05
    score_gain: float = 0.0
    compare: bool = True
    sole_joint_margin: bool = False
    contact_veto: bool = True

    def veto(self, new: Prospect, new_refs: Prospect, keep: Prospect, keep_refs: Prospect,
             on_sole: bool = False, sagittal: bool = False) -> str | None:
        """Why a candidate is out (None: it is not).

        Args:
            new: The candidate's prospect (CoM rolled out, tracking error included).
            new_refs: Its references alone (``rollout=False, error=False``).
            keep: The plan in effect's prospect.
            keep_refs: The plan in effect's references alone.
            on_sole: The candidate is planned on the sole (``Candidate.on_sole``): with
                :attr:`sole_joint_margin` it is out when it takes a joint closer to its limit
                than the plan in effect does.
            sagittal: A sagittal sole candidate (:attr:`sagittal_score_ratio`).
        """
        if sagittal and new.score < self.sagittal_score_ratio * min(keep.score, -1.0):
            return (f"on the sole's length, its predicted score {new.score:.3g} is below "
                    f"{self.sagittal_score_ratio:g} times the plan in effect's "
                    f"({keep.score:.3g})")
        if on_sole and self.sole_joint_margin and new.joint_margin < keep.joint_margin:
            return (f"on the sole, it takes a joint within {new.joint_margin:.3f} rad of its "
                    f"limit, closer than the plan in effect ({keep.joint_margin:.3f} rad)")
        if (on_sole and new.cop_margin < 0
                and new.cop_margin < self.cop_veto * min(keep.cop_margin, -COP_SCALE)):
            return (f"on the sole, its centre of pressure is predicted {-1e3 * new.cop_margin:.0f}"
                    f" mm outside the sole (the plan in effect: {-1e3 * keep.cop_margin:.0f} mm)")
        contact = self.contact_reason(new_refs, keep_refs)
        if contact is not None:
            return contact
        if new_refs.torque_ratio > max(self.torque_veto, keep_refs.torque_ratio):
            return (f"its references demand {new_refs.torque_ratio:.1f} times a joint's torque "
                    f"limit (the plan in effect's {keep_refs.torque_ratio:.2f})")
        if new.joint_margin < min(keep.joint_margin, self.joint_scale):
            return (f"it takes a joint within {new.joint_margin:.3f} rad of its limit (the plan "
                    f"in effect: {keep.joint_margin:.3f} rad)")
        if np.isfinite(new.reach) and new.joint_margin < self.joint_scale:
            return (f"its predicted CoM leaves the legs' reach after {new.reach:.3f} s with a "
                    f"joint {new.joint_margin:.3f} rad from its limit (no clean prospect to "
                    "switch to)")
        return None

    def contact_reason(self, new_refs: Prospect, keep_refs: Prospect) -> str | None:
        """The contact veto of :meth:`veto` alone (None: it does not fire). Its numbers are
        all of step k (``Prospect.contact_shortfall``, ``contact_ratio``, ``sole_capture``),
        so a prediction over step k alone decides it as one over the whole window does.

        Args:
            new_refs: The candidate's references alone (``rollout=False, error=False``).
            keep_refs: The plan in effect's references alone.
        """
        extra = new_refs.contact_shortfall - keep_refs.contact_shortfall
        if not (self.contact_veto and extra > new_refs.sole_capture):
            return None
        return (f"in step k the sole cannot give what its references ask (up to "
                f"{new_refs.contact_ratio:.3g} times its centre-of-pressure and friction "
                f"limits; inf: the foot would pull on the ground): a CoM velocity error of "
                f"{new_refs.contact_shortfall:.3f} m/s (the plan in effect's "
                f"{keep_refs.contact_shortfall:.3f}), more than the "
                f"{new_refs.sole_capture:.3f} m/s the sole can stop")

    def adopt(self, new: Prospect, keep: Prospect) -> bool:
        """Whether the best candidate ``new`` is adopted over the plan in effect ``keep``."""
        if not self.compare:
            return True
        if np.isfinite(new.reach) or np.isfinite(keep.reach):
            return bool(new.reach >= keep.reach + self.reach_gain)
        return new.score > keep.score + self.score_gain


DEFAULT_RULE = AdoptionRule()
"""The rule a :class:`~phasewalk.sim.supervisor.Replanner` uses unless given another."""
