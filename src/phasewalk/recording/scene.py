"""The 3D scene around the robot: ground, footholds, nominal paths, trails and pushes.

- ``world/terrain``: one continuous stepped ground, the simulator's (MuJoCo's) ground: each
  planned foothold's height holds from halfway to the previous foothold to halfway to the
  next; the blocks touch, so the ground reads as one surface with steps, not loose slabs.
- ``world/footholds/planned``: outlines of the planned soles (the nominal plan), in the colour
  of the landing leg; ``world/footholds/replanned_<i>``: the footholds a re-plan moved, in red,
  from the re-plan's time on; ``world/footholds/landed``: the sole where each touchdown
  happened, from that touchdown on.
- ``world/com/nominal`` (light) and ``world/com/replanned_<i>`` (red, from the re-plan on):
  nominal CoM paths; ``world/swing/nominal``: the nominal swing-ankle path, one strip per step.
- ``world/com/actual``, ``world/swing/<side>``: trails, one line segment per tick (the 3D view
  accumulates them up to the cursor); the swing trail of a side is drawn only while that leg
  swings, so touchdowns do not join the feet.
- ``world/push/<i>``: each push as an arrow at the CoM, 1 m per m/s, from its instant on.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import rerun as rr

from phasewalk.problem import Stance
from phasewalk.recording import style
from phasewalk.sim.mjcf import terrain_boxes

__all__ = ["PUSH_SCALE", "Footholds", "log_footholds", "log_pushes", "log_terrain", "log_trail",
           "terrain_blocks"]

PUSH_SCALE = 1.0
"""Length of a push arrow per unit of velocity change [m per m/s]."""


@dataclass(frozen=True, slots=True)
class Footholds:
    """Footholds of a walk.

    Attributes:
        planned: Nominal footholds, (N, 3) [m], with the landing side of each.
        sides: Side of each planned foothold.
        foot_size: Sole length and width [m].
    """

    planned: np.ndarray
    sides: tuple[Stance, ...]
    foot_size: tuple[float, float]


def terrain_blocks(footholds: np.ndarray, margin: float = 0.35, depth: float = 0.08
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Min and max corners of the ground blocks, each (n, 3) [m].

    The patches are the simulator's ground (``physics.ground = "steps"``,
    :func:`phasewalk.sim.mjcf.terrain_boxes`: each foothold's height from halfway to the
    previous foothold to halfway to the next), with the first and last cut ``margin`` beyond
    their footholds and ``depth`` below the lowest one.
    """
    feet = np.asarray(footholds, dtype=float)
    patches = np.array(terrain_boxes(feet))
    x_lo, x_hi = feet[:, 0].min() - margin, feet[:, 0].max() + margin
    patches[:, 0] = np.clip(patches[:, 0], x_lo, x_hi)
    patches[:, 1] = np.clip(patches[:, 1], x_lo, x_hi)
    bottom = float(feet[:, 2].min()) - depth
    width = max(0.6, 2 * float(np.max(np.abs(feet[:, 1] - feet[:, 1].mean()))) + 0.5)
    yc = float(feet[:, 1].mean())
    n = len(patches)
    mins = np.column_stack([patches[:, 0], np.full(n, yc - width / 2), np.full(n, bottom)])
    maxs = np.column_stack([patches[:, 1], np.full(n, yc + width / 2), patches[:, 2]])
    return mins, maxs


def log_terrain(rec: rr.RecordingStream, footholds: np.ndarray) -> None:
    """The continuous stepped ground under the footholds."""
    mins, maxs = terrain_blocks(footholds)
    colours = [style.TERRAIN[i % 2] for i in range(len(mins))]
    rec.log("world/terrain", rr.Boxes3D(mins=mins, sizes=maxs - mins, colors=colours,
                                        fill_mode="solid"), static=True)


def _soles(points: np.ndarray, size: tuple[float, float], lift: float = 0.003
           ) -> tuple[np.ndarray, np.ndarray]:
    centers = np.asarray(points, dtype=float) + np.array([0.0, 0.0, lift])
    half = np.tile([size[0] / 2, size[1] / 2, 0.001], (len(centers), 1))
    return centers, half


