"""pytest-benchmark suite: ``pytest bench/ --benchmark-only``.

Not part of the normal test run (``testpaths = ["tests"]``). The workloads are
the ones ``gpuskin bench`` times (:mod:`engine.benchmarks.cases`), built once per
session on the demo scene; only the timer differs. ``GPUSKIN_BENCH_QUICK=1``
uses the ``--quick`` inputs (smaller loader files, scale up to 320k triangles).
"""

from __future__ import annotations

import os

import pytest

from engine.benchmarks.cases import CASES, BenchEnv


@pytest.fixture(scope="session")
def bench_env():
    env = BenchEnv(quick=os.environ.get("GPUSKIN_BENCH_QUICK", "") not in ("", "0"))
    yield env
    env.close()


@pytest.fixture
def run_case(benchmark, bench_env):
    """``run_case(case, workload=None)``: time one workload of ``case`` with pytest-benchmark.

    The case's generator builds the workload, pytest-benchmark times it (warm-up
    rounds first, then rounds of one call), and the generator is closed after,
    which frees what the workload allocated.
    """

    def run(case: str, workload: str | None = None, rounds: int = 15, warmup: int = 3):
        gen = CASES[case].run(bench_env)
        try:
            for batch in gen:  # leaving the loop keeps this batch alive
                found = [w for w in batch if workload in (None, w.name)]
                if found:
                    w = found[0]
                    break
            else:
                pytest.fail(f"case {case!r} has no workload {workload!r}")
            benchmark.extra_info.update(w.extra, per=w.per)
            benchmark.group = case
            return benchmark.pedantic(w.fn, rounds=rounds, warmup_rounds=warmup, iterations=1)
        finally:
            gen.close()

    return run
