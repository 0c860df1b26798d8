"""Skinning only what a frame draws: nothing for a character out of view, the vertices
of its level of detail for the rest. The picture and every read-back stay the same."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytestmark = pytest.mark.gl

SIZE = (320, 180)
NAN = 0x7FC00000


def _crowd(n: int = 12, t: float = 0.8):
    from engine.demo.crowd import build_crowd

    scene = build_crowd(n).scene()
    scene.advance(t)
    return scene


def _renderer(ctx, scene, drawn_only: bool):
    from engine.gpu.render import SceneRenderer

    r = SceneRenderer(ctx, scene, SIZE, samples=0, lod=True)
    r.skin_drawn_only = drawn_only
    r.camera.near, r.camera.far = 0.05, 2000.0
    r.lod_thresholds = (60.0, 20.0)  # levels switch within this small view
    return r


def _reference(scene):
    """float64-free but independent: the numpy path's vertices of every batch."""
    from engine.skinning.cpu import CpuSkinner

    out = []
    for b in scene.batches():
        sk = CpuSkinner(b.layout, b.num_instances)
        pal = np.zeros((b.num_instances, b.layout.num_slots, 4, 4), np.float32)
        b.palettes(pal)
        sk.absolute(pal)
        out.append(sk.positions.copy())
    return out


def _views():
    views = [((0.0, 1.6, 5.0), (0.0, 1.0, -5.0)),       # inside, most behind the eye
             ((0.0, 40.0, 300.0), (0.0, 0.0, 0.0)),      # far: every one at a coarse level
             ((60.0, 2.0, 0.0), (-1.0, 1.0, 0.0)),       # from the side
             ((0.0, 1.5, -200.0), (0.0, 1.5, -400.0))]   # away from everything
    for k in range(6):
        a = 2 * math.pi * k / 6
        views.append(((25 * math.cos(a), 4.0, 25 * math.sin(a)), (0.0, 1.0, 0.0)))
    return views


def test_the_picture_is_the_same_whether_hidden_vertices_are_skinned_or_not(ctx):
    scene = _crowd()
    full = _renderer(ctx, scene, False)
    less = _renderer(ctx, scene, True)
    try:
        skipped = []
        for eye, target in _views():
            images = []
            # NaN in every vertex first: one drawn but not skinned would drop its
            # triangles and change the picture
            less.skin.fill_output(NAN)
            for r in (full, less):
                r.camera.look_at(eye, target, (0.0, 1.0, 0.0))
                r.update()
                images.append(r.render_image())
            np.testing.assert_array_equal(images[1], images[0], err_msg=f"view from {eye}")
            assert full.skin.num_active_groups == full.skin.num_groups
            skipped.append(1.0 - less.skin.num_active_groups / less.skin.num_groups)
        # and it did skin less: far views keep coarse levels, views away from the crowd
        # skin nothing at all
        assert max(skipped) == 1.0
        assert sorted(skipped)[len(skipped) // 2] > 0.3
    finally:
        full.release()
        less.release()


def test_a_view_moved_after_update_is_skinned_before_it_is_drawn(ctx):
    """update() skins for the camera it sees; a draw from another view skins what that
    view needs first."""
    scene = _crowd()
    full = _renderer(ctx, scene, False)
    less = _renderer(ctx, scene, True)
    try:
        for r in (full, less):
            r.camera.look_at((0.0, 1.5, -200.0), (0.0, 1.5, -400.0))  # nothing in view
            r.update()
        assert less.skin.num_active_groups == 0
        less.skin.fill_output(NAN)
        for r in (full, less):
            r.camera.look_at((0.0, 3.0, 20.0), (0.0, 1.0, 0.0))  # the whole crowd
        np.testing.assert_array_equal(less.render_image(), full.render_image())
        assert less.skin.num_active_groups > 0
    finally:
        full.release()
        less.release()


def test_read_backs_are_always_complete(ctx):
    scene = _crowd(6)
    r = _renderer(ctx, scene, True)
    try:
        r.skin.fill_output(NAN)  # anything left out would show
        r.camera.look_at((0.0, 1.5, -200.0), (0.0, 1.5, -400.0))
        r.update()
        assert r.skin.partial and r.skin.num_active_groups == 0
        ref = _reference(scene)
        for b, expected in enumerate(ref):
            got = r.read_positions(b)
            assert np.isfinite(got).all()
            extent = float(np.ptp(expected.reshape(-1, 3), axis=0).max())
            assert np.abs(got - expected).max() <= 1e-5 * extent
        assert not r.skin.partial
        lo, hi = r.current_bounds(statics=False)
        all_ref = np.concatenate([p.reshape(-1, 3) for p in ref])
        np.testing.assert_allclose(lo, all_ref.min(axis=0), atol=1e-4)
        np.testing.assert_allclose(hi, all_ref.max(axis=0), atol=1e-4)
    finally:
        r.release()


def test_levels_are_prefixes_and_full_forms_skin_everything(ctx):
    scene = _crowd(3)
    r = _renderer(ctx, scene, True)
    try:
        for b, per_level in enumerate(r.draw_list.level_need):
            assert r.skin.orders[b] is not None
            assert per_level[0] >= per_level[1] >= per_level[2] > 0
        need = r.draw_list.level_need[0]
        assert need[2] < 0.5 * need[0]  # coarse levels skin less
        # the incremental form and the CPU path skin every vertex
        r.camera.look_at((0.0, 1.5, -200.0), (0.0, 1.5, -400.0))
        r.update()
        assert r.skin.partial
        r.update("incremental")
        assert r.skin.num_active_groups == r.skin.num_groups
        r.update("absolute")
        assert r.skin.partial
        r.skinning = "cpu"
        r.update()
        assert not r.skin.partial
    finally:
        r.release()


def test_the_levels_follow_the_same_hysteresis_with_the_look_ahead(ctx):
    """update() looks at the view to skin what it draws, draw() reuses that look when the
    view is the same: the levels move exactly as a renderer that looks once, at draw."""
    scene = _crowd(6)
    full = _renderer(ctx, scene, False)
    less = _renderer(ctx, scene, True)
    try:
        seen = set()
        for z in list(range(8, 200, 12)) + list(range(200, 8, -12)):
            for r in (full, less):
                r.camera.look_at((0.0, 2.0, float(z)), (0.0, 1.0, 0.0))
                r.update()
                r.draw()
            np.testing.assert_array_equal(less.visibility.levels, full.visibility.levels,
                                          err_msg=str(z))
            seen.update(full.visibility.levels.tolist())
        assert seen == {0, 1, 2}  # the walk went through every level, both ways
    finally:
        full.release()
        less.release()
