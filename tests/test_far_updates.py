"""Far characters updated less often: what it may change (a small character's
vertices lag by at most 3 frames, staggered across characters) and what it must
not (near characters, read-backs, renders that leave it off)."""

from __future__ import annotations

import numpy as np
import pytest

from engine.demo.crowd import build_crowd

pytestmark = pytest.mark.gl

SIZE = (640, 360)


def _renderer(ctx, scene, far: bool, lod: bool = False):
    from engine.gpu.render import SceneRenderer

    r = SceneRenderer(ctx, scene, SIZE, samples=0, lod=lod)
    r.far_updates = far
    r.camera.fov_y, r.camera.near, r.camera.far = 50.0, 0.05, 2000.0
    r.camera.look_at((-20.0, 2.0, 20.0), (10.0, 1.0, -10.0))
    return r


def _vbo(r) -> list[np.ndarray]:
    """Per character, what the skin pass's output holds now (no completion)."""
    out = []
    for b in range(len(r.batches)):
        out.extend(list(r.skin.read_positions(b)))
    return out


def test_far_characters_lag_at_most_three_frames_and_near_ones_never(ctx):
    scene = build_crowd(12).scene()
    scene.advance(0.1)
    ref, far = _renderer(ctx, scene, False), _renderer(ctx, scene, True)
    try:
        n = far.frames.far.num
        last = _vbo(far)  # per character: the vertices of its last update
        since = np.zeros(n, np.int64)
        periods_seen = set()
        for frame in range(16):
            scene.advance(1 / 30)
            for r in (ref, far):  # walking away from the crowd
                r.camera.look_at((0.5, 1.6, 4.0 + 1.8 * frame), (0.0, 1.0, -4.0))
                r.update()
                r.draw()
            heights = ref.visibility.projected_heights(ref._view(), ref.frames.pose_palettes)[:n]
            period = far.frames.far.periods(heights)
            periods_seen.update(period.tolist())
            now_ref, now_far = _vbo(ref), _vbo(far)
            updated = []
            for i in range(n):
                current = np.array_equal(now_far[i], now_ref[i])
                if period[i] == 1:
                    assert current, (frame, i)  # near: always the current pose
                if not current:  # the pose of its last update, exactly
                    assert np.array_equal(now_far[i], last[i]), (frame, i)
                    since[i] += 1
                    assert since[i] <= 3, (frame, i)
                else:
                    last[i], since[i] = now_far[i].copy(), 0
                updated.append(current)
            far_chars = period > 1
            if frame > 4 and far_chars.sum() >= 4:
                # staggered: some far characters update this frame, not all of them
                assert not all(np.asarray(updated)[far_chars]), frame
        assert {1, 2, 4} <= periods_seen  # the walk had near, middle and far characters
        assert far.far_skipped > 0 and ref.far_skipped == 0
        # A read-back is the current pose for every character.
        for b in range(len(ref.batches)):
            np.testing.assert_array_equal(far.read_positions(b), ref.read_positions(b))
        assert not far.frames.far.behind.any()
    finally:
        ref.release()
        far.release()


def test_with_lod_near_characters_are_current_and_read_backs_complete(ctx):
    """With levels of detail and skinning only what is drawn: a held character that
    comes nearer (a finer level, more vertices) is skinned at once."""
    scene = build_crowd(12).scene()
    scene.advance(0.1)
    ref, far = _renderer(ctx, scene, False, lod=True), _renderer(ctx, scene, True, lod=True)
    try:
        n = far.frames.far.num
        for frame in range(14):
            scene.advance(1 / 30)
            z = 30.0 - 2.0 * frame  # walking towards the crowd: levels get finer
            for r in (ref, far):
                r.camera.look_at((0.5, 1.6, z), (0.0, 1.0, -4.0))
                r.update()
                r.draw()
            heights = ref.visibility.projected_heights(ref._view(), ref.frames.pose_palettes)[:n]
            period = far.frames.far.periods(heights)
            need = np.concatenate(ref.skin.needed)
            # every vertex the far renderer draws is in the pose its rows hold
            drawn = far.frames.needs(*far.visibility.look(far._view(), far._settings(),
                                                    far.frames.pose_palettes, commit=False))
            assert (far.frames.far.valid >= np.concatenate(drawn)).all(), frame
            now_ref, now_far = _vbo(ref), _vbo(far)
            for i in np.flatnonzero(period == 1).tolist():
                k = int(need[i])
                np.testing.assert_array_equal(now_far[i][:k], now_ref[i][:k])
        assert far.far_skipped > 0
        for b in range(len(ref.batches)):
            np.testing.assert_array_equal(far.read_positions(b), ref.read_positions(b))
        assert far.current_bounds()[0].tolist() == ref.current_bounds()[0].tolist()
    finally:
        ref.release()
        far.release()


def test_renders_leave_it_off_and_the_view_command_can_turn_it_off(ctx):
    from engine.cli import build_parser
    from engine.gpu.render import SceneRenderer

    scene = build_crowd(2).scene()
    r = SceneRenderer(ctx, scene, (64, 64), samples=0)
    try:
        assert r.far_updates is False  # offline renders, check, bake: every frame
    finally:
        r.release()
    args = build_parser().parse_args(["view", "--far-updates", "off", "--static-cache", "off",
                                      "x.bvh"])
    assert args.far_updates == "off" and args.static_cache == "off"
    args = build_parser().parse_args(["view", "x.bvh"])
    assert args.far_updates == "on" and args.static_cache == "on"
