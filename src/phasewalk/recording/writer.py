"""Write a run to one ``.rrd`` file with its blueprint.

:func:`record_walk` gathers what a :class:`~phasewalk.sim.walk.Walk` holds (plan, re-plans,
robot, run) into a :class:`Scene` and calls :func:`write_recording`. Everything is on the
``sim_time`` timeline, one row per control tick, except the static scene. The file is written
to a temporary name and renamed, so no half-written recording is left.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr

from phasewalk.atomic import atomic_path
from phasewalk.control.contact_limits import ContactLimits
from phasewalk.model.biped import Biped
from phasewalk.planner.keyframes import Plan
from phasewalk.problem import Robustness, Stance
from phasewalk.recording import style
from phasewalk.recording.blueprint import blueprint
from phasewalk.recording.events import event_lines, log_events
from phasewalk.recording.phase import PhasePortrait, PlotBox, log_portrait, portraits
from phasewalk.recording.robot import (
    centre_of_pressure,
    log_contact,
    log_robot,
    sole_thickness,
)
from phasewalk.recording.scene import (
    Footholds,
    log_footholds,
    log_marker,
    log_pushes,
    log_terrain,
    log_trail,
)
from phasewalk.recording.series import contact_use, log_series
from phasewalk.sim.result import EventKind, SimResult
from phasewalk.sim.summary import summarize
from phasewalk.sim.walk import Walk

__all__ = ["Replanned", "Scene", "events_markdown", "record_walk", "summary_markdown",
           "write_recording"]


@dataclass(frozen=True, slots=True)
class Replanned:
    """What one re-plan changed, drawn from its time on.

    Attributes:
        time: When the re-plan took effect [s].
        footholds: The footholds it moved, (n, 3) [m] (may be empty).
        steps: Their indices k.
        com: Its nominal CoM path from ``time`` on, (n, 3) [m].
        sagittal: Its sagittal portrait from ``time`` on.
        lateral: Its lateral portrait from ``time`` on.
    """

    time: float
    footholds: np.ndarray
    steps: tuple[int, ...]
    com: np.ndarray
    sagittal: PhasePortrait
    lateral: PhasePortrait


@dataclass(frozen=True, slots=True)
class Scene:
    """Static content of a recording, and what re-plans changed.

    Attributes:
        footholds: The planned footholds.
        com_nominal: Nominal CoM path, (n, 3) [m].
        swing_nominal: Nominal swing-ankle path, one (n, 3) strip per step [m].
        sagittal: Sagittal phase portrait.
        lateral: Lateral phase portrait.
        replans: The re-plans, in time order.
    """

    footholds: Footholds
    com_nominal: np.ndarray
    swing_nominal: tuple[np.ndarray, ...]
    sagittal: PhasePortrait
    lateral: PhasePortrait
    replans: tuple[Replanned, ...] = ()


def _cell(value: object) -> str | None:
    """A table cell for a scalar or a (nested) tuple of scalars; None for anything else."""
    if isinstance(value, bool | str):
        return str(value)
    if isinstance(value, int | float | np.integer | np.floating):
        return f"{float(value):.4g}" if isinstance(value, float | np.floating) else str(value)
    if isinstance(value, tuple):  # scalars, or tuples of them (e.g. one per re-plan)
        cells = [_cell(v) for v in value]
        if all(c is not None for c in cells):
            return "(" + ", ".join(c for c in cells if c is not None) + ")"
    return None


def _rows(obj: object, prefix: str = "", depth: int = 0) -> list[str]:
    rows = []
    for f in dataclasses.fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        cell = _cell(value)
        if cell is not None:
            rows.append(f"| {prefix}{f.name} | {cell} |")
        elif dataclasses.is_dataclass(value) and depth < 2:
            rows += _rows(value, f"{prefix}{f.name}.", depth + 1)
    return rows


_WALK_KNOWN = frozenset({"problem", "biped", "plan", "nominal", "result", "replans"})


def _walk_rows(walk: Walk) -> str:
    """Rows for scalar and dataclass fields a ``Walk`` holds beyond the known ones (e.g. a
    stability report), prefixed ``walk.``."""
    rows = []
    for f in dataclasses.fields(walk):
        if f.name in _WALK_KNOWN:
            continue
        value = getattr(walk, f.name)
        cell = _cell(value)
        if cell is not None:
            rows.append(f"| walk.{f.name} | {cell} |")
        elif dataclasses.is_dataclass(value):
            rows += _rows(value, f"walk.{f.name}.", 1)
    return "".join("\n" + r for r in rows)


def summary_markdown(summary: object) -> str:
    """The summary's table, then every scalar field of the dataclass (and of dataclasses it
    holds) by name, so fields added to ``Summary`` show without changes here."""
    table = summary.table() if hasattr(summary, "table") else ""
    return "\n".join(["```", table, "```", "", "| field | value |", "|---|---|",
                      *_rows(summary)])


def events_markdown(result: SimResult) -> str:
    """Every event but the contact-violation onsets, with its numbers (``Event.data``), as a
    table: what a re-plan cost and how long it took, a touchdown's timing error, a push."""
    lines = ["| t [s] | event | step | data |", "|---|---|---|---|"]
    for e in result.events:
        if e.kind is EventKind.CONTACT_VIOLATION:
            continue
        data = ", ".join(f"{k} = {_cell(v) or v}" for k, v in e.data.items())
        lines.append(f"| {e.time:.4f} | {e.kind.value} | {e.step} | {data} |")
    return "\n".join(lines)


