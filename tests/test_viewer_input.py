"""The viewer's controls and frame pacing, without a window or a GL context."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.gpu.camera import Camera
from engine.viewer.controls import (
    DEFAULT_FPS_LIMIT,
    FPS_LIMITS,
    HELP,
    MIN_DISTANCE,
    MOD_CAPS_LOCK,
    MOD_SHIFT,
    SPEEDS,
    Controls,
    Request,
    ViewerState,
    help_text,
)
from engine.viewer.timing import FpsMeter, FrameLimiter


def make(size=(800, 600), scale=2.0):
    cam = Camera(eye=np.array([0.0, 1.0, 5.0]), target=np.array([0.0, 1.0, 0.0]))
    state = ViewerState(camera=cam, light=[1.0, 2.0, 3.0], scale=scale, size=size)
    return Controls(state), state, cam


def drag(c: Controls, button: str, start, end, mods=0, steps=4):
    c.move(*start)
    c.press(button, mods)
    for i in range(1, steps + 1):
        t = i / steps
        c.move(start[0] + (end[0] - start[0]) * t, start[1] + (end[1] - start[1]) * t)
    c.release(button)


def project(cam: Camera, size, point) -> np.ndarray:
    """Window pixel (x right, y down) of a world point."""
    w, h = size
    clip = cam.view_projection(w / h) @ np.append(point, 1.0)
    ndc = clip[:3] / clip[3]
    return np.array([(ndc[0] + 1) / 2 * w, (1 - ndc[1]) / 2 * h])


# -- the seed's mouse controls ------------------------------------------------------------


def test_left_drag_moves_in_the_view_xy_plane_and_the_scene_follows_the_cursor():
    c, s, cam = make()
    point = np.array([0.3, 1.2, 0.0])  # a point in the plane the camera looks at
    before = project(cam, s.size, point)
    eye0, fwd0 = cam.eye.copy(), cam.basis()[2]
    drag(c, "left", (400, 300), (460, 260))
    after = project(cam, s.size, point)
    # The point under the cursor moved with it, pixel for pixel.
    np.testing.assert_allclose(after - before, [60.0, -40.0], atol=1e-6)
    # Pure translation in the XY plane: no Z movement, no turn.
    assert cam.eye[2] == pytest.approx(eye0[2])
    assert cam.eye[0] < eye0[0] and cam.eye[1] < eye0[1]
    np.testing.assert_allclose(cam.basis()[2], fwd0, atol=1e-12)
    assert c.dragging is None


def test_shift_left_drag_is_free_look_the_eye_stays():
    c, s, cam = make()
    eye0 = cam.eye.copy()
    fwd0 = cam.basis()[2]
    drag(c, "left", (400, 300), (500, 300), mods=MOD_SHIFT)
    np.testing.assert_allclose(cam.eye, eye0)
    fwd = cam.basis()[2]
    turned = math.acos(np.clip(np.dot(fwd, fwd0), -1, 1))
    assert turned == pytest.approx(100 * math.pi / 720, rel=1e-9)
    assert fwd[0] > 0  # dragged right: looks right
    drag(c, "left", (400, 300), (400, 250), mods=MOD_SHIFT)
    assert cam.basis()[2][1] > fwd[1]  # dragged up: looks up


def test_right_drag_moves_along_z():
    c, s, cam = make()
    eye0 = cam.eye.copy()
    drag(c, "right", (400, 300), (400, 240))  # up = forward
    moved = cam.eye - eye0
    assert moved[0] == pytest.approx(0) and moved[1] == pytest.approx(0)
    # a window height moves twice the distance to the point looked at (5 at first):
    # each of the 4 moves of 15 px takes 2 * 15 / 600 of what is left
    assert moved[2] == pytest.approx(-(5.0 - 5.0 * (1 - 2 * 15 / 600) ** 4))


def test_middle_drag_moves_the_light_in_xy_and_shift_middle_along_z():
    c, s, cam = make()
    eye0 = cam.eye.copy()
    drag(c, "middle", (100, 100), (130, 70))
    unit = s.scale / 600
    np.testing.assert_allclose(s.light, [1 + 30 * unit, 2 + 30 * unit, 3.0])
    drag(c, "middle", (100, 100), (100, 160), mods=MOD_SHIFT)
    np.testing.assert_allclose(s.light, [1 + 30 * unit, 2 + 30 * unit, 3 + 60 * unit])
    np.testing.assert_allclose(cam.eye, eye0)  # the camera did not move


def test_moving_without_a_button_or_after_release_changes_nothing():
    c, s, cam = make()
    eye0, light0 = cam.eye.copy(), list(s.light)
    c.move(10, 10)
    c.move(200, 200)
    c.press("left")
    c.release("left")
    c.move(300, 300)
    np.testing.assert_allclose(cam.eye, eye0)
    assert s.light == light0
    # Releasing another button does not end the drag.
    c.press("middle")
    c.release("left")
    assert c.dragging == "light_xy"


def test_moving_along_z_goes_through_the_point_looked_at():
    c, s, cam = make(scale=2.0)
    target0, fwd = cam.target.copy(), cam.basis()[2]
    for _ in range(200):  # the steps shrink near the target, but never to nothing
        c.scroll(5.0)
    assert cam.distance == pytest.approx(MIN_DISTANCE * s.scale)
    assert cam.eye[2] < 0.0  # went through it, carrying it along
    np.testing.assert_allclose(cam.basis()[2], fwd, atol=1e-12)  # same direction
    assert cam.target[2] < target0[2]
    eye = cam.eye.copy()
    c.scroll(-1.0)  # and back out
    assert cam.eye[2] > eye[2]


def test_a_wheel_notch_moves_a_tenth_of_the_distance_to_the_point_looked_at():
    for distance in (5.0, 50.0, 500.0):
        c, s, cam = make(scale=85.0)  # the demo's extent: no longer the step
        cam.eye = cam.target + np.array([0.0, 0.0, distance])
        c.scroll(1.0)
        assert cam.distance == pytest.approx(0.9 * distance)
        c.scroll(-1.0)
        assert cam.distance == pytest.approx(0.99 * distance)


# -- the seed's keys ------------------------------------------------------------------------


def test_page_up_down_step_the_fps_limit_through_unlimited_and_clamp():
    c, s, _ = make()
    assert s.fps_limit == DEFAULT_FPS_LIMIT
    c.key("page_up")
    assert s.fps_limit == FPS_LIMITS[FPS_LIMITS.index(DEFAULT_FPS_LIMIT) + 1]
    for _ in range(len(FPS_LIMITS) + 2):
        c.key("page_up")
    assert s.fps_limit == 0 and s.fps_limit_text == "unlimited"
    c.key("page_down")
    assert s.fps_limit == 240
    for _ in range(len(FPS_LIMITS) + 2):
        c.key("page_down")
    assert s.fps_limit == FPS_LIMITS[0]


def test_fps_limit_not_on_the_ladder_moves_to_the_nearest_step():
    c, s, _ = make()
    s.fps_limit = 50
    c.key("page_up")
    assert s.fps_limit == 60
    s.fps_limit = 50
    c.key("page_down")
    assert s.fps_limit == 45


def test_home_insert_raise_and_lower_the_speed():
    c, s, _ = make()
    assert s.speed == 1.0
    c.key("home")
    c.key("home")
    assert s.speed == 1.5
    c.key("insert")
    c.key("insert")
    c.key("insert")
    assert s.speed == 0.75
    for _ in range(20):
        c.key("insert")
    assert s.speed == SPEEDS[0]
    for _ in range(20):
        c.key("home")
    assert s.speed == SPEEDS[-1]


def test_shift_a_shows_and_a_hides_the_axes_idempotently():
    c, s, _ = make()
    assert s.axes is False  # hidden at start
    c.key("a", MOD_SHIFT)
    assert s.axes is True
    c.key("a", MOD_SHIFT)
    assert s.axes is True
    c.key("a")
    assert s.axes is False
    c.key("a")
    assert s.axes is False
    # Caps Lock types "A" without Shift, and "a" with it.
    c.key("a", MOD_CAPS_LOCK)
    assert s.axes is True
    c.key("a", MOD_CAPS_LOCK | MOD_SHIFT)
    assert s.axes is False


# -- the rest of the keys -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "mods", "request_"),
    [
        ("right", 0, Request.STEP),
        ("n", 0, Request.STEP),
        ("r", 0, Request.REWIND),
        ("p", 0, Request.REST_POSE),
        ("0", 0, Request.REST_POSE),
        ("tab", 0, Request.NEXT_ANIMATION),
        ("tab", MOD_SHIFT, Request.NEXT_ANIMATION_CROSSFADE),
        ("f", 0, Request.FRAME_SCENE),
        ("s", 0, Request.SCREENSHOT),
        ("f12", 0, Request.SCREENSHOT),
        ("h", 0, Request.HELP),
    ],
)
def test_keys_queue_their_request(name, mods, request_):
    c, s, _ = make()
    c.key(name, mods)
    assert list(s.requests) == [request_]


def test_toggles_and_quit():
    c, s, _ = make()
    c.key("space")
    assert s.paused and not s.requests
    c.key("space")
    assert not s.paused and list(s.requests) == [Request.PLAY]
    c.key("n")
    assert s.paused  # stepping a frame pauses
    c.key("g")
    assert s.skinning == "cpu"
    c.key("g")
    assert s.skinning == "gpu"
    c.key("w")
    c.key("k")
    assert s.wireframe and s.skeleton
    c.key("w")
    c.key("k")
    assert not (s.wireframe or s.skeleton)
    assert not s.quit
    c.key("q")
    assert s.quit
    c2, s2, _ = make()
    c2.key("escape")
    assert s2.quit


def test_unknown_keys_change_nothing():
    c, s, cam = make()
    before = (s.fps_limit, s.speed, s.axes, s.paused, s.skinning, list(s.light))
    for name in ("x", "z", "f1", "left", "enter"):
        c.key(name)
    assert (s.fps_limit, s.speed, s.axes, s.paused, s.skinning, list(s.light)) == before
    assert not s.requests


def test_resize_updates_the_size_that_scales_drags():
    c, s, cam = make(size=(800, 600))
    c.resize(400, 300)
    assert s.size == (400, 300)
    eye0 = cam.eye.copy()
    drag(c, "right", (10, 100), (10, 70))  # 30 px of a 300 px window
    # 4 moves of 7.5 px, each 2 * 7.5 / 300 of the distance left (5 at first)
    assert np.linalg.norm(cam.eye - eye0) == pytest.approx(5.0 - 5.0 * (1 - 15 / 300) ** 4)


def test_help_lists_every_seed_control_and_every_key():
    text = help_text()
    assert len(text.splitlines()) == len(HELP)
    for words in ("Page Up", "Home / Insert", "A / a", "Shift + middle", "Space", "Tab",
                  "G", "F12", "Esc"):
        assert words in text


# -- pacing -----------------------------------------------------------------------------------


class FakeTime:
    def __init__(self):
        self.now = 100.0
        self.slept: list[float] = []

    def clock(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.slept.append(s)
        self.now += s


def test_limiter_paces_frames_to_the_limit():
    t = FakeTime()
    lim = FrameLimiter(t.clock, t.sleep)
    starts = []
    for _ in range(10):
        lim.wait(50)
        starts.append(t.now)
        t.now += 0.004  # each frame's work
    np.testing.assert_allclose(np.diff(starts), 0.02, atol=1e-12)


def test_limiter_keeps_the_average_when_sleep_wakes_late_and_restarts_after_a_stall():
    t = FakeTime()
    lim = FrameLimiter(t.clock, lambda s: t.sleep(s + 0.001))  # oversleeps 1 ms
    starts = []
    for _ in range(11):
        lim.wait(100)
        starts.append(t.now)
    # Period 10 ms on average despite the late wakes (no drift accumulates).
    assert (starts[-1] - starts[0]) / 10 == pytest.approx(0.010, abs=2e-4)
    t.now += 1.0  # a long stall
    assert lim.wait(100) == 0.0  # no sleep, and no burst of catch-up frames after
    before = t.now
    lim.wait(100)
    assert t.now - before == pytest.approx(0.010 + 0.001)


def test_limiter_unlimited_never_sleeps():
    t = FakeTime()
    lim = FrameLimiter(t.clock, t.sleep)
    for _ in range(5):
        assert lim.wait(0) == 0.0
    assert t.slept == []


def test_fps_meter_counts_frames_over_its_window():
    t = FakeTime()
    meter = FpsMeter(t.clock, window=0.5)
    updates = 0
    for _ in range(60):
        t.now += 1 / 30
        updates += meter.tick()
    assert meter.fps == pytest.approx(30, rel=1e-6)
    assert updates >= 3  # one per half second of the two seconds, give or take rounding


def test_after_the_rest_pose_the_first_space_plays():
    """P while playing holds the rest pose as a pause; Space then plays (leaving it)."""
    c, s, _ = make()
    assert not s.paused
    c.key("p")
    assert s.paused and list(s.requests) == [Request.REST_POSE]
    s.requests.clear()
    c.key("space")
    assert not s.paused and list(s.requests) == [Request.PLAY]
