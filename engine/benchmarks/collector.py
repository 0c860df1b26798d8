"""The one collector every benchmark goes through (``gpuskin bench`` and ``pytest bench/``).

A case hands the collector a zero-argument callable; the collector warms it up,
times repeated samples with :func:`time.perf_counter` (garbage collection off,
as :mod:`timeit` does), and summarises them as a :class:`Result`. Sharing the
collector is what makes two runs comparable: they measure the same thing the
same way ("so the orchestrator and the single run measure identical things").

Slow cases are bounded by a per-case time budget instead of a fixed repeat
count, so that a 2M-triangle scale point and a 10 us pose lookup both finish in
reasonable time while still getting at least ``min_repeat`` samples.
"""

from __future__ import annotations

import gc
import logging
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

log = logging.getLogger(__name__)


@dataclass
class Result:
    """The summary of one timed case.

    ``times_ms`` are the per-call times of each sample (a sample of ``inner``
    calls divided by ``inner * per``), so every statistic is per call (or per
    ``per`` unit, e.g. per character).

    Attributes:
        name: the case name, e.g. ``"gpu_skin"`` or ``"scale.cpu_skin.320k"``.
        times_ms: (repeats,) per-call milliseconds, in the order measured.
        warmup: untimed calls made before the first sample.
        inner: calls per timed sample.
        per: the divisor that turns one call's time into the reported unit
            (1 for "per call"; the character count for ``pose``).
        extra: case-specific facts (vertex counts, loader names, ...), JSON-able.
    """

    name: str
    times_ms: list[float]
    warmup: int
    inner: int = 1
    per: float = 1.0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def repeats(self) -> int:
        return len(self.times_ms)

    @property
    def median_ms(self) -> float:
        return float(statistics.median(self.times_ms))

    @property
    def min_ms(self) -> float:
        return float(min(self.times_ms))

    @property
    def max_ms(self) -> float:
        return float(max(self.times_ms))

    @property
    def mean_ms(self) -> float:
        return float(statistics.fmean(self.times_ms))

    @property
    def stdev_ms(self) -> float:
        return float(statistics.stdev(self.times_ms)) if self.repeats > 1 else 0.0

    @property
    def iqr_ms(self) -> float:
        """Interquartile range (robust spread; 0 with fewer than 2 samples)."""
        if self.repeats < 2:
            return 0.0
        q = statistics.quantiles(self.times_ms, n=4, method="inclusive")
        return float(q[2] - q[0])

    @property
    def spread(self) -> float:
        """(max - min) / median: the whole range relative to the typical sample."""
        med = self.median_ms
        return (self.max_ms - self.min_ms) / med if med > 0 else 0.0

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "median_ms": self.median_ms,
            "min_ms": self.min_ms,
            "max_ms": self.max_ms,
            "mean_ms": self.mean_ms,
            "stdev_ms": self.stdev_ms,
            "iqr_ms": self.iqr_ms,
            "spread": self.spread,
            "repeats": self.repeats,
            "warmup": self.warmup,
            "inner": self.inner,
        }
        if self.per != 1.0:
            out["per"] = self.per
        out.update(self.extra)
        return out


