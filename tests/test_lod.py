"""Levels of detail: coarser index sets over the same vertices, chosen with hysteresis."""

from __future__ import annotations

import numpy as np
import pytest

from engine.demo import meshkit
from engine.gpu.lod import (
    HYSTERESIS,
    LEVEL_KEEP,
    MIN_TRIANGLES,
    THRESHOLDS_PX,
    choose_level,
    projected_height,
    simplify_cluster,
)

# -- choosing a level -------------------------------------------------------------------


def test_each_size_band_has_its_level_when_far_from_the_borders():
    sizes = np.array([1000.0, 300.0, 150.0, 40.0, 5.0])
    for start in (0, 1, 2):
        got = choose_level(sizes, np.full(len(sizes), start), (220.0, 70.0), 0.15)
        assert got.tolist() == [0, 0, 1, 2, 2]


def test_hysteresis_keeps_the_level_near_a_border():
    t, h = (220.0, 70.0), 0.15
    near_border = np.array([220.0 * 0.9, 220.0 * 1.1])  # inside the +-15% band
    assert choose_level(near_border, np.array([0, 0]), t, h).tolist() == [0, 0]
    assert choose_level(near_border, np.array([1, 1]), t, h).tolist() == [1, 1]
    # past the band it switches
    assert choose_level(np.array([220.0 * 0.84]), np.array([0]), t, h).tolist() == [1]
    assert choose_level(np.array([220.0 * 1.16]), np.array([1]), t, h).tolist() == [0]


def test_a_size_wobbling_round_a_threshold_never_pops():
    t = (220.0, 70.0)
    sizes = 220.0 * (1.0 + 0.1 * np.sin(np.linspace(0, 40, 400)))  # +-10% < 15%
    level = np.array([0])
    changes = 0
    for s in sizes:
        new = choose_level(np.array([s]), level, t, HYSTERESIS)
        changes += int(new[0] != level[0])
        level = new
    assert changes == 0


def test_shrinking_then_growing_switches_at_two_different_sizes():
    t = (220.0, 70.0)
    down = np.linspace(400, 20, 381)
    level, went_coarse = np.array([0]), []
    for s in down:
        new = choose_level(np.array([s]), level, t, HYSTERESIS)
        if new[0] != level[0]:
            went_coarse.append((s, int(new[0])))
        level = new
    up = down[::-1]
    went_fine = []
    for s in up:
        new = choose_level(np.array([s]), level, t, HYSTERESIS)
        if new[0] != level[0]:
            went_fine.append((s, int(new[0])))
        level = new
    assert [lv for _, lv in went_coarse] == [1, 2] and [lv for _, lv in went_fine] == [1, 0]
    assert went_coarse[0][0] < 220 * (1 - HYSTERESIS) + 1 and went_fine[-1][0] > 220 * (
        1 + HYSTERESIS) - 1


def test_thresholds_must_decrease():
    with pytest.raises(ValueError, match="thresholds"):
        choose_level(np.array([10.0]), np.array([0]), (70.0, 220.0))


def test_projected_height_follows_distance_and_viewport():
    # a 1 m radius at 10 m with a 90 degree field of view: 2/10 of the half-height * 2
    assert projected_height(np.array([1.0]), np.array([10.0]), 90.0, 720)[0] == pytest.approx(
        72.0)
    assert projected_height(np.array([1.0]), np.array([20.0]), 90.0, 720)[0] == pytest.approx(
        36.0)


# -- building a level ---------------------------------------------------------------------


def test_a_simplified_cluster_uses_only_its_own_vertices_and_fewer_triangles():
    piece = meshkit.sphere((0.0, 0.0, 0.0), 1.0, segments=32, rings=16)
    offset = 1000  # the cluster's vertices sit inside a bigger buffer
    positions = np.zeros((offset + len(piece.positions), 3))
    positions[offset:] = piece.positions
    tris = piece.triangles + offset
    for keep in LEVEL_KEEP[1:]:
        out = simplify_cluster(positions, tris, keep)
        assert set(np.unique(out)) <= set(np.unique(tris))
        assert 0 < len(out) <= 1.5 * keep * len(tris)
        assert np.all((out[:, 0] != out[:, 1]) & (out[:, 1] != out[:, 2])
                      & (out[:, 0] != out[:, 2]))


def test_small_clusters_and_full_detail_are_kept_as_they_are():
    box = meshkit.box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    assert len(box.triangles) < MIN_TRIANGLES
    assert np.array_equal(simplify_cluster(box.positions, box.triangles, 0.1), box.triangles)
    piece = meshkit.sphere((0.0, 0.0, 0.0), 1.0, segments=32, rings=16)
    assert np.array_equal(simplify_cluster(piece.positions, piece.triangles, 1.0),
                          piece.triangles)


def test_every_level_of_a_demo_character_keeps_each_vertex_in_its_palette_slot():
    from engine.demo import build_demo_scene

    lay = build_demo_scene(detail=0.5).batches()[0].layout
    for part in lay.parts:
        tris = np.asarray(lay.triangles[part.first:part.first + part.count], np.int64)
        slot_of = lay.bone_index[tris]
        assert np.all(slot_of == slot_of[:, :1])  # a triangle follows one bone
        for s in np.unique(slot_of[:, 0]):
            piece = tris[slot_of[:, 0] == s]
            out = simplify_cluster(lay.rest_positions, piece, LEVEL_KEEP[-1])
            assert np.all(lay.bone_index[out] == s)
            assert set(np.unique(out)) <= set(np.unique(piece))


