"""The frame cases of ``gpuskin bench``: frame_view, frame_naive and the crowd pair.

Structure only (what is drawn, which ratios come out), never a speed.
"""

from __future__ import annotations

import math

import pytest

from engine.benchmarks.cases import BenchEnv
from engine.benchmarks.collector import Collector
from engine.benchmarks.suite import run as run_suite

pytestmark = pytest.mark.gl


def _demo_small():
    from engine.demo import build_demo_scene

    return build_demo_scene(detail=0.3)


def test_frame_view_draws_less_than_frame_naive_which_draws_everything():
    env = BenchEnv(_demo_small, size=(160, 90), crowd=3)
    try:
        report = run_suite(env, ["frame_view", "frame_naive", "frame_view_orbit",
                                 "frame_naive_orbit", "frame_crowd"],
                           Collector(warmup=1, repeat=3, min_repeat=3, budget_s=None))
    finally:
        env.close()
    res = report["results"]
    view, naive = res["frame_view"], res["frame_naive"]
    assert naive["naive"] is True and view["naive"] is False
    assert naive["triangles_drawn"] == naive["triangles_submitted"] == report["triangles"]
    assert view["triangles_submitted"] == naive["triangles_submitted"]
    assert view["triangles_drawn"] <= view["triangles_submitted"]
    assert view["samples"] == naive["samples"] == 0 and view["size"] == [160, 90]
    crowd_view, crowd_naive = res["frame_view.crowd3"], res["frame_naive.crowd3"]
    assert crowd_view["characters"] == crowd_naive["characters"] == 3
    assert crowd_naive["triangles_drawn"] == crowd_naive["triangles_submitted"]
    ratios = report["ratios"]
    assert math.isclose(ratios["frame_view/frame_naive"],
                        view["median_ms"] / naive["median_ms"])
    assert "frame_view.crowd3/frame_naive.crowd3" in ratios
    assert "frame_view.crowd3/frame_naive.crowd3" in report["ratios_min"]
    assert report["targets"]["frame_view/frame_naive"]["target"] == "<= 0.25"
    orbit, naive_orbit = res["frame_view_orbit"], res["frame_naive_orbit"]
    assert orbit["orbit"] is True and naive_orbit["orbit"] is True and view["orbit"] is False
    assert naive_orbit["triangles_drawn"] == naive_orbit["triangles_submitted"]
    assert "frame_view_orbit/frame_naive_orbit" in ratios


def test_bench_rejects_a_crowd_of_nobody(capsys):
    from engine.cli import main

    assert main(["bench", "--cases", "frame_crowd", "--crowd", "0"]) == 2
    assert "--crowd" in capsys.readouterr().err
    with pytest.raises(ValueError, match="crowd"):
        BenchEnv(crowd=0)
