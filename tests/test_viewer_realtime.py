"""The viewer's real-time techniques in a real window (Xvfb): the static cache and far
updates on by default, the window's pixels those of a full draw, and the report."""

from __future__ import annotations

import numpy as np
import pytest
from viewer_scene import SIZE, small_scene

pytest_plugins = ("xvfb", "conftest_viewer")
pytestmark = pytest.mark.viewer


def _open(**kw):
    from engine.viewer import Viewer

    v = Viewer(small_scene(), size=SIZE, fixed_dt=1 / 30, title="gpuskin-realtime", **kw)
    v.renderer.camera.look_at((10.0, 35.0, 50.0), (8.0, 12.0, -10.0))
    v.renderer.camera.near, v.renderer.camera.far = 1.0, 400.0
    return v


def test_the_window_shows_what_a_full_draw_shows_with_the_cache_and_reports_it(xvfb):
    """A still camera: the cache is used, and the window has the full draw's pixels."""
    cached, plain = _open(), _open(static_cache=False, far_updates=False)
    try:
        for _ in range(5):
            cached.step()
            plain.step()
            np.testing.assert_array_equal(cached.read_pixels(), plain.read_pixels())
        assert cached.renderer.stats["cached"] > 0 and plain.renderer.stats["cached"] == 0
        techniques = cached.report()["techniques"]
        assert techniques["static_cache"] and techniques["static_cache_frames"] >= 3
        assert techniques["far_updates"] and techniques["culling"] and techniques["lod"]
        assert plain.report()["techniques"]["static_cache"] is False
        assert cached.report()["fps_mean"] > 0
        assert cached.ctx.error == "GL_NO_ERROR"
    finally:
        cached.close()
        plain.close()
