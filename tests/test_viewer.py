"""The viewer in a real window: glfw on Xvfb (Mesa llvmpipe through GLX).

Keys and drags go through the X server with xdotool (XTEST), so the whole
path is exercised: X events -> glfw callbacks -> Controls -> ViewerState ->
renderer. Windows are 320x240 to keep llvmpipe fast.
"""

from __future__ import annotations

import io
import json
import math
import os
import subprocess
import sys
import time
import tracemalloc

import numpy as np
import pytest
from PIL import Image
from viewer_scene import SIZE, pump_until, small_scene

# The fixtures: ``xvfb`` (the session's X server) and ``viewer`` (a window on it).
pytest_plugins = ("xvfb", "conftest_viewer")
pytestmark = pytest.mark.viewer


def focus(x, v) -> str:
    wid = str(v.x11_window_id)
    assert wid != "0", "glfw is not on X11"
    x.xdotool("windowfocus", "--sync", wid)
    return wid


def project(cam, size, point) -> np.ndarray:
    w, h = size
    clip = cam.view_projection(w / h) @ np.append(point, 1.0)
    ndc = clip[:3] / clip[3]
    return np.array([(ndc[0] + 1) / 2 * w, (1 - ndc[1]) / 2 * h])


def skin_pixels(image: np.ndarray) -> int:
    """Pixels lit in the character's colour (orange: red > green > blue, saturated)."""
    r, g, b = (image[..., i].astype(int) for i in range(3))
    return int(np.count_nonzero((r > g + 25) & (g > b + 15) & (r > 120)))


def axis_pixels(image: np.ndarray) -> int:
    """Pure-green pixels: the Y axis line (nothing else in the scene is green)."""
    r, g, b = (image[..., i].astype(int) for i in range(3))
    return int(np.count_nonzero((g > 150) & (r < 80) & (b < 80)))


# -- the context --------------------------------------------------------------------------------


def test_the_window_has_a_gl_4_3_core_context_on_llvmpipe_through_glx(viewer):
    ctx = viewer.ctx
    assert ctx.version_code >= 430
    assert "Core Profile" in ctx.info["GL_VERSION"]
    assert viewer.framebuffer_size == SIZE
    assert ctx.error == "GL_NO_ERROR"


# -- the seed's controls through the X server -----------------------------------------------------


def test_seed_keys_through_the_x_server(xvfb, viewer):
    v, s = viewer, viewer.state
    focus(xvfb, v)
    assert (s.fps_limit, s.speed, s.axes) == (60, 1.0, False)

    xvfb.xdotool("key", "Page_Up")
    pump_until(v, lambda: s.fps_limit == 75)
    xvfb.xdotool("key", "Page_Down", "Page_Down")
    pump_until(v, lambda: s.fps_limit == 45)

    xvfb.xdotool("key", "Home")
    pump_until(v, lambda: s.speed == 1.25)
    xvfb.xdotool("key", "Insert", "Insert")
    pump_until(v, lambda: s.speed == 0.75)
    v.step()
    assert v.scene.speed == 0.75  # the scene plays at the new speed

    xvfb.xdotool("key", "shift+a")
    pump_until(v, lambda: s.axes)
    v.step()
    assert v.renderer.show_axes is True
    xvfb.xdotool("key", "shift+a")  # showing again keeps them shown
    v.step()
    v.step()
    assert s.axes
    xvfb.xdotool("key", "a")
    pump_until(v, lambda: not s.axes)
    v.step()
    assert v.renderer.show_axes is False
    # The window title shows it all (read back from the X server).
    title = xvfb.xdotool("getwindowname", str(v.x11_window_id)).strip()
    assert title.startswith("gpuskin-test - ")
    for part in (" fps | frame ", "| speed 0.75x |", "| limit 45 |", "| GPU skinning"):
        assert part in title
    assert v.ctx.error == "GL_NO_ERROR"


