"""glTF joint matrices with scale: a scale animation and a scaled armature pose the scene
(viewer, render, check) as the spec formula and ``gpuskin bake`` do."""

from __future__ import annotations

import base64
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from test_gltf import Builder, node_world, spec_skin

from engine.formats.errors import LoadWarning
from engine.formats.gltf import parse_gltf


def _slerp(a: np.ndarray, b: np.ndarray, u: float) -> np.ndarray:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    d = float(a @ b)
    if d < 0:
        b, d = -b, -d
    th = np.arccos(min(d, 1.0))
    if th < 1e-9:
        return a
    return (np.sin((1 - u) * th) * a + np.sin(u * th) * b) / np.sin(th)


def _key(times: np.ndarray, values: np.ndarray, t: float, rotation: bool) -> np.ndarray:
    """LINEAR sampling, written out: clamp, find the keys, lerp (slerp for rotations)."""
    if t <= times[0]:
        return values[0]
    if t >= times[-1]:
        return values[-1]
    k = int(np.flatnonzero(times <= t)[-1])
    u = (t - times[k]) / (times[k + 1] - times[k])
    if rotation:
        return _slerp(values[k], values[k + 1], u)
    return (1 - u) * values[k] + u * values[k + 1]


def _zrot(deg: float) -> list[float]:
    h = np.radians(deg) / 2
    return [0.0, 0.0, float(np.sin(h)), float(np.cos(h))]


def _yrot(deg: float) -> list[float]:
    h = np.radians(deg) / 2
    return [0.0, float(np.sin(h)), 0.0, float(np.cos(h))]


def scaled_doc(armature_scale=(1.5, 1.5, 1.5), mid_scales=None, mid_rest_rot=None,
               extra_nodes: int = 0) -> tuple[dict, dict]:
    """A chain root -> mid -> tip under a scaled armature whose inverse bind matrices
    were made without that scale (so it does not cancel), the mid joint (turned at rest)
    with a LINEAR non-uniform scale animation, the root with a rotation animation; a
    strip of vertices blending along the chain. Returns the document and what the
    independent reference needs."""
    b = Builder()
    rng = np.random.default_rng(7)
    nv = 24
    pos = np.c_[np.linspace(-0.2, 3.2, nv), rng.uniform(-0.3, 0.3, (nv, 2))].astype(np.float32)
    nrm = rng.normal(size=(nv, 3))
    nrm = (nrm / np.linalg.norm(nrm, axis=1, keepdims=True)).astype(np.float32)
    t = np.clip(pos[:, 0] / 3.0, 0, 1).astype(np.float64)
    w = np.stack([(1 - t) ** 2, 2 * t * (1 - t), t ** 2, np.zeros(nv)], 1)
    w = (w / w.sum(1, keepdims=True)).astype(np.float32)
    joints = np.tile(np.uint8([0, 1, 2, 0]), (nv, 1))
    tri = np.array([[i, i + 1, i + 2] for i in range(nv - 2)], np.uint16).ravel()
    a_pos = b.accessor(pos, "VEC3", 5126)
    b.accessors[a_pos].update(min=pos.min(0).tolist(), max=pos.max(0).tolist())
    a_nrm = b.accessor(nrm, "VEC3", 5126)
    a_j = b.accessor(joints, "VEC4", 5121)
    a_w = b.accessor(w, "VEC4", 5126)
    a_i = b.accessor(tri, "SCALAR", 5123)
    mid_rot = _yrot(30.0) if mid_rest_rot is None else mid_rest_rot
    nodes = [{"name": "Armature", "children": [1]},
             {"name": "root", "children": [2], "rotation": _zrot(10.0)},
             {"name": "mid", "translation": [1, 0, 0], "rotation": mid_rot, "children": [3]},
             {"name": "tip", "translation": [1, 0.2, 0]},
             {"name": "mesh", "mesh": 0, "skin": 0}]
    bind = [node_world({"nodes": nodes}, i) for i in (1, 2, 3)]  # without the scale
    ibm = np.array([np.linalg.inv(m) for m in bind])
    nodes[0]["scale"] = list(armature_scale)
    a_ibm = b.accessor(np.swapaxes(ibm, 1, 2).astype(np.float32), "MAT4", 5126)
    times = np.array([0.0, 0.5, 1.0], np.float32)
    root_rot = np.array([_zrot(10.0), _zrot(60.0), _zrot(-20.0)], np.float32)
    if mid_scales is None:
        mid_scales = [[1, 1, 1], [1.6, 0.6, 1.2], [0.7, 1.3, 2.0]]
    mid_scale = np.array(mid_scales, np.float32)
    a_t = b.accessor(times, "SCALAR", 5126)
    b.accessors[a_t].update(min=[0.0], max=[1.0])
    a_rr = b.accessor(root_rot, "VEC4", 5126)
    a_ms = b.accessor(mid_scale, "VEC3", 5126)
    doc = {"asset": {"version": "2.0"}, "scenes": [{"nodes": [0, 4]}], "nodes": nodes,
           "meshes": [{"primitives": [{"attributes": {"POSITION": a_pos, "NORMAL": a_nrm,
                                                      "JOINTS_0": a_j, "WEIGHTS_0": a_w},
                                       "indices": a_i}]}],
           "skins": [{"joints": [1, 2, 3], "inverseBindMatrices": a_ibm}],
           "animations": [{"name": "squash",
                           "samplers": [{"input": a_t, "output": a_rr},
                                        {"input": a_t, "output": a_ms}],
                           "channels": [{"sampler": 0, "target": {"node": 1,
                                                                  "path": "rotation"}},
                                        {"sampler": 1, "target": {"node": 2,
                                                                  "path": "scale"}}]}],
           "accessors": b.accessors, "bufferViews": b.views,
           "buffers": [{"byteLength": len(b.blob), "uri": "data:application/octet-stream;"
                        "base64," + base64.b64encode(bytes(b.blob)).decode()}]}
    ex = {"pos": pos.astype(np.float64), "nrm": nrm.astype(np.float64), "w": w,
          "joints": joints, "ibm": ibm.astype(np.float32).astype(np.float64),
          "times": times.astype(np.float64), "root_rot": root_rot.astype(np.float64),
          "mid_scale": mid_scale.astype(np.float64)}
    return doc, ex


