"""``phasewalk bench`` suite of the sweep engines: what a job costs beyond its own work.

Each round submits ``jobs`` cheap jobs at once (a terrain-sweep spec whose plan fails at once,
~10 ms of work, so the engine's cost dominates) to a pool of two workers and waits for all of
them; the figure is the round's wall time per job. Rows: a local Dask cluster
(``distributed.LocalCluster``, two single-threaded worker processes, reached over TCP like a
real one) beside the local process pool with two processes, both started and warmed up before
timing. Without the ``cluster`` extra the suite has no rows.
"""

from __future__ import annotations

import dataclasses
import logging
import statistics
import time

from phasewalk.bench.core import Row, Timing
from phasewalk.bundled import bundled_problem
from phasewalk.problem import load_problem, problem_to_dict
from phasewalk.robustness.pool import Pool, stream
from phasewalk.robustness.runs import RunSpec

__all__ = ["suite"]

_PROBLEM = "flat_terrain.toml"


def _specs(n: int, tag: str) -> list[RunSpec]:
    """n jobs that fail in Algorithm 1 (curves that do not cross): cheap, deterministic."""
    base = load_problem(bundled_problem(_PROBLEM))
    steps = list(base.steps)
    steps[2] = dataclasses.replace(steps[2], apex_velocity=2.5)
    data = problem_to_dict(base.replace(steps=tuple(steps)))
    return [RunSpec(f"{tag}{i}", data, base.base_dir, False, 0.1) for i in range(n)]


def _per_job(pool: Pool, jobs: int, rounds: int) -> Timing:
    list(stream(_specs(2 * 2, "warm"), pool))  # workers started, imports done
    samples = []
    for r in range(rounds):
        specs = _specs(jobs, f"r{r}-")
        t0 = time.perf_counter()
        records = list(stream(specs, pool))
        samples.append((time.perf_counter() - t0) / jobs)
        if any(rec.lost or rec.survived for rec in records):
            raise RuntimeError("bench sweep jobs did not fail in planning as built")
    q = statistics.quantiles(samples, n=4) if len(samples) >= 2 else [samples[0]] * 3
    return Timing(statistics.median(samples), q[0], q[2], len(samples))


def suite(quick: bool) -> list[Row]:
    """Per-job time of a Dask cluster beside the local process pool (two workers each)."""
    try:
        from distributed import LocalCluster
    except ImportError:
        return []
    jobs, rounds = (20, 2) if quick else (60, 5)
    with Pool(workers=2) as local:
        t_local = _per_job(local, jobs, rounds)
    logging.getLogger("distributed").setLevel(logging.ERROR)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, \
            Pool(cluster=cluster.scheduler_address) as remote:
        t_dask = _per_job(remote, jobs, rounds)
    return [Row(f"sweep engine: wall time per job, {jobs} ~10 ms jobs at once, 2 workers, "
                "Dask LocalCluster over TCP", t_dask, "local process pool, 2 processes",
                t_local)]
