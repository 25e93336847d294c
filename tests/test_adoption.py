"""The adoption rule (sim/adoption.py) on predicted prospects."""

from __future__ import annotations

import numpy as np

from phasewalk.sim.adoption import AdoptionRule
from phasewalk.sim.prospects import Prospect


def _p(reach: float = np.inf, joint: float = 0.3, cop: float = 0.02, torque: float = 40.0,
       ratio: float = 0.5) -> Prospect:
    return Prospect(joint, cop, 100.0, torque, 3.0, reach, ratio)


def test_vetoes_name_their_numbers():
    rule = AdoptionRule()
    keep = _p(reach=0.3, joint=0.2, ratio=1.2)
    assert "7.0 times" in rule.veto(_p(ratio=7.0), _p(ratio=7.0), keep, keep)
    # references within 5 times, or no worse than the plan in effect's: no torque veto
    assert rule.veto(_p(), _p(ratio=4.9), keep, keep) is None
    assert rule.veto(_p(), _p(ratio=7.0), keep, _p(ratio=8.0)) is None
    assert "0.050 rad" in rule.veto(_p(joint=0.05), _p(), keep, keep)
    assert "no clean prospect" in rule.veto(_p(reach=0.4, joint=0.09), _p(), _p(joint=0.05),
                                            keep)


def test_adopt_needs_the_calibrated_reach_gain():
    rule = AdoptionRule(reach_gain=0.05)
    keep = _p(reach=0.40)
    assert not rule.adopt(_p(reach=0.44), keep)
    assert rule.adopt(_p(reach=0.46), keep)
    assert rule.adopt(_p(), keep)  # within reach over the whole window
    assert not rule.adopt(_p(reach=0.3), _p())
    # both within reach: the score decides
    assert rule.adopt(_p(cop=0.03), _p(cop=0.02)) is (rule.score_gain < 0.5)
    assert not rule.adopt(_p(cop=0.01), _p(cop=0.02))
    assert AdoptionRule(compare=False).adopt(_p(reach=0.1), _p())


def test_the_sole_joint_margin_veto_only_for_candidates_on_the_sole():
    """AdoptionRule(sole_joint_margin=True) vetoes a candidate on the sole that takes a joint
    closer to its limit than the plan in effect, and nothing else; off by default."""
    from phasewalk.sim.adoption import AdoptionRule
    from phasewalk.sim.prospects import Prospect

    new = Prospect(0.128, 0.01, 10.0, 10.0, 3.0)
    keep = Prospect(0.171, 0.01, 10.0, 10.0, 3.0, reach=0.27)
    strict = AdoptionRule(sole_joint_margin=True)
    assert "closer than the plan in effect (0.171 rad)" in strict.veto(new, new, keep, keep,
                                                                       on_sole=True)
    assert strict.veto(new, new, keep, keep, on_sole=False) is None
    assert AdoptionRule().veto(new, new, keep, keep, on_sole=True) is None
