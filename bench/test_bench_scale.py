"""Cost against scene size: crowds of the demo characters, 10k to 2M triangles."""

from __future__ import annotations

import os

import pytest

from engine.benchmarks.cases import (
    SCALE_POINTS,
    SCALE_POINTS_QUICK,
    BenchEnv,
    cpu_skin_workload,
    floor_workload,
    gpu_skin_workload,
    instanced_scene,
    label,
)

pytestmark = pytest.mark.gl

POINTS = SCALE_POINTS_QUICK if os.environ.get("GPUSKIN_BENCH_QUICK", "") not in ("", "0") \
    else SCALE_POINTS


@pytest.fixture(scope="module", params=POINTS, ids=label)
def crowd(request, bench_env: BenchEnv):
    return request.param, instanced_scene(bench_env.scene, request.param)


def _time(benchmark, gen, group):
    try:
        w = next(gen)
        benchmark.extra_info.update(w.extra)
        benchmark.group = group
        benchmark.pedantic(w.fn, rounds=7, warmup_rounds=2, iterations=1)
    finally:
        gen.close()


def test_scale_floor(benchmark, bench_env, crowd):
    n, scene = crowd
    _time(benchmark, floor_workload(bench_env, scene, f"scale.floor.{label(n)}"),
          "scale.floor")


def test_scale_gpu_skin(benchmark, bench_env, crowd):
    n, scene = crowd
    _time(benchmark, gpu_skin_workload(bench_env, scene, f"scale.gpu_skin.{label(n)}"),
          "scale.gpu_skin")


def test_scale_cpu_skin(benchmark, crowd):
    n, scene = crowd
    _time(benchmark, cpu_skin_workload(scene, f"scale.cpu_skin.{label(n)}"), "scale.cpu_skin")
