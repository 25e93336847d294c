"""Push recovery with state-space re-planning (Section 7.3, Figs. 6-7).

The uneven-terrain walk under a real (``enforced``) foot with a +0.2 m/s sagittal CoM velocity
jump at x = 0.7 m (``problems/push_recovery.toml``), run three times and recorded to
``runs/push_recovery_<variant>.rrd``: re-planning by keyframe (Fig. 7), by CoM surface
(Fig. 6) over the problem's one-step horizon and over two steps, and with re-planning off.
"""

from __future__ import annotations

import sys
from pathlib import Path

from phasewalk.problem import ReplanStrategy
from phasewalk.sim.scenario import Variant, run_scenario

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "push_recovery.toml"
VARIANTS = (
    Variant("keyframe", strategy=ReplanStrategy.KEYFRAME),
    Variant("com_surface", strategy=ReplanStrategy.COM_SURFACE),
    Variant("com_surface_h2", strategy=ReplanStrategy.COM_SURFACE, horizon=2),
    Variant("no_replan", strategy=ReplanStrategy.NONE),
)


def main() -> int:
    """Run every variant, write the recordings and print their summaries."""
    run_scenario(PROBLEM, VARIANTS, Path("runs"), report=print)
    return 0


if __name__ == "__main__":
    sys.exit(main())
