"""``gpuskin export``: the glTF it writes reopens with the posed vertices ``bake`` gives
for the scene it came from, keeps morph targets and materials, loads in pygltflib and
trimesh, and an unwritable target is one line, exit 2, nothing written."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from engine.cli import main

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def demo_files(tmp_path_factory) -> Path:
    """The demo's OBJ, MTL and BVH files (generated in code), written once."""
    d = tmp_path_factory.mktemp("demo")
    assert main(["demo", "--export", str(d / "demo"), "--skin", "smooth"]) == 0
    return d / "demo"


def part_order(model) -> np.ndarray:
    """The model vertices of each part's triangles, part by part: the vertex order the
    exported file has when it is read back (one primitive a part)."""
    return np.concatenate([np.unique(model.triangles[p.first:p.first + p.count])
                           for p in model.parts if p.count])


def reopened(path: Path, frames: tuple[int, int, int], fps: float) -> dict:
    from engine.pipeline.bake import bake_gltf

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return bake_gltf(str(path), frames, fps)


def export(args: list[str], out: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["export", *args, "-o", str(out)]) == 0


@pytest.mark.parametrize("skin", ["rigid", "smooth"])
@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_obj_and_bvh_export_reopens_with_the_baked_vertices(demo_files, tmp_path, skin,
                                                            suffix) -> None:
    from engine.commands._scene_args import scene_from_args
    from engine.pipeline.bake import bake_scene
    from engine.pipeline.export import _layout_model

    files = [str(demo_files / "alex.obj"), str(demo_files / "walk.bvh")]
    out = tmp_path / f"alex{suffix}"
    export([*files, "--skin", skin], out)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        args = type("A", (), {"files": files, "skin": skin, "unit_scale": "auto",
                              "spacing": None})()
        scene = scene_from_args(args)
    batch = scene.batches()[0]
    ft = batch.characters[0].player.motion.frame_time
    n = batch.characters[0].player.tracks[0].num_frames
    frames = (0, n, max(n // 7, 1))
    want = bake_scene(scene, frames)
    order = part_order(_layout_model(batch.layout, batch.model))
    got = reopened(out, frames, 1.0 / ft)
    size = np.ptp(want["positions"][0], axis=0).max()
    np.testing.assert_allclose(got["times"], want["times"], atol=1e-9)
    for f in range(len(want["times"])):
        err = np.abs(got["positions"][f] - want["positions"][f][order]).max()
        assert err <= 1e-5 * size, (f, err / size)
    assert np.abs(want["positions"][-1] - want["positions"][0]).max() > 1e-2 * size


def test_a_gltf_export_keeps_its_skin_and_clip(tmp_path) -> None:
    from engine.formats.gltf import load_gltf

    src = DATA / "gltf" / "RiggedFigure.gltf"
    out = tmp_path / "rf.glb"
    export([str(src)], out)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a, b = load_gltf(src), load_gltf(out)
    assert b.node_names[:len(a.node_names)] == a.node_names or set(a.node_names) <= set(
        b.node_names)
    assert [c.name for c in b.clips] == [c.name for c in a.clips]
    frames = (0, 40, 3)
    want, got = reopened(src, frames, 24.0), reopened(out, frames, 24.0)
    order = part_order(a.model)
    size = np.ptp(want["positions"][0], axis=0).max()
    assert np.abs(got["positions"] - want["positions"][:, order]).max() <= 1e-5 * size


def test_morph_targets_and_their_animation_survive_the_export(tmp_path) -> None:
    from engine.formats.gltf import load_gltf

    src = DATA / "gltf" / "morph" / "AnimatedMorphCube.gltf"
    out = tmp_path / "cube.gltf"
    export([str(src)], out)
    b = load_gltf(out)
    assert b.morph is not None and len(b.morph.names) == 2
    frames = (0, 120, 11)
    want, got = reopened(src, frames, 30.0), reopened(out, frames, 30.0)
    order = part_order(load_gltf(src).model)
    assert np.abs(got["positions"] - want["positions"][:, order]).max() <= 1e-5 * 2.0
    assert np.abs(want["positions"][3] - want["positions"][0]).max() > 0.1


def test_materials_and_textures_are_embedded(demo_files, tmp_path) -> None:
    import pygltflib

    src = DATA / "obj" / "spider" / "spider.obj"
    out = tmp_path / "spider.glb"
    export([str(src), str(DATA / "bvh" / "cmu_01_01.bvh"), "--unit-scale", "1"], out)
    from engine.formats import load_obj

    g = pygltflib.GLTF2().load(str(out))
    model = load_obj(src)
    used = {p.material for p in model.parts}
    assert sorted(m.name for m in g.materials) == sorted(used)
    assert len(g.images) == sum(1 for m in used if model.materials[m].map_kd)
    assert all(im.bufferView is not None and im.mimeType == "image/jpeg" for im in g.images)
    assert not list(tmp_path.glob("*.jpg"))  # nothing beside it


def test_pygltflib_and_trimesh_load_the_demo_export(demo_files, tmp_path) -> None:
    import pygltflib
    import trimesh

    out = tmp_path / "demo.glb"
    export([str(demo_files / "scene.toml")], out)
    g = pygltflib.GLTF2().load(str(out))
    assert len(g.skins) == 6 and len(g.animations) >= 1
    doc = json.loads(Path(out).read_bytes()[20:20 + int.from_bytes(
        Path(out).read_bytes()[12:16], "little")])
    vertices = sum(doc["accessors"][p["attributes"]["POSITION"]]["count"]
                   for m in doc["meshes"] for p in m["primitives"])
    scene = trimesh.load(str(out))
    assert isinstance(scene, trimesh.Scene)
    assert sum(len(geom.vertices) for geom in scene.geometry.values()) == vertices


@pytest.mark.parametrize("target, reason", [
    ("/proc/gpuskin_test.glb", "cannot write"),
    ("{file}/under.glb", "is a file, not a directory"),
    ("{tmp}/out.fbx", "export writes .glb or .gltf"),
])
def test_an_unwritable_target_is_one_line_and_nothing_is_written(tmp_path, capsys, target,
                                                                  reason) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    out = target.format(file=blocker, tmp=tmp_path)
    code = main(["export", str(DATA / "gltf" / "SimpleSkin.gltf"), "-o", out])
    err = capsys.readouterr().err
    assert code == 2 and reason in err and err.count("\n") == 1 and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_bad_input_to_export_is_one_line(tmp_path, capsys) -> None:
    bad = tmp_path / "bad.gltf"
    bad.write_text('{"asset": {"version": 1}}')
    assert main(["export", str(bad), "-o", str(tmp_path / "o.glb")]) == 2
    err = capsys.readouterr().err
    assert "glTF 1.0 is not supported" in err and err.count("\n") == 1
    assert not (tmp_path / "o.glb").exists()


@pytest.mark.parametrize("name", ["huesitos.fbx", "animation_with_skeleton.fbx"])
def test_an_fbx_export_keeps_its_skin_and_clip(tmp_path, name) -> None:
    """An FBX through the neutral model: the glTF reopens with the posed vertices of the
    FBX asset, sampled by the asset model at the same times."""
    from engine.asset.sample import skin_matrices
    from engine.formats.gltf import load_gltf
    from engine.formats.registry import load

    src = DATA / "fbx" / name
    out = tmp_path / "fbx.glb"
    export([str(src)], out)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        asset = load(src)
        back = load_gltf(out)
    [mesh] = asset.meshes
    clip = asset.clips[0]
    order = part_order(mesh.model)
    for t in np.linspace(clip.start, clip.end, 5):
        pal = skin_matrices(asset.skeletons[0], mesh.skin_joints, mesh.inverse_bind,
                            clip.sample(asset.skeletons[0], float(t)))
        m = np.einsum("vk,vkij->vij", mesh.weights.astype(np.float64), pal[mesh.joints])
        want = (np.einsum("vij,vj->vi", m[:, :3, :3], mesh.model.positions) + m[:, :3, 3])
        got_m = back.skin_matrices(back.clips[0], float(t))
        gm = np.einsum("vk,vkij->vij", back.weights.astype(np.float64), got_m[back.joints])
        got = np.einsum("vij,vj->vi", gm[:, :3, :3], back.model.positions) + gm[:, :3, 3]
        size = np.ptp(want, axis=0).max()
        assert np.abs(got - want[order]).max() <= 1e-5 * size, t


def test_a_gltf_with_a_retargeted_bvh_keeps_its_skin_with_the_new_clip(tmp_path) -> None:
    from engine.pipeline.bake import bake_scene
    from engine.pipeline.export import _layout_model
    from engine.pipeline.files import scene_from_files

    files = [str(DATA / "gltf" / "RiggedFigure.gltf"), str(DATA / "bvh" / "mixamo_freebvh.bvh")]
    out = tmp_path / "retargeted.glb"
    export(files, out)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = scene_from_files(files)
    batch = scene.batches()[0]
    player = batch.characters[0].player
    n = player.tracks[0].num_frames
    frames = (0, n, max(n // 5, 1))
    want = bake_scene(scene, frames)
    got = reopened(out, frames, 1.0 / player.motion.frame_time)
    order = part_order(_layout_model(batch.layout, batch.model))
    size = np.ptp(want["positions"][0], axis=0).max()
    assert np.abs(got["positions"] - want["positions"][:, order]).max() <= 1e-5 * size
    assert np.abs(want["positions"][-1] - want["positions"][0]).max() > 1e-2 * size
    # the skin is the file's own: its weights, per vertex
    from engine.formats.gltf import load_gltf

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        src, back = load_gltf(files[0]), load_gltf(out)
    np.testing.assert_allclose(np.sort(back.weights, axis=1),
                               np.sort(src.weights[order], axis=1), atol=1e-6)
