"""Sweeps on a Dask cluster and worker failure (issue 19): the same records as the local pool,
jobs of dead workers re-run or recorded as lost, never dropped."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import threading
from concurrent.futures import Future
from pathlib import Path

import pytest

from phasewalk.cli import main
from phasewalk.problem import load_problem, problem_to_dict
from phasewalk.robustness import (
    Direction,
    PushMapConfig,
    RunSpec,
    RunStore,
    Strategy,
    TerrainConfig,
    push_map,
    terrain_sweep,
)
from phasewalk.robustness.pool import LocalBackend, Pool

ROOT = Path(__file__).resolve().parents[1]


def _same(a, b) -> bool:
    """Two records with the same outcome, failure, step count and inputs, and tracking errors
    equal to 1e-9 relative (a worker's later jobs start from warm solver caches, which moves
    the last digits: 1e-15 measured). Wall-clock time aside."""
    exact = ("key", "survived", "reason", "end_time", "steps_taken", "replans",
             "replan_failures", "solver_failures", "failure_step", "inputs")
    if any(getattr(a, n) != getattr(b, n) for n in exact):
        return False
    numbers = [(x, y) for n in ("rms", "final") for x, y in zip(getattr(a, n), getattr(b, n),
                                                                  strict=True)]
    numbers.append((a.max_foothold_error, b.max_foothold_error))
    return all(math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-15) or (x != x and y != y)
               for x, y in numbers)


# --- without the extra: the pool's failure handling ----------------------------------------

class _DeadWorker(Exception):
    pass


class _AlwaysDies:
    """A backend whose every job loses its worker (to test the bookkeeping)."""

    name = "dying"

    def __init__(self) -> None:
        self.calls = 0

    def submit(self, spec):
        self.calls += 1
        f: Future = Future()
        f.set_exception(_DeadWorker("worker tcp://x:1 died"))
        return f

    def died(self, error):
        return isinstance(error, _DeadWorker)

    def close(self):
        pass


def test_job_whose_worker_keeps_dying_is_recorded_lost_and_rerun_next_time(tmp_path):
    """After its retries a job whose worker died is a lost record: kept apart in the JSON
    (``"lost"``), counted, and run again by the next call with the same store."""
    base = load_problem(ROOT / "problems" / "uneven_terrain.toml")
    config = TerrainConfig(runs=1, seed=0, duration=0.2)
    path = tmp_path / "t.json"
    pool = Pool(workers=1, retries=2)
    dying = _AlwaysDies()
    pool._backend = dying
    spec = RunSpec("run0000", problem_to_dict(base), base.base_dir, True, 0.2)
    record = pool.submit(spec).result()
    assert dying.calls == 3 and record.lost and "its worker died 3 times" in record.reason
    store = RunStore.open(path, {"m": 1})
    store.add(record)
    data = json.loads(path.read_text())
    assert data["runs"] == {} and "run0000" in data["lost"]
    stats, ran = terrain_sweep(base, config, store=RunStore.open(path, {"m": 1}), workers=1)
    assert ran == 1 and stats.lost == 0 and stats.runs == 1
    assert json.loads(path.read_text())["lost"] == {}


def test_local_pool_reruns_the_jobs_of_a_killed_process():
    """Killing a local worker process mid-job breaks the process pool; its jobs are re-run on a
    fresh pool and give the records an in-process run gives."""
    base = load_problem(ROOT / "problems" / "uneven_terrain.toml")
    flat = base.replace(steps=tuple(dataclasses.replace(s, terrain_height=0.0)
                                    for s in base.steps))
    specs = [RunSpec(f"j{i}", problem_to_dict(flat), flat.base_dir, False, 1.0 + 0.1 * i)
             for i in range(3)]
    with Pool(workers=2) as pool:
        backend = pool._backend
        assert isinstance(backend, LocalBackend)
        futures = [pool.submit(s) for s in specs]
        first = futures[0]
        while not (backend._exec and backend._exec._processes):
            threading.Event().wait(0.05)
        threading.Event().wait(2.0)  # the workers are importing phasewalk or simulating
        assert not first.done()
        os.kill(next(iter(backend._exec._processes)), signal.SIGKILL)
        records = [f.result(timeout=300) for f in futures]
    reference = [Pool(workers=1).submit(s).result() for s in specs]
    assert not any(r.lost for r in records)
    assert all(_same(a, b) for a, b in zip(records, reference, strict=True))


# --- on a Dask cluster -----------------------------------------------------------------------

@pytest.fixture(scope="module")
def cluster():
    """A local Dask cluster of two single-threaded worker processes (with nannies)."""
    distributed = pytest.importorskip(
        "distributed", reason="the cluster extra is not installed: pip install -e '.[cluster]'")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as c:
        yield c


def test_cluster_push_map_and_terrain_sweep_equal_the_local_pool(cluster, tmp_path):
    """A small push map and a small terrain sweep on the cluster give the local pool's survived
    magnitudes, probes and outcomes; the cluster sweep resumes from its JSON like a local one."""
    pushed = load_problem(ROOT / "problems" / "push_recovery.toml").replace(push=None)
    config = PushMapConfig(steps=(3,), phases=1, strategies=(Strategy.OFF,),
                           directions=(Direction.X,), max_speed=0.8, tol=0.4)
    remote = push_map(pushed, config, store=RunStore.open(tmp_path / "p.json", {"c": 1}),
                      cluster=cluster.scheduler_address)
    local = push_map(pushed, config, workers=2)
    assert remote.cells == local.cells and remote.simulations == local.simulations >= 3
    again = push_map(pushed, config, store=RunStore.open(tmp_path / "p.json", {"c": 1}),
                     cluster=cluster.scheduler_address)
    assert again.simulations == 0 and again.cells == local.cells

    base = load_problem(ROOT / "problems" / "uneven_terrain.toml")
    tconfig = TerrainConfig(runs=3, seed=0, duration=0.4)
    s_remote, s_local = RunStore(None, {}), RunStore(None, {})
    stats_r, ran = terrain_sweep(base, tconfig, store=s_remote, cluster=cluster.scheduler_address)
    stats_l, _ = terrain_sweep(base, tconfig, store=s_local, workers=1)
    assert ran == 3 and sorted(s_remote.records) == sorted(s_local.records)
    assert all(_same(s_remote.records[k], s_local.records[k]) for k in s_local.records)
    assert (stats_r.runs, stats_r.successes, stats_r.failures, stats_r.failure_steps) == \
        (stats_l.runs, stats_l.successes, stats_l.failures, stats_l.failure_steps)


def test_cluster_sweep_survives_a_killed_worker(cluster, tmp_path):
    """A worker process killed while it runs a job: the scheduler re-runs the job elsewhere and
    the sweep completes with every job's record, equal to an in-process run's."""
    from distributed import Client

    base = load_problem(ROOT / "problems" / "uneven_terrain.toml")
    config = TerrainConfig(runs=4, seed=1, height=0.0, duration=0.8)
    killed: list[str] = []
    with Client(cluster.scheduler_address, set_as_default=False) as client:
        def kill_busy_worker(done, total, record):
            if killed:
                return
            busy = [w for w, tasks in client.processing().items() if tasks]
            pids = client.run(os.getpid)
            if busy:
                killed.append(busy[0])
                os.kill(pids[busy[0]], signal.SIGKILL)

        store = RunStore.open(tmp_path / "k.json", {"k": 1})
        stats, ran = terrain_sweep(base, config, store=store, cluster=cluster.scheduler_address,
                                   progress=kill_busy_worker)
    assert killed, "no worker was busy when the first record arrived"
    assert ran == 4 and stats.runs == 4 and stats.lost == 0
    assert sorted(store.records) == [f"run{i:04d}" for i in range(4)] and not store.lost
    reference = RunStore(None, {})
    terrain_sweep(base, config, store=reference, workers=1)
    assert all(_same(store.records[k], reference.records[k]) for k in reference.records)


def test_cli_cluster_errors_are_one_line(cluster, tmp_path, monkeypatch, capsys):
    """--cluster with --workers, or an address where no scheduler listens: status 2, one line
    (after the 10 s connection timeout), before any job."""
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", "terrain", "--quick", "--cluster", cluster.scheduler_address,
                 "--workers", "2"]) == 2
    assert "give one or the other" in capsys.readouterr().err
    assert main(["sweep", "terrain", "--quick", "--cluster", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot reach a Dask scheduler" in err[0]


def test_cli_sweep_on_the_cluster(cluster, tmp_path, capsys):
    """`phasewalk sweep terrain --cluster ADDRESS`: runs there, says so, writes the same store."""
    out = tmp_path / "t.json"
    argv = ["sweep", "terrain", "--runs", "2", "--duration", "0.3", "--out", str(out),
            "--cluster", cluster.scheduler_address]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert f"running on Dask cluster {cluster.scheduler_address} (2 workers)" in err
    assert sorted(json.loads(out.read_text())["runs"]) == ["run0000", "run0001"]
    assert main(argv) == 0  # resumed: nothing left to run
    assert "0 simulations" in capsys.readouterr().out


def test_push_map_cells_of_lost_probes_are_marked_lost():
    """Probes whose worker keeps dying leave their cells lost (shown as 'lost'), not failed."""
    pushed = load_problem(ROOT / "problems" / "push_recovery.toml").replace(push=None)
    config = PushMapConfig(steps=(3,), phases=1, strategies=(Strategy.OFF,),
                           directions=(Direction.X,), max_speed=0.8, tol=0.4)
    pool = Pool(workers=1, retries=1)
    pool._backend = _AlwaysDies()
    store = RunStore(None, {})
    pmap = push_map(pushed, config, store=store, pool=pool)
    assert pmap.lost == len(pmap.cells) == 2 and not store.records and len(store.lost) == 2
    assert all(c.probes == () and c.limit == 0.0 for c in pmap.cells)
    assert pmap.table().splitlines()[-1].split()[-2:] == ["lost", "lost"]
