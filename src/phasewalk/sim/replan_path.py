r"""The re-planning path of the supervisor of Fig. 2: re-plan, weigh candidates, adopt one.

The supervisor (:mod:`phasewalk.sim.supervisor`) calls it with the disturbed state; it
computes the re-plan's candidates, checks them and adopts one (or none).

A re-plan is computed in two parts, each timed on the wall clock: first the NLP, the plan and
Algorithm 2 for the re-planned step and the next (what the robot needs before its second
landing, :data:`FIRST_STEPS`), then Algorithm 2 for the rest of the horizon. Nothing is built
inside a tick: the NLPs and the Algorithm 2 solvers exist before the loop starts, and one dry
re-plan (:meth:`ReplanPath.warm_up`) has run each of them once. Under the fixed latency the
re-plan's first step starts at the instant it takes effect, on its own CoM flow
(:func:`~phasewalk.sim.candidate_check.from_adoption`). The result is a
:class:`~phasewalk.sim.replan_record.Pending` re-plan that the supervisor hands over once its
latency has passed.

Adoption (``replanning.adoption``). With ``"predicted"`` (the default) a computed re-plan is
adopted only when it is predicted to do better on the full-order robot than the plan in effect
(:mod:`phasewalk.sim.prospects`, from the measured state, over the steps it changes and the
next two; the rule is :mod:`phasewalk.sim.adoption`'s); a declined re-plan is an event with
both predictions. The candidates weighed (:mod:`phasewalk.sim.candidates`) are the configured
NLPs' re-plans, and, when judged, the same with their lateral feet re-placed from the disturbed
lateral state (:mod:`phasewalk.planner.recapture`) and the plan in effect's footholds re-timed
through the disturbed state with lateral capture. All are built (an NLP or Algorithm 1 each);
those whose pre-impact poses are out of reach are dropped, the rest ranked by the reduced
model (:func:`~phasewalk.sim.candidate_ranking.capture_residual`: how far the measured CoM's
PIPM flow about their feet ends from the plan's orbit) and checked best first, at most
:data:`FULL_CHECKS` of them (Algorithm 2 and two predictions each; those not on the sole
first over step k only, :mod:`phasewalk.sim.candidate_check`); the first that passes is
adopted (``strategy = "auto"``: the strategies' own re-plans are all checked first, the best
adopted if it passes). ``"always"`` adopts every
re-plan (the paper's supervisor). The re-plan starts from the nominal CoM plus the detected
jump, or from the measured CoM state (``replanning.start = "measured"``).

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

import numpy as np

from phasewalk.codegen import compiled_or_fallback
from phasewalk.exceptions import PhasewalkError
from phasewalk.model.biped import Biped
from phasewalk.planner.automaton import Automaton, Classification
from phasewalk.planner.keyframes import Plan
from phasewalk.planner.replan import ReplanSolver
from phasewalk.problem import Adoption, LatencyModel, Problem, ReplanStrategy, Stance
from phasewalk.sim import candidates as candidate_set
from phasewalk.sim.adoption import AdoptionRule
from phasewalk.sim.candidate_check import FULL_CHECKS, CandidateCheck, from_adoption
from phasewalk.sim.candidate_ranking import capture_residual, unreachable_landings
from phasewalk.sim.candidates import Candidate, candidates
from phasewalk.sim.prospects import (
    SAMPLE_COUNTS,
    PredictionFunctions,
    Prospect,
    generated_samples,
    predict,
)
from phasewalk.sim.reference import Retarget, StepReference, TickState
from phasewalk.sim.replan_record import Pending, ReplanRecord, Solvers
from phasewalk.sim.result import Event, EventKind
from phasewalk.trajectory import NominalTrajectory, algorithm2, complete, regenerate
from phasewalk.trajectory.algorithm2_solver import Algorithm2
from phasewalk.trajectory.chain import ChainedAlgorithm2

__all__ = ["AUTO_CANDIDATES", "FIRST_STEPS", "FULL_CHECKS", "ReplanPath"]

_LOG = logging.getLogger(__name__)
AUTO_CANDIDATES = ((ReplanStrategy.KEYFRAME, 1), (ReplanStrategy.COM_SURFACE, 1),
                   (ReplanStrategy.COM_SURFACE, 2))
"""(strategy, H) the supervisor chooses among under ``replanning.strategy = "auto"``."""
FIRST_STEPS = 2
"""Steps regenerated before a re-plan's first references are ready: the re-planned one and
the next."""


@dataclass(slots=True)
class ReplanPath(CandidateCheck):
    """The supervisor's re-planning path: its solvers, the candidates' check, the choice.

    Args:
        problem: Robustness, re-planning and latency settings.
        biped: The robot.
        events: The supervisor's event list (failed and declined re-plans are appended to it).
        rule: When a candidate is adopted over the plan in effect (:mod:`phasewalk.sim.
            adoption`).

    Attributes:
        solvers: The re-planning NLPs per (strategy, H) (empty until :meth:`build`).
        algorithm2: Algorithm 2's solvers per stance (empty until :meth:`build`).
        last_prospects: The plan in effect's and the last weighed candidate's prospects, or
            None before the first adoption check.
        last_choice: The text of the last adopted candidate's choice ("" before one).
        last_data: Its numbers (event data).
        prediction: What the adoption check's predictions evaluate their samples with (set by
            :meth:`build`; None: the symbolic Functions).
        staged: Decide the contact veto of a candidate not planned on the sole on step k
            before solving its later steps (:mod:`phasewalk.sim.candidate_check`); False:
            every candidate checked is solved over all the steps of the check first (the same
            decisions, slower).
        judged: The plan in effect's prospect the supervisor predicted at this tick, (t,
            prospect), reused by the check (:mod:`phasewalk.sim.candidate_check`).
    """

    problem: Problem
    biped: Biped
    events: list[Event]
    rule: AdoptionRule
    solvers: dict[tuple[ReplanStrategy, int], ReplanSolver] = field(default_factory=dict)
    algorithm2: Mapping[Stance, Algorithm2] = field(default_factory=dict)
    last_prospects: tuple[Prospect, Prospect] | None = None
    last_choice: str = ""
    last_data: dict[str, float] = field(default_factory=dict)
    prediction: PredictionFunctions | None = None
    staged: bool = True
    judged: tuple[float, Prospect] | None = None

    def build(self, replacements: Solvers) -> None:
        """Build every solver a re-plan uses (before the loop starts).

        Args:
            replacements: The re-planning NLP's and Algorithm 2's solvers (the NLP's is used
                for the configured strategy; ``strategy = "auto"`` builds IPOPT NLPs).
        """
        r, g = self.problem.replanning, self.problem.planner.gravity
        if r.strategy is ReplanStrategy.AUTO:
            self.solvers = {(st, h): ReplanSolver(h, st, g) for st, h in AUTO_CANDIDATES}
        else:
            self.solvers = {(r.strategy, r.horizon): ReplanSolver(
                r.horizon, r.strategy, g, replacements.replan)}
        a2 = replacements.algorithm2  # generated chains (trajectory.chain) are kept as given
        self.algorithm2 = a2 if isinstance(a2, ChainedAlgorithm2) else {
            stance: algorithm2(self.biped, stance, a2) for stance in Stance}
        samples = replacements.prospects
        if samples is None and not isinstance(replacements.algorithm2, str):
            samples = compiled_or_fallback(lambda: generated_samples(self.biped),
                                           required=False,
                                           what="the adoption check's generated predictions",
                                           fallback="symbolic predictions", log=_LOG)
        self.prediction = PredictionFunctions(self.biped, samples)
        self.prediction.prepare(SAMPLE_COUNTS)

    def warm_up(self, plan: Plan, nominal: NominalTrajectory) -> None:
        """One dry re-plan of the undisturbed nominal in the middle of its second step, on
        the path :meth:`replan` takes (NLP, plan, Algorithm 2, references, the adoption
        check's predictions, the rest of the horizon): every Function those build on first
        use exists, and every solver (a generated twin's code and work memory) has run once,
        before the loop starts (measured: the first call of a generated re-planning NLP took
        66 ms, later ones 1 ms). The solvers' warm starts are dropped after it, so the walk's
        first re-plan starts as without it; a failing warm-up is only logged."""
        r = self.problem.replanning
        rec = nominal.steps[min(1, len(nominal.steps) - 1)]
        t = 0.5 * (rec.t_start + rec.t_end)
        p, dp, _ = nominal.step_reference(rec.index, t)
        start = nominal.com_state(p[0:3], dp[0:3])
        judged = r.strategy is ReplanStrategy.AUTO or r.adoption is Adoption.PREDICTED
        h_max = max(h for _, h in self.solvers)
        n_first = max(FIRST_STEPS, h_max + 3 if judged else 0)
        adopt = t + (r.latency if r.latency_model is LatencyModel.FIXED else 0.0)
        a2 = self.algorithm2
        for (strategy, h), solver in self.solvers.items():
            settings = dataclasses.replace(r, strategy=strategy, horizon=h)
            try:
                result = solver.solve(plan, self.problem.planner, settings, t, start,
                                      step=rec.index, swing_foot=p[6:9])
                result = dataclasses.replace(result, plan=from_adoption(result.plan, adopt))
                first = regenerate(nominal, result.plan, self.biped, from_step=rec.index,
                                   solver=a2, steps=n_first)
                ref = StepReference(first, result.plan)
                if judged:
                    unreachable_landings(self.biped, [result.plan], rec.index, n_first,
                                         nominal.com_offset,
                                         self.problem.trajectory.min_touchdown_speed)
                    q, v = self.biped.solve_inverse_kinematics(rec.stance, p, dp,
                                                               rec.stance_ankle)
                    args = (rec.index, t, q, v, h_max + 2, nominal.com_offset)
                    for pl, rf in ((plan, StepReference(nominal, plan)),
                                   (result.plan, ref)):
                        predict(self.biped, self.problem.control, pl, rf, *args,
                                functions=self.prediction)
                        predict(self.biped, self.problem.control, pl, rf, *args,
                                rollout=False, error=False, functions=self.prediction)
                complete(first, self.biped, solver=a2, previous=nominal)
            except PhasewalkError as e:
                _LOG.debug("warm-up re-plan (%s, H = %d) failed: %s", strategy.value, h, e)
            finally:
                solver.forget()

    def replan(self, state: TickState, c: Classification, t0: float, plan: Plan,
               nominal: NominalTrajectory, start: np.ndarray, swing_foot: np.ndarray,
               follow_up: bool = False) -> Pending | None:
        """Compute a re-plan now (timed); the supervisor hands it over when its time comes.

        Args:
            state: The measured state of the tick.
            c: Its classification against the automaton in effect.
            t0: The wall clock (``time.perf_counter``) at the start of the tick [s].
            plan: The plan in effect.
            nominal: Its nominal outputs.
            start: The re-plan's CoM start state (position [m], velocity [m/s]).
            swing_foot: The nominal swing-ankle position of step k now [m].
            follow_up: A follow-up re-plan (no new jump): no sagittal sole candidates
                (:meth:`_sagittal_reach`).

        Returns:
            The computed re-plan, or None (failed or declined: an event says so).
        """
        k, r = state.step, self.problem.replanning
        # The references in effect run until the re-plan takes effect (fixed latency): its
        # outputs start there, from them (module docstring).
        adopt = state.t + (r.latency if r.latency_model is LatencyModel.FIXED else 0.0)
        a2 = self.algorithm2
        auto = r.strategy is ReplanStrategy.AUTO
        judged = auto or r.adoption is Adoption.PREDICTED
        # what the robot needs before its second landing, and what the adoption check looks
        # at (the steps a re-plan changes and the next two)
        h_max = max(h for _, h in self.solvers)
        n_first = max(FIRST_STEPS, h_max + 3 if judged else 0)
        errors: list[str] = []
        built = candidates(self.solvers, plan, self.problem.planner, r, state.t, start, k,
                           swing_foot, judged, errors,
                           ground=nominal.ground if len(nominal.ground) else None,
                           sole_length=self.biped.foot.length,
                           cop_reach=self._cop_reach(),
                           sagittal_reach=self._sagittal_reach(follow_up))
        chosen: tuple[Candidate, NominalTrajectory, StepReference] | None = None
        if judged:  # every candidate built (cheap), then checked best first (module docstring)
            com = nominal.com_state(state.q, state.v)
            ranked = []
            every = list(built)
            whys = unreachable_landings(self.biped, [c.plan for c in every], k, n_first,
                                        nominal.com_offset,
                                        self.problem.trajectory.min_touchdown_speed)
            for i, (cand, why) in enumerate(zip(every, whys, strict=True)):
                if why is not None:
                    errors.append(f"{cand.name}: {why}")
                    continue
                ranked.append((self._residual(cand, plan, k, state.t, com, h_max + 2), i, cand))
            ranked.sort(key=lambda x: x[:2])
            if ranked:
                chosen, tried = self._adopt(state, plan, nominal, ranked, h_max, n_first,
                                            adopt, errors)
                if chosen is None and tried:
                    return None  # declined (an event)
        else:  # the configured NLP's re-plan (the paper's supervisor)
            for cand in built:
                try:
                    chosen = self._references(cand, nominal, k, n_first, adopt)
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
            full = complete(first, self.biped, solver=a2, previous=nominal)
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
        return Pending(record, Retarget(result.plan, first_ref, text, data),
                        Retarget(result.plan, full_ref, text, data), first, full,
                        Automaton.from_plan(result.plan, self.problem.robustness),
                        state.t + latency, ready_full)

    def _cop_reach(self) -> tuple[float, float] | None:
        """The centre-of-pressure reach the sole-pivot candidates plan with (sagittal, lateral)
        [m]: the enforced sole's half sizes less ``control.cop_margin``, times
        :data:`~phasewalk.sim.candidates.COP_FRACTION` (None when both are 0)."""
        fx, fy = candidate_set.COP_FRACTION
        if not (fx > 0 or fy > 0):
            return None
        foot, margin = self.biped.foot, self.problem.control.cop_margin
        return (fx * (0.5 * foot.length - margin[0]), fy * (0.5 * foot.width - margin[1]))

    def _sagittal_reach(self, follow_up: bool = False) -> tuple[float, float] | None:
        """The sagittal sole-pivot candidates' reach (toe, heel) [m]: the enforced sole's half
        length less ``control.cop_margin``, times :data:`~phasewalk.sim.candidates.
        SAGITTAL_COP_FRACTION` (None when both are 0, and in a follow-up re-plan: seed-0
        random push 42, (+0.10, −0.18) m/s, a toe follow-up in step 5 was adopted and the
        walk, which survives without re-planning, fell at a hip-roll limit; at −x 31 % of the
        push map, 0.59 m/s, a heel follow-up in step 4 likewise; none saved a walk)."""
        ft, fh = candidate_set.SAGITTAL_COP_FRACTION
        if follow_up or not (ft > 0 or fh > 0):
            return None
        half = 0.5 * self.biped.foot.length - self.problem.control.cop_margin[0]
        return (ft * half, fh * half)

    def _residual(self, cand: Candidate, plan: Plan, step: int, t: float, com: np.ndarray,
                  horizon: int) -> float:
        """The reduced model's ranking of a candidate (:func:`~phasewalk.sim.candidate_ranking.
        capture_residual` against the plan in effect; inf if it cannot be evaluated) [m]."""
        try:
            return capture_residual(cand.plan, plan, step, t, com, horizon)
        except PhasewalkError:
            return float("inf")
