r"""Phase portraits that read like the paper's Figs. 3, 5 and 7.

For each direction (sagittal (x, ẋ), lateral (y, ẏ)) the entity ``phase/<name>`` holds a
plot whose data stay in metres and metres per second: the child ``phase/<name>/plot`` carries a
scaling transform that maps the data box to a box of width ``ASPECT`` and height 1 with the
velocity axis pointing up (rerun's 2D views point y down). Inside the plot:

- ``nominal``: the nominal curves of every step (light, thin), Algorithm 1's plan;
- ``replanned_<i>``: the nominal curves after each re-plan (red, from the re-plan's time on);
- ``invariant``: the B(ε) boundaries ẋ² ± ε (cyan) — the orbital-energy band of Eq. 7;
- ``recoverable``: the R(B(ε), ρ) boundaries ẋ² ± ρ(x) with ρ = ε + 2 ω² u_max min(ζ̄, x_s − x)
  (violet) — sagittal only, the recovery law of Section 4;
- ``actual``: the measured trajectory (CoM position p_H + δ, hip velocity) as a trail, and
  ``now`` its state at the cursor;
- ``axes``: frame, grid, tick labels and axis names in data units, and a legend.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from phasewalk.planner.bundles import sagittal_bundles
from phasewalk.planner.keyframes import Plan
from phasewalk.problem import Robustness
from phasewalk.recording import style
from phasewalk.recording.scene import log_marker, log_trail

__all__ = ["ASPECT", "PhasePortrait", "PlotBox", "log_portrait", "portraits"]

ASPECT = 1.5
"""Width over height of a portrait's data box on screen."""


@dataclass(frozen=True, slots=True)
class PhasePortrait:
    """Static phase-space content of one direction.

    Attributes:
        nominal: Nominal curves, one (n, 2) array (position [m], velocity [m/s]) per step.
        invariant: B(ε) boundary curves, (n, 2) arrays (may be empty).
        recoverable: R(B(ε), ρ) boundary curves, (n, 2) arrays (may be empty).
    """

    nominal: tuple[np.ndarray, ...]
    invariant: tuple[np.ndarray, ...] = ()
    recoverable: tuple[np.ndarray, ...] = ()

    def curves(self) -> list[np.ndarray]:
        """All curves (for the data range)."""
        return [c for c in (*self.nominal, *self.invariant, *self.recoverable) if len(c)]


def portraits(plan: Plan, robustness: Robustness, samples: int = 60, since: float = -math.inf
              ) -> tuple[PhasePortrait, PhasePortrait, np.ndarray]:
    """Nominal phase curves per step with the B(ε) and R boundaries, and the nominal CoM path.

    Args:
        plan: The plan.
        robustness: ε, τ_max, the disturbance bound d_max and ζ̄ of the bundles.
        samples: Points per step.
        since: Leave out what the plan has before this time [s] (a re-plan's start).

    Returns:
        Sagittal and lateral portraits, and the CoM path (n, 3) [m].
    """
    eps = robustness.epsilon
    weight = plan.mass * plan.gravity
    u_max, w_max = robustness.tau_max / weight, robustness.disturbance_max / weight
    bundles = sagittal_bundles().map(samples)  # ρ(x) from its one home, per sample
    sag, lat, b_sag, r_sag, b_lat, path = ([] for _ in range(6))
    for s in plan.steps:
        if s.t_end <= since:
            continue
        t = np.linspace(max(s.t_start, since), s.t_end, samples)
        pv = np.array([np.r_[plan.com_at(ti)[0], plan.com_at(ti)[1]] for ti in t[:-1]]
                      + [np.array(s.switch_state)])
        x, xd, y, yd = pv[:, 0], pv[:, 3], pv[:, 1], pv[:, 4]
        path.append(pv[:, :3])
        sag.append(np.column_stack([x, xd]))
        lat.append(np.column_stack([y, yd]))
        rho = np.asarray(bundles(x, xd, s.foot[0], s.omega, s.apex_velocity, s.switch_state[0],
                                 eps, u_max, robustness.recovery_phase, w_max)[2]).ravel()
        b_sag += [np.column_stack([x, np.sqrt(np.maximum(xd**2 - eps, 0))]),
                  np.column_stack([x, np.sqrt(xd**2 + eps)])]
        # Where ρ > ẋ² the lower boundary of R is ẋ = 0 (R reaches down to standing still);
        # only its positive part is drawn, so the boundary does not hide the walk's curves.
        low = xd**2 - rho > 0
        r_sag += [np.column_stack([x[low], np.sqrt(xd[low]**2 - rho[low])]),
                  np.column_stack([x, np.sqrt(xd**2 + rho)])]
        sign = np.where(yd >= 0, 1.0, -1.0)
        b_lat += [np.column_stack([y, sign * np.sqrt(np.maximum(yd**2 - eps, 0))]),
                  np.column_stack([y, sign * np.sqrt(yd**2 + eps)])]
    sagittal = PhasePortrait(tuple(sag), tuple(b_sag), tuple(r_sag))
    lateral = PhasePortrait(tuple(lat), tuple(b_lat))
    return sagittal, lateral, np.vstack(path) if path else np.zeros((0, 3))


