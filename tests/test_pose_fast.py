"""The one posing route (quaternions, a level-batched hierarchy) against the plain
joint-by-joint composition and the seed's stack; the crowd composer against each
player alone."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from anim_helpers import make_motion, random_motion

from engine.animation import pose


def _reference(motion, frames=None):
    return pose.hierarchy(motion.parents, pose.local_matrices(motion, frames))


@pytest.mark.parametrize("seed", range(6))
def test_world_matrices_equal_the_joint_by_joint_hierarchy(seed):
    rng = np.random.default_rng(seed)
    m = random_motion(rng, num_joints=int(rng.integers(2, 30)), num_frames=7)
    # Angles past +-180 degrees and exactly +-180 and 90.
    frames = rng.uniform(-400, 400, m.frames.shape)
    frames[0], frames[1], frames[2] = 180.0, -180.0, 90.0
    m = dataclasses.replace(m, frames=frames)
    np.testing.assert_allclose(pose.world_matrices(m), _reference(m), rtol=0, atol=1e-12)


def test_world_matrices_over_many_chunks_and_frame_selections(monkeypatch):
    m = random_motion(np.random.default_rng(7), num_joints=14, num_frames=53)
    m = dataclasses.replace(m, frames=np.random.default_rng(8).uniform(-200, 200, m.frames.shape))
    ref = _reference(m)
    monkeypatch.setattr(pose, "CHUNK_BYTES", 8 * 14 * 128)  # 6 full chunks and a short one
    np.testing.assert_allclose(pose.world_matrices(m), ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(pose.world_matrices(m, 5), ref[5:6], rtol=0, atol=1e-12)
    np.testing.assert_allclose(pose.world_matrices(m, slice(3, 30)), ref[3:30], atol=1e-12)
    np.testing.assert_allclose(pose.world_matrices(m, np.array([52, 0])), ref[[52, 0]],
                               atol=1e-12)
    assert np.all(pose.world_matrices(m)[..., 3, :] == [0.0, 0.0, 0.0, 1.0])


def test_orders_scattered_through_the_levels_and_repeated_axes():
    # Two rotation orders alternating joint by joint (each order's joints are not one
    # run in level order), a repeated axis, a single rotation and a joint without any.
    chans = [("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"),
             ("Xrotation", "Yrotation", "Zrotation"), ("Zrotation", "Xrotation", "Yrotation"),
             ("Xrotation", "Yrotation", "Zrotation"), ("Zrotation", "Xrotation", "Zrotation"),
             ("Yrotation",), (), ("Zrotation", "Xrotation", "Yrotation")]
    parents = [-1, 0, 0, 1, 2, 3, 4, 5]
    rng = np.random.default_rng(3)
    nch = sum(len(c) for c in chans)
    m = make_motion([f"j{j}" for j in range(8)], parents, rng.normal(size=(8, 3)), chans,
                    rng.uniform(-360, 360, (9, nch)))
    np.testing.assert_allclose(pose.world_matrices(m), _reference(m), rtol=0, atol=1e-12)
    for f in range(m.num_frames):
        w, _ = pose.world_matrices_stack(m, f)
        np.testing.assert_allclose(pose.world_matrices(m)[f], w, rtol=0, atol=1e-12)


# -- the per-frame crowd path: slerp_rows, rotations_into, compose_poses -------------------


def _unit(rng, shape):
    q = rng.normal(size=shape + (4,))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def test_slerp_rows_and_rotations_into_equal_the_reference_forms():
    from engine.asset import quat

    rng = np.random.default_rng(1)
    q0, q1 = _unit(rng, (7, 5)), _unit(rng, (7, 5))
    q1[0] = q0[0]  # equal rotations: the weights' limit
    q1[1] = -q0[1]  # the same rotation, other sign: the short way is no motion
    q1[2, 0] = q0[2, 0] + 1e-13
    q1[2, 0] /= np.linalg.norm(q1[2, 0])
    t = rng.random((7, 1))
    t[3], t[4] = 0.0, 1.0
    got = quat.slerp_rows(np.stack([q0, q1]), t)
    np.testing.assert_allclose(got, quat.slerp(q0, q1, t), rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[1], q0[1], atol=1e-12)
    out = np.full((7, 5, 4, 4), np.nan)
    quat.rotations_into(q0, out[..., :3, :3])  # into the rotation block of 4x4 matrices
    np.testing.assert_allclose(out[..., :3, :3], quat.to_matrices(q0), rtol=0, atol=1e-15)
    assert np.all(np.isnan(out[..., 3, :])) and np.all(np.isnan(out[..., :3, 3]))


def _skeleton_motions(seed, count=3):
    """``count`` motions of one random skeleton (same tree, different frames)."""
    rng = np.random.default_rng(seed)
    base = random_motion(rng, num_joints=11, num_frames=5)
    out = []
    for k in range(count):
        frames = rng.uniform(-120, 120, (4 + 3 * k, base.num_channels))
        out.append(make_motion(base.joint_names, base.parents, base.offsets, base.channels,
                               frames, frame_time=0.05, source=f"<m{k}>"))
    return out


def test_composed_poses_equal_each_player_alone():
    from engine.animation.clock import Player
    from engine.animation.track import compose_poses

    motions = _skeleton_motions(2)
    players = []
    for k, (speed, phase, mode) in enumerate([(1, 0.0, "loop"), (0.7, 0.35, "once"),
                                              (-1.3, 0.6, "loop"), (1, 0.2, "pingpong"),
                                              (2.1, 0.9, "loop"), (1, 0.0, "once")]):
        p = Player(motions, speed=speed, phase=phase, mode=mode)
        p.switch(k % 3)
        p.advance(0)  # leave the switch's rest pose
        players.append(p)
    players[2].root_motion = False
    players[3].interpolate = False
    rng = np.random.default_rng(4)
    g = np.stack([np.eye(4)] * len(players))
    g[:, :3, :3] = [pose.axis_rotations(np.array(1), a) * s for a, s in
                    zip(rng.uniform(-180, 180, 6), rng.uniform(0.5, 2, 6), strict=True)]
    g[:, :3, 3] = rng.normal(size=(6, 3))
    whole_seen = between_seen = 0
    for step in range(7):
        for p in players:
            p.advance(0.05 * (0.37 if step % 3 else 1.0))
        weights = [p.sample_frames()[2] for p in players]
        whole_seen += sum(w == 0.0 for w in weights)
        between_seen += sum(w != 0.0 for w in weights)
        got = compose_poses(players, g)
        for k, p in enumerate(players):
            np.testing.assert_allclose(got[k], g[k] @ p.skin_matrices(), rtol=0, atol=1e-12,
                                       err_msg=f"step {step}, player {k}")
    assert whole_seen and between_seen


def test_composed_poses_with_a_rest_frame_rest_pose():
    # A rest frame with rotations: W_rest^-1 is no translation.
    from engine.animation.clock import Player
    from engine.animation.track import compose_poses

    motions = _skeleton_motions(5, count=2)
    players = [Player(motions, rest_frame=1, phase=ph) for ph in (0.1, 0.55)]
    players[1].switch(1)
    players[1].advance(0.013)
    assert not np.allclose(players[0].rest_world[:, :3, :3], np.eye(3))
    g = np.stack([np.eye(4), np.diag([2.0, 2.0, 2.0, 1.0])])
    got = compose_poses(players, g)
    for k, p in enumerate(players):
        np.testing.assert_allclose(got[k], g[k] @ p.skin_matrices(), rtol=0, atol=1e-12)


def test_composed_poses_of_different_skeletons_in_one_call():
    from engine.animation.clock import Player
    from engine.animation.track import compose_poses

    a = _skeleton_motions(1, count=1)[0]
    b = random_motion(np.random.default_rng(9), num_joints=5, num_frames=3)
    players = [Player([a], phase=0.3), Player([b], phase=0.45), Player([a], phase=0.8)]
    g = np.stack([np.eye(4)] * 3)
    g[:, :3, 3] = [[1, 0, 0], [0, 2, 0], [0, 0, 3]]
    got = compose_poses(players, g)
    assert [x.shape[0] for x in got] == [11, 5, 11]
    for k, p in enumerate(players):
        np.testing.assert_allclose(got[k], g[k] @ p.skin_matrices(), rtol=0, atol=1e-12)


def test_scene_absolute_palettes_follow_every_change():
    """Batches interleaved in the scene's order, players at rest, fading, switching to
    motions the bank has not seen yet, placements moved: every palette row stays
    ``G · W · W_rest^-1`` of its character (float64 before the float32 write)."""
    from anim_helpers import segmented_model

    from engine.scene import Placement, Scene

    motions = _skeleton_motions(3, count=3)
    names = motions[0].joint_names
    models = [segmented_model([((names[j],), [[[0, 0, 0], [1, 0, 0], [0, 1, 0]]])])
              for j in (0, 3)]
    scene = Scene()
    chars = [scene.add_character(models[i % 2], motions[:1] if i == 0 else motions,
                                 Placement((i, 0, 0), (0, 20 * i, 0)), phase=0.13 * i)
             for i in range(6)]
    batches = scene.batches()
    assert [len(b.characters) for b in batches] == [3, 3]
    for step in range(8):
        if step == 1:
            chars[1].player.rest_pose()
        if step == 2:
            chars[3].player.switch(2, crossfade=0.1)
            chars[5].player.switch(1)
        if step == 3:
            chars[4].placement = Placement((9, 1, 0), (10, 0, 0), 2.0)
        if step == 5:
            chars[1].player.play()
        scene.advance(0.05 * 0.41)
        for b in batches:
            pal = b.palettes()
            nj = b.layout.num_joints
            for i, c in enumerate(b.characters):
                want = c.G @ c.player.skin_matrices()
                np.testing.assert_allclose(pal[i, :nj], want.astype(np.float32), rtol=0,
                                           atol=1e-5, err_msg=f"step {step}, {c.name}")
                np.testing.assert_array_equal(pal[i, nj], c.G.astype(np.float32))


def test_composed_poses_of_tracks_with_different_rest_positions():
    # One tree, different OFFSETs per motion: the rest pose is per track.
    from engine.animation.clock import Player
    from engine.animation.track import compose_poses

    base = _skeleton_motions(6, count=2)
    shifted = make_motion(base[1].joint_names, base[1].parents, base[1].offsets * 1.5 + 0.25,
                          base[1].channels, base[1].frames, frame_time=0.05)
    players = [Player([base[0], shifted], phase=ph, mode=md) for ph, md in
               [(0.3, "loop"), (0.7, "loop"), (0.99, "loop"), (0.5, "once")]]
    for p in players[1:3]:
        p.switch(1)
        p.advance(0.0)  # leaves the switch's rest pose
    players[1].advance(0.013)
    players[2].advance(0.33)  # frame 6.6 of 7: blends the last frame into the first
    assert players[2].sample_frames()[:2] == (players[2].track.num_frames - 1, 0)
    g = np.stack([np.eye(4)] * 4)
    g[:, :3, 3] = np.arange(12.0).reshape(4, 3)
    got = compose_poses(players, g)
    for k, p in enumerate(players):
        assert p.sample_frames()[2] != 0.0
        np.testing.assert_allclose(got[k], g[k] @ p.skin_matrices(), rtol=0, atol=1e-12)
