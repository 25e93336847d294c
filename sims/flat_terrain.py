"""Flat terrain walking (Section 7.1, Figs. 3-4).

Three runs of ``problems/flat_terrain.toml``, each recorded to ``runs/flat_terrain_<variant>.rrd``:

- ``assumed``: the paper's Assumption 2 (the stance foot holds whatever the ankle torque) from
  the Section 7 initial errors of 0.2 m and 0.2 m/s — the reproduction of the paper;
- ``enforced``: a real foot (friction, unilateral force, centre of pressure and yaw friction
  as QP constraints) from the same initial errors, reported as it ends;
- ``enforced_small``: a real foot from small initial errors (2 cm, 0.05 m/s).
"""

from __future__ import annotations

import sys
from pathlib import Path

from phasewalk.sim.scenario import CONTACT_VARIANTS, run_scenario

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "flat_terrain.toml"


def main() -> int:
    """Run every variant, write the recordings and print their summaries."""
    run_scenario(PROBLEM, CONTACT_VARIANTS, Path("runs"), report=print)
    return 0


if __name__ == "__main__":
    sys.exit(main())
