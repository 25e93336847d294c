"""Robustness maps (issue 9): push maps, terrain sweeps, and R against measurement.

- :mod:`~phasewalk.robustness.runs`: one simulation per job, results in a resumable, strict
  JSON file;
- :mod:`~phasewalk.robustness.pool`: where jobs run (local processes, or a Dask cluster via
  :mod:`~phasewalk.robustness.cluster`, the optional ``phasewalk[cluster]``), jobs of dead
  workers re-run or recorded lost;
- :mod:`~phasewalk.robustness.push_cells`: the push map's grid (steps, phases, directions,
  strategies) and its results;
- :mod:`~phasewalk.robustness.bisection`: :func:`push_map`, the largest survived CoM velocity
  jump by phase and re-planning strategy (bisection);
- :mod:`~phasewalk.robustness.recoverability`: the analytic bundle R's prediction at the same
  pushes, and where it is conservative;
- :mod:`~phasewalk.robustness.rough_terrain`: seeded random terrains and keyframe speeds;
- :mod:`~phasewalk.robustness.plots`: the push map as rerun plots.
"""

from phasewalk.robustness.plots import record_push_map
from phasewalk.robustness.bisection import push_map
from phasewalk.robustness.push_cells import (
    Direction,
    PushCell,
    PushMap,
    PushMapConfig,
    Strategy,
    push_phases,
    strategy_problem,
)
from phasewalk.robustness.recoverability import (
    BoundComparison,
    RBound,
    compare,
    comparison_table,
    predicted_bound,
)
from phasewalk.robustness.pool import Pool
from phasewalk.robustness.runs import RunRecord, RunSpec, RunStore, run_one
from phasewalk.robustness.rough_terrain import (
    TerrainConfig,
    TerrainStats,
    random_problem,
    terrain_stats,
    terrain_sweep,
)

__all__ = [
    "BoundComparison",
    "Direction",
    "PushCell",
    "PushMap",
    "Pool",
    "PushMapConfig",
    "RBound",
    "RunRecord",
    "RunSpec",
    "RunStore",
    "Strategy",
    "TerrainConfig",
    "TerrainStats",
    "compare",
    "comparison_table",
    "predicted_bound",
    "push_map",
    "push_phases",
    "random_problem",
    "record_push_map",
    "run_one",
    "strategy_problem",
    "terrain_stats",
    "terrain_sweep",
]