def test_seed_mouse_drags_through_the_x_server(xvfb, viewer):
    v, s = viewer, viewer.state
    wid = focus(xvfb, v)
    cam = v.renderer.camera
    assert s.camera is cam

    def drag(button: str, start, end, shift=False):
        args = ["mousemove", "--window", wid, str(start[0]), str(start[1])]
        if shift:
            args += ["keydown", "shift"]
        args += ["mousedown", button,
                 "mousemove", "--window", wid, str(end[0]), str(end[1]),
                 "mouseup", button]
        if shift:
            args += ["keyup", "shift"]
        before = (cam.eye.copy(), cam.target.copy(), list(s.light))
        xvfb.xdotool(*args)
        pump_until(v, lambda: v.controls.dragging is None and (
            not np.array_equal(cam.eye, before[0]) or not np.array_equal(cam.target, before[1])
            or s.light != before[2]))
        v.step()

    # Left: move in the XY plane; the point looked at follows the cursor.
    target0, eye0, fwd0 = cam.target.copy(), cam.eye.copy(), cam.basis()[2]
    p0 = project(cam, s.size, target0)
    drag("1", (100, 100), (160, 140))
    np.testing.assert_allclose(project(cam, s.size, target0) - p0, [60, 40], atol=1e-6)
    np.testing.assert_allclose(cam.basis()[2], fwd0, atol=1e-12)  # no turn
    right, up, _ = cam.basis()
    moved = cam.eye - eye0
    assert abs(np.dot(moved, fwd0)) < 1e-9  # nothing along the view axis
    assert np.dot(moved, right) < 0 and np.dot(moved, up) > 0

    # Shift + left: free look; the eye stays.
    eye1, fwd1 = cam.eye.copy(), cam.basis()[2]
    drag("1", (100, 100), (172, 100), shift=True)
    np.testing.assert_allclose(cam.eye, eye1, atol=1e-12)
    # A yaw about the up axis: the heading (forward projected on XZ) turned
    # by 72 px worth, to the right (clockwise seen from above).
    f0, f1 = fwd1[[0, 2]], cam.basis()[2][[0, 2]]
    turned = math.atan2(f0[0] * f1[1] - f0[1] * f1[0], np.dot(f0, f1))
    assert turned == pytest.approx(72 * math.pi / 720, rel=1e-6)
    assert cam.basis()[2][1] == pytest.approx(fwd1[1])  # no pitch

    # Right: move along Z (the view axis), drag up = forward.
    # A window height moves twice the distance to the point looked at (less if the
    # move arrives in pieces: each piece takes its share of what is left).
    eye2, fwd2, d0 = cam.eye.copy(), cam.basis()[2], cam.distance
    drag("3", (200, 200), (200, 170))
    step = cam.eye - eye2
    np.testing.assert_allclose(step / np.linalg.norm(step), fwd2, atol=1e-9)
    assert np.linalg.norm(step) == pytest.approx(30 * 2 * d0 / SIZE[1], rel=0.15)

    # Middle: the light in XY; Shift + middle: the light along Z. The camera stays.
    eye3, light0 = cam.eye.copy(), np.array(s.light)
    unit = s.scale / SIZE[1]
    drag("2", (50, 50), (90, 30))
    np.testing.assert_allclose(s.light, light0 + [40 * unit, 20 * unit, 0], atol=1e-9)
    drag("2", (50, 50), (50, 75), shift=True)
    np.testing.assert_allclose(s.light, light0 + [40 * unit, 20 * unit, 25 * unit], atol=1e-9)
    np.testing.assert_allclose(cam.eye, eye3)
    np.testing.assert_allclose(v.renderer.light_position, s.light)  # reaches the renderer
    assert v.ctx.error == "GL_NO_ERROR"


# -- the other keys ----------------------------------------------------------------------------


