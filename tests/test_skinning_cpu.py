"""The numpy CPU skinning path: closed form, float64 reference, incremental vs absolute."""

from __future__ import annotations

import numpy as np
import pytest
from anim_helpers import make_motion, random_mesh_for, random_motion, segmented_model

from engine.animation.binding import bind
from engine.animation.pose import rest_world_matrices, world_matrices
from engine.scene import CpuSceneSkinner, Placement, Scene
from engine.skinning.cpu import CpuSkinner, skin
from engine.skinning.layout import build_layout
from engine.skinning.palette import absolute_palette, incremental_palette, normal_matrices


def arm_zx(frames):
    """Two bones along +X, each with Z then X rotation channels."""
    return make_motion(
        ["Upper", "Lower"], [-1, 0], [[0, 0, 0], [1, 0, 0]],
        [("Zrotation", "Xrotation"), ("Zrotation", "Xrotation")], frames,
    )


def arm_mesh():
    upper = [[[0.2, 0, 0], [0.8, 0, 0], [0.5, 0.3, 0]]]
    lower = [[[1.2, 0, 0], [1.8, 0, 0], [1.5, 0.3, 0]]]
    return segmented_model([(("Upper",), upper), (("Lower",), lower), (("base",), upper)])


def skinned(model, motion, frame, G=None):
    G = np.eye(4) if G is None else G
    with pytest.warns(UserWarning):  # 'base' stays rigid
        b = bind(model, motion)
    lay = build_layout(model, b.triangle_slot, b.num_joints)
    w = world_matrices(motion)[frame]
    pal = absolute_palette(G, w @ np.linalg.inv(rest_world_matrices(motion)))
    p, n = skin(lay, pal)
    # Back in the model's vertex order (triangle corners), for closed-form checks.
    order = lay.triangles.reshape(-1)
    return p[order], n[order]


def test_two_bone_arm_closed_form():
    model, motion = arm_mesh(), arm_zx([[90, 0, 0, 90]])
    p, n = skinned(model, motion, 0)
    # Upper: Rz(90) about the origin, (x, y) -> (-y, x).
    np.testing.assert_allclose(p[0:3], [[0, 0.2, 0], [0, 0.8, 0], [-0.3, 0.5, 0]], atol=1e-6)
    np.testing.assert_allclose(n[0:3], [[0, 0, 1]] * 3, atol=1e-6)
    # Lower: Rz(90) · T(1,0,0) · Rx(90) · T(-1,0,0): (1.5, 0.3, 0) -> (0, 1.5, 0.3),
    # and its normal +Z -> -Y (Rx) -> +X (Rz).
    np.testing.assert_allclose(p[3:6], [[0, 1.2, 0], [0, 1.8, 0], [0, 1.5, 0.3]], atol=1e-6)
    np.testing.assert_allclose(n[3:6], [[1, 0, 0]] * 3, atol=1e-6)
    # The unbound 'base' triangle stays where it was modelled.
    np.testing.assert_allclose(p[6:9], model.positions[6:9], atol=1e-6)


def test_placement_moves_rotates_and_scales():
    model, motion = arm_mesh(), arm_zx([[90, 0, 0, 90]])
    G = Placement(position=(10, 0, -5), rotation=(0, 90, 0), scale=2.0).matrix()
    p, n = skinned(model, motion, 0, G)
    p0, n0 = skinned(model, motion, 0)
    np.testing.assert_allclose(p, p0 @ G[:3, :3].T + G[:3, 3], atol=1e-5)
    np.testing.assert_allclose(n, n0 @ (G[:3, :3] / 2).T, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-6)


def reference_absolute(layout, G, world, rest):
    """float64, vertex by vertex through the slot index."""
    pal = np.concatenate([G @ world @ np.linalg.inv(rest), G[None]])
    m = pal[layout.bone_index]
    p = layout.rest_positions.astype(np.float64)
    pos = np.einsum("vij,vj->vi", m[:, :3, :3], p) + m[:, :3, 3]
    nrm = np.einsum("vij,vj->vi", m[:, :3, :3], layout.rest_normals.astype(np.float64))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    return pos, nrm


def test_multi_instance_matches_float64_reference():
    rng = np.random.default_rng(4)
    motion = random_motion(rng, num_joints=10, num_frames=4)
    model = random_mesh_for(motion, rng)
    scene = Scene()
    placements = [Placement((0, 0, 0)), Placement((5, 1, -3), (10, 20, 30), 1.5),
                  Placement((-7, 0, 2), (0, -90, 0), 0.5)]
    with pytest.warns(UserWarning, match="props"):
        for i, pl in enumerate(placements):
            scene.add_character(model, [motion], pl, phase=i / 4)
    (batch,) = scene.batches()
    assert batch.num_instances == 3
    sk = CpuSceneSkinner(scene)
    extent = scene.extent()
    for _ in range(3):
        (res,) = sk.skin("absolute")
        pos, nrm = res.positions, res.normals
        for i, ch in enumerate(batch.characters):
            rp, rn = reference_absolute(batch.layout, ch.G, ch.world_matrices(),
                                        rest_world_matrices(motion))
            err = np.abs(pos[i] - rp).max() / extent
            assert err < 1e-6, f"instance {i}: position error {err:.3g} of the extent"
            assert np.abs(nrm[i] - rn).max() < 1e-5
        scene.advance(motion.frame_time)


