r"""The adoption check of a re-plan's candidates (``replanning.adoption = "predicted"``, and
``strategy = "auto"``): the plan in effect's prospects from the measured state, then the
candidates the reduced model ranks best first, each with its references (Algorithm 2) and its
prospects (:mod:`phasewalk.sim.prospects`), judged by the rule of :mod:`phasewalk.sim.adoption`
until one is adopted or :data:`FULL_CHECKS` were checked (:class:`CandidateCheck`, the part of
:class:`~phasewalk.sim.replan_path.ReplanPath` that checks).

Order and cost. A candidate's check costs Algorithm 2 over the steps it changes and the next
two, and two predictions. A candidate not planned on the sole is regenerated over step k
first: its references alone over step k decide the contact veto
(``AdoptionRule.contact_reason``, whose numbers are all of step k), and only a candidate that
passes it has its later steps solved (:func:`~phasewalk.trajectory.extend`: the solves of one
regeneration) and its prospects predicted over the whole window. The vetoes before the contact
veto apply to candidates on the sole only, so the veto found, its reason and its numbers are
those of the check that solves every candidate over all its steps first
(``CandidateCheck.staged = False``); only a candidate whose later steps Algorithm 2 cannot solve
is a vetoed candidate here where it would be a failed one there. Every step of the check's
regeneration starts at the old trajectory's solution (:data:`CHECK_GUESSED`). Measured on the
re-plan bench's 16 events (README, *Order and cost*): 56.9 -> ~20 ms median, 134.6 -> ~45 ms
p99 of thread CPU per event with the generated solvers and chains, the same decisions.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from phasewalk.exceptions import PhasewalkError
from phasewalk.model.biped import Biped
from phasewalk.planner.keyframes import Plan
from phasewalk.problem import Problem, ReplanStrategy, Stance
from phasewalk.sim.adoption import AdoptionRule
from phasewalk.sim.candidates import Candidate, CandidateKind
from phasewalk.sim.prospects import PredictionFunctions, Prospect, predict
from phasewalk.sim.reference import StepReference, TickState
from phasewalk.sim.result import Event, EventKind
from phasewalk.trajectory import NominalTrajectory, extend, regenerate
from phasewalk.trajectory.algorithm2_solver import Algorithm2
from phasewalk.trajectory.chain import ChainedAlgorithm2

__all__ = ["CHECK_GUESSED", "FULL_CHECKS", "CandidateCheck", "PredictionStart",
           "from_adoption"]

FULL_CHECKS = 3
"""Candidates (the reduced model's best first) taken through Algorithm 2 and the full-order
check at a re-plan, besides ``strategy = "auto"``'s own NLPs (each costs Algorithm 2 over
H + 3 steps, more when its swing fails, and two predictions). 3 since the candidates on the
sole: with 2 they took the lateral contrast's second check, and its adopted point-foot
candidate was not checked (the walk fell)."""
CHECK_GUESSED = 4
"""Steps of a candidate's regeneration for the check (k .. k + H + 2) whose Algorithm 2 starts
at the old trajectory's solution of the same step (a re-plan's own regeneration starts only
k and k+1 there, ``trajectory.regeneration.GUESSED_VELOCITIES``, measured on the NLP's
re-plans). Measured on the re-plan bench's 16 events with the generated chains: step k+2 of
the lateral-capture candidates took 3–60 ms from the naive touchdown velocity and one solve
of about 1.5 ms from the old solution; median 35 -> 23 ms, p99 66 -> 50 ms of thread CPU per
event, the same decisions and events, and the adopted references within 3.5e-10 m/s of
touchdown velocity (the same optimum); on the seed-0 random pushes (IPOPT) the same outcomes
and events but one number of a declined candidate (its centre of pressure over a vertical
force near zero, 7115 against 6983 mm outside the sole)."""

Checked = tuple[Candidate, NominalTrajectory, StepReference]
"""A checked candidate (from its adoption instant), its references over the check's steps and
their ``StepReference``."""


class PredictionStart(NamedTuple):
    """Where the check's predictions start (:func:`~phasewalk.sim.prospects.predict`'s
    arguments after the plan and its references, in its order).

    Attributes:
        step: Current step index k.
        t: Time of the measured state [s].
        q: The measured configuration.
        v: The measured velocity.
        horizon: Steps after k predicted.
        com_offset: δ of the hip references [m] (3).
    """

    step: int
    t: float
    q: np.ndarray
    v: np.ndarray
    horizon: int
    com_offset: np.ndarray


Staged = tuple[Candidate, Prospect, Checked, Prospect]
"""The best candidate of an exhaustive stage so far: the candidate, its prospect, its checked
references (:data:`Checked`) and its references' prospect alone."""


