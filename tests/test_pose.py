"""Pose evaluation: local matrices, the vectorised hierarchy, the seed's stack traversal."""

from __future__ import annotations

import math

import numpy as np
import pytest
from anim_helpers import arm_motion, make_motion, random_motion

from engine.animation import pose


@pytest.fixture(params=[0, 1, 2])
def rnd_motion(request):
    return random_motion(np.random.default_rng(request.param), num_joints=12, num_frames=6)


def test_stack_traversal_agrees_with_vectorised(rnd_motion):
    world = pose.world_matrices(rnd_motion)
    for f in range(rnd_motion.num_frames):
        w, inv = pose.world_matrices_stack(rnd_motion, f)
        np.testing.assert_allclose(w, world[f], rtol=0, atol=1e-12)
        err = np.abs(w @ inv - np.eye(4)).max()
        assert err < 1e-12, f"frame {f}: max |W I - 1| = {err:.3g}"


def test_motion_is_frozen_and_world_matrices_are_a_function_of_it(rnd_motion):
    import dataclasses

    w = pose.world_matrices(rnd_motion)
    assert w.shape == (rnd_motion.num_frames, rnd_motion.num_joints, 4, 4)
    assert w.dtype == np.float64
    with pytest.raises(ValueError, match="read-only"):
        rnd_motion.frames[0, 0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        rnd_motion.frames = np.zeros_like(rnd_motion.frames)  # type: ignore[misc]
    source = np.array(rnd_motion.frames)
    edited = dataclasses.replace(rnd_motion, frames=source)
    source[:] = 0.0  # the caller's array: the motion holds its own copy
    np.testing.assert_array_equal(pose.world_matrices(edited), w)
    moved = dataclasses.replace(rnd_motion, frames=rnd_motion.frames + 10.0)
    assert not np.allclose(pose.world_matrices(moved), w)


def test_rotation_order_is_file_order():
    m = make_motion(["a"], [-1], [[0, 0, 0]], [("Xrotation", "Yrotation")], [[90, 90]])
    r = pose.local_matrices(m)[0, 0, :3, :3]
    rx = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    ry = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]])
    np.testing.assert_allclose(r, rx @ ry, atol=1e-15)
    assert not np.allclose(r, ry @ rx)


def test_position_channels_replace_offset_per_axis():
    m = make_motion(
        ["root", "child"],
        [-1, 0],
        [[10, 20, 30], [1, 2, 3]],
        [("Xposition", "Yposition", "Zposition"), ("Zposition", "Xrotation")],
        [[4, 5, 6, 7, 0]],
    )
    t = pose.local_matrices(m)[0, :, :3, 3]
    np.testing.assert_array_equal(t[0], [4, 5, 6])  # all three replace the OFFSET
    np.testing.assert_array_equal(t[1], [1, 2, 7])  # only Z replaced; X, Y keep the OFFSET


def test_rest_pose_is_offsets_only():
    m = make_motion(
        ["root", "child"],
        [-1, 0],
        [[0, 1, 0], [0, 2, 0]],
        [("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"),
         ("Zrotation",)],
        [[5, 5, 5, 30, 40, 50, 60]],
    )
    rest = pose.rest_world_matrices(m)
    np.testing.assert_array_equal(rest[:, :3, :3], np.broadcast_to(np.eye(3), (2, 3, 3)))
    np.testing.assert_array_equal(rest[:, :3, 3], [[0, 1, 0], [0, 3, 0]])
    np.testing.assert_array_equal(pose.rest_world_matrices(m, frame=0), pose.world_matrices(m)[0])


