"""The re-plan bench's replayed tick (bench/replan_loop.py ``_ReplayedTick``): every tick the loop
makes, by either path, is untimed and followed by one timed replay of the first call of its
kind, so the timings and the preemption flags stay one per tick."""

from __future__ import annotations

import numpy as np

from phasewalk.bench.replan_loop import _ReplayedTick
from phasewalk.problem import Stance


class _Recorder:
    """A controller stand-in that records its calls (kind, stance, first value)."""

    qp = None

    def __init__(self) -> None:
        self.calls: list[tuple[str, object, float]] = []

    def load_transfer(self, stance: Stance, since: float) -> None:
        self.calls.append(("transfer", stance, since))

    def __call__(self, stance: Stance, q: np.ndarray, *rest: np.ndarray) -> str:
        self.calls.append(("call", stance, float(q[0])))
        return "solution"

    def tick_at(self, stance: Stance, q: np.ndarray, *rest: object) -> str:
        self.calls.append(("tick_at", stance, float(q[0])))
        return "fused"


def test_policy_calls_and_tick_at_both_replay_their_first_call() -> None:
    """Three policy calls (the simulator's fallback path) and two ``tick_at`` calls: each
    real call untimed, then its kind's first call replayed after the first tick's load
    transfer; five timings and five preemption flags."""
    inner = _Recorder()
    policy = _ReplayedTick(inner)  # type: ignore[arg-type]
    q = np.zeros(3)
    for x in (1.0, 2.0, 3.0):
        q[0] = x  # the caller's array changes in place: the replay keeps a copy
        assert policy(Stance.LEFT, q, q) == "solution"
    for x in (4.0, 5.0):
        assert policy.tick_at(Stance.RIGHT, np.array([x]), 0.0) == "fused"
    real = [c for c in inner.calls if c[0] != "transfer"]
    assert real == [("call", Stance.LEFT, 1.0), ("call", Stance.LEFT, 1.0),
                    ("call", Stance.LEFT, 2.0), ("call", Stance.LEFT, 1.0),
                    ("call", Stance.LEFT, 3.0), ("call", Stance.LEFT, 1.0),
                    ("tick_at", Stance.RIGHT, 4.0), ("tick_at", Stance.RIGHT, 4.0),
                    ("tick_at", Stance.RIGHT, 5.0), ("tick_at", Stance.RIGHT, 4.0)]
    transfers = [c for c in inner.calls if c[0] == "transfer"]
    assert transfers == [("transfer", Stance.LEFT, np.inf)] * 3 + \
        [("transfer", Stance.RIGHT, np.inf)] * 2
    assert len(policy.cpu) == len(policy.wall) == len(policy.preempted) == 5
