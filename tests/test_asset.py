"""The neutral asset model: the quaternion module, the clip sampler and the registry.

Every format's clip sampled by the one sampler must pose its skeleton as that
format's own reference path does: a BVH as :mod:`engine.animation.pose` (the Euler
route, checked against the seed's stack traversal in test_pose), a glTF as
:meth:`GltfAsset.skin_matrices` (the spec's formula, node by node).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from anim_helpers import random_motion
from test_gltf import two_bone_doc, write
from test_gltf_scale import scaled_doc

import engine
from engine.animation import pose
from engine.asset import Asset, Clip, JointTrack, Skeleton, quat
from engine.asset.sample import sample, sample_track, skin_matrices, world_matrices
from engine.formats.bvh import load_bvh
from engine.formats.errors import GpuskinError
from engine.formats.gltf import gltf_to_asset, load_gltf, parse_gltf
from engine.formats.motion import motion_asset
from engine.formats.registry import LOADERS, load

DATA = Path(__file__).parent / "data"
GLTFS = sorted((DATA / "gltf").glob("*.gltf"))
BVHS = sorted((DATA / "bvh").glob("*.bvh"))


# ------------------------------------------------------------------ quaternions


def test_quaternion_helpers_round_trip():
    rng = np.random.default_rng(3)
    q = quat.normalize(rng.normal(size=(200, 4)))
    assert np.allclose(quat.from_xyzw(quat.to_xyzw(q)), q)
    m = quat.to_matrices(q)
    back = quat.from_matrices(m)
    assert np.allclose(np.abs(np.sum(back * q, axis=-1)), 1.0, atol=1e-12)  # q or -q
    # half turns (w = 0) come back exactly too
    half = quat.normalize(np.c_[np.zeros(50), rng.normal(size=(50, 3))])
    assert np.allclose(quat.to_matrices(quat.from_matrices(quat.to_matrices(half))),
                       quat.to_matrices(half), atol=1e-12)


def test_euler_quaternions_are_the_product_in_channel_order():
    axes = np.array([2, 0, 1])
    deg = np.array([30.0, -70.0, 110.0])
    q = quat.euler_quaternions(axes, deg)
    r = pose.axis_rotations(axes, deg)
    assert np.allclose(quat.to_matrices(q), r[0] @ r[1] @ r[2], atol=1e-14)


# ------------------------------------------------------------------ BVH


def _bvh_sampled_world(motion):
    asset = motion_asset(motion)
    clip, sk = asset.clips[0], asset.skeletons[0]
    times = np.arange(motion.num_frames) * motion.frame_time
    return world_matrices(sk, sample(clip, sk, times))


@pytest.mark.parametrize("path", BVHS, ids=lambda p: p.name)
def test_bvh_clip_at_frame_times_poses_as_the_pose_path(path):
    motion = load_bvh(path)
    frames = slice(0, 400)  # the first 400 frames: each one a different pose
    sub = engine.Motion(joint_names=motion.joint_names, parents=motion.parents,
                        offsets=motion.offsets, channels=motion.channels,
                        channel_start=motion.channel_start, frame_time=motion.frame_time,
                        frames=motion.frames[frames], source=motion.source)
    want = pose.world_matrices(sub)
    got = _bvh_sampled_world(sub)
    assert np.max(np.abs(got - want)) <= 1e-12 * max(1.0, np.abs(want).max())


def test_bvh_clip_of_random_channel_orders_and_positions_poses_as_the_pose_path():
    rng = np.random.default_rng(11)
    for _ in range(5):
        motion = random_motion(rng, num_joints=12, num_frames=9)
        want = pose.world_matrices(motion)
        got = _bvh_sampled_world(motion)
        assert np.max(np.abs(got - want)) <= 1e-12


def test_bvh_asset_shape():
    motion = random_motion(np.random.default_rng(2), num_joints=6, num_frames=4,
                           frame_time=0.25)
    asset = motion_asset(motion)
    sk, clip = asset.skeletons[0], asset.clips[0]
    assert sk.names == tuple(motion.joint_names)
    assert np.array_equal(sk.translation, motion.offsets)
    assert np.array_equal(sk.rotation, np.tile([1.0, 0, 0, 0], (6, 1)))
    assert (clip.start, clip.end, clip.frame_time) == (0.0, 0.75, 0.25)
    # joint 1 has no channels: no track, so it keeps its rest (OFFSET, identity)
    assert all(tr.joint != 1 for tr in clip.tracks)
    assert {tr.interpolation for tr in clip.tracks} == {"LINEAR"}
    p = clip.sample(sk, 0.6)
    assert np.array_equal(p.translation[1], motion.offsets[1])
    # between frames: rotations slerped, translations linear, as playback does
    a, b = clip.sample(sk, 0.5), clip.sample(sk, 0.75)
    mid = clip.sample(sk, 0.625)
    assert np.allclose(mid.translation, 0.5 * (a.translation + b.translation))
    assert np.allclose(mid.rotation, quat.normalize(quat.slerp(a.rotation, b.rotation, 0.5)))


# ------------------------------------------------------------------ glTF


def _check_gltf(g, times, tol=1e-12):
    asset = gltf_to_asset(g)
    sk = asset.skeletons[0]
    mesh = asset.meshes[0]
    for clip, gclip in zip(asset.clips, g.clips, strict=True):
        poses = sample(clip, sk, np.asarray(times))
        got = skin_matrices(sk, mesh.skin_joints, mesh.inverse_bind, poses)
        for i, t in enumerate(times):
            want = g.skin_matrices(gclip, float(t))
            scale = max(1.0, np.abs(want).max())
            assert np.max(np.abs(got[i] - want)) <= tol * scale, (clip.name, t)
            one = skin_matrices(sk, mesh.skin_joints, mesh.inverse_bind, clip.sample(sk, t))
            assert np.array_equal(one, got[i])  # a scalar time is the same sample
    rest = skin_matrices(sk, mesh.skin_joints, mesh.inverse_bind)
    assert np.allclose(rest, g.skin_matrices(), atol=1e-12 * max(1.0, np.abs(rest).max()))


@pytest.mark.parametrize("path", GLTFS, ids=lambda p: p.name)
def test_gltf_clip_samples_as_skin_matrices(path):
    g = load_gltf(path)
    start = min(c.start for c in g.clips)
    end = max(c.end for c in g.clips)
    # before the start, at every key-ish place, between keys, past the end
    times = np.r_[start - 0.5, np.linspace(start, end, 97), end + 0.3]
    _check_gltf(g, times)


def test_gltf_step_cubicspline_matrix_node_and_a_late_start(tmp_path):
    doc, blob, _ = two_bone_doc(tmp_path)
    g = load_gltf(write(doc, blob, tmp_path / "two.gltf", "external"))
    assert {ch.interpolation for ch in g.clips[0].channels} == {"STEP", "CUBICSPLINE", "LINEAR"}
    _check_gltf(g, np.linspace(-0.2, 1.2, 71))
    # the same clip, every key 2.25 s later: sampled at absolute time, not from 0
    d = json.loads(json.dumps(doc))
    for acc in d["accessors"]:
        if acc.get("min") == [0.0] and acc.get("max") == [1.0]:
            acc["min"], acc["max"] = [2.25], [3.25]
    late_blob = bytearray(blob)
    a_t = d["animations"][0]["samplers"][0]["input"]
    view = d["bufferViews"][d["accessors"][a_t]["bufferView"]]
    off = view.get("byteOffset", 0) + d["accessors"][a_t].get("byteOffset", 0)
    times = np.frombuffer(blob, np.float32, 3, off) + np.float32(2.25)
    late_blob[off:off + 12] = times.tobytes()
    late = load_gltf(write(d, bytes(late_blob), tmp_path / "late.gltf", "external"))
    assert late.clips[0].start == pytest.approx(2.25)
    _check_gltf(late, np.linspace(2.0, 3.5, 61))
    a, b = gltf_to_asset(g), gltf_to_asset(late)
    for t in (0.0, 0.3, 0.5, 0.77, 1.0):
        pa = a.clips[0].sample(a.skeletons[0], t)
        pb = b.clips[0].sample(b.skeletons[0], t + 2.25)
        assert np.allclose(pa.rotation, pb.rotation, atol=1e-6)
        assert np.allclose(pa.translation, pb.translation, atol=1e-6)


def test_gltf_scaled_armature_and_scale_track():
    doc, _ = scaled_doc()
    g = parse_gltf(json.dumps(doc).encode(), source="squash.gltf")
    _check_gltf(g, np.linspace(-0.1, 1.1, 40))


def test_gltf_skeleton_is_parents_first_with_unique_names():
    doc, _ = scaled_doc()
    doc["nodes"][3]["name"] = "root"  # a second node called root
    asset = gltf_to_asset(parse_gltf(json.dumps(doc).encode(), source="dup.gltf"))
    sk = asset.skeletons[0]
    assert len(set(sk.names)) == sk.num_joints
    assert all(p < j for j, p in enumerate(sk.parents.tolist()))
    assert np.allclose(np.linalg.norm(sk.rotation, axis=1), 1.0)


# ------------------------------------------------------------------ the sampler alone


def _skeleton(n=2):
    return Skeleton(names=tuple(f"j{i}" for i in range(n)), parents=np.arange(n) - 1,
                    translation=np.ones((n, 3)), rotation=np.tile([1.0, 0, 0, 0], (n, 1)),
                    scale=np.ones((n, 3)))


def test_sampler_step_linear_cubic_by_the_spec():
    times = np.array([1.0, 2.0, 4.0])
    lin = JointTrack(0, "translation", "LINEAR", times, [[0, 0, 0], [2, 0, 0], [2, 4, 0]])
    step = JointTrack(1, "translation", "STEP", times, [[0, 0, 0], [1, 0, 0], [5, 0, 0]])
    assert np.allclose(sample_track(lin, 1.5), [1, 0, 0])
    assert np.allclose(sample_track(lin, 3.0), [2, 2, 0])
    assert np.allclose(sample_track(lin, [0.0, 9.0]), [[0, 0, 0], [2, 4, 0]])  # clamped
    assert np.allclose(sample_track(step, [1.0, 1.99, 2.0, 3.9, 4.0, 7.0])[:, 0],
                       [0, 0, 1, 1, 5, 5])
    v = np.zeros((3, 3, 3))
    v[:, 1, 0] = [0.0, 1.0, 0.0]  # values
    v[:, 2, 0] = [1.0, 0.0, 0.0]  # out-tangents
    v[:, 0, 0] = [0.0, 0.0, -3.0]  # in-tangents
    cub = JointTrack(0, "scale", "CUBICSPLINE", times, v)
    u, dt = 0.25, 2.0
    want = ((2 * u**3 - 3 * u**2 + 1) * 1.0 + (u**3 - 2 * u**2 + u) * 0.0 * dt
            + (-2 * u**3 + 3 * u**2) * 0.0 + (u**3 - u**2) * -3.0 * dt)
    assert sample_track(cub, 2.5)[0] == pytest.approx(want)
    clip = Clip("c", 0, (lin, step), start=1.0, end=4.0)
    p = clip.sample(_skeleton(), np.array([1.5, 3.0]))
    assert p.translation.shape == (2, 2, 3)
    assert np.array_equal(p.scale, np.ones((2, 2, 3)))  # untracked: the rest value
    assert np.array_equal(p.rotation[..., 0], np.ones((2, 2)))


def test_rotation_is_slerped_the_short_way_and_normalised_after():
    times = np.array([0.0, 1.0])
    a = quat.axis_quaternions(np.array(2), np.array(10.0))
    b = -quat.axis_quaternions(np.array(2), np.array(50.0))  # the same rotation, other sign
    tr = JointTrack(0, "rotation", "LINEAR", times, np.stack([a, b]))
    q = sample_track(tr, 0.5)
    want = quat.axis_quaternions(np.array(2), np.array(30.0))
    assert abs(abs(np.dot(q, want)) - 1.0) < 1e-14
    # keys a little off unit length (float files): the result is a unit quaternion
    off = JointTrack(0, "rotation", "LINEAR", times, np.stack([a * 1.0002, b * 0.9998]))
    q = sample_track(off, 0.3)
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-15)
    cub = JointTrack(0, "rotation", "CUBICSPLINE", times,
                     np.stack([np.stack([a * 0, a * 3, a]), np.stack([a, a * 3, a * 0])]))
    assert np.linalg.norm(sample_track(cub, 0.4)) == pytest.approx(1.0, abs=1e-15)


def test_morph_weight_tracks_come_back_per_mesh():
    w = JointTrack(0, "weights", "LINEAR", [0.0, 1.0], [[0.0, 1.0, 0.5], [1.0, 0.0, 0.5]])
    clip = Clip("m", 0, (w,), start=0.0, end=1.0)
    p = clip.sample(_skeleton(1), 0.25)
    assert np.allclose(p.weights[0], [0.25, 0.75, 0.5])


def test_world_matrices_compose_parents_first():
    sk = _skeleton(3)
    p = sample(Clip("none", 0, (), 0.0, 0.0), sk, 0.0)
    w = world_matrices(sk, p)
    assert np.allclose(w[:, :3, 3], [[1, 1, 1], [2, 2, 2], [3, 3, 3]])


# ------------------------------------------------------------------ the registry


def test_registry_reads_every_format_into_an_asset():
    obj = load(DATA / "obj" / "spider" / "spider.obj") if (DATA / "obj" / "spider" /
                                                          "spider.obj").exists() else None
    if obj is not None:
        assert isinstance(obj, Asset) and obj.meshes[0].kind == "static"
        assert not obj.skeletons and not obj.clips
    bvh = engine.load(BVHS[0])
    assert len(bvh.skeletons) == 1 and len(bvh.clips) == 1 and not bvh.meshes
    g = engine.load(DATA / "gltf" / "RiggedSimple.gltf")
    assert g.meshes[0].kind == "skin" and g.clips[0].start > 0
    assert g.meters_per_unit == 1.0
    assert set(LOADERS) >= {".obj", ".bvh", ".gltf", ".glb"}


def test_registry_refuses_an_unknown_extension_with_path_and_reason(tmp_path):
    p = tmp_path / "model.xyz"
    p.write_text("")
    with pytest.raises(GpuskinError) as e:
        load(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}: ") and "'.xyz'" in msg and ".gltf" in msg
    with pytest.raises(GpuskinError, match="no extension"):
        load(tmp_path / "noext")


def test_registry_lists_loader_warnings_in_the_asset():
    with pytest.warns(engine.LoadWarning, match="renormalised"):
        a = load(DATA / "gltf" / "RiggedFigure.gltf")
    assert any("renormalised" in w for w in a.warnings)


# ------------------------------------------------------------------ playback of clips


def test_a_bvh_tracks_table_is_the_pose_modules_rows_bit_for_bit():
    from engine.animation.track import Track

    rng = np.random.default_rng(5)
    for motion in [random_motion(rng, num_joints=10, num_frames=7), load_bvh(BVHS[0])]:
        tr = Track(motion)
        want = np.concatenate([pose.local_quaternions(motion), pose.local_translations(motion)],
                              axis=-1)
        assert not tr.keyed and tr.table is not None
        assert np.array_equal(tr.table, want)
        assert np.array_equal(tr.rest_world, pose.rest_world_matrices(motion))


def _gltf_player(path, fps=30.0, **kw):
    from engine.animation.clock import Player
    from engine.animation.track import Track

    a = load(path)
    mesh, sk = a.meshes[0], a.skeletons[0]
    tracks = [Track(skeleton=sk, clip=c, skin_joints=mesh.skin_joints,
                    inverse_bind=mesh.inverse_bind, frame_time=1.0 / fps) for c in a.clips]
    return a, Player(tracks, **kw)


def _palette_at(a, t):
    mesh, sk = a.meshes[0], a.skeletons[0]
    return skin_matrices(sk, mesh.skin_joints, mesh.inverse_bind, a.clips[0].sample(sk, t))


@pytest.mark.filterwarnings("ignore:.*renormalised")
@pytest.mark.parametrize("name", ["RiggedSimple.gltf", "RiggedFigure.gltf"])
def test_a_gltf_clip_plays_at_absolute_time_and_loops_as_threejs(name):
    a, p = _gltf_player(DATA / "gltf" / name)
    clip = a.clips[0]
    end = clip.end  # three.js's duration: the last key time (the clip may start after 0)
    assert p.track.keyed and p.track.period == pytest.approx(end)
    for t in (0.0, 0.01, 0.5, 1.0, end - 1e-3, end + 0.25, 2 * end + 0.6, 3 * end - 0.01):
        p.rewind()
        p.advance(t)
        want = _palette_at(a, t % end)  # absolute clip time, no shift by the start
        assert np.allclose(p.skin_matrices(), want, atol=1e-12), t
    # no held frame at the wrap: just before and just after it the poses are the end's and
    # the start's, which next_frame reaches one frame time apart
    p.rewind()
    steps = [p.time]
    for _ in range(int(3 * end * 30) + 2):
        p.next_frame()
        steps.append(p.time)
    want = [(s + 1 / 30) % end for s in steps[:-1]]  # one frame time on, modulo the period
    assert np.allclose(steps[1:], want, atol=1e-9)
    assert sum(b < a for a, b in zip(steps, steps[1:], strict=False)) == 3  # three wraps


def test_a_gltf_clip_is_posed_by_the_crowd_composer_like_the_player():
    from engine.animation.track import compose_poses

    a, p = _gltf_player(DATA / "gltf" / "SimpleSkin.gltf")
    _, q = _gltf_player(DATA / "gltf" / "SimpleSkin.gltf")
    p.advance(1.3)
    q.advance(4.9)
    G = np.stack([np.eye(4), np.diag([2.0, 2.0, 2.0, 1.0])])
    got = compose_poses([p, q], G)
    assert np.allclose(got[0], p.skin_matrices(), atol=1e-12)
    assert np.allclose(got[1], G[1] @ q.skin_matrices(), atol=1e-12)
    # the skeleton's world matrices are the whole tree's; at rest the palette is the bind
    assert p.world_matrices().shape[0] == a.skeletons[0].num_joints
    p.rest_pose()
    assert np.array_equal(p.skin_matrices(), np.broadcast_to(np.eye(4), (2, 4, 4)))


def test_a_clip_starting_after_zero_holds_its_first_key_before_its_start():
    a, p = _gltf_player(DATA / "gltf" / "RiggedSimple.gltf", fps=24)
    start = a.clips[0].start
    assert start > 0
    first = _palette_at(a, start)
    assert np.allclose(p.skin_matrices(), first, atol=1e-12)  # t = 0 < start: clamped
    for _ in range(24):
        p.next_frame()
    assert p.time == pytest.approx(1.0)
    assert np.allclose(p.skin_matrices(), _palette_at(a, 1.0), atol=1e-12)
    assert not np.allclose(p.skin_matrices(), _palette_at(a, 1.0 + start), atol=1e-4)


# ------------------------------------------------------------------ scene files


@pytest.mark.filterwarnings("ignore:.*renormalised")
def test_a_scene_file_names_a_gltf_model(tmp_path):
    from engine.commands.render import _step_to
    from engine.scenefile import format_scene, parse_spec, read_spec

    fig = (DATA / "gltf" / "RiggedFigure.gltf").as_posix()
    toml = (f'[models]\nfig = "{fig}"\nbox = {{ file = "{fig}" }}\n'
            '[[instance]]\nmodel = "fig"\nposition = [1.0, 0.0, 0.0]\nspeed = 2.0\n'
            '[[static]]\nmodel = "box"\n')
    path = tmp_path / "s.toml"
    path.write_text(toml)
    spec = read_spec(path)
    assert spec.instances[0].motions == [] and spec.instances[0].skin == "smooth"
    scene = spec.build()
    [ch] = scene.characters
    assert len(scene.statics) == 1 and ch.player.track.keyed and ch.player.speed == 2.0
    _step_to(scene, 9)
    a = load(DATA / "gltf" / "RiggedFigure.gltf")
    pal = scene.batches()[0].palettes()[0].astype(np.float64)
    want = ch.G @ _palette_at(a, 9 / 30)
    assert np.allclose(pal[:-1], want, atol=1e-5)
    # written back, it reads the same
    again = parse_spec(format_scene(spec), source="again.toml", base_dir=tmp_path)
    assert again.instances[0].motions == [] and again.instances[0].model == "fig"
    # a BVH whose joints match none of the glTF's (and no humanoid): the scene's line
    bvh = (tmp_path / "arm.bvh").as_posix()
    (tmp_path / "arm.bvh").write_text(
        "HIERARCHY\nROOT X\n{\n OFFSET 0 0 0\n CHANNELS 1 Zrotation\n JOINT Y\n {\n"
        "  OFFSET 1 0 0\n  CHANNELS 1 Zrotation\n  End Site\n  {\n   OFFSET 1 0 0\n  }\n"
        " }\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n0 0\n10 20\n")
    bad = tmp_path / "bad.toml"
    bad.write_text(f'[models]\nfig = "{fig}"\n[motions]\nwalk = "{bvh}"\n'
                   '[[instance]]\nmodel = "fig"\nmotions = ["walk"]\n')
    with pytest.raises(engine.ParseError, match=r"bad.toml:\d+: .*fewer than two"):
        read_spec(bad).build()


def test_a_gltf_clip_plays_once_and_pingpong_on_its_timeline():
    a, p = _gltf_player(DATA / "gltf" / "SimpleSkin.gltf", mode="once")
    end = a.clips[0].end
    p.advance(end + 2.0)
    assert p.finished and np.allclose(p.skin_matrices(), _palette_at(a, end), atol=1e-12)
    a, q = _gltf_player(DATA / "gltf" / "SimpleSkin.gltf", mode="pingpong")
    q.advance(end + 1.5)  # on the way back: 1.5 s before the end
    assert np.allclose(q.skin_matrices(), _palette_at(a, end - 1.5), atol=1e-12)
    q.advance(end - 1.5 + 0.25)  # past the start again: 0.25 s into the next period
    assert np.allclose(q.skin_matrices(), _palette_at(a, 0.25), atol=1e-12)
