"""A picture of a recording's default view, rendered headless.

rerun's native viewer renders under a virtual X server (``xvfb-run``, with Mesa's software
Vulkan driver: Debian ``apt-get install xvfb mesa-vulkan-drivers``) and writes one screenshot
with ``--screenshot-to``. The viewer's warnings (software renderer, container) would appear as
notifications over the views, so its log is limited to errors.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

from phasewalk.exceptions import PhasewalkError

__all__ = ["ScreenshotError", "screenshot"]


class ScreenshotError(PhasewalkError):
    """The headless viewer is missing or could not render."""


def screenshot(rrd: str | os.PathLike[str], png: str | os.PathLike[str],
               size: tuple[int, int] = (1600, 900), timeout: float = 300.0) -> Path:
    """Render ``rrd``'s default view to ``png``.

    Args:
        rrd: The recording.
        png: The picture to write (twice ``size`` in pixels: the viewer renders at 2×).
        size: Window size in logical points (width, height).
        timeout: Give up after this long [s].

    Returns:
        The picture's path.

    Raises:
        ScreenshotError: If ``xvfb-run`` or the ``rerun`` executable is not found, or the
            viewer writes no picture (with its exit status and the end of its messages).
    """
    xvfb, rerun = shutil.which("xvfb-run"), shutil.which("rerun")
    if xvfb is None:
        raise ScreenshotError("xvfb-run not found: install xvfb (and mesa-vulkan-drivers) to "
                              "render recordings headless")
    if rerun is None:
        raise ScreenshotError("the rerun viewer executable is not on PATH (pip install "
                              "rerun-sdk provides it)")
    w, h = size
    if w <= 0 or h <= 0:
        raise ScreenshotError(f"screenshot size = {size}: width and height must be > 0")
    out = Path(png)
    out.unlink(missing_ok=True)
    env = {**os.environ, "RUST_LOG": "error"}
    try:
        proc = subprocess.run([xvfb, "-a", "-s", f"-screen 0 {2 * w}x{2 * h}x24", rerun,
                               str(rrd), "--window-size", f"{w}x{h}", "--screenshot-to",
                               str(out)], env=env, capture_output=True, text=True,
                              timeout=timeout, check=False)
    except subprocess.TimeoutExpired as e:
        raise ScreenshotError(f"the viewer did not render {str(rrd)!r} within {timeout:g} s"
                              ) from e
    if not out.is_file():
        raise ScreenshotError(f"the viewer wrote no picture of {str(rrd)!r} (status "
                              f"{proc.returncode}): {proc.stderr.strip()[-300:]}")
    return out