def spec_pose(doc: dict, ex: dict, t: float) -> tuple[np.ndarray, np.ndarray]:
    """float64 posed positions and the joint matrices at time ``t``, by the spec."""
    over = {1: {"rotation": _key(ex["times"], ex["root_rot"], t, True)},
            2: {"scale": _key(ex["times"], ex["mid_scale"], t, False)}}
    worlds = [node_world(doc, i, over) for i in (1, 2, 3)]
    posed = spec_skin(ex["pos"], ex["joints"][:, :3], ex["w"][:, :3].astype(np.float64),
                      worlds, ex["ibm"])
    return posed, np.array([wm @ ib for wm, ib in zip(worlds, ex["ibm"], strict=True)])


def _asset(doc: dict, name: str = "squash.gltf"):
    return parse_gltf(json.dumps(doc).encode(), source=name)


def _scene_positions(scene, frame: int, method: str | None = None) -> np.ndarray:
    from engine.commands.render import _step_to
    from engine.skinning.weighted import skin_weighted

    _step_to(scene, frame)
    batch = scene.batches()[0]
    return skin_weighted(batch.layout, batch.palettes()[0], method)[0]


def _player(asset, fps: float):
    from engine.animation.clock import Player
    from engine.animation.track import Track
    from engine.formats.gltf import gltf_to_asset

    a = gltf_to_asset(asset)
    mesh = a.meshes[0]
    return Player([Track(skeleton=a.skeletons[0], clip=a.clips[0], skin_joints=mesh.skin_joints,
                         inverse_bind=mesh.inverse_bind, frame_time=1.0 / fps)])


def test_the_clip_poses_scaled_joint_matrices_exactly_without_a_warning() -> None:
    doc, ex = scaled_doc()
    asset = _asset(doc)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # scale plays natively: nothing to warn about
        player = _player(asset, 20.0)
    assert player.track.keyed and player.track.num_frames == 21
    for f in range(20):
        _, ref = spec_pose(doc, ex, f / 20.0)
        # exact to the float32 rounding of the file's inverse bind matrices
        got = player.skin_matrices()
        assert np.abs(got - ref).max() <= 1e-7 * np.abs(ref).max(), f
        player.next_frame()
    # and the joint matrices really have non-uniform scale and shear
    player.rewind()
    player.advance(0.5)
    a = player.skin_matrices()[2, :3, :3]
    assert np.abs(a.T @ a - np.diag(np.diag(a.T @ a))).max() > 0.05