class CandidateCheck:
    """The checking part of :class:`~phasewalk.sim.replan_path.ReplanPath` (a base of it: the
    attributes below are its fields).

    Attributes:
        problem: Control, re-planning settings.
        biped: The robot.
        events: The supervisor's event list (declined re-plans are appended to it).
        rule: The adoption rule.
        algorithm2: Algorithm 2's solvers per stance (or the generated chains).
        prediction: What the predictions evaluate their samples with.
        staged: Decide the contact veto of a candidate not planned on the sole on step k
            first (module docstring); False: solve every checked candidate over all the
            check's steps first (the same decisions, slower).
        last_prospects, last_choice, last_data: The last check's prospects, choice text and
            numbers.
        judged: (t, the plan in effect's prospect) already predicted at the tick of time t
            with the check's arguments (the supervisor's ``doomed`` judgement), which the
            check then takes instead of predicting it again; None: none.
    """

    __slots__ = ()
    problem: Problem
    biped: Biped
    events: list[Event]
    rule: AdoptionRule
    algorithm2: Mapping[Stance, Algorithm2] | ChainedAlgorithm2
    prediction: PredictionFunctions | None
    staged: bool
    last_prospects: tuple[Prospect, Prospect] | None
    last_choice: str
    last_data: dict[str, float]
    judged: tuple[float, Prospect] | None

    def _references(self, cand: Candidate, nominal: NominalTrajectory, step: int,
                    n_first: int, adopt: float
                    ) -> Checked:
        """A candidate starting at its adoption instant, with its references over the first
        ``n_first`` steps (Algorithm 2)."""
        cand = dataclasses.replace(cand, plan=from_adoption(cand.plan, adopt))
        first = regenerate(nominal, cand.plan, self.biped, from_step=step,
                           solver=self.algorithm2, steps=n_first, guessed=CHECK_GUESSED)
        return cand, first, StepReference(first, cand.plan)

    def _staged(self, cand: Candidate, nominal: NominalTrajectory, n_first: int, adopt: float,
                args: PredictionStart, keep_refs: Prospect
                ) -> tuple[Checked | None, str | None]:
        """A candidate's references over the first ``n_first`` steps (:meth:`_references`),
        or, for a candidate not planned on the sole, the contact veto's reason when its
        references alone over step k already fire it (``AdoptionRule.contact_reason``: its
        numbers are all of step k), its later steps then not solved.

        The veto :meth:`_adopt` would find is the same: the vetoes before the contact veto
        apply to candidates on the sole only, and Algorithm 2 of step k is the same solve
        either way (:func:`~phasewalk.trajectory.extend` carries a partial regeneration on
        with the solves one regeneration makes). One difference: a candidate whose later
        steps Algorithm 2 cannot solve is a vetoed candidate here, a failed one there.

        Args:
            cand: The candidate.
            nominal: The nominal outputs in effect.
            n_first: Steps regenerated for the check.
            adopt: When the re-plan takes effect [s].
            args: Where the predictions start.
            keep_refs: The plan in effect's references alone (the veto's comparison).

        Raises:
            PhasewalkError: If Algorithm 2 fails on a step it solves.
        """
        if cand.on_sole or not (self.staged and self.rule.contact_veto):
            return self._references(cand, nominal, args.step, n_first, adopt), None
        cand, step_k, ref = self._references(cand, nominal, args.step, 1, adopt)
        over_k = predict(self.biped, self.problem.control, cand.plan, ref,
                         *args._replace(horizon=0), rollout=False, error=False,
                         functions=self.prediction)
        why = self.rule.contact_reason(over_k, keep_refs)
        if why is not None:
            return None, why
        first = extend(step_k, nominal, self.biped, solver=self.algorithm2, steps=n_first,
                       guessed=CHECK_GUESSED)
        return (cand, first, StepReference(first, cand.plan)), None

    def _adopt(self, state: TickState, plan: Plan, nominal: NominalTrajectory,
               ranked: list[tuple[float, int, Candidate]], horizon: int, n_first: int,
               adopt: float, errors: list[str]
               ) -> tuple[Checked | None, int]:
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
        predicted margin, Section 4.2); the lateral-capture candidates follow as above. A
        declined re-plan is an event with both predictions; an adopted one's numbers go into
        its event."""
        args = PredictionStart(state.step, state.t, state.q, state.v, horizon + 2,
                               nominal.com_offset)
        ctl, old_ref = self.problem.control, StepReference(nominal, plan)
        fns = self.prediction
        judged, self.judged = self.judged, None
        keep = (judged[1] if judged is not None and judged[0] == state.t else
                predict(self.biped, ctl, plan, old_ref, *args, functions=fns))
        keep_d = predict(self.biped, ctl, plan, old_ref, *args, rollout=False, error=False,
                         functions=fns)
        best: tuple[Candidate, Prospect] | None = None
        reasons, rule, tried, new = [], self.rule, 0, keep
        own = CandidateKind.NLP  # the strategies' own re-plans
        stages = ([[c for _, _, c in ranked if c.kind is own],
                   [c for _, _, c in ranked if c.kind is not own]]
                  if self.problem.replanning.strategy is ReplanStrategy.AUTO
                  else [[], [c for _, _, c in ranked]])
        for exhaustive, stage in zip((True, False), stages, strict=True):
            stage_best: Staged | None = None
            for n, cand in enumerate(stage):
                if not exhaustive and n >= FULL_CHECKS:
                    reasons.append(f"not checked: {', '.join(c.name for c in stage[n:])}")
                    break
                try:
                    found, why = self._staged(cand, nominal, n_first, adopt, args, keep_d)
                except PhasewalkError as e:
                    errors.append(f"{cand.name}: {e}")
                    continue
                tried += 1
                if why is not None:  # the contact veto, decided on step k (_staged)
                    reasons.append(f"{cand.name}: {why}")
                    continue
                assert found is not None
                ref = found[2]
                new = predict(self.biped, ctl, found[0].plan, ref, *args, functions=fns)
                new_d = predict(self.biped, ctl, found[0].plan, ref, *args, rollout=False,
                                error=False, functions=fns)
                why = rule.veto(new, new_d, keep, keep_d, on_sole=cand.on_sole,
                                sagittal=cand.sagittal)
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
                        stage_best = (cand, new, found, new_d)
                    else:
                        reasons.append(f"{cand.name}: predicted {new.text()}")
                    continue
                if rule.adopt(new, keep):
                    rest = [c.name for c in stage[n + 1:]]
                    return self._chosen(found, new, keep, reasons, rest, tried,
                                        len(ranked), (new_d, keep_d)), tried
                reasons.append(f"{cand.name}: predicted {new.text()}")
            if stage_best is not None:
                if rule.adopt(stage_best[1], keep):
                    rest = [c.name for c in stages[1]]
                    return self._chosen(stage_best[2], stage_best[1], keep, reasons, rest,
                                        tried, len(ranked), (stage_best[3], keep_d)), tried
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

    def _chosen(self, found: Checked, new: Prospect,
                keep: Prospect, reasons: list[str], rest: list[str], tried: int,
                total: int, refs: tuple[Prospect, Prospect]
                ) -> Checked:
        """Record the adopted candidate's choice text and numbers (``refs``: its and the plan
        in effect's references alone); return it."""
        self.last_prospects = (keep, new)
        self.last_choice = (f"{found[0].name}, {new.text()} (the plan in effect: {keep.text()})"
                            + (f"; not {'; '.join(reasons)}" if reasons else "")
                            + (f"; not checked: {', '.join(rest)}" if rest else ""))
        self.last_data = {**_prospect_data(new, keep), "checked": float(tried),
                          "candidates": float(total),
                          "contact_new": refs[0].contact_ratio,
                          "contact_keep": refs[1].contact_ratio,
                          "shortfall_new": refs[0].contact_shortfall,
                          "shortfall_keep": refs[1].contact_shortfall}
        return found


def from_adoption(plan: Plan, t: float) -> Plan:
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
