"""The viewer's triangle counts, --lod and dynamic resolution, in a real window (Xvfb)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from viewer_scene import SIZE, small_scene

pytest_plugins = ("xvfb", "conftest_viewer")
pytestmark = pytest.mark.viewer


def test_the_title_gives_fps_and_triangles_drawn_of_submitted(viewer):
    v = viewer
    text = v.status_text()
    stats = v.renderer.stats
    assert "fps" in text and " tris" in text
    assert stats["submitted"] == v.scene.num_triangles
    assert 0 < stats["drawn"] <= stats["submitted"]
    report = v.report()
    assert report["triangles_submitted"] == stats["submitted"]
    assert report["triangles_drawn"] == stats["drawn"]
    assert "fps" in report and report["lod"] is True


def test_looking_away_draws_nothing_and_says_so(viewer):
    v = viewer
    cam = v.renderer.camera
    cam.look_at((0.0, 500.0, 0.0), (0.0, 900.0, 0.1))
    cam.near, cam.far = 1.0, 300.0
    v.step()
    assert v.renderer.stats["drawn"] == 0
    v._update_status()
    assert v.status_text().split("|")[-1].strip().startswith("0/")


def test_lod_off_draws_every_triangle_far_away(xvfb):
    from engine.viewer import Viewer

    with Viewer(small_scene(), size=SIZE, fixed_dt=1 / 30, lod=False) as v:
        cam = v.renderer.camera
        cam.look_at((0.0, 40.0, 2500.0), (0.0, 10.0, 0.0))
        cam.near, cam.far = 1.0, 6000.0
        v.step()
        assert not v.renderer.lod
        assert v.renderer.stats["drawn"] == v.renderer.stats["submitted"]


def test_dynamic_resolution_shrinks_a_slow_frame_and_shows_it(xvfb):
    from engine.viewer import Viewer

    clock = [0.0]
    with Viewer(small_scene(), size=SIZE, fixed_dt=1 / 30, dynamic_resolution=True,
                clock=lambda: clock[0], sleep=lambda s: None) as v:
        v.renderer.camera.look_at((10.0, 35.0, 50.0), (8.0, 12.0, -10.0))
        v.renderer.camera.near, v.renderer.camera.far = 1.0, 400.0
        assert v.dynamic.scale == 1.0 and "res " not in v.status_text()
        for _ in range(12):  # 100 ms frames against a 60 fps budget
            clock[0] += 0.1
            v.step()
        assert v.dynamic.scale < 1.0
        assert f"res {v.dynamic.scale:.0%}" in v.status_text()
        image = v.read_pixels()
        assert v.ctx.error == "GL_NO_ERROR"
        # the scene is still there, stretched over the whole window
        assert len(np.unique(image.reshape(-1, 3), axis=0)) > 20
        for _ in range(40):  # 5 ms frames: back to full size
            clock[0] += 0.005
            v.step()
        assert v.dynamic.scale == 1.0


def test_gpuskin_view_report_gives_fps_and_triangles(xvfb, data_dir):
    bvh = data_dir / "bvh" / "cmu_01_01.bvh"
    out = subprocess.run(
        [sys.executable, "-m", "engine.cli", "view", str(bvh), "--frames", "5", "--report",
         "--lod", "off", "--size", "160x120"],
        capture_output=True, text=True, timeout=120, env=xvfb.env())
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout[out.stdout.index("{"):])
    assert report["frames"] == 5 and report["lod"] is False
    assert report["triangles_drawn"] <= report["triangles_submitted"]
    assert report["triangles_submitted"] > 0
