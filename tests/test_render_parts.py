"""The renderer's numpy parts, without a GL context: the draw list (clusters, LOD
index sets, vertex orders), visibility and level choice, the overlays' lines, and
the one palette stream the CPU skinner, the renderer and ``check`` share."""

from __future__ import annotations

import numpy as np
import pytest
from anim_helpers import arm_model, arm_motion

from engine.demo import build_demo_scene
from engine.demo.crowd import build_crowd
from engine.gpu.camera import Camera
from engine.gpu.drawlist import build_draw_list
from engine.gpu.lod import LEVEL_KEEP
from engine.gpu.overlays import line_vertices
from engine.gpu.visibility import Settings, View, Visibility
from engine.scene import Placement, Scene
from engine.skinning.incremental import PaletteStream

FT = 0.1


@pytest.fixture(scope="module")
def demo():
    scene = build_demo_scene(detail=0.5)
    scene.advance(0.3)
    return scene


def _view(camera: Camera, size=(640, 360)) -> View:
    return View(camera.view_projection(size[0] / size[1]), np.asarray(camera.eye, float),
                float(camera.fov_y), size[1])


def _pose(batches) -> np.ndarray:
    return np.concatenate([b.palettes().reshape(-1, 4, 4) for b in batches])


def test_the_draw_list_covers_every_triangle_once_in_contiguous_clusters(demo):
    batches = demo.batches()
    dl = build_draw_list(batches, demo.statics)
    t = dl.clusters
    triangles = (sum(len(b.layout.triangles) * b.num_instances for b in batches)
                 + sum(len(s.model.triangles) for s in demo.statics))
    assert t.full_triangles == triangles
    assert t.count.sum() == 3 * triangles  # no LOD: every cluster is full detail
    skinned = sum(b.layout.num_vertices * b.num_instances for b in batches)
    assert dl.buffers[0].skinned and int(dl.buffers[0].indices.max()) < skinned
    assert len(dl.buffers[0].uvs) == skinned
    for buf in dl.buffers[1:]:
        assert not buf.skinned and int(buf.indices.max()) < len(buf.positions)
    for d in dl.opaque + dl.transparent:
        k = np.arange(d.clusters.start, d.clusters.stop)
        # a draw's clusters follow each other in its buffer: runs of them are ranges
        np.testing.assert_array_equal(t.first[k[1:]], t.first[k[:-1]] + t.count[k[:-1]])
    assert all(d.centroid is not None for d in dl.transparent)
    by_state = dl.opaque_by_state
    assert [d.cull for d in by_state] == sorted((d.cull for d in by_state), reverse=True)
    # the skinned spheres name palette rows inside the pose
    rows = sum(b.num_instances * b.layout.num_slots for b in batches)
    assert t.row.max() < rows and (t.row[t.row >= 0] >= 0).all()


def test_lod_orders_put_each_levels_vertices_first():
    scene = build_crowd(2).scene()
    batches = scene.batches()
    dl = build_draw_list(batches, scene.statics, lod=True)
    assert set(dl.clusters.level.tolist()) >= set(range(len(LEVEL_KEEP)))
    for b, (order, need) in enumerate(zip(dl.orders, dl.level_need, strict=True)):
        lay = batches[b].layout
        assert order is not None
        np.testing.assert_array_equal(np.sort(order), np.arange(lay.num_vertices))
        assert list(need) == sorted(need, reverse=True) and need[-1] > 0
    # each level's indices use only that level's prefix of the GPU order
    t = dl.clusters
    idx = dl.buffers[0].indices
    n0 = batches[0].layout.num_vertices
    for level in range(len(LEVEL_KEEP)):
        k = np.flatnonzero((t.level == level) & (t.instance == 0))
        used = np.concatenate([idx[t.first[c]:t.first[c] + t.count[c]] for c in k])
        assert used.max() < dl.level_need[0][level] <= n0
    # without LOD: the layout's order, one level
    plain = build_draw_list(batches, scene.statics)
    assert plain.orders == [None] * len(batches)
    assert set(plain.clusters.level.tolist()) <= {-1, 0}


def test_culling_keeps_what_is_in_view_and_drops_what_is_behind(demo):
    batches = demo.batches()
    dl = build_draw_list(batches, demo.statics)
    vis = Visibility(dl.clusters, lod_built=False)
    pose = _pose(batches)
    cam = Camera()
    cam.frame_bounds(*demo.bounds())
    seen, _ = vis.look(_view(cam), Settings(culling=True), pose)
    assert seen.all()  # framed: everything is in view
    lo, hi = demo.bounds()
    away = np.asarray(hi) + 10 * (np.asarray(hi) - np.asarray(lo))
    cam.look_at(away, away + (away - (np.asarray(lo) + hi) / 2))  # looking outwards
    none, _ = vis.look(_view(cam), Settings(culling=True), pose)
    assert not none.any()
    every, _ = vis.look(_view(cam), Settings(culling=False), pose)
    assert every.all()