def test_player_and_view_keys_through_the_x_server(xvfb, viewer, tmp_path):
    v, s = viewer, viewer.state
    v.screenshot_dir = tmp_path
    out = io.StringIO()
    v.out = out
    player = v.scene.characters[0].player
    focus(xvfb, v)
    for _ in range(5):
        v.step()
    assert player.frame > 0

    xvfb.xdotool("key", "space")  # pause: the frame holds
    pump_until(v, lambda: s.paused)
    held = player.frame
    for _ in range(3):
        v.step()
    assert player.frame == held and "paused" in v.status_text()

    xvfb.xdotool("key", "Right")  # next frame
    pump_until(v, lambda: player.frame == math.floor(held) + 1)
    xvfb.xdotool("key", "n")
    pump_until(v, lambda: player.frame == math.floor(held) + 2)

    xvfb.xdotool("key", "r")  # rewind
    pump_until(v, lambda: player.frame == 0)

    xvfb.xdotool("key", "p")  # rest pose, held while playing
    pump_until(v, lambda: player.at_rest)
    assert "frame rest" in v.status_text()
    xvfb.xdotool("key", "space")  # play leaves it
    pump_until(v, lambda: not s.paused and not player.at_rest and player.frame > 0)

    assert player.index == 0
    xvfb.xdotool("key", "Tab")  # next animation, through the rest pose
    pump_until(v, lambda: player.index == 1)
    assert player.at_rest and player.frame == 0
    v.step()
    assert not player.at_rest and player.frame == 0  # the new one starts at its first frame
    xvfb.xdotool("key", "shift+Tab")  # and back, crossfading
    pump_until(v, lambda: player.index == 0)
    assert player.fading and not player.at_rest

    xvfb.xdotool("key", "g")
    pump_until(v, lambda: s.skinning == "cpu")
    v.step()
    assert v.renderer.skinning == "cpu" and "CPU skinning" in v.status_text()
    xvfb.xdotool("key", "g")
    pump_until(v, lambda: s.skinning == "gpu")

    xvfb.xdotool("key", "w", "k")
    pump_until(v, lambda: s.wireframe and s.skeleton)
    v.step()
    assert v.renderer.wireframe and v.renderer.show_skeleton

    xvfb.xdotool("key", "space")  # pause, so the pose framed is the one checked
    pump_until(v, lambda: s.paused)
    v.renderer.camera.look_at((500.0, 500.0, 500.0), (400.0, 0.0, 0.0))  # looking away
    xvfb.xdotool("key", "f")  # frame the scene as it is posed now
    pump_until(v, lambda: v.renderer.camera.target[0] != 400.0)
    lo, hi = v.renderer.current_bounds(statics=False)  # the character, not the floor
    np.testing.assert_allclose(v.renderer.camera.target, (lo + hi) / 2)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    for corner in corners:  # all of it in view
        px = project(v.renderer.camera, s.size, corner)
        assert 0 <= px[0] <= SIZE[0] and 0 <= px[1] <= SIZE[1]
    xvfb.xdotool("key", "space")
    pump_until(v, lambda: not s.paused)

    xvfb.xdotool("key", "s")
    pump_until(v, lambda: len(v.screenshots) == 1)
    xvfb.xdotool("key", "F12")
    pump_until(v, lambda: len(v.screenshots) == 2)
    for path in v.screenshots:
        assert path.parent == tmp_path and path.suffix == ".png"
        assert Image.open(path).size == SIZE
        assert f"wrote {path}" in out.getvalue()

    xvfb.xdotool("key", "h")  # help: printed and drawn over the scene
    pump_until(v, lambda: "Page Up / Page Down" in out.getvalue())
    with_help = v.read_pixels()
    xvfb.xdotool("key", "h")
    for _ in range(3):
        v.step()
    without = v.read_pixels()
    assert np.abs(with_help.astype(int) - without.astype(int)).sum(axis=2).max() > 100

    xvfb.xdotool("key", "q")
    pump_until(v, lambda: s.quit)
    assert v.step() is False
    assert v.ctx.error == "GL_NO_ERROR"


def test_escape_quits_and_run_returns(xvfb, viewer):
    focus(xvfb, viewer)
    xvfb.xdotool("key", "Escape")
    frames = viewer.run(max_frames=viewer.frames + 500)
    assert viewer.state.quit and frames < 500


