"""Rigid auto-binding: each triangle to the nearest bone of the rest pose."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import engine
from engine.animation.autobind import (
    NOTE,
    autobind,
    bind_or_autobind,
    bone_segments,
    nearest_segment,
)
from engine.animation.binding import bind
from engine.formats.model import Material, Model, Part

ARM = """\
HIERARCHY
ROOT Shoulder
{
  OFFSET 0 0 0
  CHANNELS 3 Zrotation Xrotation Yrotation
  JOINT Elbow
  {
    OFFSET 10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 10 0 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.1
0 0 0 0 0 0
0 0 0 90 0 0
"""


def one_group(model: Model, name: str = "body") -> Model:
    """The same triangles and vertices in a single group (an unsegmented mesh)."""
    t = model.num_triangles
    return Model(
        positions=model.positions, normals=model.normals, uvs=model.uvs,
        triangles=model.triangles, groups={name: np.arange(t)}, group_sets=[(name,)],
        triangle_group_set=np.zeros(t, np.int32), materials=model.materials,
        parts=model.parts, source=f"{model.source} (one group)",
    )


def box_mesh(x0: float, x1: float) -> tuple[np.ndarray, np.ndarray]:
    from engine.demo.meshkit import box

    piece = box(((x0 + x1) / 2, 0.0, 0.0), (x1 - x0, 2.0, 2.0))
    return piece.positions, piece.triangles


@pytest.fixture(scope="module")
def arm_model() -> Model:
    pa, ta = box_mesh(0.5, 9.0)
    pb, tb = box_mesh(11.0, 19.5)
    pos = np.concatenate([pa, pb]).astype(np.float32)
    tri = np.concatenate([ta, tb + len(pa)]).astype(np.uint32)
    t = len(tri)
    return Model(
        positions=pos, normals=np.zeros_like(pos), uvs=np.zeros((len(pos), 2), np.float32),
        triangles=tri, groups={"sleeve": np.arange(t)}, group_sets=[("sleeve",)],
        triangle_group_set=np.zeros(t, np.int32), materials={"m": Material("m")},
        parts=[Part("m", 0, t)], source="arm.obj",
    )


def test_one_group_mesh_binds_each_triangle_to_its_bone(arm_model):
    motion = engine.parse_bvh(ARM, source="arm.bvh")
    with pytest.warns(engine.LoadWarning, match="sleeve"):
        by_name = bind(arm_model, motion)
    assert by_name.unbound == ["sleeve"]  # the names cannot help here
    binding = autobind(arm_model, motion)
    assert binding.triangle_slot.tolist() == [0] * 12 + [1] * 12
    assert binding.note == NOTE
    assert binding.report().startswith(f"binding ({NOTE}): 24 of 24 triangles follow a bone")
    assert binding.group_to_joint == {"sleeve": "Shoulder"}  # most of its triangles
    assert binding.how == {"sleeve": "nearest bone"}


def test_auto_bound_mesh_skins_with_its_bones(arm_model):
    from engine.scene import Placement, Scene, skin_scene_cpu

    motion = engine.parse_bvh(ARM, source="arm.bvh")
    scene = Scene()
    scene.add_character(arm_model, [motion], Placement(), binding=autobind(arm_model, motion),
                        interpolate=False)
    scene.next_frame()  # elbow turned 90 degrees about Z
    (res,) = skin_scene_cpu(scene)
    pos = res.positions
    forearm = pos[0][scene.characters[0].layout.num_vertices // 2:]
    # The forearm box (x in [11, 19.5]) now points up from the elbow at (10, 0, 0).
    assert forearm[:, 0].min() == pytest.approx(9.0, abs=1e-4)
    assert forearm[:, 1].min() == pytest.approx(1.0, abs=1e-4)
    assert forearm[:, 1].max() == pytest.approx(9.5, abs=1e-4)


def test_nearest_segment_matches_a_float64_loop():
    rng = np.random.default_rng(7)
    a = rng.normal(size=(9, 3))
    b = a + rng.normal(size=(9, 3))
    b[3] = a[3]  # a point segment
    pts = rng.normal(size=(500, 3)) * 2

    def dist(p, s):
        d = b[s] - a[s]
        dd = d @ d
        t = 0.0 if dd == 0 else min(max((p - a[s]) @ d / dd, 0.0), 1.0)
        return np.linalg.norm(p - (a[s] + t * d))

    want = [min(range(9), key=lambda s, p=p: dist(p, s)) for p in pts]
    assert nearest_segment(pts, a, b).tolist() == want
    with pytest.raises(ValueError, match="points"):
        nearest_segment(np.zeros((4, 2)), a, b)


def test_segments_cover_children_end_sites_and_lone_joints():
    motion = engine.parse_bvh(ARM.replace("    End Site\n    {\n      OFFSET 10 0 0\n    }\n",
                                          ""), source="noend.bvh")
    a, b, joint = bone_segments(motion)
    assert joint.tolist() == [0, 1]  # shoulder -> elbow, and the elbow as a point
    np.testing.assert_allclose(a[1], b[1])


def test_demo_character_merged_into_one_group_binds_like_its_groups():
    from engine.demo import build_demo

    demo = build_demo(detail=0.5)
    model, motion = demo.models["alex"], demo.motions["walk"]
    merged = one_group(model)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", engine.LoadWarning)
        assert bind(merged, motion).unbound == ["body"]
    auto = autobind(merged, motion)
    named = bind(model, motion)
    assert not np.any(auto.triangle_slot == auto.static_slot)
    # Away from the joints (where two bones are equally near) the nearest
    # bone is the one the mesh was modelled on.
    joints = engine.animation.rest_world_matrices(motion)[:, :3, 3]
    c = model.positions[model.triangles.astype(np.int64)].mean(axis=1)
    far = np.linalg.norm(c[:, None] - joints[None], axis=2).min(axis=1) > 12.0
    assert far.sum() > 0.1 * len(c)
    agree = np.mean(auto.triangle_slot[far] == named.triangle_slot[far])
    assert agree > 0.95


def test_bind_or_autobind_falls_back_only_when_no_group_matches(arm_model):
    motion = engine.parse_bvh(ARM, source="arm.bvh")
    with pytest.warns(engine.LoadWarning, match="no group matches a joint") as caught:
        fallback = bind_or_autobind(arm_model, motion)
    assert len(caught) == 1  # the name binding's own warning is not passed on
    assert fallback.note == NOTE and fallback.triangle_slot.tolist() == [0] * 12 + [1] * 12
    # An explicit mapping is the user's choice: no fallback.
    with pytest.warns(engine.LoadWarning, match="stay rigid"):
        mapped = bind_or_autobind(arm_model, motion, {"sleeve": None})
    assert mapped.note == "by group name" and mapped.unbound == ["sleeve"]
    # A segmented model binds by name, quietly.
    from engine.demo.bonemesh import bone_mesh

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        named = bind_or_autobind(bone_mesh(motion), motion)
    assert named.note == "by group name" and named.unbound == []