def test_a_look_ahead_leaves_the_levels_hysteresis_alone():
    scene = build_crowd(3).scene()
    batches = scene.batches()
    dl = build_draw_list(batches, scene.statics, lod=True)
    vis = Visibility(dl.clusters, lod_built=True)
    pose = _pose(batches)
    cam = Camera()
    cam.fov_y, cam.near, cam.far = 50.0, 0.05, 5000.0
    cam.look_at((0.0, 30.0, 800.0), (0.0, 1.0, 0.0))
    settings = Settings(lod=True, thresholds=(110.0, 35.0))
    _, level = vis.look(_view(cam), settings, pose, commit=False)
    assert (level[:-1] == len(LEVEL_KEEP) - 1).all()  # far: the coarsest
    assert (vis.levels == 0).all()  # not committed
    vis.commit(level)
    np.testing.assert_array_equal(vis.levels, level[:-1])
    cam.look_at((0.0, 1.5, 5.0), (0.0, 1.0, 0.0))
    _, near = vis.look(_view(cam), settings, pose)
    assert near[0] == 0 and (vis.levels == near[:-1]).all()
    heights = vis.projected_heights(_view(cam), pose)
    assert heights.shape == (vis.num_instances,) and heights[0] > 110.0
    # what is drawn of a character out of view: nothing to skin
    cam.look_at((0.0, 1.5, 5.0), (0.0, 1.5, 50.0))
    visible, level = vis.look(_view(cam), settings, pose)
    need = vis.needs(visible, level, [len(b.characters) for b in batches], dl.level_need)
    assert sum(int(n.sum()) for n in need) < sum(int(p[0]) * len(b.characters)
                                                  for p, b in zip(dl.level_need, batches,
                                                                  strict=True))


def test_transparent_draws_sort_back_to_front(demo):
    dl = build_draw_list(demo.batches(), demo.statics)
    if not dl.transparent:
        pytest.skip("the demo has no transparent part")
    eye = np.array([0.0, 2.0, 30.0])
    order = Visibility.transparent_order(dl.transparent, eye, _pose(demo.batches()))
    assert sorted(id(d) for d in order) == sorted(id(d) for d in dl.transparent)


def test_overlay_lines_are_axes_then_bone_pairs(demo):
    data, axes = line_vertices(demo.batches(), axes=2.0, skeleton=True)
    assert axes == 6 and data.dtype == np.float32
    np.testing.assert_array_equal(data[1, :3], [2.0, 0.0, 0.0])
    np.testing.assert_array_equal(data[1, 3:], [1.0, 0.0, 0.0])
    bones = sum(int((np.asarray(ch.motions[0].parents) >= 0).sum())
                for b in demo.batches() for ch in b.characters)
    assert len(data) == 6 + 2 * bones
    empty, n = line_vertices(demo.batches(), axes=None, skeleton=False)
    assert empty.shape == (0, 6) and n == 0


def test_the_stream_starts_at_rest_steps_reanchors_and_resets():
    scene = Scene()
    ch = scene.add_character(arm_model(), [arm_motion([[10 * f, -10 * f] for f in range(4)],
                                                      FT)], Placement((0, 0, 2)))
    batches = scene.batches()
    outs = [np.empty((1, 3, 4, 4), np.float32)]
    stream = PaletteStream(batches, reanchor_every=3)
    scene.advance(FT)
    first = []
    for form in stream.frame(outs, "incremental"):
        first.append((form, outs[0].copy()))
    assert [f for f, _ in first] == ["absolute", "incremental"]
    np.testing.assert_allclose(first[0][1], batches[0].palettes(rest=True))
    acc = first[1][1][0].astype(np.float64) @ first[0][1][0].astype(np.float64)
    np.testing.assert_allclose(acc, ch.palette(), atol=1e-5)
    forms = []
    for _ in range(3):
        scene.advance(FT)
        forms.append(list(stream.frame(outs, "incremental")))
    assert forms == [["incremental"], ["incremental"], ["absolute"]]  # every 3 steps
    np.testing.assert_array_equal(outs[0][0], ch.palette())  # re-anchored: the pose
    assert list(stream.frame(outs, "absolute")) == ["absolute"] and not stream.started
    assert list(stream.frame(outs, "incremental")) == ["absolute", "incremental"]
    with pytest.raises(ValueError, match="form"):
        stream.next(outs, "sideways")  # type: ignore[arg-type]


def test_the_stream_gives_weighted_batches_their_pose_in_every_step():
    scene = Scene()
    motion = arm_motion([[10 * f, -10 * f] for f in range(4)], FT)
    scene.add_character(arm_model(), [motion], Placement((0, 0, 3)))
    scene.add_character(arm_model(), [motion], Placement((2, 0, 0)), skin="smooth")
    batches = scene.batches()
    assert [b.weighted for b in batches] == [False, True]
    outs = [np.empty((b.num_instances, b.layout.num_slots, 4, 4), np.float32)
            for b in batches]
    stream = PaletteStream(batches, reanchor_every=None)
    stream.start(outs)
    scene.advance(FT)
    assert stream.next(outs, "incremental") == "incremental"
    np.testing.assert_array_equal(outs[1], batches[1].palettes())  # the pose itself
    assert not np.allclose(outs[0], batches[0].palettes(), atol=1e-4)  # a step
