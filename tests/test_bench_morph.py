"""The morph target bench cases build, check the GPU against numpy and run (no timing)."""

from __future__ import annotations

import pytest
from test_bench_smooth import small_demo

from engine.benchmarks.cases import CASES, BenchEnv

pytestmark = pytest.mark.gl


def test_morph_cases_run_and_agree_with_numpy():
    env = BenchEnv(small_demo, quick=True)
    try:
        seen = {}
        for name in ("morph_gpu", "morph_cpu"):
            gen = CASES[name].run(env)
            for w in next(gen):
                w.fn()
                seen[w.name] = w.extra
            gen.close()
        assert sorted(seen) == sorted(f"morph_{p}.a{a}" for p in ("gpu", "cpu")
                                      for a in (0, 1, 4, 8))
        for a in (0, 1, 4, 8):
            gpu = seen[f"morph_gpu.a{a}"]
            assert gpu["active_targets"] == a and gpu["max_error_vs_cpu"] <= 1e-5
            assert gpu["vertices"] == seen[f"morph_cpu.a{a}"]["vertices"] > 0
    finally:
        env.close()
