"""Hybrid full-order simulation: continuous dynamics, touchdown events, impacts and pushes."""

from phasewalk.sim.dynamics import BAUMGARTE, StanceDynamics
from phasewalk.sim.events import FailureLimits, OutputResetMap, apply_impact, locate_touchdown
from phasewalk.sim.push import apply_push, push_due
from phasewalk.sim.reference import Retarget, StepReference, Supervisor, TickState
from phasewalk.sim.result import Event, EventKind, Outcome, SimResult, TickLog
from phasewalk.sim.simulator import TorquePolicy, initial_state, simulate

__all__ = [
    "BAUMGARTE",
    "Event",
    "EventKind",
    "FailureLimits",
    "Outcome",
    "OutputResetMap",
    "Retarget",
    "SimResult",
    "StanceDynamics",
    "StepReference",
    "Supervisor",
    "TickLog",
    "TickState",
    "TorquePolicy",
    "apply_impact",
    "apply_push",
    "initial_state",
    "locate_touchdown",
    "push_due",
    "simulate",
]
