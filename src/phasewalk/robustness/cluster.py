r"""Sweeps on an existing Dask cluster (``phasewalk sweep ... --cluster tcp://HOST:8786``).

The optional extra ``pip install 'phasewalk[cluster]'`` brings Dask's ``distributed`` (pure
Python, ~5 MB with its dependencies). :class:`DaskBackend` connects to a running scheduler and
submits each job as ``run_one(spec)`` through ``Client.get_executor`` (so the jobs are
``concurrent.futures`` futures, like the local pool's); the JSON store, resume and the records
are the same as with the local pool, and a job's record does not depend on the worker that ran
it. Workers need the same phasewalk installed (``run_one`` is pickled by reference) and one
thread each (``dask worker ADDRESS --nthreads 1 --nworkers N``): IPOPT's MUMPS and the
simulator are not thread-safe, so a cluster whose workers run more threads is refused.

Worker failure: the scheduler re-runs a task whose worker died on another worker
(``distributed.scheduler.allowed-failures``, 3 by default) and then fails it with
``KilledWorker``; :class:`~phasewalk.robustness.pool.Pool` then submits it again (``retries``)
and finally records it as lost. A task cancelled because the scheduler lost it is treated the
same way.
"""

from __future__ import annotations

import os
from concurrent.futures import CancelledError, Future
from typing import Any

from phasewalk.exceptions import PhasewalkError
from phasewalk.robustness.runs import RunRecord, RunSpec, run_one

__all__ = ["DaskBackend", "INSTALL"]

INSTALL = "pip install 'phasewalk[cluster]'"
"""How to install the cluster engine."""


class DaskBackend:
    """Jobs on the Dask scheduler at ``address``.

    Args:
        address: The scheduler, e.g. ``tcp://10.0.0.5:8786``.
        timeout: How long to wait for the scheduler and for a first worker [s].

    Raises:
        PhasewalkError: If ``distributed`` is not installed, the scheduler cannot be reached,
            it has no worker within ``timeout``, or a worker runs more than one thread.
    """

    __slots__ = ("_client", "_executor", "_killed", "address", "name")

    def __init__(self, address: str, timeout: float = 10.0) -> None:
        try:
            from distributed import Client, KilledWorker
        except ImportError:
            raise PhasewalkError(f"--cluster {address!r}: Dask distributed is not installed "
                                 f"({INSTALL})") from None
        self.address = address
        self._killed = KilledWorker
        try:
            self._client: Any = Client(address, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as e:
            raise PhasewalkError(f"--cluster {address!r}: cannot reach a Dask scheduler there "
                                 f"({type(e).__name__}: {e})") from None
        try:
            self._client.wait_for_workers(1, timeout=timeout)
        except (OSError, TimeoutError) as e:
            self._client.close()
            raise PhasewalkError(f"--cluster {address!r}: the scheduler has no worker after "
                                 f"{timeout:g} s ({type(e).__name__})") from None
        workers = self._client.scheduler_info(n_workers=-1)["workers"]
        threaded = {a: w["nthreads"] for a, w in workers.items() if w.get("nthreads", 1) > 1}
        if threaded:
            self._client.close()
            a, n = next(iter(threaded.items()))
            raise PhasewalkError(f"--cluster {address!r}: worker {a} runs {n} threads; "
                                 "phasewalk's solvers are not thread-safe: start workers with "
                                 "`dask worker ADDRESS --nthreads 1 --nworkers N`")
        self.name = f"Dask cluster {address} ({len(workers)} workers)"
        self._executor = self._client.get_executor(pure=False)

    def submit(self, spec: RunSpec) -> Future[RunRecord]:
        """Start ``run_one(spec)`` on a worker."""
        return self._executor.submit(run_one, spec)

    def died(self, error: BaseException) -> bool:
        """A worker died under the job (``KilledWorker``), or the scheduler dropped it."""
        return isinstance(error, (self._killed, CancelledError))

    def close(self) -> None:
        """Disconnect (the cluster keeps running)."""
        self._client.close()

    def worker_pids(self) -> dict[str, int]:
        """Process id of each worker by address (for tests that kill one)."""
        return dict(self._client.run(os.getpid))