def _landings(result: SimResult, ankles: dict[Stance, np.ndarray]
              ) -> list[tuple[float, np.ndarray, Stance]]:
    """(time, landed ankle, side) of each touchdown (the tick at it is in the new stance)."""
    out = []
    t = result.t
    for e in result.events_of(EventKind.TOUCHDOWN):
        i = min(int(np.searchsorted(t, e.time)), len(t) - 1)
        if abs(t[i] - e.time) < 1e-12:
            side = Stance.LEFT if result.stance[i] == 0 else Stance.RIGHT
        else:
            i = max(i - 1, 0)
            side = (Stance.LEFT if result.stance[i] == 0 else Stance.RIGHT).other
        out.append((float(e.time), ankles[side][i], side))
    return out


def write_recording(path: str | os.PathLike[str], result: SimResult, scene: Scene,
                    biped: Biped, hip_velocity: np.ndarray, *, name: str = "phasewalk",
                    com_offset: np.ndarray | None = None, friction: float | None = None,
                    robot_every: int = 1, summary: str | None = None) -> Path:
    """Write a run to an ``.rrd`` file with phasewalk's blueprint.

    Args:
        path: Target file (``.rrd``); its folder is created if needed.
        result: The simulated run (possibly failed: everything up to the failure is written).
        scene: Footholds, nominal paths, phase portraits and re-plans.
        biped: The robot (its URDF's shapes, its model's kinematics, its foot and limits).
        hip_velocity: Measured hip velocity per tick, (T, 3) [m/s].
        name: Application id of the recording.
        com_offset: δ [m] (3): the measured CoM is drawn as the hip + δ
            (``NominalTrajectory.com_offset``); None for zero.
        friction: μ of the contact limits; None for the foot's.
        robot_every: Pose the robot every this many ticks (1 = every tick).
        summary: Markdown for the ``summary`` document, if any.

    Returns:
        The written file's path.

    Raises:
        PhasewalkError: If the file cannot be written.
    """
    target = Path(path)
    r = result
    t = np.asarray(r.t, dtype=float)
    offset = np.zeros(3) if com_offset is None else np.asarray(com_offset, dtype=float)
    com = r.y[:, :3] + r.p_ref[:, :3] + offset if len(t) else np.zeros((0, 3))
    vel = np.asarray(hip_velocity, dtype=float)
    limits = ContactLimits.from_foot(biped.foot, friction)
    with atomic_path(target, "recording path") as tmp:
        rec = rr.RecordingStream(name)
        rec.save(str(tmp))
        log_terrain(rec, scene.footholds.planned)
        rec.log("world/com/nominal", rr.LineStrips3D([scene.com_nominal], colors=[style.NOMINAL],
                                                     radii=[style.THIN]), static=True)
        if scene.swing_nominal:
            rec.log("world/swing/nominal", rr.LineStrips3D(
                list(scene.swing_nominal), colors=[style.NOMINAL], radii=[style.THIN]),
                static=True)
        for i, rp in enumerate(scene.replans):
            rec.set_time("sim_time", duration=rp.time)
            rec.log(f"world/com/replanned_{i + 1}", rr.LineStrips3D(
                [rp.com], colors=[style.REPLANNED], radii=[style.MEDIUM]))
        rec.reset_time()
        boxes: dict[str, PlotBox] = {}
        use = contact_use(limits, ground_moment(r), r.force) if len(t) else np.zeros((0, 4))
        landed = _log_measured(rec, r, biped, com, robot_every) if len(t) else []
        groups = (log_series(rec, r, limits, biped.joint_lower, biped.joint_upper,
                             biped.mass * float(np.linalg.norm(biped.gravity)), use)
                  if len(t) else [])
        log_footholds(rec, scene.footholds, [(rp.time, rp.footholds, rp.steps)
                                             for rp in scene.replans if len(rp.footholds)],
                      landed)
        for direction, portrait, cols, names in (
                ("sagittal", scene.sagittal, 0, ("x [m]", "ẋ [m/s]")),
                ("lateral", scene.lateral, 1, ("y [m]", "ẏ [m/s]"))):
            actual = (np.column_stack([com[:, cols], vel[:, cols]]) if len(t)
                      else np.zeros((0, 2)))
            replanned = [(rp.time, rp.sagittal if cols == 0 else rp.lateral)
                         for rp in scene.replans]
            boxes[direction] = log_portrait(rec, direction, portrait, replanned, t, actual,
                                            names)
        log_events(rec, event_lines(r, use) if len(t) else [])
        if summary is not None:
            rec.log("summary", rr.TextDocument(summary, media_type="text/markdown"),
                    static=True)
        rec.send_blueprint(blueprint(groups, boxes, scene.footholds.planned),
                           make_active=True, make_default=True)
        rec.flush()
        rec.disconnect()
    return target


