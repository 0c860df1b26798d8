"""The weighted-skinning bench cases build, check their results and run (no timing here)."""

from __future__ import annotations

import pytest

from engine.benchmarks.cases import CASES, BenchEnv
from engine.benchmarks.suite import RATIOS, TARGETS

pytestmark = pytest.mark.gl


def small_demo():
    from engine.demo import build_demo_scene

    return build_demo_scene(detail=0.3)


def test_smooth_cases_run_and_agree_with_numpy():
    env = BenchEnv(small_demo, quick=True)
    try:
        seen = {}
        for name in ("gpu_copy", "gpu_skin_lbs4", "gpu_skin_dqs4", "cpu_skin_lbs4",
                     "peer_lbs4"):
            gen = CASES[name].run(env)
            for w in next(gen):
                w.fn()
                seen[w.name] = w.extra
            gen.close()
        assert set(seen) == {"gpu_copy", "gpu_skin_lbs4", "gpu_skin_dqs4", "cpu_skin_lbs4",
                             "peer_lbs4"}
        for name in ("gpu_skin_lbs4", "gpu_skin_dqs4"):
            assert seen[name]["max_error_vs_cpu"] <= 1e-5
        assert seen["gpu_copy"]["vertices"] > 0
        assert seen["cpu_skin_lbs4"]["vertices"] == seen["peer_lbs4"]["vertices"]
    finally:
        env.close()
    assert ("gpu_skin_lbs4", "gpu_copy") in RATIOS
    assert TARGETS["gpu_skin_lbs4/gpu_copy"] == ("<=", 1.5)
