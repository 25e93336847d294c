"""rerun plots of a push map: the survived jump against the push position, per strategy.

Entities (all on the ``push_x`` timeline, the sagittal CoM position of the push in mm, so each
series is a curve over the step): ``push_map/<direction><sign>/<strategy>`` the largest
survived jump [m/s], and ``push_map/<direction><sign>/R`` the analytic bound of R when given.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import rerun as rr

from phasewalk.atomic import atomic_path
from phasewalk.robustness.push_cells import PushMap
from phasewalk.robustness.recoverability import BoundComparison

__all__ = ["record_push_map"]


def _entity(direction: str, sign: int) -> str:
    return f"push_map/{direction}{'pos' if sign > 0 else 'neg'}"


def record_push_map(pmap: PushMap, path: str | os.PathLike[str],
                    bounds: Sequence[BoundComparison] = ()) -> Path:
    """Write a push map (and R's bounds) to an ``.rrd`` file, atomically.

    Args:
        pmap: The measured map.
        path: Target ``.rrd`` file; its folder is created if needed.
        bounds: R's predictions at the map's ``off`` cells (may be empty).

    Raises:
        PhasewalkError: If the file cannot be written.
    """
    target = Path(path)
    with atomic_path(target, "recording path") as tmp:
        rec = rr.RecordingStream("phasewalk_push_map")
        rec.save(str(tmp))
        for c in sorted(pmap.cells, key=lambda c: c.at_x):
            rec.set_time("push_x", sequence=int(round(1000 * c.at_x)))
            rec.log(f"{_entity(c.direction.value, c.sign)}/{c.strategy.value}",
                    rr.Scalars(c.limit))
        for b in sorted(bounds, key=lambda b: b.bound.at_x):
            rec.set_time("push_x", sequence=int(round(1000 * b.bound.at_x)))
            rec.log(f"{_entity(b.bound.direction.value, b.bound.sign)}/R",
                    rr.Scalars(b.bound.magnitude))
        rec.flush()
        rec.disconnect()
    return target