@dataclass
class Collector:
    """Warm up, repeat, summarise.

    Attributes:
        warmup: untimed calls before sampling (at least 1: the first call pays
            for shader compiles, page faults, lazy imports).
        repeat: the most samples per case.
        min_repeat: the fewest samples per case, whatever the budget says.
        budget_s: seconds of sampling per case; the repeat count is cut to fit
            it from the warm-up's timing (``None``: always ``repeat``).
        min_sample_s: a sample shorter than this is grown to ``inner`` calls so
            the timer's resolution and call overhead do not dominate.
        results: every :class:`Result` measured, by name, in order.
    """

    warmup: int = 2
    repeat: int = 15
    min_repeat: int = 5
    budget_s: float | None = 2.0
    min_sample_s: float = 2e-3
    results: dict[str, Result] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.warmup < 1:
            raise ValueError(f"warmup: must be >= 1, got {self.warmup}")
        if self.min_repeat < 1 or self.repeat < self.min_repeat:
            raise ValueError(
                f"repeat: need 1 <= min_repeat <= repeat, got {self.min_repeat}, {self.repeat}"
            )

    def measure(
        self,
        name: str,
        fn: Callable[[], object],
        *,
        per: float = 1.0,
        repeat: int | None = None,
        warmup: int | None = None,
        inner: int | None = None,
        extra: dict[str, Any] | None = None,
    ) -> Result:
        """Time ``fn()`` and record the result under ``name``.

        Args:
            name: the result's key; measuring the same name again replaces it.
            fn: the work of one call, with everything it needs already built.
            per: divide each call's time by this (e.g. characters per call).
            repeat: samples (default: the collector's, cut to its budget).
            warmup: untimed calls first (default: the collector's).
            inner: calls per sample (default: grown until a sample lasts
                ``min_sample_s``).
            extra: facts stored with the result.
        """
        if per <= 0:
            raise ValueError(f"per: must be > 0, got {per}")
        n_warm = self.warmup if warmup is None else max(1, warmup)
        gc_was = gc.isenabled()
        gc.collect()
        gc.disable()
        try:
            t_warm = math.inf
            for _ in range(n_warm):
                t0 = time.perf_counter()
                fn()
                t_warm = min(t_warm, time.perf_counter() - t0)
            if inner is None:
                inner = 1
                if t_warm < self.min_sample_s:
                    inner = max(1, math.ceil(self.min_sample_s / max(t_warm, 1e-7)))
            n = self.repeat if repeat is None else repeat
            if repeat is None and self.budget_s is not None:
                fit = int(self.budget_s / max(t_warm * inner, 1e-9))
                n = max(self.min_repeat, min(n, fit))
            times: list[float] = []
            for _ in range(n):
                t0 = time.perf_counter()
                for _ in range(inner):
                    fn()
                dt = time.perf_counter() - t0
                times.append(1000.0 * dt / (inner * per))
        finally:
            if gc_was:
                gc.enable()
        res = Result(name, times, n_warm, inner, float(per), dict(extra or {}))
        self.results[name] = res
        log.info("%s: median %.4f ms (min %.4f, max %.4f, n=%d x %d)", name,
                 res.median_ms, res.min_ms, res.max_ms, res.repeats, inner)
        return res

    def measure_interleaved(
        self,
        items: Sequence[tuple[str, Callable[[], object], float, dict[str, Any]]],
        *,
        rounds: int | None = None,
        rewarm: int = 1,
    ) -> list[Result]:
        """Time several workloads in alternation: round after round, every workload takes
        one sample in turn.

        A ratio of two medians is then immune to slow drifts of the machine (another
        process starting, frequency scaling): both numbers saw the same conditions.
        Each sample is preceded by ``rewarm`` untimed calls of the same workload, so
        that it does not pay for what the previous workload did to the caches and to
        llvmpipe's worker threads (asleep after a stretch of numpy work): without it
        the compute pass measured ~1.5-2x slower in alternation than alone.

        Args:
            items: ``(name, fn, per, extra)`` for each workload.
            rounds: samples per workload (default: the collector's repeat count, cut
                so the whole set fits ``budget_s`` times the number of workloads).
            rewarm: untimed calls before each sample.
        """
        if rewarm < 0:
            raise ValueError(f"rewarm: must be >= 0, got {rewarm}")
        gc_was = gc.isenabled()
        gc.collect()
        gc.disable()
        try:
            inner: list[int] = []
            cost = 0.0
            for _, fn, _, _ in items:
                t_warm = math.inf
                for _ in range(self.warmup):
                    t0 = time.perf_counter()
                    fn()
                    t_warm = min(t_warm, time.perf_counter() - t0)
                k = 1
                if t_warm < self.min_sample_s:
                    k = max(1, math.ceil(self.min_sample_s / max(t_warm, 1e-7)))
                inner.append(k)
                cost += t_warm * k
            n = self.repeat if rounds is None else rounds
            if rounds is None and self.budget_s is not None:
                fit = int(self.budget_s * len(items) / max(cost * (1 + rewarm), 1e-9))
                n = max(self.min_repeat, min(n, fit))
            times: list[list[float]] = [[] for _ in items]
            for _ in range(n):
                for i, (_, fn, per, _) in enumerate(items):
                    k = inner[i]
                    for _ in range(rewarm * k):
                        fn()
                    t0 = time.perf_counter()
                    for _ in range(k):
                        fn()
                    times[i].append(1000.0 * (time.perf_counter() - t0) / (k * per))
        finally:
            if gc_was:
                gc.enable()
        out = []
        for i, (name, _, per, extra) in enumerate(items):
            res = Result(name, times[i], self.warmup, inner[i], float(per),
                         {**extra, "interleaved": True})
            self.results[name] = res
            out.append(res)
            log.info("%s: median %.4f ms (interleaved, n=%d x %d)", name, res.median_ms,
                     res.repeats, inner[i])
        return out

    def to_json(self) -> dict[str, dict[str, Any]]:
        return {name: r.to_json() for name, r in self.results.items()}


