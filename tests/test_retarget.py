"""Retargeting: roles, rest-pose correction, chains, root motion, foot contacts,
the BVH writer and ``gpuskin retarget``, on built skeletons and on real files."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from engine.animation import ik, rigs
from engine.animation import retarget as rt
from engine.asset import Skeleton
from engine.asset.quat import to_matrices
from engine.cli import main
from engine.formats import load_bvh, parse_bvh
from engine.formats.registry import load

DATA = Path(__file__).parent / "data"
CMU = DATA / "bvh" / "cmu_01_01.bvh"
MIXAMO = DATA / "bvh" / "mixamo_freebvh.bvh"
FIGURE = DATA / "gltf" / "RiggedFigure.gltf"


# ----------------------------------------------------------------------------- helpers


def _quat(axis, degrees: float) -> np.ndarray:
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    h = np.radians(degrees) / 2
    return np.r_[np.cos(h), np.sin(h) * axis]


def _from_world(names, parents, world_pos, world_rot) -> Skeleton:
    """A skeleton whose rest joints sit at ``world_pos`` with world rotations
    ``world_rot`` (so any bone roll)."""
    n = len(names)
    t = np.zeros((n, 3))
    local = np.zeros((n, 3, 3))
    for j, p in enumerate(parents):
        if p < 0:
            t[j], local[j] = world_pos[j], world_rot[j]
        else:
            t[j] = world_rot[p].T @ (world_pos[j] - world_pos[p])
            local[j] = world_rot[p].T @ world_rot[j]
    return Skeleton(tuple(names), np.array(parents), t, rt.matrices_to_quaternions(local),
                    np.ones((n, 3)), source="built")


def _humanoid(spine: int, arm_drop_deg: float, rolls: bool, scale: float = 1.0,
              prefix: str = "") -> Skeleton:
    """A humanoid standing on y = 0, facing +Z, left at +X: ``spine`` joints between
    the hips and the chest, arms ``arm_drop_deg`` below horizontal (0: T pose)."""
    names, parents, pos = [], [], []

    def add(name, parent, p):
        names.append(prefix + name)
        parents.append(parent)
        pos.append(np.asarray(p, float) * scale)
        return len(names) - 1

    hips = add("Hips", -1, (0, 1.0, 0))
    prev = hips
    for k in range(spine):
        height = 1.0 + 0.4 * (k + 1) / (spine + 1)
        prev = add("Spine" + ("" if k == 0 else str(k)), prev, (0, height, 0))
    chest = add("Spine" + str(spine) if spine else "Spine", prev, (0, 1.4, 0))
    neck = add("Neck", chest, (0, 1.5, 0))
    add("Head", neck, (0, 1.6, 0))
    drop = np.radians(arm_drop_deg)
    for side, sx, nm in ((1, 1.0, "Left"), (-1, -1.0, "Right")):
        sh = add(nm + "Shoulder", chest, (0.05 * sx, 1.45, 0))
        a0 = np.array([0.18 * sx, 1.45, 0])
        d = np.array([np.cos(drop) * sx, -np.sin(drop), 0])
        arm = add(nm + "Arm", sh, a0)
        fore = add(nm + "ForeArm", arm, a0 + 0.3 * d)
        add(nm + "Hand", fore, a0 + 0.55 * d)
        up = add(nm + "UpLeg", hips, (0.1 * sx, 0.95, 0))
        leg = add(nm + "Leg", up, (0.1 * sx, 0.5, 0.01))
        foot = add(nm + "Foot", leg, (0.1 * sx, 0.08, 0))
        add(nm + "ToeBase", foot, (0.1 * sx, 0.02, 0.12))
        del side
    rng = np.random.default_rng(7)
    rot = np.stack([to_matrices(_quat(rng.normal(size=3), rng.uniform(-90, 90)))
                    if rolls else np.eye(3) for _ in names])
    return _from_world(names, parents, np.array(pos), rot)


def _animate(sk: Skeleton, frames: int = 40, walk: float = 0.0) -> rt.Posed:
    """The skeleton swinging its arms, legs and spine (and walking ``walk`` per frame)."""
    rng = np.random.default_rng(3)
    t = np.arange(frames) / 30.0
    rot = np.broadcast_to(np.asarray(sk.rotation), (frames, sk.num_joints, 4)).copy()
    from engine.asset.quat import multiply

    for j in range(1, sk.num_joints):
        axis = rng.normal(size=3)
        amp = rng.uniform(5, 35)
        q = np.stack([_quat(axis, amp * np.sin(2 * np.pi * (0.5 * ti + j / 7))) for ti in t])
        rot[:, j] = multiply(rot[:, j], q)
    trans = np.broadcast_to(np.asarray(sk.translation), (frames, sk.num_joints, 3)).copy()
    trans[:, 0, 2] += walk * np.arange(frames)
    return rt.Posed(sk, t, rot, trans)


def _world(res: rt.Retargeted) -> np.ndarray:
    return rt.forward(res.skeleton, to_matrices(res.rotations), res.translations)[1]


# ----------------------------------------------------------------------------- maths


def test_matrices_to_quaternions_round_trip():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(500, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    back = rt.matrices_to_quaternions(to_matrices(q))
    assert np.allclose(np.abs(np.sum(back * q, axis=1)), 1.0, atol=1e-9)


def test_two_bone_reaches_goal_and_keeps_lengths():
    rng = np.random.default_rng(1)
    a = np.zeros((50, 3))
    b = np.tile([0.0, -0.5, 0.05], (50, 1))
    c = np.tile([0.0, -1.0, 0.0], (50, 1))
    goal = np.c_[rng.uniform(-0.3, 0.3, 50), rng.uniform(-0.9, -0.5, 50), rng.uniform(-.3, .3, 50)]
    r_up, r_low, end = ik.two_bone(a, b, c, goal)
    knee = a + (r_up @ (b - a)[..., None])[..., 0]
    foot = knee + (r_low @ (c - b)[..., None])[..., 0]
    assert np.allclose(foot, goal, atol=1e-9)
    assert np.allclose(np.linalg.norm(knee - a, axis=1), np.linalg.norm(b - a, axis=1))
    assert np.allclose(np.linalg.norm(foot - knee, axis=1), np.linalg.norm(c - b, axis=1))
    # out of reach: stretched straight towards it
    _, _, far = ik.two_bone(a[:1], b[:1], c[:1], np.array([[0.0, -3.0, 0.0]]))
    assert np.linalg.norm(far) == pytest.approx(np.linalg.norm(b[0]) + 0.5025, abs=1e-3)


def test_contacts_low_and_slow():
    f = 60
    p = np.zeros((f, 3))
    p[:, 2] = np.where(np.arange(f) < 30, 0.0, 0.05 * (np.arange(f) - 30))  # then moves
    p[45:, 1] = 0.3  # and lifts
    c = ik.contacts(p, 1 / 30, height=0.05, speed=0.2)
    assert c[:29].all() and not c[35:].any()


# ----------------------------------------------------------------------------- roles


def test_presets_name_the_common_rigs():
    rigs_names = {
        "unreal": ["root", "pelvis", "spine_01", "spine_02", "spine_03", "neck_01", "head",
                   "clavicle_l", "upperarm_l", "lowerarm_l", "hand_l", "clavicle_r",
                   "upperarm_r", "lowerarm_r", "hand_r", "thigh_l", "calf_l", "foot_l", "ball_l",
                   "thigh_r", "calf_r", "foot_r", "ball_r"],
        "vrm": ["J_Bip_C_Hips", "J_Bip_C_Spine", "J_Bip_C_Chest", "J_Bip_C_UpperChest",
                "J_Bip_C_Neck", "J_Bip_C_Head", "J_Bip_L_Shoulder", "J_Bip_L_UpperArm",
                "J_Bip_L_LowerArm", "J_Bip_L_Hand", "J_Bip_R_Shoulder", "J_Bip_R_UpperArm",
                "J_Bip_R_LowerArm", "J_Bip_R_Hand", "J_Bip_L_UpperLeg", "J_Bip_L_LowerLeg",
                "J_Bip_L_Foot", "J_Bip_L_ToeBase", "J_Bip_R_UpperLeg", "J_Bip_R_LowerLeg",
                "J_Bip_R_Foot", "J_Bip_R_ToeBase"],
        "biped": ["Bip01", "Bip01 Pelvis", "Bip01 Spine", "Bip01 Spine1", "Bip01 Neck",
                  "Bip01 Head", "Bip01 L Clavicle", "Bip01 L UpperArm", "Bip01 L Forearm",
                  "Bip01 L Hand", "Bip01 R Clavicle", "Bip01 R UpperArm", "Bip01 R Forearm",
                  "Bip01 R Hand", "Bip01 L Thigh", "Bip01 L Calf", "Bip01 L Foot",
                  "Bip01 L Toe0", "Bip01 R Thigh", "Bip01 R Calf", "Bip01 R Foot",
                  "Bip01 R Toe0"],
        "smpl": ["pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee",
                 "spine2", "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot",
                 "neck", "left_collar", "right_collar", "head", "left_shoulder",
                 "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist"],
        "mixamo": ["mixamorig:" + n for n in ["Hips", "Spine", "Spine1", "Spine2", "Neck",
                                              "Head", "LeftShoulder", "LeftArm", "LeftForeArm",
                                              "LeftHand", "RightShoulder", "RightArm",
                                              "RightForeArm", "RightHand", "LeftUpLeg",
                                              "LeftLeg", "LeftFoot", "LeftToeBase",
                                              "RightUpLeg", "RightLeg", "RightFoot",
                                              "RightToeBase"]],
    }
    for rig, names in rigs_names.items():
        roles = rigs.name_roles(names)
        assert roles.rig == rig, (rig, roles.rig)
        assert not roles.missing(), (rig, roles.missing())
        assert names[roles.joints["left_upper_arm"]] in (
            "upperarm_l", "J_Bip_L_UpperArm", "Bip01 L UpperArm", "left_shoulder",
            "mixamorig:LeftArm")
    # Mixamo without its prefix: the same roles
    bare = [n.split(":")[1] for n in rigs_names["mixamo"]]
    assert rigs.name_roles(bare).joints == rigs.name_roles(rigs_names["mixamo"]).joints


def test_topology_finds_riggedfigure_roles_and_sides():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sk = load(FIGURE).skeletons[0]
    _, pos = rt.rest_world(sk)
    roles = rigs.find_roles(sk.names, sk.parents, pos)
    assert not roles.missing()
    assert all(h in ("topology", "structure (where the arms branch)") for h in roles.how.values())
    # left is +X (the figure faces +Z); upper limbs above lower ones
    for limb in ("upper_arm", "lower_arm", "hand", "upper_leg", "lower_leg", "foot"):
        assert pos[roles.joints[f"left_{limb}"], 0] > 0 > pos[roles.joints[f"right_{limb}"], 0]
    j = roles.joints
    assert pos[j["left_upper_leg"], 1] > pos[j["left_lower_leg"], 1] > pos[j["left_foot"], 1]
    assert pos[j["head"], 1] > pos[j["neck"], 1] > pos[j["chest"], 1] > pos[j["hips"], 1]
    assert sk.names[j["hips"]] == "node2" and sk.names[j["chest"]] == "node12"


def test_topology_agrees_with_names_on_mixamo():
    sk = rt.skeleton_from_motion(load_bvh(MIXAMO))
    _, pos = rt.rest_world(sk)
    topo = rigs.topology_roles(sk.names, sk.parents, pos)
    names = rigs.name_roles(sk.names)
    for role, j in names.joints.items():
        assert topo.joints.get(role) == j, role


# ----------------------------------------------------------------------------- retargeting


def test_t_pose_clip_on_a_pose_character_with_rolls_and_more_spine():
    src = _animate(_humanoid(spine=1, arm_drop_deg=0, rolls=False), walk=0.01)
    target = _humanoid(spine=3, arm_drop_deg=40, rolls=True, scale=0.8, prefix="mixamorig:")
    res = rt.retarget(src, target)
    worst_max, _ = res.worst()
    assert worst_max < 1e-4
    assert "hips" in res.chains and len(res.chains["hips"]) == 3
    assert res.leg_ratio == pytest.approx(0.8)
    # the source at rest (frame of zero turns): the target's arms horizontal as the source's
    rest = rt.Posed(src.skeleton, np.zeros(1), np.asarray(src.skeleton.rotation)[None],
                    np.asarray(src.skeleton.translation)[None])
    p = _world(rt.retarget(rest, target))[0]
    n = {k: i for i, k in enumerate(target.names)}
    arm = p[n["mixamorig:LeftForeArm"]] - p[n["mixamorig:LeftArm"]]
    assert abs(arm[1]) < 1e-9 and arm[0] > 0
    # without the correction the A pose stays: the arms hang 40 degrees down
    p0 = _world(rt.retarget(rest, target, correct_rest=False))[0]
    arm0 = p0[n["mixamorig:LeftForeArm"]] - p0[n["mixamorig:LeftArm"]]
    assert np.degrees(np.arctan2(-arm0[1], arm0[0])) == pytest.approx(40.0, abs=1e-6)


def test_root_motion_scaled_by_leg_length():
    src = _animate(_humanoid(1, 0, False), walk=0.02)
    target = _humanoid(2, 30, False, scale=0.5)
    res = rt.retarget(src, target)
    hips = _world(res)[:, 0]
    assert np.allclose(np.diff(hips[:, 2]), 0.01, atol=1e-9)


def test_missing_roles_say_what_matched():
    src = _animate(_humanoid(1, 0, False), frames=3)
    names = [f"bone{i}" for i in range(4)]
    target = Skeleton(tuple(names), np.array([-1, 0, 1, 2]), np.tile([0, 1.0, 0], (4, 1)),
                      np.tile([1.0, 0, 0, 0], (4, 1)), np.ones((4, 3)), source="stick")
    with pytest.raises(rt.RetargetError) as e:
        rt.retarget(src, target)
    msg = str(e.value)
    assert "\n" not in msg and "matched 0 roles" in msg and "stick lacks hips" in msg


# ----------------------------------------------------------------------------- real files


def _demo_skeleton() -> Skeleton:
    from engine.demo.motions import motion_text

    return rt.skeleton_from_motion(parse_bvh(motion_text("walk"), source="demo walk.bvh"))


@pytest.fixture(scope="module")
def cmu() -> rt.Posed:
    return rt.posed_from_motion(load_bvh(CMU))


@pytest.fixture(scope="module")
def targets() -> dict[str, tuple[Skeleton, float | None]]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        figure = load(FIGURE).skeletons[0]
    return {"mixamo": (rt.skeleton_from_motion(load_bvh(MIXAMO)), None),
            "riggedfigure": (figure, 1.0), "demo": (_demo_skeleton(), None)}


@pytest.mark.parametrize("name", ["mixamo", "riggedfigure", "demo"])
def test_cmu_onto_real_skeletons_within_2_degrees(cmu, targets, name):
    target, metres = targets[name]
    res = rt.retarget(cmu, target, target_metres=metres)
    measured = [j for j in res.joints if j.p95_deg is not None]
    assert len(measured) >= 12  # RiggedFigure has no shoulder joints
    for j in measured:
        assert j.p95_deg <= 2.0, (j.role, j.p95_deg)
    # the bones really point where the source's do (an independent check)
    s_pos = cmu.world()[1]
    t_pos = _world(res)
    tr = {j.role: target.names.index(j.target) for j in res.joints}
    sr = {j.role: cmu.skeleton.names.index(j.source) for j in res.joints}
    for a, b in (("left_upper_arm", "left_lower_arm"), ("right_upper_leg", "right_lower_leg")):
        u = t_pos[:, tr[b]] - t_pos[:, tr[a]]
        v = s_pos[:, sr[b]] - s_pos[:, sr[a]]
        cos = np.sum(u * v, 1) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1)
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 0.01


@pytest.mark.parametrize("name", ["mixamo", "riggedfigure", "demo"])
def test_cmu_feet_held_within_2_cm(cmu, targets, name):
    target, metres = targets[name]
    free = rt.retarget(cmu, target, target_metres=metres)
    held = rt.retarget(cmu, target, feet=True, target_metres=metres)
    for side in ("left", "right"):
        assert held.slide_cm[side]["contacts"] >= 10
        assert held.slide_cm[side]["target"] <= 2.0
        assert free.slide_cm[side]["target"] > held.slide_cm[side]["target"]
    # the feet do not sink: never lower than they went without the IK
    t_idx = {j.role: target.names.index(j.target) for j in held.joints}
    for side in ("left", "right"):
        k = t_idx[f"{side}_foot"]
        assert _world(held)[:, k, 1].min() >= _world(free)[:, k, 1].min() - 1e-6
    # the hips take most of the hold: every bone still within 2 degrees (95th percentile)
    for j in held.joints:
        assert j.p95_deg is None or j.p95_deg <= 2.0, (j.role, j.p95_deg)
    # the arms are untouched by the legs' IK
    arms = {j.role: j.p95_deg for j in held.joints if "arm" in j.role}
    assert max(arms.values()) < 1e-4


# ----------------------------------------------------------------------------- writing, CLI


def test_written_bvh_plays_the_retargeted_pose(tmp_path, cmu, targets):
    target, _ = targets["mixamo"]
    res = rt.retarget(cmu, target)
    out = tmp_path / "out.bvh"
    tips = rt.posed_from_motion(load_bvh(MIXAMO)).tips
    rt.write_result(str(out), rt.FileResult(res, tips, 1 / 120), quiet=True)
    back = rt.posed_from_motion(load_bvh(out))
    assert back.skeleton.names == target.names and back.num_frames == cmu.num_frames
    assert np.allclose(back.world()[1], _world(res), atol=1e-4)


def test_cli_retarget_report_json_and_map(tmp_path, capsys):
    out = tmp_path / "figure.bvh"
    assert main(["retarget", str(CMU), "--to", str(FIGURE), "-o", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["direction_error_deg"]["p95"] <= 2.0
    assert {j["role"] for j in report["joints"]} >= set(rigs.REQUIRED)
    assert {"left", "right"} <= set(report["foot_slide_cm"])
    assert out.exists()
    # a mapping file: swap the figure's arms (its joints have no names to go by)
    mapping = tmp_path / "map.toml"
    mapping.write_text('[joints]\nnode16 = "RightArm"\nnode13 = "LeftArm"\n')
    assert main(["retarget", str(CMU), "--to", str(FIGURE), "-o", str(out), "--json",
                 "--map", str(mapping)]) == 0
    joints = {j["role"]: j for j in json.loads(capsys.readouterr().out)["joints"]}
    assert joints["right_upper_arm"]["target"] == "node16"
    assert joints["right_upper_arm"]["how"].startswith("map file")


def test_cli_map_file_naming_a_missing_joint(tmp_path, capsys):
    mapping = tmp_path / "map.toml"
    mapping.write_text('# arms\n[joints]\nnode16 = "LeftArm"\nnode99 = "RightArm"\n')
    out = tmp_path / "x.bvh"
    assert main(["retarget", str(CMU), "--to", str(FIGURE), "-o", str(out),
                 "--map", str(mapping)]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if not ln.startswith("warning:")]
    assert len(err) == 1 and err[0].startswith(f"{mapping}:4: ") and "node99" in err[0]
    assert not out.exists()
    mapping.write_text('[joints]\nnode16 = "LeftArmm"\n')
    assert main(["retarget", str(CMU), "--to", str(FIGURE), "-o", str(out),
                 "--map", str(mapping)]) == 2
    assert f"{mapping}:2: " in capsys.readouterr().err


def test_cli_unmatchable_clip_one_line_nothing_written(tmp_path, capsys):
    stick = tmp_path / "stick.bvh"
    stick.write_text("HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 3 Zrotation Yrotation "
                     "Xrotation\n JOINT b\n {\n  OFFSET 0 1 0\n  CHANNELS 3 Zrotation Yrotation "
                     "Xrotation\n  End Site\n  {\n   OFFSET 0 1 0\n  }\n }\n}\nMOTION\n"
                     "Frames: 2\nFrame Time: 0.1\n0 0 0 0 0 0\n0 0 10 0 0 0\n")
    out = tmp_path / "out.bvh"
    assert main(["retarget", str(stick), "--to", str(MIXAMO), "-o", str(out)]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if not ln.startswith("warning:")]
    assert len(err) == 1 and "matched" in err[0] and "not matched" in err[0]
    assert not out.exists() and not list(tmp_path.glob(".*partial*"))


def test_cli_glb_output_carries_the_target_skin_and_the_clip(tmp_path, capsys):
    """``-o out.glb``: the target's skin with the retargeted clip, which plays back (read
    by the glTF reader) in the pose the report measured."""
    from engine.asset.sample import sample

    out = tmp_path / "out.glb"
    assert main(["retarget", str(CMU), "--to", str(FIGURE), "-o", str(out)]) == 0
    capsys.readouterr()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        back = load(out)
        res = rt.retarget_files(str(CMU), str(FIGURE)).result
    assert len(back.meshes) == 1 and back.meshes[0].kind == "skin" and len(back.clips) == 1
    sk = back.skeletons[back.clips[0].skeleton]
    t = res.times[[0, 700, 2000]]
    pose = sample(back.clips[0], sk, t)
    got = rt.forward(sk, to_matrices(pose.rotation), pose.translation)[1]
    want = _world(res)[[0, 700, 2000]]
    names = [sk.names.index(n) for n in res.skeleton.names if n in sk.names]
    mine = [res.skeleton.names.index(n) for n in res.skeleton.names if n in sk.names]
    assert len(names) >= 19
    assert np.allclose(got[:, names], want[:, mine], atol=1e-4)


def test_gltf_scene_plays_cmu_retargeted_and_check_has_the_figures():
    """A glTF figure with a CMU clip: the scene plays the humanoid retarget, and the
    figures check prints come from it."""
    from engine.pipeline.files import scene_from_files

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = scene_from_files([str(FIGURE), str(CMU)])
    figures, lines = rt.scene_figures(scene)
    assert len(figures) == 1 and figures[0]["direction_error_deg"]["p95"] <= 2.0
    assert lines[0].startswith("retargeted ") and "p95" in lines[0]


@pytest.mark.gl
def test_check_prints_retarget_figures(capsys):
    assert main(["check", str(FIGURE), str(CMU), "--frames", "5", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["retarget"][0]["direction_error_deg"]["p95"] <= 2.0


@pytest.mark.gl
def test_newcomers_obj_with_cmu_passes_check(tmp_path, capsys):
    """render, view and check build the same scene (scene_from_files): check's GPU and
    CPU paths agree on the aligned character."""
    from engine.demo import export_demo

    export_demo(tmp_path)
    assert main(["check", str(tmp_path / "alex.obj"), str(CMU), "--frames", "4",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] is True


def test_scene_file_map_key_for_a_gltf_instance(tmp_path):
    """``map = "map.toml"`` on a glTF [[instance]] with BVH motions: the retargeting
    takes the file's pairs (here the figure's arms swapped)."""
    from engine.formats.errors import ParseError
    from engine.scenefile import load_scene

    (tmp_path / "map.toml").write_text('[joints]\nnode16 = "RightArm"\nnode13 = "LeftArm"\n')
    scene = tmp_path / "scene.toml"
    head = f'[models]\nfig = "{FIGURE}"\n[motions]\ncmu = "{CMU}"\n'
    scene.write_text(head + '[[instance]]\nmodel = "fig"\nmotions = ["cmu"]\nmap = "map.toml"\n')
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        built = load_scene(scene)
    [made] = rt.figures_of(built)
    joints = {j.role: j for j in made.joints}
    assert joints["right_upper_arm"].target == "node16"
    assert joints["right_upper_arm"].how.startswith("map file")
    scene.write_text(head + '[[instance]]\nmodel = "fig"\nmotions = ["cmu"]\nmap = "nope.toml"\n')
    with pytest.raises(ParseError, match=r"scene.toml:8: .*nope.toml"):
        load_scene(scene)


def test_gltf_clip_onto_a_bvh_skeleton(tmp_path, capsys):
    """A glTF source (RiggedFigure's own animation, unnamed joints) onto the demo's
    skeleton: matched by topology, directions kept, a BVH written."""
    from engine.demo.motions import motion_text

    demo = tmp_path / "walk.bvh"
    demo.write_text(motion_text("walk"))
    out = tmp_path / "out.bvh"
    assert main(["retarget", str(FIGURE), "--to", str(demo), "-o", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["frames"] > 10 and report["direction_error_deg"]["p95"] <= 2.0
    assert load_bvh(out).num_frames == report["frames"]
