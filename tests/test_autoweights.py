"""Automatic (bone heat) weights: seams closed, sums to 1, nothing from the far side."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from anim_helpers import make_motion
from test_weighted import make_model

from engine.animation.pose import rest_world_matrices, world_matrices
from engine.skinning.autoweights import auto_weights, bone_segments, seam_gap
from engine.skinning.weighted import WeightedSkinner, build_weighted_layout


def seamed_tube(n_along: int = 31, n_around: int = 12, radius: float = 0.25,
                length: float = 3.0):
    """An unsegmented tube along x with a uv seam: the ring's first column is duplicated
    (same positions, different vertices), as exporters write a cylinder's uv seam."""
    x = np.linspace(0.0, length, n_along)
    a = np.linspace(0.0, 2 * np.pi, n_around + 1)  # last column = first, a seam
    X, A = np.meshgrid(x, a, indexing="ij")
    p = np.stack([X, radius * np.cos(A), radius * np.sin(A)], -1).reshape(-1, 3)
    p[:, 1:][np.abs(p[:, 1:]) < 1e-12] = 0.0
    cols = n_around + 1
    tris = []
    for i in range(n_along - 1):
        for j in range(n_around):
            a0, a1 = i * cols + j, i * cols + j + 1
            b0, b1 = a0 + cols, a1 + cols
            tris += [(a0, a1, b1), (a0, b1, b0)]
    n = np.c_[np.zeros(len(p)), p[:, 1:] / radius]
    # the seam column's copy: exactly the same position (cos/sin of 2 pi rounded to 0)
    p[n_around::cols] = p[0::cols]
    return make_model(p, np.array(tris), n)


def chain_motion(frames):
    """Three joints along +x, 1 unit apart, Z rotations, an End Site 1 unit further."""
    m = make_motion(["A", "B", "C"], [-1, 0, 1], [[0, 0, 0], [1, 0, 0], [1, 0, 0]],
                    [("Zrotation",), ("Zrotation",), ("Zrotation",)], frames)
    return dataclasses.replace(m, end_site_parents=np.array([2], np.int32),
                               end_site_offsets=np.array([[1.0, 0.0, 0.0]]))


def skin_palettes(motion, frames) -> np.ndarray:
    """(F, J + 1, 4, 4) float32 ``W_j W_rest_j^-1`` (static slot identity)."""
    w = world_matrices(motion)[frames]
    rest_inv = np.linalg.inv(rest_world_matrices(motion))
    pal = np.tile(np.eye(4), (len(frames), motion.num_joints + 1, 1, 1))
    pal[:, :-1] = w @ rest_inv
    return pal.astype(np.float32)


def test_bone_segments_belong_to_the_joint_that_moves_them():
    m = chain_motion([[0, 0, 0]])
    a, b, owner = bone_segments(m)
    assert owner.tolist() == [0, 1, 2]
    np.testing.assert_allclose(a, [[0, 0, 0], [1, 0, 0], [2, 0, 0]])
    np.testing.assert_allclose(b, [[1, 0, 0], [2, 0, 0], [3, 0, 0]])


def test_unsegmented_tube_weights_blend_and_seam_stays_closed():
    model = seamed_tube()
    motion = chain_motion([[0, 0, 0], [30, -50, 40], [-20, 80, -60]])
    joints, weights = auto_weights(model, motion)
    np.testing.assert_allclose(weights.sum(1), 1.0, atol=1e-9)
    assert (weights >= 0).all()
    x = model.positions[:, 0]
    dominant = joints[np.arange(len(x)), np.argmax(weights, 1)]
    # each bone dominates its own segment's middle, and joints blend
    assert (dominant[np.abs(x - 0.5) < 0.2] == 0).all()
    assert (dominant[np.abs(x - 1.5) < 0.2] == 1).all()
    assert (dominant[np.abs(x - 2.5) < 0.2] == 2).all()
    at_joint = np.abs(x - 1.0) < 0.05
    w_b = np.where(joints == 1, weights, 0).sum(1)
    w_a = np.where(joints == 0, weights, 0).sum(1)
    assert (w_a[at_joint] > 0.2).all() and (w_b[at_joint] > 0.2).all()
    # the far end never hears of bone A
    assert w_a[x > 2.2].max() == 0.0
    layout = build_weighted_layout(model, joints, weights, motion.num_joints)
    pal = skin_palettes(motion, [1, 2])
    sk = WeightedSkinner(layout, 2, "lbs")
    sk.skin(pal)
    assert seam_gap(model.positions, sk.positions) <= 1e-6
    dq = WeightedSkinner(layout, 2, "dqs")
    dq.skin(pal)
    assert seam_gap(model.positions, dq.positions) <= 1e-6
    # coincident vertices get identical weights
    assert np.array_equal(weights[0::13], weights[12::13])


def test_seam_gap_sees_an_open_seam():
    model = seamed_tube(5, 6)
    moved = model.positions.astype(np.float64).copy()
    moved[6] += (0.0, 0.01, 0.0)  # open the seam at one vertex
    assert seam_gap(model.positions, moved) == pytest.approx(
        0.01 / np.ptp(moved, axis=0).max(), rel=1e-6)
    assert seam_gap(model.positions, model.positions) == 0.0


@pytest.fixture(scope="module")
def demo():
    from engine.demo import build_demo

    return build_demo(detail=0.4)


def test_demo_characters_seams_closed_and_no_far_side_weights(demo):
    motion = demo.motions["walk"]
    names = motion.joint_names
    right_leg = {names.index(n) for n in ("RightUpLeg", "RightLeg", "RightFoot",
                                           "RightToeBase")}
    left_leg = {names.index(n) for n in ("LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase")}
    frames = [0, motion.num_frames // 3, 2 * motion.num_frames // 3]
    pal = skin_palettes(motion, frames)
    for name in ("alex", "bea", "chen", "dara"):
        model = demo.models[name]
        joints, weights = auto_weights(model, motion)
        np.testing.assert_allclose(weights.sum(1), 1.0, atol=1e-9)
        used = weights > 0
        for group, far in (("LeftHand", right_leg | left_leg), ("RightHand", right_leg),
                           ("LeftFoot", right_leg), ("RightFoot", left_leg)):
            tris = model.groups[group]
            verts = np.unique(model.triangles[tris])
            bad = np.isin(joints[verts], list(far)) & used[verts]
            assert not bad.any(), group
        # a group's own bone dominates inside it: along the middle of its bone
        a, b, owner = bone_segments(motion)
        for group in ("LeftForeArm", "RightLeg", "LeftUpLeg", "RightArm"):
            verts = np.unique(model.triangles[model.groups[group]])
            own = names.index(group)
            k = int(np.flatnonzero(owner == own)[0])
            ab = b[k] - a[k]
            t = (model.positions[verts] - a[k]) @ ab / (ab @ ab)
            inside = (t > 0.3) & (t < 0.7)
            assert inside.sum() >= 4, group
            w_own = np.where(joints[verts] == own, weights[verts], 0).sum(1)
            assert (w_own[inside] > 0.5).all(), group
            assert (w_own < 1).any(), group  # and it blends somewhere (its ends)
        layout = build_weighted_layout(model, joints, weights, motion.num_joints)
        sk = WeightedSkinner(layout, len(frames), "lbs")
        sk.skin(pal)
        assert seam_gap(model.positions, sk.positions) <= 1e-6
