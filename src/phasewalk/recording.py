"""rerun recording of a run: one ``.rrd`` file with a blueprint (design.md, "Outputs").

Entities, all on the ``sim_time`` timeline (one sample per control tick) unless static:

- ``world/terrain``, ``world/footholds``, ``world/com/nominal``, ``world/swing/nominal``
  (static), ``world/com/actual``, ``world/robot`` (link segments from the model's forward
  kinematics), ``world/swing/actual``;
- ``phase/sagittal/*`` and ``phase/lateral/*``: the nominal phase-space curves, the bundle
  boundaries (static) and the actual state;
- ``errors/<output>`` for the nine outputs of Eq. 20, ``torques/<input>``, ``contact/force/*``,
  ``contact/margin/*``, ``solver/time``;
- ``events``: touchdowns, pushes, re-plans and failures as text logs.

The file is written to a temporary name and renamed, so no half-written recording is left.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import rerun as rr
import rerun.blueprint as rrb

from phasewalk.atomic import atomic_path
from phasewalk.control.contact_limits import MARGIN_NAMES
from phasewalk.model.outputs import OUTPUT_NAMES
from phasewalk.planner.keyframes import Plan
from phasewalk.problem import Robustness
from phasewalk.sim.result import EventKind, SimResult
from phasewalk.sim.walk import Walk

__all__ = ["INPUT_NAMES", "OUTPUT_NAMES", "PhasePortrait", "Scene", "record_walk",
           "write_recording"]

INPUT_NAMES = ("left_hip_roll", "left_hip_pitch", "left_knee", "right_hip_roll",
               "right_hip_pitch", "right_knee", "ankle_x", "ankle_y", "ankle_z")
_LEVEL = {EventKind.TOUCHDOWN: "INFO", EventKind.PUSH: "WARN", EventKind.REPLAN: "INFO",
          EventKind.REPLAN_FAILED: "ERROR", EventKind.CONTACT_VIOLATION: "WARN",
          EventKind.SOLVER_FAILURE: "ERROR", EventKind.FAILURE: "CRITICAL"}


@dataclass(frozen=True, slots=True)
class PhasePortrait:
    """Static phase-space content of one direction.

    Attributes:
        nominal: Nominal curves, one (n, 2) array (position, velocity) per step.
        bundle_lower: Lower bundle boundaries, one (n, 2) array per step (may be empty).
        bundle_upper: Upper bundle boundaries, one (n, 2) array per step (may be empty).
    """

    nominal: tuple[np.ndarray, ...]
    bundle_lower: tuple[np.ndarray, ...] = ()
    bundle_upper: tuple[np.ndarray, ...] = ()


@dataclass(frozen=True, slots=True)
class Scene:
    """Static content of a recording.

    Attributes:
        footholds: Foothold positions, shape (N, 3) [m].
        foot_size: Foot length and width [m].
        com_nominal: Nominal CoM path, shape (n, 3) [m].
        swing_nominal: Nominal swing-ankle path, shape (n, 3) [m] (may be empty).
        sagittal: Sagittal phase portrait.
        lateral: Lateral phase portrait.
    """

    footholds: np.ndarray
    foot_size: tuple[float, float]
    com_nominal: np.ndarray
    swing_nominal: np.ndarray
    sagittal: PhasePortrait
    lateral: PhasePortrait


def _blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(name="walk", origin="world"),
                rrb.TextLogView(name="events", origin="events"),
                row_shares=[3, 1],
            ),
            rrb.Vertical(
                rrb.Spatial2DView(name="sagittal phase (x, xdot)", origin="phase/sagittal"),
                rrb.Spatial2DView(name="lateral phase (y, ydot)", origin="phase/lateral"),
            ),
            rrb.Tabs(
                rrb.TimeSeriesView(name="tracking errors", origin="errors"),
                rrb.TimeSeriesView(name="torques", origin="torques"),
                rrb.TimeSeriesView(name="contact", origin="contact"),
                rrb.TimeSeriesView(name="solver", origin="solver"),
            ),
            column_shares=[3, 2, 2],
        ),
        collapse_panels=False,
    )


def _link_strips(model: pin.Model, q: np.ndarray) -> list[np.ndarray]:
    """Segments from each joint to its children and to the frames it carries (ankles)."""
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    strips = []
    for j in range(2, model.njoints):
        parent = model.parents[j]
        strips.append(np.array([data.oMi[parent].translation, data.oMi[j].translation]))
    for f, frame in enumerate(model.frames):
        if frame.type == pin.FrameType.OP_FRAME or "ankle" in frame.name:
            j = frame.parentJoint if hasattr(frame, "parentJoint") else frame.parent
            if j >= 2:
                strips.append(np.array([data.oMi[j].translation, data.oMf[f].translation]))
    return strips


def _static_scene(rec: rr.RecordingStream, scene: Scene) -> None:
    feet = np.asarray(scene.footholds, dtype=float)
    length, width = scene.foot_size
    rec.log("world/terrain", rr.Boxes3D(
        centers=[[p[0], p[1], p[2] / 2 - 0.005] for p in feet],
        half_sizes=[[0.16, 0.2, max(p[2], 0.0) / 2 + 0.005] for p in feet],
        colors=[[120, 120, 120]] * len(feet)), static=True)
    rec.log("world/footholds", rr.Boxes3D(
        centers=feet + np.array([0.0, 0.0, 0.002]),
        half_sizes=[[length / 2, width / 2, 0.002]] * len(feet),
        colors=[[40, 160, 40]] * len(feet)), static=True)
    rec.log("world/com/nominal", rr.LineStrips3D([scene.com_nominal], colors=[[0, 0, 0]]),
            static=True)
    if len(scene.swing_nominal):
        rec.log("world/swing/nominal", rr.LineStrips3D([scene.swing_nominal],
                                                       colors=[[150, 150, 255]]), static=True)
    for name, portrait in (("sagittal", scene.sagittal), ("lateral", scene.lateral)):
        rec.log(f"phase/{name}/nominal", rr.LineStrips2D(list(portrait.nominal),
                                                         colors=[[0, 0, 0]]), static=True)
        bounds = [b for b in (*portrait.bundle_lower, *portrait.bundle_upper) if len(b)]
        if bounds:
            rec.log(f"phase/{name}/bundles", rr.LineStrips2D(bounds, colors=[[255, 140, 0]]),
                    static=True)


def _series(rec: rr.RecordingStream, path: str, times: rr.TimeColumn,
            values: np.ndarray) -> None:
    rr.send_columns(path, indexes=[times], columns=rr.Scalars.columns(scalars=values),
                    recording=rec)


def write_recording(path: str | os.PathLike[str], result: SimResult, scene: Scene,
                    model: pin.Model, hip_velocity: np.ndarray, name: str = "phasewalk",
                    swing_actual: np.ndarray | None = None, robot_every: int = 1,
                    extra_paths: dict[str, np.ndarray] | None = None,
                    com_offset: np.ndarray | None = None) -> Path:
    """Write a run to an ``.rrd`` file with phasewalk's blueprint.

    Args:
        path: Target file (``.rrd``); its folder is created if needed.
        result: The simulated run (possibly failed: everything up to the failure is written).
        scene: Static content (terrain, footholds, nominal paths and phase portraits).
        model: The robot's Pinocchio model, for the links' forward kinematics.
        hip_velocity: Actual hip velocity per tick, shape (T, 3) [m/s].
        name: Application id of the recording.
        swing_actual: Actual swing-ankle position per tick, shape (T, 3) [m], if known.
        robot_every: Log the robot's links every this many ticks (1 = every tick).
        extra_paths: More static 3D paths by entity path (e.g. re-planned CoM paths).
        com_offset: δ [m] (3): the actual CoM drawn against the plan is the hip + δ
            (``NominalTrajectory.com_offset``); None for zero (the hip itself).

    Returns:
        The written file's path.

    Raises:
        PhasewalkError: If the file cannot be written.
    """
    target = Path(path)
    with atomic_path(target, "recording path") as tmp:
        rec = rr.RecordingStream(name)
        rec.save(str(tmp), default_blueprint=_blueprint())
        _static_scene(rec, scene)
        for entity, points in (extra_paths or {}).items():
            rec.log(entity, rr.LineStrips3D([points], colors=[[220, 40, 40]]), static=True)
        offset = np.zeros(3) if com_offset is None else np.asarray(com_offset, dtype=float)
        _log_run(rec, result, model, np.asarray(hip_velocity, dtype=float), swing_actual,
                 max(1, robot_every), offset)
        rec.flush()
        rec.disconnect()
    return target


def _log_run(rec: rr.RecordingStream, result: SimResult, model: pin.Model,
             hip_velocity: np.ndarray, swing_actual: np.ndarray | None, every: int,
             com_offset: np.ndarray) -> None:
    t = np.asarray(result.t, dtype=float)
    if len(t) == 0:
        return
    times = rr.TimeColumn("sim_time", duration=t)
    hip = result.y[:, :3] + result.p_ref[:, :3] + com_offset  # the CoM estimate p_H + δ
    rr.send_columns("world/com/actual", indexes=[times],
                    columns=rr.Points3D.columns(positions=hip), recording=rec)
    if swing_actual is not None:
        rr.send_columns("world/swing/actual", indexes=[times],
                        columns=rr.Points3D.columns(positions=swing_actual), recording=rec)
    idx = np.arange(0, len(t), every)
    strips = [_link_strips(model, result.q[i]) for i in idx]
    n_seg = len(strips[0])
    rr.send_columns("world/robot", indexes=[rr.TimeColumn("sim_time", duration=t[idx])],
                    columns=rr.LineStrips3D.columns(
                        strips=[s for row in strips for s in row]).partition([n_seg] * len(idx)),
                    recording=rec)
    rr.send_columns("phase/sagittal/actual", indexes=[times], columns=rr.Points2D.columns(
        positions=np.column_stack([hip[:, 0], hip_velocity[:, 0]])), recording=rec)
    rr.send_columns("phase/lateral/actual", indexes=[times], columns=rr.Points2D.columns(
        positions=np.column_stack([hip[:, 1], hip_velocity[:, 1]])), recording=rec)
    for i, n in enumerate(OUTPUT_NAMES):
        _series(rec, f"errors/{n}", times, result.y[:, i])
    for i, n in enumerate(INPUT_NAMES):
        _series(rec, f"torques/{n}", times, result.tau[:, i])
    for i, n in enumerate("xyz"):
        _series(rec, f"contact/force/{n}", times, result.force[:, i])
    for i, n in enumerate(MARGIN_NAMES):
        _series(rec, f"contact/margin/{n}", times, result.margins[:, i])
    _series(rec, "solver/time", times, result.solve_time)
    _series(rec, "solver/bundle", times, result.bundle.astype(float))
    events: Sequence = result.events
    if events:
        rr.send_columns("events", indexes=[rr.TimeColumn("sim_time",
                                                         duration=[e.time for e in events])],
                        columns=rr.TextLog.columns(text=[f"[{e.kind.value}] {e.text}"
                                                         for e in events],
                                                   level=[_LEVEL[e.kind] for e in events]),
                        recording=rec)


def _portraits(plan: Plan, robustness: Robustness, samples: int = 60
               ) -> tuple[PhasePortrait, PhasePortrait, np.ndarray]:
    """Nominal phase curves per step with the B(ε) and R boundaries, and the nominal CoM path."""
    eps = robustness.epsilon
    u_max = robustness.tau_max / (plan.mass * plan.gravity)
    sag, lat, b_lo, b_hi, r_lo, r_hi, yb_lo, yb_hi, path = ([] for _ in range(9))
    for s in plan.steps:
        t = np.linspace(s.t_start, s.t_end, samples)
        pv = np.array([np.r_[plan.com_at(ti)[0], plan.com_at(ti)[1]] for ti in t[:-1]]
                      + [np.array(s.switch_state)])
        x, xd, y, yd = pv[:, 0], pv[:, 3], pv[:, 1], pv[:, 4]
        path.append(pv[:, :3])
        sag.append(np.column_stack([x, xd]))
        lat.append(np.column_stack([y, yd]))
        rho = eps + 2 * s.omega**2 * u_max * np.clip(np.minimum(robustness.recovery_phase,
                                                                s.switch_state[0] - x), 0, None)
        b_lo.append(np.column_stack([x, np.sqrt(np.maximum(xd**2 - eps, 0))]))
        b_hi.append(np.column_stack([x, np.sqrt(xd**2 + eps)]))
        r_lo.append(np.column_stack([x, np.sqrt(np.maximum(xd**2 - rho, 0))]))
        r_hi.append(np.column_stack([x, np.sqrt(xd**2 + rho)]))
        sign = np.where(yd >= 0, 1.0, -1.0)
        yb_lo.append(np.column_stack([y, sign * np.sqrt(np.maximum(yd**2 - eps, 0))]))
        yb_hi.append(np.column_stack([y, sign * np.sqrt(yd**2 + eps)]))
    sagittal = PhasePortrait(tuple(sag), tuple(b_lo + r_lo), tuple(b_hi + r_hi))
    lateral = PhasePortrait(tuple(lat), tuple(yb_lo), tuple(yb_hi))
    return sagittal, lateral, np.vstack(path)


def record_walk(walk: Walk, path: str | os.PathLike[str], robot_every: int = 1) -> Path:
    """Write an end-to-end run (:func:`phasewalk.sim.walk.run_walk`) to an ``.rrd`` file.

    Args:
        walk: The run.
        path: Target ``.rrd`` file.
        robot_every: Log the robot's links every this many ticks.
    """
    plan, nominal, r = walk.plan, walk.nominal, walk.result
    sagittal, lateral, com_path = _portraits(plan, walk.problem.robustness)
    t = np.linspace(plan.t_start, plan.t_end, 400)
    swing = np.array([nominal.at(ti)[0][6:9] for ti in t])
    feet = np.array([s.foot for s in plan.steps] + [plan.next_foot], dtype=float)
    scene = Scene(feet, (walk.biped.foot.length, walk.biped.foot.width), com_path, swing,
                  sagittal, lateral)
    swing_actual = r.y[:, 6:9] + r.p_ref[:, 6:9] if len(r.t) else None
    replanned = {f"world/com/replanned_{i + 1}": _portraits(rp.plan, walk.problem.robustness)[2]
                 for i, rp in enumerate(walk.replans)}
    return write_recording(path, r, scene, walk.biped.model, r.v[:, :3], walk.problem.name,
                           swing_actual, robot_every, replanned, walk.nominal.com_offset)