def _nice_step(span: float, target: int = 6) -> float:
    raw = span / max(target, 1)
    mag = 10 ** math.floor(math.log10(raw)) if raw > 0 else 1.0
    return next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)


@dataclass(frozen=True, slots=True)
class PlotBox:
    """The data box of a portrait and its map to the screen box [0, ASPECT] × [−1, 0].

    Attributes:
        x: (min, max) position [m].
        v: (min, max) velocity [m/s].
    """

    x: tuple[float, float]
    v: tuple[float, float]

    @classmethod
    def around(cls, curves: Sequence[np.ndarray], pad: float = 0.05) -> PlotBox:
        """The box around the curves, padded by ``pad`` of each span on each side."""
        pts = np.vstack([c for c in curves if len(c)])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        span = np.maximum(hi - lo, 1e-3)
        return cls((float(lo[0] - pad * span[0]), float(hi[0] + pad * span[0])),
                   (float(lo[1] - pad * span[1]), float(hi[1] + pad * span[1])))

    def transform(self) -> rr.Transform3D:
        """Data → screen: x to [0, ASPECT], v to [−1, 0] with velocity up."""
        sx = ASPECT / (self.x[1] - self.x[0])
        sy = 1.0 / (self.v[1] - self.v[0])
        return rr.Transform3D(translation=[-sx * self.x[0], sy * self.v[0], 0.0],
                              scale=[sx, -sy, 1.0])

    def bounds(self) -> rrb.VisualBounds2D:
        """The view's bounds: the screen box with room for the tick labels and the legend."""
        return rrb.VisualBounds2D(x_range=[-0.2 * ASPECT, 1.04 * ASPECT], y_range=[-1.22, 0.19])


def _log_axes(rec: rr.RecordingStream, root: str, box: PlotBox, names: tuple[str, str]) -> None:
    """Frame, grid at round values, tick labels and axis names, in data units."""
    (x0, x1), (v0, v1) = box.x, box.v
    dx, dv = _nice_step(x1 - x0), _nice_step(v1 - v0)
    xt = np.arange(math.ceil(x0 / dx) * dx, x1 + 1e-9, dx)
    vt = np.arange(math.ceil(v0 / dv) * dv, v1 + 1e-9, dv)
    grid = [np.array([[x, v0], [x, v1]]) for x in xt] + [np.array([[x0, v], [x1, v]]) for v in vt]
    rec.log(f"{root}/axes/grid", rr.LineStrips2D(grid, colors=[style.GRID], radii=[-0.5],
                                                 draw_order=-10), static=True)
    frame = np.array([[x0, v0], [x1, v0], [x1, v1], [x0, v1], [x0, v0]])
    rec.log(f"{root}/axes/frame", rr.LineStrips2D([frame], colors=[style.AXIS], radii=[-0.8],
                                                  draw_order=-9), static=True)
    below = 0.035 * (v1 - v0)
    left = 0.09 * (x1 - x0)
    pts = [[x, v0 - below] for x in xt] + [[x0 - left, v] for v in vt]
    labels = [f"{round(x, 6) + 0.0:g}" for x in xt] + [f"{round(v, 6) + 0.0:g}" for v in vt]
    pts += [[(x0 + x1) / 2, v0 - 3.3 * below], [x0 - 1.3 * left, v1 + 1.9 * below]]
    labels += [names[0], names[1]]
    rec.log(f"{root}/axes/labels", rr.Points2D(pts, labels=labels, radii=[-0.01],
                                               colors=[style.AXIS], show_labels=True),
            static=True)