@pytest.mark.parametrize("armature", [(1.5, 1.5, 1.5), (1.0, 2.0, 0.5), (-1.0, 1.0, 1.0)])
def test_scene_route_poses_like_the_spec_and_bake(tmp_path: Path, armature) -> None:
    """Uniform, non-uniform and mirroring armature scales, under the scale animation."""
    from engine.commands.bake import bake_gltf
    from engine.scene import Scene

    doc, ex = scaled_doc(armature_scale=armature)
    path = tmp_path / "squash.gltf"
    path.write_text(json.dumps(doc))
    from engine.formats.gltf import load_gltf

    scene = Scene()
    scene.add_gltf(load_gltf(path), fps=20.0)
    baked = bake_gltf(str(path), (0, 21, 1), 20.0)
    for f in range(21):  # frame 20 is t = 1 s, the clip's end: the loop's start again
        ref, _ = spec_pose(doc, ex, (f % 20) / 20.0)
        extent = np.ptp(ref, axis=0).max()
        got = _scene_positions(scene, f)
        assert np.abs(got - ref).max() <= 1e-5 * extent, f
        assert np.abs(got - baked["positions"][f]).max() <= 1e-5 * extent, f


def test_between_samples_the_scale_interpolates_smoothly() -> None:
    """Half way between two samples the scene's pose (scales lerped, rotations slerped in
    the continuous decomposition) stays near the spec's: no axis flips between samples."""
    from engine.scene import Scene

    doc, ex = scaled_doc(armature_scale=(1.0, 2.0, 0.5))
    scene = Scene()
    [ch] = scene.add_gltf(_asset(doc), fps=60.0)
    from engine.skinning.weighted import skin_weighted

    worst = 0.0
    for f in range(60):
        scene.rewind()
        ch.player.advance((f + 0.5) / 60.0)
        batch = scene.batches()[0]
        got = skin_weighted(batch.layout, batch.palettes()[0])[0]
        ref, _ = spec_pose(doc, ex, (f + 0.5) / 60.0)
        worst = max(worst, float(np.abs(got - ref).max() / np.ptp(ref, axis=0).max()))
    assert worst < 2e-3


def test_uniform_scale_normals_are_exact_after_renormalisation() -> None:
    """With a uniform scale the blended 3x3 is the rotation times the scale: renormalised,
    the normal is the spec's (the inverse transpose's) direction."""
    from engine.scene import Scene
    from engine.skinning.weighted import skin_weighted

    doc, ex = scaled_doc(armature_scale=(2.5, 2.5, 2.5),
                         mid_scales=[[1, 1, 1], [1.7, 1.7, 1.7], [0.6, 0.6, 0.6]])
    scene = Scene()
    scene.add_gltf(_asset(doc), fps=20.0)
    from engine.commands.render import _step_to

    for f in (0, 7, 15):
        _step_to(scene, f)
        batch = scene.batches()[0]
        _, normals = skin_weighted(batch.layout, batch.palettes()[0])
        _, mats = spec_pose(doc, ex, f / 20.0)
        ref = np.zeros((len(ex["pos"]), 3))
        for v in range(len(ex["pos"])):
            m = sum(float(ex["w"][v, i]) * mats[ex["joints"][v, i]][:3, :3] for i in range(3))
            n = np.linalg.inv(m).T @ ex["nrm"][v]
            ref[v] = n / np.linalg.norm(n)
        # where one joint carries a vertex its matrix is a rotation times a scale; (where
        # joints blend, LBS's blended 3x3 is its approximation whatever the scale)
        one = ex["w"].max(1) > 0.999
        assert one.sum() >= 2
        assert np.abs(normals[one] - ref[one]).max() <= 1e-5


def test_dqs_with_a_scaled_palette_falls_back_to_lbs_with_one_warning() -> None:
    from engine.scene import Scene

    doc, _ = scaled_doc(armature_scale=(1.0, 2.0, 0.5))
    scene = Scene()
    scene.add_gltf(_asset(doc), fps=20.0, skin="dqs")
    batch = scene.batches()[0]
    assert batch.method == "dqs"
    from engine.commands.render import _step_to
    from engine.skinning.weighted import WeightedSkinner

    _step_to(scene, 8)
    pal = batch.palettes()
    sk = WeightedSkinner(batch.layout, 1, "dqs", name="squash.gltf")
    with pytest.warns(LoadWarning, match="squash.gltf.*falls back") as rec:
        sk.skin(pal)
        sk.skin(pal)
    assert len([r for r in rec if "falls back" in str(r.message)]) == 1
    lbs = WeightedSkinner(batch.layout, 1, "lbs")
    lbs.skin(pal)
    np.testing.assert_allclose(sk.positions, lbs.positions, atol=1e-6)


