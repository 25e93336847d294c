"""What a run-time re-plan is built with and leaves behind.

The loop's solvers, the record of one re-planning event and of one judged jump, and a
computed re-plan pending its latency (:mod:`phasewalk.sim.supervisor`,
:mod:`phasewalk.sim.replan_path`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca

from phasewalk.planner.automaton import Automaton
from phasewalk.planner.keyframes import Plan
from phasewalk.problem import Stance
from phasewalk.sim.reference import Retarget
from phasewalk.trajectory import NominalTrajectory

__all__ = ["JudgeRecord", "Pending", "ReplanRecord", "Solvers"]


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
        prospects: The adoption check's per-sample prediction Function per stance
            (``sim.prospects.prediction_sample``'s twins), or None: its generated twins
            (``sim.prospects.generated_samples``) when ``algorithm2`` holds generated solvers
            and a C compiler exists, else the symbolic Functions.
    """

    replan: str | ca.Function = "ipopt"
    algorithm2: str | Mapping[Stance, ca.Function] = "ipopt"
    qp_data: Mapping[Stance, ca.Function] | None = None
    prospects: Mapping[Stance, ca.Function] | None = None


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


@dataclass(frozen=True, slots=True)
class JudgeRecord:
    """One judged jump: the plan in effect predicted from the measured state at a detection
    whose state R still admits (``replanning.adoption = "predicted"``,
    ``sim.supervisor.doomed``). Its time is on the re-planning path (detection → references),
    not the control tick's: it is not in the supervisor's ``tick_times``; when it triggers a
    re-plan it is part of that re-plan's ``wall_first`` too.

    Attributes:
        time: The detection tick's time [s].
        step: Step index k at that time.
        wall: Wall time of the prediction [s].
        cpu: Thread CPU time of the prediction [s].
        doomed: Whether the plan in effect was predicted doomed (a re-plan followed).
    """

    time: float
    step: int
    wall: float
    cpu: float
    doomed: bool


@dataclass(slots=True)
class Pending:
    """A computed re-plan waiting for its latency to pass.

    Attributes:
        record: Its record (``applied`` and ``rest_time`` are set at the hand-over).
        first: The references of its first steps (:data:`~phasewalk.sim.replan_path.
            FIRST_STEPS` or more).
        full: The references of the whole horizon.
        first_nominal: The nominal outputs behind ``first``.
        full_nominal: The nominal outputs behind ``full``.
        automaton: H_PSP of the new plan.
        ready_first: When ``first`` takes effect [s].
        ready_full: When ``full`` takes effect at the earliest [s].
        delivered: Whether ``first`` has taken effect.
    """

    record: ReplanRecord
    first: Retarget
    full: Retarget
    first_nominal: NominalTrajectory
    full_nominal: NominalTrajectory
    automaton: Automaton
    ready_first: float
    ready_full: float
    delivered: bool = False
