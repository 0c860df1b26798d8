"""Batch work over a mocap library on Dask: one task per input file.

    from engine.batch import run
    for result in run("check", ["cmu/"], frames=200):
        print(result.path, result.status, result.figures["ok"])

Without a ``client`` a ``distributed.LocalCluster`` of worker processes (one per
core, one thread each) is started for the batch; pass a ``distributed.Client``
to use an existing cluster. Each worker makes its headless GL context once and
keeps it. ``gpuskin batch`` is the command-line form.
"""

from engine.batch.driver import Batch, Result, exit_status, run
from engine.batch.inputs import Input, discover

__all__ = ["Batch", "Input", "Result", "discover", "exit_status", "run"]
