"""Binding OBJ groups to BVH joints by name."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from anim_helpers import make_motion, segmented_model

from engine import LoadWarning
from engine.animation.binding import Binding, bind, normalise_name
from engine.skinning.layout import build_layout

TRI = [[[0, 0, 0], [1, 0, 0], [0, 1, 0]]]


def skeleton(names):
    return make_motion(
        names, [-1] + list(range(len(names) - 1)), np.zeros((len(names), 3)),
        [("Zrotation",)] * len(names), np.zeros((1, len(names))), source="skel.bvh",
    )


def test_normalise_name():
    assert normalise_name("mixamorig:Left_Arm") == "leftarm"
    assert normalise_name("left arm") == "leftarm"
    assert normalise_name("Left-Fore.Arm") == "leftforearm"
    assert normalise_name("a:b:RightHand") == "righthand"


def test_exact_then_normalised_then_mapping():
    motion = skeleton(["Hips", "mixamorig:LeftArm", "leftarm", "Head"])
    model = segmented_model([
        (("Hips",), TRI),          # exact
        (("LeftArm",), TRI),       # normalised: both 'mixamorig:LeftArm' and 'leftarm' fit
        (("leftarm",), TRI),       # exact wins over the normalised match
        (("head_geo",), TRI),      # only through the mapping
    ])
    b = bind(model, motion, mapping={"head_geo": "Head"})
    assert b.group_to_joint == {
        "Hips": "Hips", "LeftArm": "mixamorig:LeftArm", "leftarm": "leftarm", "head_geo": "Head",
    }
    assert b.how == {"Hips": "exact", "LeftArm": "normalised", "leftarm": "exact",
                     "head_geo": "mapping"}
    np.testing.assert_array_equal(b.triangle_slot, [0, 1, 2, 3])
    assert b.unbound == []


def test_mapping_overrides_exact_match_and_can_keep_rigid():
    motion = skeleton(["A", "B"])
    model = segmented_model([(("A",), TRI), (("B",), TRI)])
    with pytest.warns(LoadWarning, match="B"):
        b = bind(model, motion, mapping={"A": "B", "B": None})
    np.testing.assert_array_equal(b.triangle_slot, [1, 2])
    assert b.unbound == ["B"]


def test_unbound_groups_stay_static_with_one_warning():
    motion = skeleton(["Hips", "Spine"])
    model = segmented_model([(("Hips",), TRI), (("crate",), TRI * 2), (("lamp",), TRI)])
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        b = bind(model, motion)
    msgs = [str(w.message) for w in rec if issubclass(w.category, LoadWarning)]
    assert len(msgs) == 1 and "crate" in msgs[0] and "lamp" in msgs[0]
    np.testing.assert_array_equal(b.triangle_slot, [0, 2, 2, 2])
    assert b.static_slot == 2
    assert b.unbound == ["crate", "lamp"]
    rep = b.report()
    assert "Hips -> Hips (exact)" in rep and "crate, lamp" in rep and "3 rigid" in rep
    d = b.to_dict()
    assert json.loads(json.dumps(d)) == d
    assert d["static_triangles"] == 3 and d["group_to_joint"] == {"Hips": "Hips"}


def test_first_bound_name_of_a_group_set_wins():
    motion = skeleton(["Hips", "Spine"])
    model = segmented_model([(("shell", "Spine", "Hips"), TRI), (("Hips", "Spine"), TRI)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # 'shell' is unbound, but none of its triangles is rigid
        b = bind(model, motion)
    np.testing.assert_array_equal(b.triangle_slot, [1, 0])


def test_end_sites_never_bind(data_dir):
    from engine import load_bvh

    motion = load_bvh(data_dir / "bvh" / "mixamo_freebvh.bvh")
    assert "mixamorig:HeadTop_End" in motion.joint_names  # a JOINT, so it may bind
    model = segmented_model([(("Head",), TRI), (("End Site",), TRI), (("Site",), TRI),
                             (("HeadTop_End",), TRI)])
    with pytest.warns(LoadWarning):
        b = bind(model, motion)
    head = motion.joint_names.index("mixamorig:Head")
    top = motion.joint_names.index("mixamorig:HeadTop_End")
    j = motion.num_joints
    np.testing.assert_array_equal(b.triangle_slot, [head, j, j, top])
    assert b.how["Head"] == "normalised"


def test_bad_mapping_names_the_argument():
    motion = skeleton(["A"])
    model = segmented_model([(("A",), TRI)])
    with pytest.raises(ValueError, match="mapping: the motion has no joint 'Z'"):
        bind(model, motion, mapping={"A": "Z"})
    with pytest.raises(ValueError, match="mapping: the model has no group 'Q'"):
        bind(model, motion, mapping={"Q": "A"})


def test_binding_from_triangle_slot_and_layout():
    model = segmented_model([(("x",), TRI * 3)])
    b = Binding.from_triangle_slot(np.array([1, -1, 0]), 2, how="nearest bone")
    np.testing.assert_array_equal(b.triangle_slot, [1, 2, 0])
    assert b.note == "nearest bone" and "nearest bone" in b.report()
    lay = build_layout(model, b.triangle_slot, b.num_joints)
    assert lay.num_slots == 3
    np.testing.assert_array_equal(lay.bone_ranges, [[0, 3], [3, 6], [6, 9]])
    with pytest.raises(ValueError, match="triangle_slot"):
        Binding.from_triangle_slot(np.array([3]), 2)
    with pytest.raises(ValueError, match="triangle_slot"):
        b = Binding.from_triangle_slot(np.array([0]), 2)
        build_layout(model, b.triangle_slot, b.num_joints)


def test_real_obj_binds_by_normalised_names(data_dir):
    from engine import load_obj

    model = load_obj(data_dir / "obj" / "spider" / "spider.obj")
    legs = ["Bein1Li", "Bein1Re", "Bein2Li", "Bein2Re", "Bein3Li", "Bein3Re", "Bein4Li",
            "Bein4Re"]
    # Joints spelled as another tool would: prefixed, lower case, with separators.
    motion = skeleton(["rig:HLeib01", "brust"] + [f"rig:{n[:5].lower()}_{n[5:]}" for n in legs])
    with pytest.warns(LoadWarning, match="Kopf"):
        b = bind(model, motion)
    assert b.group_to_joint["HLeib01"] == "rig:HLeib01" and b.how["HLeib01"] == "normalised"
    assert b.group_to_joint["Brust"] == "brust"
    assert b.group_to_joint["Bein3Re"] == "rig:bein3_Re"
    assert "Kopf" in b.unbound and "Auge" in b.unbound
    assert len(b.group_to_joint) == motion.num_joints
    counts = b.triangles_per_slot()
    for group, joint in b.group_to_joint.items():
        assert counts[motion.joint_index(joint)] == len(model.groups[group]), group
    assert counts[-1] == sum(len(model.groups[g]) for g in b.unbound)
