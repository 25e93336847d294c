"""Hybrid full-order simulation: continuous dynamics, touchdown events, impacts and pushes."""

from phasewalk.sim.result import Event, EventKind, Outcome, SimResult, TickLog

__all__ = ["Event", "EventKind", "Outcome", "SimResult", "TickLog"]