# -- the renderer -------------------------------------------------------------------------


@pytest.mark.gl
def test_far_characters_draw_fewer_triangles_and_near_ones_all_of_theirs(ctx):
    from engine.demo.crowd import build_crowd
    from engine.gpu.render import SceneRenderer

    scene = build_crowd(4).scene()
    scene.advance(0.5)
    r = SceneRenderer(ctx, scene, (640, 360), samples=0, lod=True)
    try:
        r.camera.fov_y = 50.0
        r.camera.near, r.camera.far = 0.05, 2000.0
        r.lod_thresholds = (110.0, 35.0)  # the default's, for a 360-pixel-high view
        r.camera.look_at((0.0, 1.5, 6.0), (0.0, 1.0, 0.0))
        r.render_image()
        assert set(r.visibility.levels.tolist()) == {0}
        near = r.stats["drawn"]
        r.camera.look_at((0.0, 30.0, 400.0), (0.0, 1.0, 0.0))
        r.render_image()
        assert set(r.visibility.levels.tolist()) == {len(LEVEL_KEEP) - 1}
        far = r.stats["drawn"]
        assert far < 0.2 * near
        r.lod = False  # switched off: full detail again at any distance
        r.render_image()
        assert r.stats["drawn"] == r.stats["submitted"]
    finally:
        r.release()


@pytest.mark.gl
def test_walking_away_and_back_switches_levels_at_different_distances(ctx):
    from engine.demo.crowd import build_crowd
    from engine.gpu.render import SceneRenderer

    scene = build_crowd(1).scene()
    r = SceneRenderer(ctx, scene, (320, 180), samples=0, lod=True)
    try:
        r.camera.fov_y = 50.0
        r.camera.near, r.camera.far = 0.05, 2000.0
        r.lod_thresholds = (55.0, 17.5)  # the default's, for a 180-pixel-high view
        target = np.array([0.0, 1.0, 0.0])
        out, back = [], []
        distances = np.linspace(2.0, 60.0, 117)
        for d in distances:
            r.camera.look_at(target + [0.0, 0.0, d], target)
            r.draw()
            out.append(int(r.visibility.levels[0]))
        for d in distances[::-1]:
            r.camera.look_at(target + [0.0, 0.0, d], target)
            r.draw()
            back.append(int(r.visibility.levels[0]))
        back = back[::-1]
        assert out[0] == back[0] == 0 and out[-1] == back[-1] == 2
        assert np.all(np.diff(out) >= 0) and np.all(np.diff(back) >= 0)  # no popping
        first_coarse_out = distances[out.index(1)]
        first_coarse_back = distances[back.index(1)]
        assert first_coarse_back < first_coarse_out  # hysteresis: back to full detail nearer
    finally:
        r.release()


@pytest.mark.gl
def test_offline_rendering_keeps_full_detail_unless_asked(ctx):
    from engine.demo.crowd import build_crowd
    from engine.gpu.render import SceneRenderer

    scene = build_crowd(4).scene()
    r = SceneRenderer(ctx, scene, (320, 180), samples=0)
    try:
        r.camera.look_at((0.0, 30.0, 400.0), (0.0, 1.0, 0.0))
        r.camera.near, r.camera.far = 1.0, 2000.0
        r.render_image()
        assert r.stats["drawn"] == r.stats["submitted"] and not r.lod
    finally:
        r.release()


def test_thresholds_are_ordered_for_the_default_levels():
    assert len(THRESHOLDS_PX) == len(LEVEL_KEEP) - 1
    assert list(THRESHOLDS_PX) == sorted(THRESHOLDS_PX, reverse=True)


@pytest.mark.gl
def test_dense_closed_props_get_levels_and_boxes_and_the_ground_keep_theirs(ctx):
    from engine.demo import build_demo
    from engine.gpu.render import SceneRenderer
    from engine.scene import Scene

    demo = build_demo()
    scene = Scene()
    scene.add_static(demo.models["props"])
    scene.add_static(demo.models["ground"])
    r = SceneRenderer(ctx, scene, (320, 180), samples=0, lod=True)
    try:
        levels = {d.material.name: set() for d in r.draw_list.opaque}
        for d in r.draw_list.opaque:
            levels[d.material.name].add(d.level)
        assert levels["marble"] == {0, 1, 2}  # columns, fountain: dense and closed
        for name in ("tile_light", "tile_dark", "lawn"):
            assert levels[name] == {-1}, name  # open: never simplified
        assert levels["wood_dark"] == {-1}  # crate boards: boxes of 12 triangles
        r.camera.near, r.camera.far = 0.1, 5000.0
        r.camera.look_at((0.0, 60.0, 900.0), (0.0, 1.0, 0.0))
        r.lod = False
        r.render_image()
        full = r.stats["drawn"]
        assert full == r.stats["submitted"]  # all of it in view
        r.lod = True
        r.render_image()
        assert r.stats["drawn"] < 0.6 * full
    finally:
        r.release()
