"""Preloaded by the LocalCluster's worker processes (Dask's ``preload``).

The workers share the terminal's process group, so Ctrl-C reaches them as well
as the command; the command stops them itself (cancelling the tasks, closing
the cluster), so they ignore SIGINT instead of each printing a traceback.
"""

from __future__ import annotations

import signal
import threading


def dask_setup(worker) -> None:
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