def format_ms(x: float) -> str:
    """A duration in milliseconds with 3-4 significant digits, for every report writer."""
    if x >= 100:
        return f"{x:.0f}"
    if x >= 10:
        return f"{x:.1f}"
    if x >= 0.1:
        return f"{x:.2f}"
    return f"{x:.4f}"


def median_ms(fn: Callable[[], object], *, repeat: int, warmup: int = 1) -> float:
    """Median milliseconds of ``repeat`` single calls of ``fn()`` after ``warmup``
    untimed ones, timed by the collector: for the stand-alone scripts in bench/
    that want one number measured the way the suite measures."""
    col = Collector(warmup=max(1, warmup), repeat=repeat, min_repeat=1, budget_s=None)
    return col.measure("median_ms", fn, inner=1).median_ms


def ratio(results: dict[str, Result], num: str, den: str) -> float | None:
    """median(num) / median(den) when both were measured in this run, else ``None``."""
    a, b = results.get(num), results.get(den)
    if a is None or b is None or b.median_ms <= 0:
        return None
    return a.median_ms / b.median_ms


# -- machine description --------------------------------------------------------------


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "?"


def _usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _load_average() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def _mesa_version(gl_version: str) -> str | None:
    """``"4.5 (Core Profile) Mesa 22.3.6"`` -> ``"22.3.6"``; None for non-Mesa drivers."""
    parts = gl_version.split()
    for i, word in enumerate(parts):
        if word == "Mesa" and i + 1 < len(parts):
            return parts[i + 1]
    return None


def machine_info(gl: dict[str, str] | None = None) -> dict[str, Any]:
    """What the numbers were measured on.

    Args:
        gl: :func:`engine.gpu.context.describe` of the context used, if any.
    """
    import numpy as np

    info: dict[str, Any] = {
        "cpu": _cpu_model(),
        "cores": _usable_cores(),
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "LP_NUM_THREADS": os.environ.get("LP_NUM_THREADS"),
        # Other processes' load when the run started: how far to trust the spread.
        "load_average": _load_average(),
    }
    try:
        import moderngl

        info["moderngl"] = getattr(moderngl, "__version__", "?")
    except ImportError:  # pragma: no cover - a hard dependency
        pass
    if "torch" in sys.modules:
        info["torch"] = sys.modules["torch"].__version__
    if gl:
        info["renderer"] = gl.get("renderer", "?")
        info["gl_vendor"] = gl.get("vendor", "?")
        info["gl_version"] = gl.get("version", "?")
        info["driver"] = gl.get("version", "?")
        mesa = _mesa_version(gl.get("version", ""))
        if mesa:
            info["mesa"] = mesa
    return info

