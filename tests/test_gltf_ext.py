"""glTF extensions and morph targets: real files (gltfpack's output, Khronos samples)
against their uncompressed originals and the extensions' own formulas, and malformed
extension data refused with the place."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree
from test_gltf import broken, two_bone_doc
from test_gltf_corpus import Ref

from engine.formats.errors import ParseError
from engine.formats.gltf import load_gltf, parse_gltf

DATA = Path(__file__).parent / "data" / "gltf"


def quiet_load(path: Path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_gltf(path)


# ---------------------------------------------------------------- KHR_mesh_quantization


def test_gltfpack_quantized_figure_poses_like_the_original() -> None:
    """gltfpack's default output (14-bit positions, 8-bit normals and weights, the
    dequantisation folded into the inverse bind matrices, animation resampled) poses
    like the float file to its quantisation step."""
    from engine.pipeline.bake import bake_gltf

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # within the first loop: gltfpack's resampling ends the clip at 1.267 s, not
        # 1.25 s, so the two loop with different periods (three.js's LoopRepeat)
        a = bake_gltf(str(DATA / "RiggedFigure.gltf"), (0, 38, 12), 30)
        b = bake_gltf(str(DATA / "RiggedFigure_q.glb"), (0, 38, 12), 30)
    size = np.ptp(a["positions"][0], axis=0).max()
    for f in range(a["positions"].shape[0]):
        d = cKDTree(a["positions"][f]).query(b["positions"][f])[0]
        assert d.max() <= 5e-4 * size, f


def test_quantized_texcoords_and_transform_give_the_original_uvs() -> None:
    """gltfpack writes uint16 normalised TEXCOORD_0 and a KHR_texture_transform that
    scales it back: the loaded uvs are the float file's."""
    o = quiet_load(DATA / "ext" / "BoxTextured" / "BoxTextured.gltf")
    q = quiet_load(DATA / "ext" / "BoxTextured_q.glb")
    orig, qm = o.model, q.model

    def world(asset):  # vertices and normals in world space (the nodes hold the
        # dequantisation, and the original's Z-up turn)
        m = asset.world_matrices()[asset.palette_nodes[asset.joints[:, 0]]]
        p = np.einsum("vij,vj->vi", m[:, :3, :3], asset.model.positions) + m[:, :3, 3]
        n = np.einsum("vij,vj->vi", m[:, :3, :3], asset.model.normals)
        return np.c_[p / np.ptp(p, axis=0).max(), n / np.linalg.norm(n, axis=1)[:, None]]

    key_o, key_q = world(o), world(q)
    d, idx = cKDTree(key_o).query(key_q)
    assert d.max() < 1e-2
    # gltfpack may move a chart by whole texture repeats (the sampler repeats)
    shift = qm.uvs - orig.uvs[idx]
    # to half of gltfpack's 12-bit step over the uv range (16 / 4095 / 2)
    np.testing.assert_allclose(shift, np.rint(shift), atol=2e-3)
    [sampler] = [m.map_kd_sampler for m in qm.materials.values()]
    for axis, wrap in enumerate((sampler.wrap_s, sampler.wrap_t)):
        if wrap == 33648:  # MIRRORED_REPEAT repeats every 2
            assert np.all(np.rint(shift[:, axis]) % 2 == 0)
        elif wrap != 10497:  # CLAMP_TO_EDGE: no shift at all
            assert np.all(np.rint(shift[:, axis]) == 0)
    assert np.ptp(orig.uvs) > 0.5


def test_texture_transform_sample_follows_the_extension_formula() -> None:
    """Khronos' TextureTransformTest: each material's uvs are the file's through
    ``T(offset) R(rotation) S(scale)`` as the extension writes it (3x3, v down)."""
    path = DATA / "ext" / "TextureTransformTest" / "TextureTransformTest.gltf"
    ref = Ref(path)
    asset = quiet_load(path)
    model = asset.model
    start = 0
    checked = 0
    for _, prim in ref.primitives():
        raw = ref.accessor(prim["attributes"]["TEXCOORD_0"])
        n = raw.shape[0]
        mat = ref.doc["materials"][prim["material"]]
        tt = mat["pbrMetallicRoughness"]["baseColorTexture"].get("extensions", {}).get(
            "KHR_texture_transform", {})
        ox, oy = tt.get("offset", [0, 0])
        r = tt.get("rotation", 0.0)
        sx, sy = tt.get("scale", [1, 1])
        t = np.array([[1, 0, ox], [0, 1, oy], [0, 0, 1]])
        rot = np.array([[math.cos(r), math.sin(r), 0], [-math.sin(r), math.cos(r), 0],
                        [0, 0, 1]])
        s = np.array([[sx, 0, 0], [0, sy, 0], [0, 0, 1]])
        want = (t @ rot @ s @ np.c_[raw, np.ones(n)].T).T[:, :2]
        got = model.uvs[start:start + n] * (1, -1) + (0, 1)  # back to glTF's v down
        np.testing.assert_allclose(got, want, atol=1e-6)
        checked += bool(tt)
        start += n
    assert checked == 6


