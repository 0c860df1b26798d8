"""The benchmark collector and the structure of ``gpuskin bench`` output.

Behaviour only: what is measured, how it is summarised and reported. No
assertion here depends on how fast anything is (speed lives in bench/).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from engine.benchmarks import peer
from engine.benchmarks.cases import CASES, BenchEnv, instanced_scene
from engine.benchmarks.collector import Collector, Result, _mesa_version, machine_info, ratio
from engine.benchmarks.suite import (
    TARGETS,
    check_targets,
    format_table,
    linear_fit,
    scale_summary,
)
from engine.benchmarks.suite import run as run_suite

# -- a tiny scene: two boxes, one per joint of a two-joint skeleton ----------------------

TINY_BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 1 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 1 0
    }
  }
}
MOTION
Frames: 4
Frame Time: 0.1
0 0 0 0 0 0 0 0 0
0 0 0 10 0 0 20 0 0
0 0 0 20 0 0 40 0 0
0 0 0 30 0 0 60 0 0
"""


def _box(lo, hi):
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    v = [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0),
         (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)]
    f = [(0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7), (0, 1, 5), (0, 5, 4),
         (3, 6, 2), (3, 7, 6), (0, 4, 7), (0, 7, 3), (1, 2, 6), (1, 6, 5)]
    return np.array(v, np.float32), np.array(f, np.uint32)


def tiny_obj_text() -> str:
    lines = []
    base = 0
    for name, lo, hi in (("Hips", (-0.3, -0.2, -0.2), (0.3, 0.9, 0.2)),
                         ("Chest", (-0.3, 1.0, -0.2), (0.3, 1.9, 0.2))):
        v, f = _box(lo, hi)
        lines += [f"v {a} {b} {c}" for a, b, c in v]
        lines.append(f"g {name}")
        lines += [f"f {a + base + 1} {b + base + 1} {c + base + 1}" for a, b, c in f]
        base += len(v)
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def tiny_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("tiny")
    (d / "tiny.obj").write_text(tiny_obj_text())
    (d / "tiny.bvh").write_text(TINY_BVH)
    return d / "tiny.obj", d / "tiny.bvh"


def tiny_scene_factory(obj, bvh, copies: int = 2):
    def build():
        from engine.formats import load_bvh, load_obj
        from engine.scene import Placement, Scene

        model, motion = load_obj(obj), load_bvh(bvh)
        scene = Scene()
        for i in range(copies):
            scene.add_character(model, motion, Placement(position=(2.0 * i, 0, 0)))
        return scene

    return build


# -- the collector -------------------------------------------------------------------


def test_collector_warms_up_then_repeats():
    calls = []
    col = Collector(warmup=3, repeat=6, min_repeat=2, budget_s=None)
    res = col.measure("x", lambda: calls.append(1), inner=2)
    assert len(calls) == 3 + 6 * 2
    assert res.repeats == 6 and res.warmup == 3 and res.inner == 2
    assert col.results["x"] is res


def test_interleaved_sampling_alternates_workloads():
    order = []
    col = Collector(warmup=2, repeat=4, min_repeat=1, budget_s=None, min_sample_s=0)
    res = col.measure_interleaved([
        ("a", lambda: order.append("a"), 1.0, {}),
        ("b", lambda: order.append("b"), 2.0, {"k": 1}),
    ], rewarm=0)
    assert order[:4] == ["a", "a", "b", "b"]  # warm-up, workload by workload
    assert order[4:] == ["a", "b"] * 4  # then one sample of each in turn
    assert [r.name for r in res] == ["a", "b"] and res[1].per == 2.0
    assert res[1].to_json()["k"] == 1 and res[0].to_json()["interleaved"] is True
    assert set(col.results) == {"a", "b"}
    order.clear()
    col.measure_interleaved([("a", lambda: order.append("a"), 1.0, {}),
                             ("b", lambda: order.append("b"), 1.0, {})], rounds=2, rewarm=1)
    assert order[4:] == ["a", "a", "b", "b"] * 2  # an untimed call before each sample
    with pytest.raises(ValueError, match="rewarm"):
        col.measure_interleaved([], rewarm=-1)


def test_collector_stats_of_known_samples():
    r = Result("x", [4.0, 1.0, 3.0, 2.0, 10.0], warmup=1)
    assert r.median_ms == 3.0
    assert r.min_ms == 1.0 and r.max_ms == 10.0
    assert r.mean_ms == 4.0
    assert math.isclose(r.spread, 9.0 / 3.0)
    assert r.iqr_ms == 2.0  # quartiles 2 and 4 (inclusive method)
    j = r.to_json()
    for key in ("median_ms", "min_ms", "max_ms", "spread", "repeats", "warmup"):
        assert key in j
    assert json.loads(json.dumps(j)) == j


