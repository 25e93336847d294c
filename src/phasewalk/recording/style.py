"""Colours and line widths of the recording, in one place.

The views keep the viewer's dark background: nominal things are drawn light and thin, measured
things saturated and thicker, and each meaning has one colour across the 3D view and the
phase portraits (left leg blue, right leg orange, re-planned red, B(ε) cyan, R violet).
Widths are negative: rerun reads a negative radius as UI points, so lines keep their width
under the phase portraits' scaling transforms and at any zoom.
"""

from __future__ import annotations

from phasewalk.problem import Stance

__all__ = ["SERIES", "Rgb", "side_colour"]

Rgb = tuple[int, int, int]

LEFT: Rgb = (70, 150, 255)
RIGHT: Rgb = (255, 130, 40)
TRUNK: Rgb = (205, 205, 215)
TERRAIN: tuple[Rgb, Rgb] = ((92, 96, 104), (104, 108, 116))
NOMINAL: Rgb = (235, 235, 235)
ACTUAL: Rgb = (255, 215, 0)
REPLANNED: Rgb = (255, 60, 60)
INVARIANT: Rgb = (0, 210, 230)
RECOVERABLE: Rgb = (200, 120, 255)
PUSH: Rgb = (255, 0, 170)
COP: Rgb = (255, 255, 255)
FORCE: Rgb = (60, 220, 90)
GRID: Rgb = (70, 70, 70)
AXIS: Rgb = (170, 170, 170)

THIN = -1.0
"""Nominal curves and bundle boundaries [UI points]."""
MEDIUM = -1.4
"""Re-planned curves and outlines [UI points]."""
THICK = -1.8
"""Measured trails [UI points]."""

SERIES: tuple[Rgb, ...] = ((31, 119, 255), (255, 127, 14), (44, 200, 44), (230, 40, 40),
                           (170, 110, 230), (170, 100, 70), (240, 110, 200), (180, 180, 180),
                           (220, 220, 30), (23, 210, 230))
"""Distinct hues for the lines of one time-series view (tab10, brightened for a dark plot)."""


def side_colour(side: Stance, darker: float = 1.0) -> Rgb:
    """The leg colour of one side, optionally scaled towards black (``darker`` < 1)."""
    c = LEFT if side is Stance.LEFT else RIGHT
    return (int(c[0] * darker), int(c[1] * darker), int(c[2] * darker))