def test_incremental_agrees_with_absolute_at_frame_one():
    rng = np.random.default_rng(5)
    motion = random_motion(rng, num_joints=8, num_frames=3)
    model = random_mesh_for(motion, rng, extra_groups=())
    scene = Scene()
    scene.add_character(model, [motion], Placement((1, 2, 3), (30, 0, 0), 1.0))
    scene.advance(motion.frame_time)  # frame 1
    inc = CpuSceneSkinner(scene)
    (i,) = inc.skin("incremental")  # rest -> frame 1 in one increment
    (a,) = CpuSceneSkinner(scene).skin("absolute")
    p_inc, n_inc, p_abs, n_abs = i.positions, i.normals, a.positions, a.normals
    np.testing.assert_allclose(p_inc, p_abs, atol=1e-5 * scene.extent())
    np.testing.assert_allclose(n_inc, n_abs, atol=1e-5)


@pytest.mark.slow
def test_incremental_drift_over_10000_frames(data_dir):
    from engine import load_bvh

    motion = load_bvh(data_dir / "bvh" / "cmu_01_01.bvh")
    rng = np.random.default_rng(6)
    model = random_mesh_for(motion, rng, tris_per_joint=2, extra_groups=())
    scene = Scene()
    ch = scene.add_character(model, [motion], Placement((20, 0, 10), (0, 35, 0)))
    # The seed's pure form, and the default one that re-anchors from the rest pose.
    inc, ab = CpuSceneSkinner(scene, reanchor_every=None), CpuSceneSkinner(scene)
    anchored = CpuSceneSkinner(scene)
    extent = scene.extent()
    worst_anchored = 0.0
    for f in range(10_000):
        scene.advance(motion.frame_time)
        inc.skin("incremental")
        (an,) = anchored.skin("incremental")
        if f % 97 == 0 or f > 9_900:
            (a,) = ab.skin("absolute")
            worst_anchored = max(worst_anchored,
                                 float(np.abs(an.positions - a.positions).max()) / extent)
    (i,) = inc.outputs()
    (a,) = ab.skin("absolute")
    p_inc, n_inc, p_abs, n_abs = i.positions, i.normals, a.positions, a.normals
    drift = float(np.abs(p_inc - p_abs).max()) / extent
    ndrift = float(np.abs(n_inc - n_abs).max())
    # Incremental float32 playback accumulates rounding; the absolute form does not.
    assert 0 < drift < 1e-3, f"incremental drift after 10,000 frames: {drift:.3g} of the extent"
    assert ndrift < 1e-2, f"incremental normal drift after 10,000 frames: {ndrift:.3g}"
    # Re-anchored every REANCHOR_EVERY frames and at every loop wrap, it stays bounded.
    assert worst_anchored < 1e-5 and worst_anchored < drift / 10, (worst_anchored, drift)
    rp, rn = reference_absolute(ch.layout, ch.G, ch.world_matrices(), rest_world_matrices(motion))
    # Exact to float32 rounding of the coordinates (a few ulps of the largest one).
    ulps = float(np.abs(p_abs[0] - rp).max()) / (np.finfo(np.float32).eps * np.abs(rp).max())
    assert ulps < 8, f"absolute after 10,000 frames: off by {ulps:.2f} float32 ulps"
    assert np.abs(n_abs[0] - rn).max() < 1e-6


def test_palette_forms_static_slot():
    motion = random_motion(np.random.default_rng(7), num_joints=4, num_frames=2)
    G = Placement((1, 2, 3), (10, 20, 30), 2.0).matrix()
    w, rest = world_matrices(motion), rest_world_matrices(motion)
    pal = absolute_palette(G, w[1] @ np.linalg.inv(rest))
    assert pal.shape == (5, 4, 4) and pal.dtype == np.float32
    np.testing.assert_allclose(pal[4], G, rtol=1e-7)
    inc = incremental_palette(G, w[1], np.linalg.inv(w[0]))
    np.testing.assert_allclose(inc[4], np.eye(4), atol=1e-6)
    np.testing.assert_allclose(inc[:4], (G @ w[1] @ np.linalg.inv(w[0]) @ np.linalg.inv(G)),
                               atol=1e-5)
    nm = normal_matrices(pal)
    np.testing.assert_allclose(nm[4], G[:3, :3] / 2, atol=1e-6)
    with pytest.raises(ValueError, match="out"):
        absolute_palette(G, w[1], out=np.zeros((4, 4, 4), np.float32))


def test_skinner_checks_and_no_reallocation():
    motion = random_motion(np.random.default_rng(8), num_joints=3, num_frames=2)
    model = random_mesh_for(motion, np.random.default_rng(9), extra_groups=())
    b = bind(model, motion)
    lay = build_layout(model, b.triangle_slot, b.num_joints)
    sk = CpuSkinner(lay, 2)
    assert sk.vertices.shape == (2, lay.num_vertices, 6)
    assert np.shares_memory(sk.positions, sk.vertices)
    buf = sk.vertices
    pal = np.tile(np.eye(4, dtype=np.float32), (2, lay.num_slots, 1, 1))
    sk.absolute(pal)
    assert sk.vertices is buf
    np.testing.assert_array_equal(sk.positions[1], lay.rest_positions)
    np.testing.assert_array_equal(sk.normals[0], lay.rest_normals)
    with pytest.raises(ValueError, match="palettes"):
        sk.absolute(pal[:1])
    with pytest.raises(ValueError, match="palettes"):
        sk.absolute(pal.astype(np.float64))