# -- pictures ------------------------------------------------------------------------------------


def test_screenshot_shows_the_scene_as_the_offscreen_renderer_draws_it(viewer, tmp_path):
    v = viewer
    v.inject(("key", "a", 1))  # Shift+A: show the axes
    for _ in range(20):
        v.step()
    path = v.screenshot(tmp_path / "shot.png")
    shot = np.asarray(Image.open(path).convert("RGB"))
    assert shot.shape == (SIZE[1], SIZE[0], 3)
    colours = np.unique(shot.reshape(-1, 3), axis=0)
    assert len(colours) > 50  # shaded geometry, not a clear colour
    background = np.round(np.asarray(v.renderer.background) * 255)
    is_bg = np.all(np.abs(shot.astype(int) - background) <= 2, axis=2)
    assert 0.05 < is_bg.mean() < 0.95
    assert skin_pixels(shot) > 300  # the character is in view
    assert axis_pixels(shot) > 20  # and the axes are shown

    # The window shows what the offscreen path (gpuskin render) draws, up to
    # antialiasing along edges.
    offscreen = v.renderer.render_image()
    v.renderer.resize(*SIZE)
    diff = np.abs(offscreen.astype(int) - shot.astype(int)).max(axis=2)
    assert np.mean(diff > 40) < 0.03
    assert v.ctx.error == "GL_NO_ERROR"


def test_the_picture_follows_the_state(viewer):
    v = viewer
    v.inject(("key", "a", 0))
    v.step()
    assert axis_pixels(v.read_pixels()) == 0
    v.inject(("key", "a", 1))
    v.step()
    assert axis_pixels(v.read_pixels()) > 20
    first = v.read_pixels()
    for _ in range(30):
        v.step()
    moved = v.read_pixels()
    # A second of animation later the character has moved: its pixels changed.
    changed = np.abs(first.astype(int) - moved.astype(int)).max(axis=2) > 30
    assert changed.sum() > 100


def test_resize_through_the_x_server(xvfb, viewer):
    v = viewer
    wid = focus(xvfb, v)
    xvfb.xdotool("windowsize", "--sync", wid, "400", "300")
    pump_until(v, lambda: v.state.size == (400, 300))
    v.step()
    assert v.renderer.size == (400, 300)
    image = v.read_pixels()
    assert image.shape == (300, 400, 3)
    assert skin_pixels(image) > 300
    # Drags are scaled by the new height.
    assert v.framebuffer_size == (400, 300)
    assert v.ctx.error == "GL_NO_ERROR"


# -- pacing --------------------------------------------------------------------------------------


def test_fps_limit_paces_the_real_loop(xvfb):
    from engine.viewer import Viewer

    slept = []

    def sleep(seconds):
        slept.append(seconds)
        time.sleep(seconds)

    with Viewer(small_scene(), size=SIZE, fps_limit=20, sleep=sleep) as v:
        v.step()
        start = time.perf_counter()
        for _ in range(8):
            v.step()
        elapsed = time.perf_counter() - start
    # Eight frames at no more than 20 a second take at least seven periods.
    assert elapsed >= 7 / 20
    assert len(slept) >= 7 and all(0 < s <= 1 / 20 + 1e-9 for s in slept)


def test_run_viewer_plays_an_event_script_for_max_frames(xvfb):
    from engine.viewer import run_viewer

    frames = run_viewer(
        small_scene(), size=SIZE, fixed_dt=1 / 30, max_frames=12, fps_limit=0,
        event_script=[(2, ("key", "page_up", 0)), (4, ("key", "space", 0))],
    )
    assert frames == 12
    quit_early = run_viewer(small_scene(), size=SIZE, fixed_dt=1 / 30, max_frames=100,
                            event_script=[(3, ("key", "escape", 0))])
    assert quit_early == 3


# -- long runs and cleanup -----------------------------------------------------------------