def ground_moment(result: SimResult) -> np.ndarray:
    """The ground's moment about the stance ankle per tick, (T, 3) [N·m]: the engine's
    (``SimResult.ground_moment``) where the run has it, else the commanded ankle torques
    (equal under the ideal-foot Pinocchio engine)."""
    moment = getattr(result, "ground_moment", None)
    if moment is not None and len(moment) == len(result.t):
        return np.asarray(moment, dtype=float)
    return np.asarray(result.tau[:, 6:9], dtype=float)


def _log_measured(rec: rr.RecordingStream, r: SimResult, biped: Biped, com: np.ndarray,
                  robot_every: int) -> list[tuple[float, np.ndarray, Stance]]:
    """The posed robot, CoP and force, the CoM and swing trails and the pushes; returns the
    touchdowns (time, landed ankle, side)."""
    t = np.asarray(r.t, dtype=float)
    times = rr.TimeColumn("sim_time", duration=t)
    poses = log_robot(rec, biped.model, biped.urdf, biped.foot, t, r.q, max(1, robot_every))
    ankles = poses.ankles
    stance = np.asarray(r.stance)
    stance_ankle = np.where((stance == 0)[:, None], ankles[Stance.LEFT], ankles[Stance.RIGHT])
    log_contact(rec, times, centre_of_pressure(stance_ankle, ground_moment(r), r.force),
                r.force, sole_thickness(biped.foot))
    log_trail(rec, "world/com/actual", t, com, style.ACTUAL)
    log_marker(rec, "world/com/now", t, com, style.ACTUAL, 0.018, "CoM")
    for side in Stance:
        swinging = stance != (0 if side is Stance.LEFT else 1)
        log_trail(rec, f"world/swing/{side.value}", t, ankles[side], style.side_colour(side),
                  style.MEDIUM, keep=swinging[1:] & swinging[:-1])
    log_pushes(rec, [(e.time, com[min(int(np.searchsorted(t, e.time)), len(t) - 1)],
                      np.array([e.data.get(k, 0.0) for k in ("dx", "dy", "dz")]))
                     for e in r.events_of(EventKind.PUSH)])
    return _landings(r, ankles)


def _footholds(plan: Plan) -> dict[int, np.ndarray]:
    """Foothold of each step index k (the last one is the landing target's, k = N + 1)."""
    feet = {s.index: np.asarray(s.foot, dtype=float) for s in plan.steps}
    feet[plan.steps[-1].index + 1] = np.asarray(plan.next_foot, dtype=float)
    return feet


def _replanned(original: Plan, replans: Sequence, robustness: Robustness
               ) -> tuple[Replanned, ...]:
    out = []
    before = _footholds(original)
    for rp in replans:
        after = _footholds(rp.plan)
        moved = [k for k, p in after.items()
                 if k not in before or np.linalg.norm(p - before[k]) > 1e-3]
        sag, lat, path = portraits(rp.plan, robustness, since=rp.time)
        out.append(Replanned(float(rp.time),
                             np.array([after[k] for k in moved]).reshape(-1, 3),
                             tuple(moved), path, sag, lat))
        before = after
    return tuple(out)


def record_walk(walk: Walk, path: str | os.PathLike[str], robot_every: int = 1) -> Path:
    """Write an end-to-end run (:func:`phasewalk.sim.walk.run_walk`) to an ``.rrd`` file.

    Args:
        walk: The run.
        path: Target ``.rrd`` file.
        robot_every: Pose the robot every this many ticks.

    Raises:
        PhasewalkError: If the file cannot be written.
    """
    plan, nominal, r = walk.plan, walk.nominal, walk.result
    sagittal, lateral, com_path = portraits(plan, walk.problem.robustness)
    swing = tuple(np.array([nominal.at(ti)[0][6:9]
                            for ti in np.linspace(s.t_start, s.t_end, 40)])
                  for s in plan.steps)
    feet = _footholds(plan)
    sides = tuple(s.stance for s in plan.steps) + (plan.next_stance,)
    footholds = Footholds(np.array(list(feet.values())), sides,
                          (walk.biped.foot.length, walk.biped.foot.width))
    scene = Scene(footholds, com_path, swing, sagittal, lateral,
                  _replanned(plan, walk.replans, walk.problem.robustness))
    summary = (summary_markdown(summarize(walk)) + _walk_rows(walk) + "\n\n"
               + events_markdown(r) if len(r.t) else None)
    return write_recording(path, r, scene, walk.biped, r.v[:, :3], name=walk.problem.name,
                           com_offset=walk.nominal.com_offset,
                           friction=walk.problem.control.friction, robot_every=robot_every,
                           summary=summary)

