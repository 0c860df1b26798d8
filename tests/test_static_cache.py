"""The static cache: the opaque statics' colour and depth kept while the view, the
light and the size stand still, the characters and the transparent parts drawn over
it each frame. The picture must be the one a full draw gives, pixel for pixel."""

from __future__ import annotations

import numpy as np
import pytest
from render_scenes import boxes_model

from engine.demo import build_demo_scene
from engine.formats.model import Material
from engine.gpu.targets import release_framebuffer

pytestmark = pytest.mark.gl

SIZE = (240, 160)


def _scene_with_glass():
    """The demo (its ground, columns, fountain and props, six characters) and glass
    panes (transparent statics) in front of and behind the first character, seen
    from +z."""
    scene = build_demo_scene(detail=0.5)
    scene.advance(0.2)
    c = np.asarray(scene.characters[0].G, np.float64)[:3, 3]
    materials = {
        "glass": Material("glass", kd=(0.1, 0.3, 0.9), d=0.45),
        "mist": Material("mist", kd=(0.2, 0.9, 0.3), d=0.3, ke=(0.05, 0.1, 0.05)),
    }
    panes = boxes_model([
        ("glass", tuple(c + (0.0, 0.9, 0.8)), (0.6, 0.7, 0.02)),   # in front
        ("mist", tuple(c + (0.2, 1.0, -0.9)), (0.8, 0.8, 0.02)),   # behind
    ], materials)
    scene.add_static(panes)
    return scene, c


def _aim(r, eye, centre) -> None:
    r.camera.near, r.camera.far = 0.05, 200.0
    r.camera.look_at(eye, centre + (0.0, 1.0, 0.0))


def _path(centre: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """(eye, angle) along an orbit that stops and moves."""
    angles = [0.0, 0.0, 0.0, 0.3, 0.6, 0.6, 0.6, 0.6, 0.6, 2.8, 2.8, 2.8, 3.2, 3.2]
    return [(centre + np.array([4.0 * np.sin(a), 1.6, 4.0 * np.cos(a)]), a) for a in angles]


@pytest.mark.parametrize("samples", [0, 4])
def test_a_cached_frame_is_a_full_draw_pixel_for_pixel(ctx, samples):
    from engine.gpu.render import SceneRenderer

    scene, centre = _scene_with_glass()
    full = SceneRenderer(ctx, scene, SIZE, samples=samples, lod=True)
    cached = SceneRenderer(ctx, scene, SIZE, samples=samples, lod=True)
    cached.static_cache = True
    assert full.draw_list.transparent and cached.samples == full.samples
    try:
        reused, views = [], []
        for step, (eye, angle) in enumerate(_path(centre)):
            scene.advance(1 / 30)
            if step == 6:  # the light moves while the camera stands still
                for r in (full, cached):
                    r.light_position = r.light_position + np.array([0.5, 0.0, 0.0])
            views.append((angle, step >= 6))
            # drawn on the first frame of a still view, kept on its second, used after
            still = len(views) >= 3 and views[-1] == views[-2] == views[-3]
            for r in (full, cached):
                _aim(r, eye, centre)
                r.update()
            want, got = full.render_image(), cached.render_image()
            assert np.array_equal(want, got), f"step {step}: {(want != got).any(axis=2).sum()}"
            assert full.stats["drawn"] > 0
            assert (cached.stats["cached"] > 0) == still, step
            reused.append(cached.stats["cached"] > 0)
            # what a still frame sends to GL: the characters and the transparent parts
            if still:
                assert cached.stats["drawn"] + cached.stats["cached"] == full.stats["drawn"]
        assert any(reused) and not all(reused)
    finally:
        full.release()
        cached.release()


@pytest.mark.parametrize("depth", ["renderbuffer", "texture"])
def test_a_framebuffer_of_the_callers_gets_the_same_pixels(ctx, depth):
    """Into a framebuffer the renderer does not own: with a depth renderbuffer like the
    cache's, the cache is blitted into it; with another depth (a window's, here a
    depth texture), the frame is composed aside and its colour blitted out."""
    from engine.gpu.render import SceneRenderer

    scene, centre = _scene_with_glass()
    full = SceneRenderer(ctx, scene, SIZE, samples=0, lod=True)
    cached = SceneRenderer(ctx, scene, SIZE, samples=0, lod=True)
    cached.static_cache = True
    fbos = [ctx.framebuffer([ctx.renderbuffer(SIZE, 4)],
                            ctx.depth_renderbuffer(SIZE) if depth == "renderbuffer"
                            else ctx.depth_texture(SIZE)) for _ in range(2)]
    try:
        for step, (eye, _) in enumerate(_path(centre)[:8]):
            scene.advance(1 / 30)
            images = []
            for r, fbo in zip((full, cached), fbos, strict=True):
                _aim(r, eye, centre)
                r.update()
                r.draw(fbo)
                images.append(np.frombuffer(fbo.read(components=3), np.uint8))
            assert np.array_equal(*images), step
        assert cached.stats["cached"] > 0  # the last frames reused it
        assert (cached.cache._compose is not None) == (depth == "texture")
        assert ctx.error == "GL_NO_ERROR"
    finally:
        for fbo in fbos:
            release_framebuffer(ctx, fbo)  # leaves GL on a live framebuffer
        full.release()
        cached.release()


def test_the_cache_follows_a_resize_and_the_settings(ctx):
    from engine.gpu.render import SceneRenderer

    scene, centre = _scene_with_glass()
    r = SceneRenderer(ctx, scene, SIZE, samples=0)
    r.static_cache = True
    try:
        _aim(r, centre + (0.0, 1.6, 4.0), centre)
        for _ in range(3):
            r.render_image()
        assert r.stats["cached"] > 0
        r.resize(200, 100)
        assert r.render_image().shape == (100, 200, 3) and r.stats["cached"] == 0
        for _ in range(2):
            r.render_image()
        assert r.stats["cached"] > 0
        r.wireframe = True
        r.render_image()
        assert r.stats["cached"] == 0
        r.wireframe = False
        for _ in range(3):
            r.render_image()
        assert r.stats["cached"] > 0
        r.invalidate_static_cache()
        r.render_image()
        assert r.stats["cached"] == 0
    finally:
        r.release()


def test_a_scene_without_statics_keeps_no_cache(ctx):
    from engine.demo.crowd import build_crowd
    from engine.gpu.render import SceneRenderer
    from engine.scene import Scene

    crowd = build_crowd(2).scene()
    scene = Scene()
    for ch in crowd.characters:  # the characters alone, no ground
        scene.add_character(ch.model, ch.motions, ch.placement)
    r = SceneRenderer(ctx, scene, SIZE, samples=0)
    r.static_cache = True
    try:
        for _ in range(3):
            r.render_image()
        assert r.cache._cache is None and r.stats["cached"] == 0 and r.stats["drawn"] > 0
    finally:
        r.release()
