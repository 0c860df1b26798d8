"""Benchmarks: one shared collector, the cases, and the report ``gpuskin bench`` prints.

``pytest bench/ --benchmark-only`` times the same workloads (:mod:`engine.benchmarks.cases`)
with pytest-benchmark; ``gpuskin bench`` times them with :class:`Collector`.
"""

from engine.benchmarks.collector import Collector, Result, machine_info, ratio

__all__ = ["Collector", "Result", "machine_info", "ratio"]
