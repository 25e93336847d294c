"""The ``events`` text log: touchdowns, pushes, re-plans and failures, one line each.

The simulator reports each onset of a contact-limit violation (``CONTACT_VIOLATION``, only
under the ``assumed`` contact model, which lets the sole exceed its limits); a walk can have
dozens, each with a margin in its own unit. The log shows one line per step instead, at the
step's first violation, with how many ticks exceeded which limit and by how much, as the
fraction of what the sole allows (``series.contact_use``: 1 = the limit).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr

from phasewalk.sim.result import Event, EventKind, SimResult

__all__ = ["LEVEL", "event_lines"]

LEVEL = {EventKind.TOUCHDOWN: "INFO", EventKind.PUSH: "WARN", EventKind.REPLAN: "INFO",
         EventKind.REPLAN_FAILED: "ERROR", EventKind.CONTACT_VIOLATION: "WARN",
         EventKind.SOLVER_FAILURE: "ERROR", EventKind.FAILURE: "CRITICAL"}
"""Text-log level of each event kind."""

_USE_NAMES = ("friction", "CoP x", "CoP y", "yaw")


def _violation_line(step: int, first: Event, result: SimResult, use: np.ndarray) -> str:
    ticks = np.asarray(result.step) == step
    undefined = np.isnan(use) & (np.asarray(result.force)[:, 2] > 1e-9)[:, None]
    undefined[:, :3] = False  # only the yaw use is undefined with a normal force: no yaw room
    over = ticks[:, None] & ((use > 1.0) | undefined)
    parts = []
    for j, name in enumerate(_USE_NAMES):
        n = int(over[:, j].sum())
        if n:
            worst = use[over[:, j], j]
            worst = worst[np.isfinite(worst)]
            peak = f"up to {worst.max():.2f}×" if worst.size else "no room left"
            parts.append(f"{name} on {n} ticks, {peak}")
    if not parts:
        parts = [first.text]
    return (f"step {step}: contact limits exceeded (× the sole's limit): " + "; ".join(parts))


def event_lines(result: SimResult, use: np.ndarray) -> list[tuple[float, str, str]]:
    """(time [s], text, level) of every line of the log, in time order.

    Args:
        result: The run.
        use: Contact use per tick, (T, 4) (``series.contact_use``).
    """
    lines: list[tuple[float, str, str]] = []
    seen: set[int] = set()
    for e in result.events:
        if e.kind is EventKind.CONTACT_VIOLATION:
            if e.step in seen:
                continue
            seen.add(e.step)
            lines.append((e.time, _violation_line(e.step, e, result, use), LEVEL[e.kind]))
        else:
            lines.append((e.time, f"[{e.kind.value}] {e.text}", LEVEL[e.kind]))
    return sorted(lines, key=lambda x: x[0])


def log_events(rec: rr.RecordingStream, lines: Sequence[tuple[float, str, str]]) -> None:
    """The lines as a text log on ``events``."""
    if not lines:
        return
    rr.send_columns("events", indexes=[rr.TimeColumn("sim_time",
                                                     duration=[t for t, _, _ in lines])],
                    columns=rr.TextLog.columns(text=[s for _, s, _ in lines],
                                               level=[lv for _, _, lv in lines]),
                    recording=rec)
