"""SceneRenderer life cycle: empty scenes, resizing, and release freeing every GL object."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from render_scenes import skinned_scene, transparent_scene

from engine.gpu.render import SceneRenderer
from engine.scene import Scene

pytestmark = pytest.mark.gl


def egl_proc_address():
    egl = ctypes.CDLL("libEGL.so.1")
    egl.eglGetProcAddress.restype = ctypes.c_void_p
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    return lambda name: egl.eglGetProcAddress(name.encode())


def test_empty_scene_draws_background_and_axes(ctx):
    renderer = SceneRenderer(ctx, Scene(), (40, 30))
    try:
        renderer.update("incremental")
        assert len(np.unique(renderer.render_image().reshape(-1, 3), axis=0)) == 1
        renderer.show_axes = True
        assert len(np.unique(renderer.render_image().reshape(-1, 3), axis=0)) > 3
        with pytest.raises(ValueError, match="no animated characters"):
            renderer.read_positions(0)
    finally:
        renderer.release()


def test_resize_changes_the_image_size(ctx):
    renderer = SceneRenderer(ctx, transparent_scene(), (40, 30))
    try:
        assert renderer.render_image().shape == (30, 40, 3)
        renderer.resize(24, 50)
        assert renderer.render_image().shape == (50, 24, 3)
    finally:
        renderer.release()


def test_bad_update_arguments_name_themselves(ctx):
    renderer = SceneRenderer(ctx, Scene(), (8, 8))
    try:
        with pytest.raises(ValueError, match="form"):
            renderer.update("relative")
        renderer.skinning = "tpu"
        with pytest.raises(ValueError, match="skinning"):
            renderer.update()
        renderer.skinning = "gpu"
        renderer.scene.add_static(transparent_scene().statics[0].model)
        with pytest.raises(ValueError, match="new SceneRenderer"):
            renderer.update()
    finally:
        renderer.release()


def test_release_frees_every_gl_object(ctx):
    from engine.viewer.diagnostics import live_gl_objects

    proc = egl_proc_address()
    before = live_gl_objects(ctx, proc)
    renderer = SceneRenderer(ctx, skinned_scene(), (64, 48))
    renderer.show_skeleton = renderer.show_axes = True
    renderer.render_image()
    renderer.skinning = "cpu"
    renderer.update("incremental")
    renderer.resize(32, 32)
    renderer.render_image()
    during = live_gl_objects(ctx, proc)
    renderer.release()
    after = live_gl_objects(ctx, proc)
    assert during["buffers"] > before["buffers"]
    # Mesa keeps the last-used program alive through context state; everything else goes.
    assert {k: v for k, v in after.items() if k != "programs"} == {
        k: v for k, v in before.items() if k != "programs"}


def test_packed_normal_layout_draws_the_same_picture(ctx):
    images = []
    for packed in (False, True):
        renderer = SceneRenderer(ctx, skinned_scene(), (96, 72), packed_normals=packed)
        try:
            renderer.update()
            renderer.camera.frame_bounds(*renderer.current_bounds())
            images.append(renderer.render_image().astype(int))
        finally:
            renderer.release()
    assert len(np.unique(images[0].reshape(-1, 3), axis=0)) > 20
    assert np.abs(images[0] - images[1]).mean() < 0.5