def test_emissive_strength_multiplies_the_emissive_factor(tmp_path) -> None:
    doc, blob, _ = two_bone_doc(tmp_path)

    def add(d: dict) -> None:
        d["materials"][0].update({"emissiveFactor": [0.5, 0.25, 1.0], "extensions": {
            "KHR_materials_emissive_strength": {"emissiveStrength": 4.0}}})
        d["extensionsUsed"] = ["KHR_materials_emissive_strength"]
        d["extensionsRequired"] = ["KHR_materials_emissive_strength"]

    asset = parse_gltf(broken(doc, blob, add), source="e.gltf")
    assert asset.model.materials["skin"].ke == (2.0, 1.0, 4.0)


def test_a_texture_coordinate_set_other_than_0_is_read(tmp_path) -> None:
    doc, blob, _ = two_bone_doc(tmp_path)
    prim = doc["meshes"][0]["primitives"][0]
    n = doc["accessors"][prim["attributes"]["POSITION"]]["count"]
    uv1 = np.tile([[0.25, 0.75]], (n, 1)).astype(np.float32)
    blob2 = blob + uv1.tobytes()

    def add(d: dict) -> None:
        d["buffers"][0]["byteLength"] = len(blob2)
        d["bufferViews"].append({"buffer": 0, "byteOffset": len(blob),
                                 "byteLength": uv1.nbytes})
        d["accessors"].append({"bufferView": len(d["bufferViews"]) - 1, "componentType": 5126,
                               "count": n, "type": "VEC2"})
        d["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_1"] = len(d["accessors"]) - 1
        d["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["texCoord"] = 1

    asset = parse_gltf(broken(doc, blob2, add), source="uv1.gltf")
    np.testing.assert_allclose(asset.model.uvs[:n], np.tile([[0.25, 0.25]], (n, 1)))


# ---------------------------------------------------------------- refusals


@pytest.mark.parametrize("name, message", [
    ("RiggedFigure_meshopt.glb", "meshopt-compressed buffers (EXT_meshopt_compression) are not "
                                 "supported"),
    ("gltf1_Cube_v1.gltf", "glTF 1.0 is not supported"),
])
def test_refused_real_files_say_why_in_one_line(name: str, message: str, capsys) -> None:
    from engine.cli import main

    path = DATA / "refused" / name
    with pytest.raises(ParseError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_gltf(path)
    assert main(["info", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "Traceback" not in err


@pytest.mark.parametrize("version", [1, 1.0, "1.0", "1"])
def test_gltf1_is_named_as_such(tmp_path, version) -> None:
    doc, blob, _ = two_bone_doc(tmp_path)
    data = broken(doc, blob, lambda d: d["asset"].update(version=version))
    with pytest.raises(ParseError, match="glTF 1.0 is not supported"):
        parse_gltf(data, source="v1.gltf")


def test_draco_and_unknown_required_extensions_are_refused(tmp_path) -> None:
    doc, blob, _ = two_bone_doc(tmp_path)
    data = broken(doc, blob, lambda d: d.update(extensionsRequired=[
        "KHR_mesh_quantization", "KHR_draco_mesh_compression"]))
    with pytest.raises(ParseError, match="Draco"):
        parse_gltf(data, source="d.gltf")
    data = broken(doc, blob, lambda d: d.update(extensionsRequired=["EXT_fancy"]))
    with pytest.raises(ParseError, match="required extensions are not supported: EXT_fancy"):
        parse_gltf(data, source="d.gltf")


def _material_with(ext: dict) -> object:
    def add(d: dict) -> None:
        d["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["extensions"] = {
            "KHR_texture_transform": ext}
    return add


@pytest.mark.parametrize("ext, message", [
    ({"offset": [1]}, "offset: expected 2 numbers"),
    ({"scale": "big"}, "scale: expected 2 numbers"),
    ({"rotation": [0.3]}, "rotation: expected a number"),
    ({"texCoord": -1}, "texCoord: expected an integer"),
    ("not an object", "must be an object"),
])
def test_malformed_texture_transform_is_refused_at_its_line(tmp_path, ext, message) -> None:
    doc, blob, _ = two_bone_doc(tmp_path)
    data = broken(doc, blob, _material_with(ext))
    with pytest.raises(ParseError, match=message) as info:
        parse_gltf(data, source="tt.gltf")
    text = data.decode()
    line = int(str(info.value).split(":")[1])
    assert "KHR_texture_transform" in "\n".join(text.splitlines()[line - 2:line + 1])


def test_malformed_emissive_strength_is_refused(tmp_path) -> None:
    doc, blob, _ = two_bone_doc(tmp_path)
    data = broken(doc, blob, lambda d: d["materials"][0].update(extensions={
        "KHR_materials_emissive_strength": {"emissiveStrength": -2}}))
    with pytest.raises(ParseError, match="emissiveStrength: expected a number >= 0"):
        parse_gltf(data, source="es.gltf")


def test_cli_refuses_malformed_extension_data_in_one_line(tmp_path, capsys) -> None:
    from engine.cli import main

    doc, blob, _ = two_bone_doc(tmp_path)
    path = tmp_path / "bad_tt.gltf"
    path.write_bytes(broken(doc, blob, _material_with({"offset": "x"})))
    assert main(["info", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{path}:") and err.count("\n") == 1
    json.loads(path.read_text())


# ---------------------------------------------------------------- morph targets


def morph_doc(tmp_path) -> tuple[dict, bytes]:
    """two_bone_doc with two morph targets on the skinned mesh (POSITION and NORMAL
    deltas on both primitives, which share their accessors), default weights, a
    LINEAR weights animation and a texture transform: the new reader paths at once."""
    doc, blob, _ = two_bone_doc(tmp_path)
    prim = doc["meshes"][0]["primitives"][0]
    n = doc["accessors"][prim["attributes"]["POSITION"]]["count"]
    rng = np.random.default_rng(7)
    parts = [rng.uniform(-0.3, 0.3, (n, 3)).astype(np.float32) for _ in range(4)]
    times = np.array([0.0, 0.5, 1.0], np.float32)
    wts = np.array([[0.0, 1.0], [0.5, 0.25], [1.0, -0.5]], np.float32)
    extra = b"".join(p.tobytes() for p in parts) + times.tobytes() + wts.tobytes()
    d = json.loads(json.dumps(doc))
    first = len(d["accessors"])
    at = len(blob)
    for p in parts:
        d["bufferViews"].append({"buffer": 0, "byteOffset": at, "byteLength": p.nbytes})
        d["accessors"].append({"bufferView": len(d["bufferViews"]) - 1, "componentType": 5126,
                               "count": n, "type": "VEC3"})
        at += p.nbytes
    for arr, kind in ((times, "SCALAR"), (wts, "SCALAR")):
        d["bufferViews"].append({"buffer": 0, "byteOffset": at, "byteLength": arr.nbytes})
        d["accessors"].append({"bufferView": len(d["bufferViews"]) - 1, "componentType": 5126,
                               "count": arr.size, "type": kind})
        at += arr.nbytes
    d["accessors"][first + 4].update(min=[0.0], max=[1.0])
    targets = [{"POSITION": first, "NORMAL": first + 1},
               {"POSITION": first + 2, "NORMAL": first + 3}]
    for p in d["meshes"][0]["primitives"]:
        p["targets"] = targets
    d["meshes"][0]["weights"] = [0.25, 0.5]
    d["meshes"][0]["extras"] = {"targetNames": ["smile", "blink"]}
    d["animations"][0]["samplers"].append({"input": first + 4, "output": first + 5})
    d["animations"][0]["channels"].append({"sampler": len(d["animations"][0]["samplers"]) - 1,
                                           "target": {"node": 3, "path": "weights"}})
    d["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["extensions"] = {
        "KHR_texture_transform": {"offset": [0.1, 0.2], "rotation": 0.3, "scale": [2, 3]}}
    d["extensionsUsed"] = ["KHR_texture_transform"]
    d["buffers"][0]["byteLength"] = at
    return d, blob + extra


def test_morph_targets_are_read_with_names_defaults_and_animation(tmp_path) -> None:
    doc, blob = morph_doc(tmp_path)
    asset = parse_gltf(broken(doc, blob, lambda d: None), source="m.gltf")
    m = asset.morph
    assert m is not None and m.names == ("smile", "blink")
    assert m.positions.shape == (2, asset.model.num_vertices, 3)
    np.testing.assert_array_equal(m.default_weights, [0.25, 0.5])
    np.testing.assert_allclose(asset.morph_weights(), [0.25, 0.5])
    np.testing.assert_allclose(asset.morph_weights(asset.clips[0], 0.75), [0.75, -0.125])
    np.testing.assert_allclose(asset.morph_weights(asset.clips[0], 5.0), [1.0, -0.5])
    # the second mesh (no targets) has zero deltas
    n = doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]["count"]
    assert not m.positions[:, 2 * n:].any() and m.positions[:, :2 * n].any()


def test_animated_morph_cube_bakes_as_the_spec_says() -> None:
    """Khronos' AnimatedMorphCube, read here by json and numpy: the posed vertex is
    ``W_node (p + sum_t w_t(t) dp_t)`` with the weights interpolated linearly."""
    from engine.pipeline.bake import bake_gltf

    path = DATA / "morph" / "AnimatedMorphCube.gltf"
    ref = Ref(path)
    [(node, prim)] = ref.primitives()
    p = ref.accessor(prim["attributes"]["POSITION"])
    deltas = np.array([ref.accessor(t["POSITION"]) for t in prim["targets"]])
    smp = ref.doc["animations"][0]["samplers"][0]
    times = ref.accessor(smp["input"])[:, 0]
    keys = ref.accessor(smp["output"]).reshape(len(times), -1)
    world = ref.world(node, {})
    baked = bake_gltf(str(path), (0, 127, 7), 30)
    moved = 0.0
    for f, t in enumerate(baked["times"]):
        w = np.array([np.interp(t, times, keys[:, k]) for k in range(keys.shape[1])])
        want = (world @ np.c_[p + np.tensordot(w, deltas, 1), np.ones(len(p))].T).T[:, :3]
        size = np.ptp(want, axis=0).max()
        assert np.abs(baked["positions"][f] - want).max() <= 1e-5 * size, f
        moved = max(moved, float(np.abs(baked["positions"][f] - baked["positions"][0]).max()))
    assert moved > 0.5  # the targets move it (the cube is 2 units wide)


def test_quantized_morph_cube_morphs_like_the_original() -> None:
    """gltfpack's quantised deltas and 8-bit weights: the same cube to the weights' step
    (two targets, each weight to 1/255, times the largest delta, 1.9 units: 1.5e-2; the
    cube is 2 units wide)."""
    from engine.pipeline.bake import bake_gltf

    a = bake_gltf(str(DATA / "morph" / "AnimatedMorphCube.gltf"), (0, 127, 9), 30)
    b = bake_gltf(str(DATA / "morph" / "AnimatedMorphCube_q.glb"), (0, 127, 9), 30)
    for f in range(a["positions"].shape[0]):
        d = cKDTree(a["positions"][f]).query(b["positions"][f])[0]
        assert d.max() <= 1.5e-2, f


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d["meshes"][0]["primitives"][0]["targets"][0].update(POSITION=0),
     None),  # accessor 0 is the VEC3 positions: a valid count, accepted
    (lambda d: d["meshes"][0]["primitives"][0]["targets"][1].update(POSITION=5),
     "morph target 1 POSITION must be VEC3"),
    (lambda d: d["meshes"][0].update(weights=[1.0]), "weights: 1 of them for 2 morph targets"),
    (lambda d: d["meshes"][0]["primitives"][1].update(
        targets=d["meshes"][0]["primitives"][1]["targets"][:1]),
     "1 morph targets, primitive 0 of the mesh has 2"),
    (lambda d: d["nodes"][3].update(weights=["a", 2]), "weights: expected an array of numbers"),
    (lambda d: d["meshes"][0]["primitives"][0].update(targets={}), "targets must be an array"),
    (lambda d: d["meshes"][0]["primitives"][0]["targets"].__setitem__(0, 3),
     "morph target 0 must be an object"),
])
def test_morph_targets_with_wrong_shapes_are_refused(tmp_path, mutate, message) -> None:
    doc, blob = morph_doc(tmp_path)
    data = broken(doc, blob, mutate)
    if message is None:
        parse_gltf(data, source="m.gltf")
        return
    with pytest.raises(ParseError, match=message):
        parse_gltf(data, source="m.gltf")


def test_morph_targets_with_a_wrong_vertex_count_are_refused(tmp_path, capsys) -> None:
    from engine.cli import main

    doc, blob = morph_doc(tmp_path)

    def short(d: dict) -> None:
        acc = d["meshes"][0]["primitives"][0]["targets"][0]["POSITION"]
        d["accessors"][acc]["count"] -= 1

    path = tmp_path / "short.gltf"
    path.write_bytes(broken(doc, blob, short))
    with pytest.raises(ParseError, match="morph target 0 POSITION has 11 deltas, the "
                                         "primitive has 12 vertices"):
        load_gltf(path)
    assert main(["info", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_weights_animation_with_the_wrong_output_count_is_refused(tmp_path) -> None:
    doc, blob = morph_doc(tmp_path)

    def cut(d: dict) -> None:
        d["accessors"][-1]["count"] = 5

    with pytest.raises(ParseError, match="weights: 5 outputs for 3 keys of 2 morph targets"):
        parse_gltf(broken(doc, blob, cut), source="m.gltf")