def test_two_bone_arm_closed_form():
    m = arm_motion([[90, 0], [90, 90], [0, -90]])
    w = pose.world_matrices(m)
    # Upper at 90: Lower's origin swings from (1, 0, 0) to (0, 1, 0).
    np.testing.assert_allclose(w[0, 1, :3, 3], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(w[1, 1, :3, :3] @ [1, 0, 0], [-1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(w[2, 1, :3, :3] @ [1, 0, 0], [0, -1, 0], atol=1e-15)


def test_local_matrices_frame_selection(rnd_motion):
    full = pose.local_matrices(rnd_motion)
    np.testing.assert_array_equal(pose.local_matrices(rnd_motion, 2), full[2:3])
    np.testing.assert_array_equal(pose.local_matrices(rnd_motion, slice(1, 4)), full[1:4])
    np.testing.assert_array_equal(pose.local_matrices(rnd_motion, np.array([5, 0])), full[[5, 0]])


def test_rigid_inverse(rnd_motion):
    w = pose.world_matrices(rnd_motion)
    np.testing.assert_allclose(pose.rigid_inverse(w), np.linalg.inv(w), atol=1e-12)


def test_hierarchy_levels_cover_joints(rnd_motion):
    levels = pose.hierarchy_levels(rnd_motion.parents)
    joined = np.sort(np.concatenate(levels))
    np.testing.assert_array_equal(joined, np.arange(rnd_motion.num_joints))
    for d, lv in enumerate(levels[1:], start=1):
        assert set(rnd_motion.parents[lv].tolist()) <= set(levels[d - 1].tolist())


def test_skeleton_without_frames():
    m = make_motion(["a", "b"], [-1, 0], [[0, 0, 0], [0, 1, 0]], [("Zrotation",), ()],
                    np.zeros((0, 1)))
    assert pose.world_matrices(m).shape == (0, 2, 4, 4)
    assert pose.rest_world_matrices(m)[1, 1, 3] == 1.0


# -- an independent float64 reference, for the real CMU file ------------------------------


def _elementary(axis: str, degrees: float) -> np.ndarray:
    """Rodrigues' formula about a unit axis: written independently of engine.animation."""
    k = {"X": np.array([1.0, 0, 0]), "Y": np.array([0, 1.0, 0]), "Z": np.array([0, 0, 1.0])}[axis]
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    a = math.radians(degrees)
    return np.eye(3) + math.sin(a) * kx + (1 - math.cos(a)) * (kx @ kx)


def _reference_positions(motion, frame: int) -> np.ndarray:
    """Joint positions by a recursive walk, one joint at a time."""
    row = motion.frames[frame]
    children = {j: [] for j in range(motion.num_joints)}
    for j, p in enumerate(motion.parents):
        if p >= 0:
            children[int(p)].append(j)
    out = np.zeros((motion.num_joints, 3))

    def walk(j, parent_r, parent_t):
        t = np.array(motion.offsets[j], dtype=float)
        r = np.eye(3)
        for i, name in enumerate(motion.channels[j]):
            v = row[motion.channel_start[j] + i]
            if name.endswith("position"):
                t["XYZ".index(name[0])] = v
            else:
                r = r @ _elementary(name[0], v)
        wr, wt = parent_r @ r, parent_r @ t + parent_t
        out[j] = wt
        for c in children[j]:
            walk(c, wr, wt)

    for j, p in enumerate(motion.parents):
        if p < 0:
            walk(j, np.eye(3), np.zeros(3))
    return out


def test_cmu_world_positions_match_reference(data_dir):
    from engine import load_bvh

    m = load_bvh(data_dir / "bvh" / "cmu_01_01.bvh")
    assert m.num_joints == 31 and m.num_frames == 2752
    w = pose.world_matrices(m)
    for f in (0, 1, 700, 1999, 2751):
        ref = _reference_positions(m, f)
        np.testing.assert_allclose(w[f, :, :3, 3], ref, rtol=0, atol=1e-9, err_msg=f"frame {f}")
    w_stack, inv = pose.world_matrices_stack(m, 1234)
    np.testing.assert_allclose(w_stack, w[1234], atol=1e-12)
    assert np.abs(w_stack @ inv - np.eye(4)).max() < 1e-12


def test_stack_increments_telescope(rnd_motion):
    # v_3 = M_L(2->3) M_L(1->2) M_L(0->1) v_0 is W_3 W_0^-1 v_0: the product telescopes.
    acc = np.eye(4)
    for f in range(1, 4):
        acc = pose.stack_increments(rnd_motion, f - 1, f) @ acc
    w = pose.world_matrices(rnd_motion)
    np.testing.assert_allclose(acc, w[3] @ np.linalg.inv(w[0]), atol=1e-11)


def test_local_rotations_match_per_joint_products(rnd_motion):
    rot = pose.local_rotations(rnd_motion)
    for f in range(rnd_motion.num_frames):
        for j, chans in enumerate(rnd_motion.channels):
            ref = np.eye(3)
            for i, name in enumerate(chans):
                if name.endswith("rotation"):
                    v = rnd_motion.frames[f, rnd_motion.channel_start[j] + i]
                    ref = ref @ _elementary(name[0], v)
            np.testing.assert_allclose(rot[f, j], ref, atol=1e-14, err_msg=f"{f}, {j}")
    simple = pose.axis_rotations(np.array([[0, 1, 2]]), np.array([[30.0, 40.0, 50.0]]))[0]
    np.testing.assert_allclose(simple[0] @ simple[1] @ simple[2],
                               _elementary("X", 30) @ _elementary("Y", 40) @ _elementary("Z", 50),
                               atol=1e-15)


def test_local_quaternions_are_the_local_rotations(rnd_motion):
    from engine.asset import quat

    q = pose.local_quaternions(rnd_motion)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-14)
    np.testing.assert_allclose(quat.to_matrices(q), pose.local_rotations(rnd_motion), atol=1e-14)
    # and the Hamilton product of the joint's single-axis quaternions, in file order
    for f in range(rnd_motion.num_frames):
        for j, chans in enumerate(rnd_motion.channels):
            ref = np.array([1.0, 0.0, 0.0, 0.0])
            for i, name in enumerate(chans):
                if name.endswith("rotation"):
                    half = math.radians(rnd_motion.frames[f, rnd_motion.channel_start[j] + i]) / 2
                    axis = np.zeros(4)
                    axis[0], axis[1 + "XYZ".index(name[0])] = math.cos(half), math.sin(half)
                    ref = quat.multiply(ref, axis)
            np.testing.assert_allclose(q[f, j], ref, atol=1e-15, err_msg=f"{f}, {j}")
