"""The viewer's real-time techniques in a real window (Xvfb): the static cache and far
updates on by default, the window's pixels those of a full draw, and the report."""

from __future__ import annotations

import numpy as np
import pytest
from viewer_scene import SIZE, small_scene

pytest_plugins = ("xvfb", "conftest_viewer")
pytestmark = pytest.mark.viewer

#: levels a blended channel may differ between an RGBA8 target and a window's format
BLEND_ROUNDING = 1
#: the fraction of channels that may differ by it
ROUNDED_FRACTION = 1e-4


def _open(**kw):
    from engine.viewer import Viewer

    v = Viewer(small_scene(), size=SIZE, fixed_dt=1 / 30, title="gpuskin-realtime", **kw)
    v.renderer.camera.look_at((10.0, 35.0, 50.0), (8.0, 12.0, -10.0))
    v.renderer.camera.near, v.renderer.camera.far = 1.0, 400.0
    return v


def test_the_window_shows_what_a_full_draw_shows_with_the_cache_and_reports_it(xvfb):
    """A still camera: the cache is used, and the window has the full draw's pixels up
    to the rounding of blending into the window's own format: the frame is composed in
    an RGBA8 target and its colour copied, and llvmpipe may round a blended channel
    differently by one level there (exact identity is tested offscreen, where the
    formats are the same: tests/test_static_cache.py). One window at a time: each
    suspends the EGL context current when it opens and gives it back when it closes."""
    plain = _open(static_cache=False, far_updates=False)
    try:
        frames = []
        for _ in range(5):
            plain.step()
            frames.append(plain.read_pixels())
        assert plain.renderer.stats["cached"] == 0
        assert plain.report()["techniques"]["static_cache"] is False
    finally:
        plain.close()
    cached = _open(far_updates=False)  # far updates may hold a small character's pose
    try:
        for k in range(5):
            cached.step()
            diff = np.abs(cached.read_pixels().astype(int) - frames[k].astype(int))
            assert diff.max() <= BLEND_ROUNDING, k
            assert (diff > 0).mean() <= ROUNDED_FRACTION, k
        assert cached.renderer.stats["cached"] > 0
        techniques = cached.report()["techniques"]
        assert techniques["static_cache"] and techniques["static_cache_frames"] >= 3
        assert techniques["culling"] and techniques["lod"] and not techniques["far_updates"]
        assert cached.report()["fps_mean"] > 0
        assert cached.ctx.error == "GL_NO_ERROR"
    finally:
        cached.close()


def test_the_viewer_turns_the_cache_and_far_updates_on_by_default():
    import inspect

    from engine.viewer import Viewer

    params = inspect.signature(Viewer).parameters
    assert params["static_cache"].default is True and params["far_updates"].default is True
