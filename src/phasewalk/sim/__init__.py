"""Hybrid full-order simulation: engines (Pinocchio, MuJoCo), touchdown events, impacts, pushes."""

from phasewalk.sim.dynamics import BAUMGARTE, StanceDynamics
from phasewalk.sim.engine import Engine, Landing, PinocchioEngine
from phasewalk.sim.events import FailureLimits, OutputResetMap, apply_impact, locate_touchdown
from phasewalk.sim.push import apply_push, push_due
from phasewalk.sim.reference import Retarget, StepReference, Supervisor, TickState
from phasewalk.sim.result import Event, EventKind, Outcome, SimResult, TickLog
from phasewalk.sim.simulator import TorquePolicy, initial_state, make_engine, simulate

__all__ = [
    "BAUMGARTE",
    "Engine",
    "Event",
    "EventKind",
    "FailureLimits",
    "Landing",
    "Outcome",
    "OutputResetMap",
    "PinocchioEngine",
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
    "make_engine",
    "push_due",
    "simulate",
]