@pytest.mark.slow
def test_long_run_keeps_memory_and_gl_objects_flat(viewer):
    v = viewer
    v.state.fps_limit = 0

    def cycle(n):
        # Everything a user flips, over and over: skinning path, overlays, help, poses.
        for i in range(n):
            if i % 30 == 0:
                v.inject(("key", "g", 0))
            if i % 20 == 0:
                v.inject(("key", "k", 0))
                v.inject(("key", "w", 0))
            if i % 40 == 0:
                v.inject(("key", "h", 0))
            if i % 60 == 0:
                v.inject(("key", "tab", 1))
            v.step()

    cycle(60)  # warm up: every path has run once
    objects0 = v.gl_objects()
    tracemalloc.start()
    try:
        before = tracemalloc.take_snapshot()
        cycle(240)
        after = tracemalloc.take_snapshot()
    finally:
        tracemalloc.stop()
    growth = sum(d.size_diff for d in after.compare_to(before, "filename"))
    assert growth < 64 * 1024, f"Python heap grew by {growth} bytes over 240 frames"
    assert v.gl_objects() == objects0
    assert v.ctx.error == "GL_NO_ERROR"


def test_close_releases_the_renderer_context_and_window(xvfb):
    from engine.viewer import Viewer

    v = Viewer(small_scene(), size=SIZE, fixed_dt=1 / 30, title="gpuskin-close-test")
    for _ in range(3):
        v.step()
    v.screenshot_dir = None
    v.read_pixels()
    assert xvfb.xdotool("search", "--name", "gpuskin-close-test").strip()
    v.close()
    left = v.leftover_gl_objects
    # Everything is gone before the context goes. The current program is unbound first
    # (a deleted program lives on while current); Mesa's derived draw state still holds
    # the last one drawn with until the next draw or the context's end: at most that one.
    assert {k: n for k, n in left.items() if k != "programs"} == {
        "buffers": 0, "textures": 0, "vertex_arrays": 0, "framebuffers": 0, "renderbuffers": 0}
    assert left["programs"] <= 1
    assert v.ctx is None and v.renderer is None and v.window is None
    done = subprocess.run(["xdotool", "search", "--name", "gpuskin-close-test"],
                          env=xvfb.env(), capture_output=True, text=True)
    assert done.returncode == 1 and not done.stdout.strip()  # the window is gone
    v.close()  # twice is fine
    # glfw was terminated cleanly: a new viewer starts from scratch.
    with Viewer(small_scene(), size=SIZE, fixed_dt=1 / 30) as again:
        assert again.step()


# -- display detection and the command -------------------------------------------------------------


def test_display_available_follows_the_environment(xvfb, monkeypatch):
    from engine.viewer import display_available

    assert display_available()
    monkeypatch.setenv("DISPLAY", ":4093")  # no server there
    assert not display_available()
    monkeypatch.delenv("DISPLAY")
    assert not display_available()


def test_gpuskin_view_without_a_display_exits_2_with_one_line(data_dir):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    done = subprocess.run(
        [sys.executable, "-m", "engine.cli", "view", str(data_dir / "bvh" / "cmu_01_01.bvh")],
        env=env, capture_output=True, text=True, timeout=60,
    )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "no display" in lines[0] and "gpuskin render" in lines[0]
    assert "Traceback" not in done.stderr


def _view(xvfb, *args, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "engine.cli", "view", "--size", "320x240", *args],
        env=xvfb.env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw,
    )


def _read_line_with(proc: subprocess.Popen, text: str, timeout: float,
                    stream: str = "stdout") -> str:
    """Read ``proc``'s stdout (or ``stream``) up to and including the first line
    containing ``text``."""
    import selectors

    pipe = getattr(proc, stream)

    seen = ""
    deadline = time.monotonic() + timeout
    with selectors.DefaultSelector() as sel:
        sel.register(pipe, selectors.EVENT_READ)
        while text not in seen:
            if time.monotonic() > deadline or proc.poll() is not None:
                raise AssertionError(f"no {text!r} from gpuskin view; stdout so far: {seen!r}")
            if sel.select(timeout=0.1):
                seen += pipe.readline()
    return seen