def test_collector_divides_by_per_and_inner():
    # A fake clock would hide the real timer; instead time a call that sleeps a
    # known minimum and check the division never goes below it.
    import time

    col = Collector(warmup=1, repeat=3, min_repeat=1, budget_s=None)
    res = col.measure("sleep", lambda: time.sleep(0.004), per=4, inner=2)
    assert res.min_ms >= 1.0  # 4 ms / 4 per call, whatever the inner count
    assert res.to_json()["per"] == 4


def test_collector_budget_cuts_repeats_but_keeps_the_minimum():
    import time

    col = Collector(warmup=1, repeat=50, min_repeat=4, budget_s=0.001, min_sample_s=0)
    res = col.measure("slow", lambda: time.sleep(0.002))
    assert res.repeats == 4


def test_collector_grows_inner_for_tiny_calls():
    col = Collector(warmup=1, repeat=3, min_repeat=1, budget_s=None, min_sample_s=1e-3)
    res = col.measure("tiny", lambda: None)
    assert res.inner > 1


def test_collector_rejects_bad_settings():
    with pytest.raises(ValueError, match="warmup"):
        Collector(warmup=0)
    with pytest.raises(ValueError, match="repeat"):
        Collector(repeat=2, min_repeat=3)
    with pytest.raises(ValueError, match="per"):
        Collector().measure("x", lambda: None, per=0)


def test_ratio_needs_both_names_from_the_run():
    res = {"a": Result("a", [2.0], 1), "b": Result("b", [4.0], 1)}
    assert ratio(res, "b", "a") == 2.0
    assert ratio(res, "b", "missing") is None


def test_machine_info_names_cpu_cores_driver():
    info = machine_info({"renderer": "llvmpipe (LLVM 15.0.6, 256 bits)", "vendor": "Mesa",
                         "version": "4.5 (Core Profile) Mesa 22.3.6"})
    assert info["renderer"].startswith("llvmpipe")
    assert info["mesa"] == "22.3.6"
    assert info["cores"] >= 1 and info["cpu"]
    assert info["numpy"] == np.__version__
    assert "LP_NUM_THREADS" in info
    assert _mesa_version("4.6.0 NVIDIA 550.54") is None


def test_linear_fit_recovers_a_line_and_flags_a_curve():
    fit = linear_fit([1, 2, 3, 4], [3, 5, 7, 9])
    assert math.isclose(fit["slope"], 2.0) and math.isclose(fit["intercept"], 1.0)
    assert math.isclose(fit["r2"], 1.0)
    curve = linear_fit([1, 2, 3, 4, 5], [1, 4, 9, 16, 100])
    assert curve["r2"] < 0.9 and curve["max_rel_residual"] > 0.1
    with pytest.raises(ValueError, match="x"):
        linear_fit([1, 1], [2, 3])


def test_scale_summary_keeps_every_point_and_fits_the_slope():
    res = {}
    for tag, nv in (("10k", 5_000), ("1.2M", 600_000), ("2M", 1_000_000)):
        res[f"scale.gpu_skin.{tag}"] = Result("g", [2.0 * nv / 1e6 + 0.1], 1,
                                              extra={"skinned_vertices": nv})
    s = scale_summary(res)["gpu_skin"]
    assert [p["label"] for p in s["points"]] == ["10k", "1.2M", "2M"]
    assert math.isclose(s["slope_ms_per_mvert"], 2.0) and math.isclose(s["intercept_ms"], 0.1)
    assert "cpu_skin" not in scale_summary(res)


def test_targets_compare_with_the_issue_bounds():
    res = {"pose": Result("pose", [0.010], 1)}
    t = check_targets({"gpu_skin/floor": 1.4, "peer_lbs/gpu_skin": 4.0}, res, {})
    assert t["gpu_skin/floor"]["met"] is True
    assert t["peer_lbs/gpu_skin"]["met"] is False
    assert t["pose_us"]["met"] is True and math.isclose(t["pose_us"]["value"], 10.0)
    assert set(t) <= set(TARGETS)


# -- the peer and the floor compute what gpuskin computes -----------------------------


def test_peer_lbs_equals_rigid_skinning():
    rng = np.random.default_rng(1)
    v, j, b = 50, 4, 3
    bone = rng.integers(0, j, v)
    rp = rng.standard_normal((v, 3)).astype(np.float32)
    rn = rng.standard_normal((v, 3)).astype(np.float32)
    pal = np.tile(np.eye(4, dtype=np.float32), (b, j, 1, 1))
    pal[..., :3, :3] = np.linalg.qr(rng.standard_normal((b, j, 3, 3)))[0]
    pal[..., :3, 3] = rng.standard_normal((b, j, 3))
    pos, nrm = peer.lbs_numpy(peer.one_hot_weights(bone, j), rp, rn, pal)
    p64 = pal.astype(np.float64)[:, bone]  # (b, v, 4, 4)
    ref_p = np.einsum("bvij,vj->bvi", p64[..., :3, :3], rp) + p64[..., :3, 3]
    ref_n = np.einsum("bvij,vj->bvi", p64[..., :3, :3], rn)
    assert np.allclose(pos, ref_p, atol=1e-5) and np.allclose(nrm, ref_n, atol=1e-5)
    if peer.torch_available():
        import torch

        tp, tn = peer.lbs_torch(*(torch.from_numpy(a) for a in (
            peer.one_hot_weights(bone, j), rp, rn, pal)))
        assert np.allclose(tp.numpy(), ref_p, atol=1e-5)
        assert np.allclose(tn.numpy(), ref_n, atol=1e-5)


