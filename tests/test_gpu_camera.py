"""Camera helpers (no GL needed): framing, orbit, pan, dolly, free look."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.gpu.camera import Camera, look_at, perspective


def ndc(camera: Camera, points, aspect=16 / 9):
    p = np.c_[np.asarray(points, float), np.ones(len(points))] @ camera.view_projection(aspect).T
    return p[:, :3] / p[:, 3:]


def corners(lo, hi):
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                     for z in (lo[2], hi[2])])


@pytest.mark.parametrize("direction", [(0.35, 0.45, 1.0), (1, 0, 0), (0, 1, 0.01), (-1, -1, -1)])
def test_frame_bounds_puts_every_corner_in_view(direction):
    lo, hi = np.array([-3.0, 0.0, -1.0]), np.array([5.0, 2.0, 4.0])
    cam = Camera()
    cam.frame_bounds(lo, hi, direction=direction)
    p = ndc(cam, corners(lo, hi))
    assert np.all(np.abs(p) <= 1.0)
    np.testing.assert_allclose(cam.target, (lo + hi) / 2)


def test_look_at_maps_eye_to_origin_and_target_to_minus_z():
    v = look_at([1.0, 2.0, 3.0], [1.0, 2.0, -7.0], [0, 1, 0])
    np.testing.assert_allclose(v @ [1, 2, 3, 1], [0, 0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(v @ [1, 2, -7, 1], [0, 0, -10, 1], atol=1e-12)


def test_perspective_maps_near_and_far_to_the_clip_range():
    m = perspective(60.0, 2.0, 0.5, 50.0)
    for z, expected in ((-0.5, -1.0), (-50.0, 1.0)):
        clip = m @ [0.0, 0.0, z, 1.0]
        assert clip[2] / clip[3] == pytest.approx(expected)


def test_orbit_keeps_distance_and_target_and_stops_at_the_pole():
    cam = Camera(eye=np.array([0.0, 0.0, 10.0]))
    cam.orbit(0.7, 0.3)
    assert cam.distance == pytest.approx(10.0)
    np.testing.assert_allclose(cam.target, 0.0)
    cam.orbit(0.0, 10.0)  # far past the pole
    up_angle = math.acos(np.dot(cam.eye / cam.distance, [0, 1, 0]))
    assert 0 < up_angle < 0.01


def test_pan_moves_eye_and_target_together_in_the_view_plane():
    cam = Camera(eye=np.array([0.0, 0.0, 10.0]))
    cam.pan(2.0, -1.0)
    np.testing.assert_allclose(cam.target, [2.0, -1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(cam.eye, [2.0, -1.0, 10.0], atol=1e-12)


def test_dolly_moves_towards_the_target_but_not_past_it():
    cam = Camera(eye=np.array([0.0, 0.0, 10.0]))
    cam.dolly(4.0)
    assert cam.distance == pytest.approx(6.0)
    cam.dolly(100.0)
    assert 0 < cam.distance < 1e-3
    assert cam.eye[2] > 0


def test_free_look_turns_the_target_around_the_eye():
    cam = Camera(eye=np.array([0.0, 0.0, 10.0]))
    cam.look(math.pi / 2, 0.0)
    np.testing.assert_allclose(cam.eye, [0, 0, 10])
    assert cam.distance == pytest.approx(10.0)
    np.testing.assert_allclose(cam.target, [-10.0, 0.0, 10.0], atol=1e-9)
