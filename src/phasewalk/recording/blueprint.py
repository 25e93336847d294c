"""The recording's default layout (rerun blueprint).

Three columns: the 3D walk over the events and the run's summary; the sagittal and lateral
phase portraits; the time series, three stacks of tabs (tracking errors, contact, torques and
controller). The time cursor follows the end of the recording; the 3D view and the portraits
show everything up to the cursor (trails) and the robot at the cursor.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun.blueprint as rrb

from phasewalk.recording.phase import PlotBox
from phasewalk.recording.series import SeriesGroup

__all__ = ["blueprint"]

_HISTORY = rrb.VisibleTimeRange("sim_time", start=rrb.TimeRangeBoundary.infinite(),
                                end=rrb.TimeRangeBoundary.cursor_relative())


def _series_view(g: SeriesGroup, whole_run: bool = False) -> rrb.TimeSeriesView:
    kwargs = {}
    if not whole_run:
        if g.range is not None:
            kwargs["axis_y"] = rrb.ScalarAxis(range=g.range)
        if g.start is not None:
            kwargs["time_ranges"] = rrb.VisibleTimeRange(
                # A few ticks after the touchdown: the view also draws the last sample
                # before its start, which would reach back into the transient.
                "sim_time", start=rrb.TimeRangeBoundary.absolute(seconds=g.start + 0.005),
                end=rrb.TimeRangeBoundary.infinite())
    title = f"whole run: {g.title}" if whole_run else g.title
    return rrb.TimeSeriesView(name=title, origin=f"series/{g.key}",
                              plot_legend=rrb.PlotLegend(rrb.Corner2D.LeftTop), **kwargs)


def _eye(footholds: np.ndarray) -> rrb.EyeControls3D:
    """A view from the robot's right, ahead of the walk's end, looking back along it."""
    feet = np.asarray(footholds, dtype=float)
    x0, x1 = float(feet[:, 0].min()), float(feet[:, 0].max())
    span = max(x1 - x0, 0.5)
    y, z = float(feet[:, 1].mean()), float(feet[:, 2].mean())
    return rrb.EyeControls3D(position=[x1 + 0.2 * span, y - 0.62 * span - 0.2,
                                       z + 0.25 * span + 0.45],
                             look_target=[x0 + 0.6 * span, y, z + 0.3],
                             eye_up=[0.0, 0.0, 1.0])


def blueprint(groups: Sequence[SeriesGroup], boxes: dict[str, PlotBox],
              footholds: np.ndarray) -> rrb.Blueprint:
    """The layout for a recording with these series views, portrait boxes and footholds."""
    by_key = {g.key: g for g in groups}

    def tabs(*keys: str, whole: Sequence[str] = ()) -> rrb.Tabs:
        views = [_series_view(by_key[k]) for k in keys if k in by_key]
        views += [_series_view(by_key[k], whole_run=True) for k in whole if k in by_key]
        return rrb.Tabs(*views)

    portraits = [rrb.Spatial2DView(name=title, origin=f"phase/{name}", time_ranges=_HISTORY,
                                   visual_bounds=boxes[name].bounds())
                 for name, title in (("sagittal", "sagittal phase portrait (x, ẋ)"),
                                     ("lateral", "lateral phase portrait (y, ẏ)"))
                 if name in boxes]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(name="walk", origin="world", time_ranges=_HISTORY,
                                  eye_controls=_eye(footholds)),
                rrb.Tabs(rrb.TextLogView(name="events", origin="events"),
                         rrb.TextDocumentView(name="summary", origin="summary")),
                row_shares=[3, 1],
            ),
            rrb.Vertical(*portraits),
            rrb.Vertical(
                tabs("position", "trunk", whole=("position",)),
                tabs("contact_use", "force", "joint_range"),
                tabs("joint_torque", "ankle_torque", "tick", "residual", "bundle",
                     *(g.key for g in groups if g.key.startswith("extra_")),
                     whole=("joint_torque",)),
            ),
            column_shares=[5, 3, 3],
        ),
        rrb.TimePanel(state="collapsed", play_state="following"),
        collapse_panels=True,
    )