def test_one_hot_weights_rejects_out_of_range():
    with pytest.raises(ValueError, match="bone_index"):
        peer.one_hot_weights(np.array([0, 3]), 3)


def test_floor_copies_rest_into_out():
    arrays = peer.floor_arrays(10)
    peer.copy_floor(*arrays)
    assert np.array_equal(arrays[2], arrays[0]) and np.array_equal(arrays[3], arrays[1])


# -- the suite on the tiny scene -------------------------------------------------------


def test_instanced_scene_reaches_the_triangle_count(tiny_files):
    base = tiny_scene_factory(*tiny_files, copies=1)()
    scene = instanced_scene(base, 100)
    tris = sum(b.layout.num_triangles * b.num_instances for b in scene.batches())
    assert tris >= 100 and tris - 24 < 100  # 24 triangles a character
    assert len(scene.batches()) == 1  # instances share the layout


@pytest.mark.gl
@pytest.mark.slow
def test_bench_quick_json_structure(tiny_files, capsys, tmp_path):
    from engine.cli import main

    out = tmp_path / "bench.json"
    rc = main(["bench", "--quick", "--json", "--scale", "48,96", "--size", "64x48",
               "--samples", "0", "--out", str(out), str(tiny_files[0]), str(tiny_files[1])])
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    assert json.loads(out.read_text()) == report
    assert {"machine", "triangles", "vertices", "results", "ratios"} <= set(report)
    assert report["triangles"] == 24 and report["vertices"] > 0  # one character from files
    m = report["machine"]
    for key in ("renderer", "cpu", "cores", "numpy", "LP_NUM_THREADS", "gl_version"):
        assert key in m
    results = report["results"]
    for case in ("floor", "gpu_skin", "cpu_skin", "cpu_skin_upload", "frame_gpu", "frame_cpu",
                 "frame_static", "pose", "peer_lbs", "load_bvh", "load_obj"):
        assert case in results, case
    for name, r in results.items():
        assert r["min_ms"] <= r["median_ms"] <= r["max_ms"], name
        assert r["repeats"] >= 3 and r["warmup"] >= 1, name
    for ratio_key in ("gpu_skin/floor", "cpu_skin_upload/floor", "cpu_skin_upload/gpu_skin",
                      "frame_gpu/frame_static", "peer_lbs/gpu_skin"):
        num, den = ratio_key.split("/")
        assert math.isclose(report["ratios"][ratio_key],
                            results[num]["median_ms"] / results[den]["median_ms"])
    # The timed passes did the right work: the GPU's to float32 precision, the upload exactly.
    assert results["gpu_skin"]["max_error_vs_cpu"] <= 1e-5
    assert results["cpu_skin_upload"]["max_error_vs_cpu"] == 0.0
    assert results["frame_gpu"]["size"] == [64, 48] and results["frame_gpu"]["samples"] == 0
    assert "median_us" in results["pose"]
    scale = report["scale"]
    for path in ("gpu_skin", "cpu_skin"):
        pts = scale[path]["points"]
        assert [p["label"] for p in pts] == ["48", "96"]
        assert pts[0]["vertices"] < pts[1]["vertices"]
        assert "slope_ms_per_mvert" in scale[path] and "r2" in scale[path]
    assert "gpu_skin/floor" in report["targets"]


def test_bench_table_names_every_case(tiny_files):
    env = BenchEnv(tiny_scene_factory(*tiny_files), quick=True)
    try:
        report = run_suite(env, ["floor", "cpu_skin", "pose", "peer_lbs"],
                           Collector(warmup=1, repeat=3, min_repeat=3, budget_s=None))
    finally:
        env.close()
    text = format_table(report)
    for name in ("floor", "cpu_skin", "pose", "peer_lbs", "cpu_skin/floor", "us per character"):
        assert name in text
    assert report["results"]["floor"]["vertices"] == report["scene"]["skinned_vertices"]


def test_bench_rejects_unknown_case(tiny_files, capsys):
    from engine.cli import main

    assert main(["bench", "--cases", "nope"]) == 2
    assert "unknown case 'nope'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="cases"):
        run_suite(BenchEnv(tiny_scene_factory(*tiny_files)), ["nope"])


def test_bench_env_rejects_bad_options():
    with pytest.raises(ValueError, match="size"):
        BenchEnv(size=(0, 720))
    with pytest.raises(ValueError, match="scale_points"):
        BenchEnv(scale_points=(0,))
    with pytest.raises(ValueError, match="samples"):
        BenchEnv(samples=-1)


def test_every_case_has_a_description():
    for case in CASES.values():
        assert case.description, case.name
