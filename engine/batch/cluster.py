"""The embedded default: a Dask LocalCluster of worker processes on this machine."""

from __future__ import annotations

import logging
import os
from typing import Any

#: Scheduler settings every batch wants, on a LocalCluster we start; on an existing
#: cluster its scheduler's own configuration applies (README: how to set them there).
#: A task runs alone on its worker (saturation 1.0) so that, when the worker dies,
#: only that task is blamed; a task whose workers die twice is given up (KilledWorker).
SCHEDULER_CONFIG: dict[str, Any] = {
    "distributed.scheduler.allowed-failures": 1,
    "distributed.scheduler.worker-saturation": 1.0,
}


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def local_cluster(workers: int | None = None, *, dashboard: bool = False,
                  quiet: bool = True):
    """A ``distributed.LocalCluster`` of ``workers`` processes (default one per core),
    one thread each, listening on 127.0.0.1 only, secured by Dask's own security:
    every connection is TLS with certificates made for this cluster alone
    (``distributed.security.Security.temporary()``, kept in memory), so another
    process on the machine can neither join it nor submit code to it. A
    ``Client(cluster)`` takes the cluster's security with it.

    Each worker's llvmpipe gets ``cores / workers`` threads (``LP_NUM_THREADS``,
    unless set already), so the workers do not oversubscribe the machine.
    ``dashboard`` serves Dask's dashboard on a free port (it needs bokeh).
    Close it with ``.close()`` (or use it in a ``with``).
    """
    import dask
    from distributed import LocalCluster
    from distributed.security import Security

    n = workers or cores()
    if n < 1:
        raise ValueError(f"workers: must be >= 1, got {n}")
    env = {"LP_NUM_THREADS": os.environ.get("LP_NUM_THREADS", str(max(1, cores() // n)))}
    with dask.config.set(SCHEDULER_CONFIG):
        return LocalCluster(
            n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
            protocol="tls://", security=Security.temporary(),
            dashboard_address="127.0.0.1:0" if dashboard else None,
            silence_logs=logging.CRITICAL if quiet else logging.WARNING, env=env,
            preload=["engine.batch.worker"],
        )


def dashboard_available() -> bool:
    """Whether Dask's dashboard can be served here (bokeh installed)."""
    import importlib.util

    return importlib.util.find_spec("bokeh") is not None