def _log_legend(rec: rr.RecordingStream, root: str, box: PlotBox,
                entries: Sequence[tuple[str, style.Rgb]]) -> None:
    """One row of coloured swatches with their names above the plot."""
    (x0, x1), (v0, v1) = box.x, box.v
    step = (x1 - x0) / max(len(entries), 1)
    y = v1 + 0.12 * (v1 - v0)
    for i, (name, colour) in enumerate(entries):
        xa = x0 + i * step
        rec.log(f"{root}/legend/{i}", rr.LineStrips2D(
            [np.array([[xa, y], [xa + 0.22 * step, y]])], colors=[colour], radii=[style.THICK],
            labels=[name], show_labels=True), static=True)


def log_portrait(rec: rr.RecordingStream, name: str, portrait: PhasePortrait,
                 replanned: Sequence[tuple[float, PhasePortrait]], t: np.ndarray,
                 actual: np.ndarray, names: tuple[str, str]) -> PlotBox:
    """Log one phase portrait (module docstring).

    Args:
        rec: The recording.
        name: ``"sagittal"`` or ``"lateral"``.
        portrait: The nominal plan's portrait.
        replanned: Per re-plan, its time [s] and its portrait from then on.
        t: Tick times [s].
        actual: Measured (position [m], velocity [m/s]) per tick, (T, 2).
        names: Axis names (position, velocity), with units.

    Returns:
        The data box (for the view's bounds).
    """
    curves = portrait.curves() + [c for _, p in replanned for c in p.curves()]
    box = PlotBox.around(curves + ([actual] if len(actual) else []))
    root = f"phase/{name}/plot"
    rec.log(root, box.transform(), static=True)
    _log_axes(rec, root, box, names)
    rec.log(f"{root}/nominal", rr.LineStrips2D(list(portrait.nominal), colors=[style.NOMINAL],
                                               radii=[style.THIN], draw_order=5), static=True)
    entries = [("nominal", style.NOMINAL), ("actual", style.ACTUAL),
               ("B(ε)", style.INVARIANT)]
    if portrait.invariant:
        rec.log(f"{root}/invariant", rr.LineStrips2D(list(portrait.invariant),
                                                     colors=[style.INVARIANT],
                                                     radii=[style.THIN]), static=True)
    if portrait.recoverable:
        entries.append(("R", style.RECOVERABLE))
        rec.log(f"{root}/recoverable", rr.LineStrips2D(list(portrait.recoverable),
                                                       colors=[style.RECOVERABLE],
                                                       radii=[style.THIN]), static=True)
    for i, (when, p) in enumerate(replanned):
        rec.set_time("sim_time", duration=when)
        rec.log(f"{root}/replanned_{i + 1}", rr.LineStrips2D(list(p.nominal),
                                                             colors=[style.REPLANNED],
                                                             radii=[style.MEDIUM],
                                                             draw_order=4))
    rec.reset_time()
    if replanned:
        entries.insert(1, ("re-planned", style.REPLANNED))
    _log_legend(rec, root, box, entries)
    if len(t):
        log_trail(rec, f"{root}/actual", t, actual, style.ACTUAL, style.MEDIUM)
        log_marker(rec, f"{root}/now", t, actual, style.ACTUAL, -5.0)
    return box
