"""Playback: a caller-driven clock, fixed steps only."""

from __future__ import annotations

import math

import numpy as np
import pytest
from anim_helpers import arm_motion, make_motion

from engine.animation.clock import Clock, Player
from engine.animation.pose import rest_world_matrices, world_matrices

FT = 0.1


def rz(deg):
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


@pytest.fixture
def walk():
    # Upper: 0, 10, 20, 30 degrees; Lower: 0, -10, -20, -30.
    return arm_motion([[10 * f, -10 * f] for f in range(4)], FT)


@pytest.fixture
def wave():
    return arm_motion([[0, 90], [45, 45]], FT)


def frame_world(motion, f):
    return world_matrices(motion)[f]


def test_clock_fixed_steps():
    c = Clock(step=0.25)
    assert c.next_frame() == (0.25, 0.25)
    assert c.next_frame(0.5) == (0.75, 0.5)
    assert c.frames == 2
    with pytest.raises(ValueError, match="step"):
        Clock(step=0)


def test_advance_honours_frame_time(walk):
    p = Player([walk])
    np.testing.assert_array_equal(p.world_matrices(), frame_world(walk, 0))
    for f in (1, 2, 3):
        p.advance(FT)
        assert p.frame == f
        np.testing.assert_array_equal(p.world_matrices(), frame_world(walk, f))
    slow = arm_motion([[0, 0], [90, 0]], frame_time=0.25)
    q = Player([slow])
    q.advance(0.25)
    assert q.frame == 1


def test_rest_pose_holds_until_play(walk):
    p = Player([walk])
    p.advance(2 * FT)
    p.rest_pose()
    np.testing.assert_array_equal(p.world_matrices(), rest_world_matrices(walk))
    np.testing.assert_array_equal(p.skin_matrices(), np.broadcast_to(np.eye(4), (2, 4, 4)))
    p.advance(FT)
    np.testing.assert_array_equal(p.world_matrices(), rest_world_matrices(walk))
    p.play()
    assert p.frame == 2


def test_rewind_and_next_frame(walk):
    p = Player([walk])
    p.advance(0.25)  # between frames 2 and 3
    p.next_frame()
    assert p.frame == 3
    p.next_frame()  # loop: wraps to the first frame
    assert p.frame == 0
    p.advance(0.15)
    p.rewind()
    assert p.frame == 0
    np.testing.assert_array_equal(p.world_matrices(), frame_world(walk, 0))


def test_switch_goes_through_rest_pose(walk, wave):
    p = Player([walk, wave])
    p.advance(FT)
    p.switch(1)
    np.testing.assert_array_equal(p.world_matrices(), rest_world_matrices(wave))
    p.advance(FT)  # leaves the rest pose at the new animation's first frame
    np.testing.assert_array_equal(p.world_matrices(), frame_world(wave, 0))
    p.advance(FT)
    np.testing.assert_array_equal(p.world_matrices(), frame_world(wave, 1))
    p.next_animation()
    assert p.index == 0 and p.at_rest


def test_speed_fractional_and_negative(walk):
    p = Player([walk], speed=0.5)
    p.advance(FT)
    assert p.frame == pytest.approx(0.5)
    p.advance(FT)
    assert p.frame == 1
    back = Player([walk], speed=-1.0)
    back.advance(FT)  # loop period is 4 frames: one frame back from 0 is frame 3
    assert back.frame == 3
    np.testing.assert_array_equal(back.world_matrices(), frame_world(walk, 3))
    back.advance(2 * FT)
    assert back.frame == 1


def test_loop_once_pingpong(walk):
    loop = Player([walk], mode="loop")
    loop.advance(4 * FT)
    assert loop.frame == 0
    loop.advance(3.5 * FT)  # halfway from the last frame back to the first
    np.testing.assert_allclose(loop.world_matrices()[0, :3, :3], rz(15), atol=1e-12)

    once = Player([walk], mode="once")
    once.advance(10 * FT)
    assert once.frame == 3 and once.finished
    np.testing.assert_array_equal(once.world_matrices(), frame_world(walk, 3))
    rev = Player([walk], mode="once", speed=-1)
    rev.advance(FT)
    assert rev.frame == 0 and rev.finished

    pp = Player([walk], mode="pingpong")
    pp.advance(4 * FT)  # 3 frames out, 1 back
    assert pp.frame == 2
    pp.advance(2 * FT)
    assert pp.frame == 0
    pp.advance(FT)
    assert pp.frame == 1
    with pytest.raises(ValueError, match="mode"):
        Player([walk], mode="bounce")


