"""The vectorised world matrices (closed-form Euler matrices, level-batched 3x4
hierarchy) against the plain joint-by-joint composition and the seed's stack."""

from __future__ import annotations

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
    # Angles past +-180 degrees and exactly +-180 (tan of the half angle is huge there).
    m.frames[:] = rng.uniform(-400, 400, m.frames.shape)
    m.frames[0] = 180.0
    m.frames[1] = -180.0
    m.frames[2] = 90.0
    np.testing.assert_allclose(pose.world_matrices(m), _reference(m), rtol=0, atol=1e-12)


def test_world_matrices_over_many_chunks_and_frame_selections(monkeypatch):
    m = random_motion(np.random.default_rng(7), num_joints=14, num_frames=53)
    m.frames[:] = np.random.default_rng(8).uniform(-200, 200, m.frames.shape)
    ref = _reference(m)
    monkeypatch.setattr(pose, "FRAME_CHUNK", 8)  # 6 full chunks and a short one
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


def test_euler_polynomials_are_the_matrix_products():
    rng = np.random.default_rng(5)
    for axes in [(0, 1, 2), (2, 0, 1), (1, 0, 1), (2,), (), (0, 0, 0)]:
        ang = rng.uniform(-3, 3, len(axes))
        val = {("c", q): np.cos(a) for q, a in enumerate(ang)}
        val.update({("s", q): np.sin(a) for q, a in enumerate(ang)})
        got = np.zeros((3, 3))
        for (i, k), terms in pose.euler_polynomials(axes).items():
            got[i, k] = sum(coef * np.prod([val[v] for v in mono]) for mono, coef in
                            terms.items())
        ref = np.eye(3)
        for ax, a in zip(axes, ang, strict=True):
            ref = ref @ pose.axis_rotations(np.array(ax), np.degrees(a))
        np.testing.assert_allclose(got, ref, atol=1e-15, err_msg=str(axes))
