"""The ``viewer`` fixture for the real-window tests (a pytest plugin of
tests/test_viewer.py, with tests/xvfb.py for the X server)."""

from __future__ import annotations

import pytest
from viewer_scene import SIZE, small_scene


@pytest.fixture
def viewer(xvfb):
    """A visible 320x240 window on :func:`small_scene`, 1/30 s of animation a frame."""
    from engine.viewer import Viewer

    v = Viewer(small_scene(), size=SIZE, fixed_dt=1 / 30, title="gpuskin-test")
    # The drawn frame the tests look at must frame the animated character, not
    # the rest pose at the origin: aim at the scene as it plays.
    v.renderer.camera.look_at((10.0, 35.0, 50.0), (8.0, 12.0, -10.0))
    v.renderer.camera.near, v.renderer.camera.far = 1.0, 400.0
    for _ in range(3):  # mapped and drawn
        v.step()
    yield v
    v.close()