def test_slerp_halfway_is_exact():
    m = make_motion(
        ["j"], [-1], [[0, 0, 0]],
        [("Xposition", "Yposition", "Zposition", "Zrotation")],
        [[0, 0, 0, 170], [2, 4, -6, -170]],
    )
    p = Player([m], mode="once")
    p.advance(0.5 * FT)
    w = p.world_matrices()[0]
    # The short way from 170 to -170 degrees passes through 180, not 0.
    np.testing.assert_allclose(w[:3, :3], rz(180), atol=1e-12)
    np.testing.assert_allclose(w[:3, 3], [1, 2, -3], atol=1e-12)

    two_axes = make_motion(["j"], [-1], [[0, 0, 0]], [("Xrotation", "Yrotation")],
                           [[0, 0], [90, 0]])
    q = Player([two_axes], mode="once")
    q.advance(0.5 * FT)
    c = math.cos(math.radians(45))
    np.testing.assert_allclose(q.world_matrices()[0, :3, :3],
                               [[1, 0, 0], [0, c, -c], [0, c, c]], atol=1e-12)


def test_interpolated_pose_goes_through_the_hierarchy(walk):
    p = Player([walk])
    p.advance(1.5 * FT)  # Upper 15, Lower -15
    w = p.world_matrices()
    np.testing.assert_allclose(w[1, :3, :3], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(w[1, :3, 3], rz(15) @ [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(p.skin_matrices(), w @ np.linalg.inv(rest_world_matrices(walk)),
                               atol=1e-12)
    snap = Player([walk], interpolate=False)
    snap.advance(1.5 * FT)
    np.testing.assert_array_equal(snap.world_matrices(), frame_world(walk, 1))


def test_crossfade_endpoints(walk, wave):
    p = Player([walk, wave])
    p.advance(FT)
    p.switch(1, crossfade=2 * FT)
    np.testing.assert_allclose(p.world_matrices(), frame_world(walk, 1), atol=1e-12)
    assert p.fading and p.blend_weight() == 0.0
    p.advance(FT)  # halfway: walk at frame 2, wave at frame 1
    assert p.blend_weight() == pytest.approx(0.5)
    upper = p.world_matrices()[0, :3, :3]
    np.testing.assert_allclose(upper, rz((20 + 45) / 2), atol=1e-12)
    p.advance(FT)
    assert not p.fading
    np.testing.assert_allclose(p.world_matrices(), frame_world(wave, 0), atol=1e-12)


def test_crossfade_from_rest(walk, wave):
    p = Player([walk, wave])
    p.rest_pose()
    p.switch(1, crossfade=FT)
    np.testing.assert_allclose(p.world_matrices(), rest_world_matrices(wave), atol=1e-12)
    p.advance(FT)
    np.testing.assert_allclose(p.world_matrices(), frame_world(wave, 1), atol=1e-12)


def test_root_motion_toggle():
    m = make_motion(
        ["hips", "leg"], [-1, 0], [[0, 1, 0], [0, -1, 0]],
        [("Xposition", "Yposition", "Zposition", "Yrotation"), ("Xrotation",)],
        [[0, 1, 0, 0, 0], [5, 1.5, 7, 90, 30]],
    )
    p = Player([m])
    p.advance(FT)
    np.testing.assert_allclose(p.world_matrices()[0, :3, 3], [5, 1.5, 7])
    p.root_motion = False
    w = p.world_matrices()
    np.testing.assert_allclose(w[0, :3, 3], [0, 1.5, 0])  # height kept, X and Z held
    np.testing.assert_allclose(w[0, :3, :3], frame_world(m, 1)[0, :3, :3], atol=1e-12)
    p.advance(0.5 * FT)
    assert p.world_matrices()[0, 0, 3] == 0.0


def test_phase_and_skeleton_check(walk):
    p = Player([walk], phase=0.5)  # half of the 4-frame loop
    assert p.frame == 2
    other = make_motion(["x"], [-1], [[0, 0, 0]], [("Zrotation",)], [[0]])
    with pytest.raises(ValueError, match="motions"):
        Player([walk, other])
    with pytest.raises(ValueError, match="index"):
        Player([walk]).switch(3)


@pytest.mark.parametrize("mode", ["loop", "once", "pingpong"])
def test_degenerate_motions(mode):
    skeleton_only = make_motion(["a", "b"], [-1, 0], [[0, 0, 0], [0, 1, 0]],
                                [("Zrotation",), ("Zrotation",)], np.zeros((0, 2)))
    p = Player([skeleton_only], mode=mode)
    p.advance(FT)
    p.next_frame()
    np.testing.assert_array_equal(p.world_matrices(), rest_world_matrices(skeleton_only))
    single = arm_motion([[30, 0]], FT)
    q = Player([single], mode=mode)
    for _ in range(3):
        q.advance(0.7 * FT)
        assert 0 <= q.frame < 1
        np.testing.assert_allclose(q.world_matrices(), frame_world(single, 0), atol=1e-12)


def test_rest_frame_option(walk):
    p = Player([walk], rest_frame=2)
    np.testing.assert_allclose(p.rest_world, frame_world(walk, 2), atol=1e-12)
    p.advance(2 * FT)
    np.testing.assert_allclose(p.skin_matrices(), np.broadcast_to(np.eye(4), (2, 4, 4)),
                               atol=1e-12)
    p.advance(0.5 * FT)  # between frames, through slerp
    w = p.world_matrices()
    np.testing.assert_allclose(p.skin_matrices(), w @ np.linalg.inv(frame_world(walk, 2)),
                               atol=1e-12)


def test_many_players_posed_together_equal_each_alone(walk, wave):
    from engine.animation.track import compose_poses

    players = [Player([walk, wave], speed=s, phase=ph) for s, ph in
               [(1, 0), (0.5, 0.3), (-1.3, 0.6), (1, 0.1), (2, 0.2), (1, 0.7)]]
    players[1].rest_pose()
    players[2].root_motion = False
    players[3].switch(1, crossfade=0.3)
    players[4].switch(1)
    players[4].advance(0)
    players.append(Player([walk, wave], mode="once", interpolate=False))
    g = np.stack([np.eye(4)] * len(players))
    g[:, :3, 3] = np.arange(3.0 * len(players)).reshape(-1, 3)
    g[:, :3, :3] *= 1.5
    for _ in range(3):
        for p in players:
            p.advance(0.37 * FT)
        for k, (p, s) in enumerate(zip(players, compose_poses(players, g), strict=True)):
            np.testing.assert_allclose(s, g[k] @ p.skin_matrices(), atol=1e-12)
            np.testing.assert_allclose(p.skin_matrices() @ p.rest_world, p.world_matrices(),
                                       atol=1e-12)


def test_interpolated_pose_on_a_deep_tree_matches_the_joint_by_joint_hierarchy():
    from anim_helpers import random_motion

    from engine.animation import pose
    from engine.asset import quat

    rng = np.random.default_rng(11)
    m = random_motion(rng, num_joints=25, num_frames=4, frame_time=FT)
    assert len(pose.hierarchy_levels(m.parents)) >= 5
    p = Player([m], mode="once")
    p.advance(1.3 * FT)
    q0, q1 = pose.local_quaternions(m, 1)[0], pose.local_quaternions(m, 2)[0]
    t0, t1 = pose.local_translations(m, 1)[0], pose.local_translations(m, 2)[0]
    local = pose.compose(quat.to_matrices(quat.slerp(q0, q1, 0.3)), t0 + 0.3 * (t1 - t0))
    np.testing.assert_allclose(p.world_matrices(), pose.hierarchy(m.parents, local), atol=1e-12)