def log_footholds(rec: rr.RecordingStream, feet: Footholds,
                  replanned: Sequence[tuple[float, np.ndarray, Sequence[int]]],
                  landed: Sequence[tuple[float, np.ndarray, Stance]]) -> None:
    """Planned (static), re-planned (from each re-plan's time) and landed footholds.

    Args:
        rec: The recording.
        feet: Planned footholds.
        replanned: Per re-plan: its time [s], its footholds (n, 3) [m] and their step indices.
        landed: Per touchdown: its time [s], the landed ankle (3) [m] and the landing side.
    """
    centers, half = _soles(feet.planned, feet.foot_size)
    labels = [f"foot {k}" for k in range(len(centers))]
    rec.log("world/footholds/planned", rr.Boxes3D(
        centers=centers, half_sizes=half, colors=[style.side_colour(s) for s in feet.sides],
        radii=[style.MEDIUM], labels=labels, show_labels=False), static=True)
    for i, (t, points, steps) in enumerate(replanned):
        c, h = _soles(points, feet.foot_size, lift=0.006)
        rec.set_time("sim_time", duration=t)
        rec.log(f"world/footholds/replanned_{i + 1}", rr.Boxes3D(
            centers=c, half_sizes=h, colors=[style.REPLANNED], radii=[style.THICK],
            labels=[f"re-planned foot {k}" if j == 0 else "" for j, k in enumerate(steps)],
            show_labels=True))
    for i, (t, point, side) in enumerate(landed):
        c, h = _soles(np.asarray(point)[None, :], feet.foot_size, lift=0.0015)
        rec.set_time("sim_time", duration=t)
        rec.log(f"world/footholds/landed/{i + 1}", rr.Boxes3D(
            centers=c, half_sizes=h, colors=[style.side_colour(side, 0.45)], fill_mode="solid"))
    rec.reset_time()


def log_trail(rec: rr.RecordingStream, entity: str, t: np.ndarray, points: np.ndarray,
              colour: style.Rgb, width: float = style.THICK,
              keep: np.ndarray | None = None) -> None:
    """A trail: the segment from each tick's point to the next, logged at the later tick.

    Args:
        rec: The recording.
        entity: Entity path.
        t: Tick times [s] (n,).
        points: Positions (n, 2) or (n, 3).
        colour: Line colour.
        width: Line radius (negative: UI points).
        keep: Per segment (n − 1,), whether to draw it (None: all); dropped segments are
            logged empty, so every tick still has a row.
    """
    if len(t) < 2:
        return
    pts = np.asarray(points, dtype=float)
    segments = np.stack([pts[:-1], pts[1:]], axis=1)
    strips = [s if (keep is None or keep[i]) else s[:0] for i, s in enumerate(segments)]
    archetype = rr.LineStrips3D if pts.shape[1] == 3 else rr.LineStrips2D
    rr.send_columns(entity, indexes=[rr.TimeColumn("sim_time", duration=t[1:])],
                    columns=archetype.columns(strips=strips), recording=rec)
    rec.log(entity, archetype.from_fields(colors=[colour], radii=[width]), static=True)


def log_marker(rec: rr.RecordingStream, entity: str, t: np.ndarray, points: np.ndarray,
               colour: style.Rgb, radius: float, label: str | None = None) -> None:
    """A point that sits at ``points[i]`` at tick ``t[i]`` (a static point moved per tick)."""
    pts = np.asarray(points, dtype=float)
    if pts.shape[1] == 2:
        rec.log(entity, rr.Points2D([[0.0, 0.0]], radii=[radius], colors=[colour],
                                    labels=[label] if label else None), static=True)
        pts = np.column_stack([pts, np.zeros(len(pts))])
    else:
        rec.log(entity, rr.Points3D([[0.0, 0.0, 0.0]], radii=[radius], colors=[colour],
                                    labels=[label] if label else None), static=True)
    rr.send_columns(entity, indexes=[rr.TimeColumn("sim_time", duration=t)],
                    columns=rr.Transform3D.columns(translation=pts), recording=rec)


def log_pushes(rec: rr.RecordingStream, pushes: Sequence[tuple[float, np.ndarray, np.ndarray]]
               ) -> None:
    """Each push (time [s], CoM position [m], velocity change [m/s]) as an arrow at the CoM."""
    for i, (t, where, dv) in enumerate(pushes):
        rec.set_time("sim_time", duration=t)
        speed = float(np.linalg.norm(dv))
        rec.log(f"world/push/{i + 1}", rr.Arrows3D(
            origins=[np.asarray(where) - PUSH_SCALE * np.asarray(dv)],
            vectors=[PUSH_SCALE * np.asarray(dv)], colors=[style.PUSH], radii=[-4.0],
            labels=[f"push {speed:.2f} m/s"], show_labels=True))
    rec.reset_time()
