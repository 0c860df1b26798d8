"""Bone meshes for a BVH on its own: groups named after joints, closed, wound outward."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from engine.animation.autobind import bone_segments, nearest_segment
from engine.animation.units import scale_motion
from engine.demo.bonemesh import RADIUS_FRACTION, bone_mesh, bone_mesh_scene


@pytest.fixture(scope="module")
def cmu(data_dir):
    return engine.load_bvh(data_dir / "bvh" / "cmu_01_01.bvh")


@pytest.fixture(scope="module")
def mixamo(data_dir):
    return engine.load_bvh(data_dir / "bvh" / "mixamo_freebvh.bvh")


def _edges(tri: np.ndarray) -> np.ndarray:
    return np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])


@pytest.mark.parametrize("which", ["cmu", "mixamo"])
def test_one_group_per_joint_named_exactly(which, request):
    motion = request.getfixturevalue(which)
    model = bone_mesh(motion)
    assert list(model.groups) == list(motion.joint_names)
    assert all(len(idx) > 0 for idx in model.groups.values())
    binding = engine.animation.bind(model, motion)
    assert binding.unbound == [] and binding.how == {n: "exact" for n in motion.joint_names}


def test_closed_every_edge_in_exactly_two_triangles(cmu):
    tri = bone_mesh(cmu).triangles.astype(np.int64)
    directed = _edges(tri)
    # Each directed edge once and its reverse once: closed and consistently wound.
    keys = directed[:, 0] * (tri.max() + 1) + directed[:, 1]
    rev = directed[:, 1] * (tri.max() + 1) + directed[:, 0]
    assert len(np.unique(keys)) == len(keys)
    assert np.array_equal(np.sort(keys), np.sort(rev))
    undirected = np.sort(directed, axis=1)
    _, counts = np.unique(undirected, axis=0, return_counts=True)
    assert set(counts.tolist()) == {2}


def test_normals_point_outward(cmu):
    model = bone_mesh(cmu)
    p = model.positions.astype(np.float64)
    tri = model.triangles.astype(np.int64)
    face = np.cross(p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]])
    centroid = p[tri].mean(axis=1)
    # Away from its own bones: from the nearest point of the segments (and the
    # joint) of the triangle's group.
    a, b, joint = bone_segments(cmu)
    joints = engine.animation.rest_world_matrices(cmu)[:, :3, 3]
    for j, name in enumerate(cmu.joint_names):
        idx = model.groups[name]
        sa = np.concatenate([a[joint == j], joints[j:j + 1]])
        sb = np.concatenate([b[joint == j], joints[j:j + 1]])
        c = centroid[idx]
        k = nearest_segment(c, sa, sb)
        d = sb[k] - sa[k]
        t = np.clip(np.einsum("ij,ij->i", c - sa[k], d) / np.maximum(
            np.einsum("ij,ij->i", d, d), 1e-300), 0, 1)
        out = c - (sa[k] + t[:, None] * d)
        assert np.all(np.einsum("ij,ij->i", face[idx], out) > 0), name
    # Vertex normals agree with their faces.
    n = model.normals.astype(np.float64)
    for k in range(3):
        assert np.all(np.einsum("ij,ij->i", n[tri[:, k]], face) > 0)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)


def test_radius_follows_skeleton_size(cmu):
    small = bone_mesh(cmu)
    big = bone_mesh(scale_motion(cmu, 10.0))
    np.testing.assert_allclose(big.positions, small.positions * 10.0, rtol=1e-5, atol=1e-4)
    # One bone 100 units long: radius 2.5 % of it, a ball of 1.35 x that at
    # the joint, the capsule thinning to 0.45 x at the End Site.
    motion = engine.parse_bvh("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 0\nEnd Site\n{\n"
                              "OFFSET 0 100 0\n}\n}\nMOTION\nFrames: 0\nFrame Time: 0.1\n")
    p = bone_mesh(motion).positions.astype(np.float64)
    r = RADIUS_FRACTION * 100.0
    assert np.abs(p[:, 0]).max() == pytest.approx(1.35 * r, rel=1e-3)
    assert p[:, 1].max() == pytest.approx(100.0 + 0.45 * r, rel=1e-3)
    p = bone_mesh(motion, radius=4.0).positions.astype(np.float64)
    assert np.abs(p[:, 2]).max() == pytest.approx(1.35 * 4.0, rel=1e-3)


def test_bad_radius():
    motion = engine.parse_bvh("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 0\n}\n"
                              "MOTION\nFrames: 0\nFrame Time: 0.1\n")
    assert bone_mesh(motion).num_triangles > 0  # a lone joint: just its ball
    with pytest.raises(ValueError, match="radius"):
        bone_mesh(motion, radius=0.0)


def test_bvh_alone_plays_on_a_bone_mesh_through_the_scene_arguments(data_dir):
    import argparse

    from engine.commands._scene_args import add_scene_arguments, scene_from_args

    parser = argparse.ArgumentParser()
    add_scene_arguments(parser)
    scene = scene_from_args(parser.parse_args([str(data_dir / "bvh" / "cmu_01_01.bvh")]))
    (ch,) = scene.characters
    assert ch.binding.unbound == [] and np.all(ch.binding.triangles_per_slot()[-1] == 0)
    # CMU's unit is no known one: unit_scale auto brings it to a person's height
    from engine.animation.units import HUMAN_HEIGHT, rest_height

    assert ch.unit_scale * rest_height(ch.motions[0]) == pytest.approx(HUMAN_HEIGHT)


def test_bone_mesh_scene_groups_motions_by_skeleton(cmu, mixamo):
    scene = bone_mesh_scene([cmu, mixamo, cmu], unit_scale=1.0)
    assert [len(c.motions) for c in scene.characters] == [2, 1]
    xs = [c.G[0, 3] for c in scene.characters]
    assert xs[1] > xs[0]