def test_gpuskin_view_plays_a_bvh_alone_driven_through_the_x_server(xvfb, data_dir, tmp_path):
    proc = _view(xvfb, str(data_dir / "bvh" / "cmu_01_01.bvh"), "--report",
                 "--screenshot-dir", str(tmp_path))
    try:
        # The title carries the FPS only once the first frame is drawn, that is once
        # the key callbacks exist: a key sent before then would be lost.
        wid = xvfb.xdotool("search", "--sync", "--name", "gpuskin view - .* fps",
                           timeout=60).split()[0]
        xvfb.xdotool("windowfocus", "--sync", wid)
        xvfb.xdotool("key", "s")
        # printed once the PNG is saved; with --report on stderr: stdout is the JSON alone
        wrote = _read_line_with(proc, "wrote ", timeout=60, stream="stderr")
        xvfb.xdotool("key", "Escape")
        out, err = proc.communicate(timeout=60)
        err = wrote + err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    report = json.loads(out)  # all of stdout: the help and "wrote" lines are on stderr
    assert report["frames"] > 0 and report["gl_error"] == "GL_NO_ERROR"
    assert report["gl_objects"] == report["gl_objects_start"]
    left = report["gl_objects_left_at_close"]
    assert all(n == 0 for k, n in left.items() if k != "programs")
    (shot,) = tmp_path.glob("*.png")
    assert f"wrote {shot}" in err
    image = np.asarray(Image.open(shot).convert("RGB"))
    assert image.shape == (240, 320, 3)
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 50  # the bone mesh, shaded


def test_gpuskin_view_shows_an_obj_alone_as_a_static_model(xvfb, data_dir):
    proc = _view(xvfb, str(data_dir / "obj" / "spider" / "spider.obj"), "--frames", "3",
                 "--report")
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    report = json.loads(out[out.index("{"):])
    assert report["frames"] == 3 and report["gl_error"] == "GL_NO_ERROR"


def test_the_demo_scene_plays_in_the_window(xvfb, tmp_path):
    from engine.demo import build_demo_scene
    from engine.viewer import Viewer

    scene = build_demo_scene()
    assert 70_000 <= scene.num_triangles <= 90_000
    with Viewer(scene, size=SIZE, fixed_dt=1 / 30, screenshot_dir=tmp_path) as v:
        for _ in range(3):
            v.step()
        v.inject(("key", "f12", 0))
        v.step()
        (shot,) = v.screenshots
        assert v.ctx.error == "GL_NO_ERROR"
    image = np.asarray(Image.open(shot).convert("RGB"))
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 200


def test_a_missing_xvfb_skips_here_but_fails_under_ci(monkeypatch):
    import xvfb as fixture_module

    monkeypatch.setattr(fixture_module.shutil, "which", lambda name: None)
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="Xvfb is not installed"):
        fixture_module.need("Xvfb")
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="CI must run the viewer tests"):
        fixture_module.need("Xvfb")


def test_glfw_key_and_button_codes_reach_the_controls(viewer):
    import glfw

    from engine.viewer.window import BUTTON_NAMES, KEY_NAMES, REPEATING

    v, s = viewer, viewer.state
    on_key = v.callbacks["key"]
    # Every key the help lists has a glfw code.
    for name in ("page_up", "page_down", "home", "insert", "a", "space", "right", "n", "r",
                 "p", "0", "tab", "g", "w", "k", "f", "s", "f12", "h", "escape", "q"):
        assert name in KEY_NAMES.values()
    assert set(BUTTON_NAMES.values()) == {"left", "right", "middle"}
    assert REPEATING <= set(KEY_NAMES.values())
    # Held keys: stepping keys repeat, toggles do not.
    on_key(v.window, glfw.KEY_PAGE_UP, 0, glfw.PRESS, 0)
    on_key(v.window, glfw.KEY_PAGE_UP, 0, glfw.REPEAT, 0)
    assert s.fps_limit == 90
    on_key(v.window, glfw.KEY_SPACE, 0, glfw.PRESS, 0)
    on_key(v.window, glfw.KEY_SPACE, 0, glfw.REPEAT, 0)
    on_key(v.window, glfw.KEY_SPACE, 0, glfw.RELEASE, 0)
    assert s.paused
    on_key(v.window, glfw.KEY_A, 0, glfw.PRESS, glfw.MOD_SHIFT)
    assert s.axes
    on_key(v.window, glfw.KEY_A, 0, glfw.PRESS, glfw.MOD_CAPS_LOCK | glfw.MOD_SHIFT)
    assert not s.axes
    on_key(v.window, glfw.KEY_F1, 0, glfw.PRESS, 0)  # not ours: nothing
    # Closing the window (the title bar's button) quits.
    v.callbacks["close"](v.window)
    assert v.step() is False