def test_retargeted_bvh_keeps_a_non_uniform_rest_scale() -> None:
    from anim_helpers import make_motion

    from engine.animation.clock import Player
    from engine.animation.name_retarget import retarget_by_name
    from engine.animation.track import Track
    from engine.formats.gltf import gltf_to_asset

    doc, ex = scaled_doc(armature_scale=(1.0, 2.0, 0.5), mid_scales=[[1, 1, 1]] * 3)
    a = gltf_to_asset(_asset(doc))
    mesh, sk = a.meshes[0], a.skeletons[0]
    bvh = make_motion(["root", "mid", "tip"], [-1, 0, 1],
                      [[0, 0, 0], [1, 0, 0], [1, 0, 0]],
                      [("Zrotation",), ("Zrotation",), ("Zrotation",)], [[0, 0, 0], [0, 0, 0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        clip = retarget_by_name(sk, mesh.skin_joints, bvh)
    player = Player([Track(skeleton=sk, clip=clip, skin_joints=mesh.skin_joints,
                           inverse_bind=mesh.inverse_bind)])
    # a BVH at its rest pose leaves the glTF at its rest pose, armature scale and all
    _, ref = spec_pose(doc, ex, 0.0)
    for _ in range(2):
        np.testing.assert_allclose(player.skin_matrices(), ref, atol=1e-7)
        player.next_frame()


@pytest.mark.gl
def test_check_passes_on_a_scaled_gltf(tmp_path: Path, capsys) -> None:
    from engine.cli import main

    doc, _ = scaled_doc(armature_scale=(1.0, 2.0, 0.5))
    path = tmp_path / "squash.gltf"
    path.write_text(json.dumps(doc))
    assert main(["check", str(path), "--frames", "12", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] is True


def _scaled_arm(frames):
    from anim_helpers import make_motion

    return make_motion(["Upper", "Lower"], [-1, 0], [[0, 0, 0], [1, 0, 0]],
                       [("Xposition", "Yposition", "Zposition", "Zrotation", "Xscale",
                         "Yscale"), ("Zrotation", "Zscale")], frames)


def test_scale_channels_pose_as_t_r_s_and_interpolate_linearly() -> None:
    from anim_helpers import arm_motion

    from engine.animation.clock import Player
    from engine.animation.pose import local_matrices, world_matrices
    from engine.animation.track import compose_poses

    m = _scaled_arm([[0.5, 0, 0, 90, 2.0, 1.0, 0, 3.0], [1.5, 0, 0, 0, 1.0, 0.5, 90, 1.0]])
    local = local_matrices(m)
    # frame 0: Upper = T(0.5, 0, 0) Rz(90) diag(2, 1, 1)
    np.testing.assert_allclose(local[0, 0, :3, :3], [[0, -1, 0], [2, 0, 0], [0, 0, 1]],
                               atol=1e-12)
    np.testing.assert_allclose(local[0, 1, :3, :3], np.diag([1.0, 1.0, 3.0]), atol=1e-12)
    world = world_matrices(m)
    np.testing.assert_allclose(world, np.stack([local[:, 0], local[:, 0] @ local[:, 1]], 1),
                               atol=1e-12)
    p = Player([m])
    np.testing.assert_allclose(p.world_matrices(), world[0], atol=1e-12)
    p.advance(0.05)  # half way: scales lerped
    q, t, s = p.local_pose()
    np.testing.assert_allclose(s, [[1.5, 0.75, 1.0], [1.0, 1.0, 2.0]], atol=1e-12)
    np.testing.assert_allclose(t[0], (1.0, 0, 0), atol=1e-12)
    # the crowd composer agrees with the player, next to a player without scale channels
    other = Player([arm_motion([[10, 20], [30, 40]])])
    other.advance(0.03)
    got = compose_poses([p, other], np.stack([np.eye(4), np.eye(4)]))
    np.testing.assert_allclose(got[0], p.skin_matrices(), atol=1e-12)
    np.testing.assert_allclose(got[1], other.skin_matrices(), atol=1e-12)
    # walking on the spot holds the root's X and Z, never a scale
    p.root_motion = False
    _, t, s = p.local_pose()
    assert t[0, 0] == 0.0 and s[0, 0] == pytest.approx(1.5)


def test_crossfade_into_a_scaled_motion_blends_the_scale_from_one() -> None:
    from anim_helpers import make_motion

    from engine.animation.clock import Player

    plain = make_motion(["Upper", "Lower"], [-1, 0], [[0, 0, 0], [1, 0, 0]],
                        [("Zrotation",), ("Zrotation",)], [[0, 0], [0, 0]])
    scaled = _scaled_arm([[0, 0, 0, 0, 3.0, 1.0, 0, 1.0]] * 2)
    p = Player([plain, scaled])
    p.switch(1, crossfade=1.0)
    p.advance(0.5)
    _, _, s = p.local_pose()
    np.testing.assert_allclose(s[0], (2.0, 1.0, 1.0), atol=1e-12)