def test_the_real_loop_plays_by_the_clock_and_a_stall_does_not_jump(xvfb):
    from engine.viewer import Viewer
    from engine.viewer.window import MAX_DT

    now = [100.0]
    with Viewer(small_scene(), size=SIZE, fps_limit=0, clock=lambda: now[0]) as v:
        player = v.scene.characters[0].player
        v.step()
        t0 = player.time
        now[0] += 0.1
        v.step()
        assert player.time - t0 == pytest.approx(0.1)
        now[0] += 30.0  # the window was dragged for half a minute
        v.step()
        assert player.time - t0 == pytest.approx(0.1 + MAX_DT)


# -- framing, title, a lone BVH ------------------------------------------------------------


def test_f_frames_the_animated_character_not_the_ground(xvfb, viewer):
    v = viewer
    focus(xvfb, v)
    v.renderer.camera.look_at((300.0, 300.0, 300.0), (0.0, 0.0, 0.0))  # far off
    xvfb.xdotool("key", "f")
    pump_until(v, lambda: v.renderer.camera.distance < 200)
    lo, hi = v.renderer.current_bounds(statics=False)
    size = float(np.linalg.norm(hi - lo))
    # framed on the character (~20 units), not on the 50-unit floor
    assert v.renderer.camera.distance < 3 * size
    centre = project(v.renderer.camera, SIZE, (lo + hi) / 2)
    assert np.all(np.abs(centre - np.array(SIZE) / 2) < 0.1 * np.array(SIZE))


def test_the_title_shows_the_speed_while_paused(xvfb, viewer):
    v, s = viewer, viewer.state
    focus(xvfb, v)
    for _ in range(3):
        v.step()
    speed = s.speed
    xvfb.xdotool("key", "Home")  # one step faster
    pump_until(v, lambda: s.speed > speed)
    xvfb.xdotool("key", "space")
    pump_until(v, lambda: s.paused)
    v.step()
    assert f"speed {s.speed:g}x paused" in v.status_text()


def test_a_bvh_alone_stays_in_view_over_its_whole_path(xvfb, data_dir):
    from engine.demo.bonemesh import bone_mesh_scene
    from engine.formats import load_bvh
    from engine.viewer import Viewer

    scene = bone_mesh_scene([load_bvh(data_dir / "bvh" / "cmu_01_01.bvh")])
    with Viewer(scene, size=SIZE, fixed_dt=1 / 30, title="gpuskin-test") as v:
        player = scene.characters[0].player
        seen = []
        for _ in range(12):  # CMU 01_01 walks for 23 s: look every 2 s
            v.step()
            lo, hi = v.renderer.current_bounds()
            corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                                for z in (lo[2], hi[2])])
            px = np.array([project(v.renderer.camera, SIZE, c) for c in corners])
            assert px.min() >= -1 and (px.max(axis=0) <= np.array(SIZE) + 1).all(), player.time
            seen.append((lo + hi) / 2)
            scene.advance(2.0)
        assert np.linalg.norm(seen[-1] - seen[0]) > 1.0  # it did walk
