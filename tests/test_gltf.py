"""glTF 2.0 reader: files written here with pygltflib, and a real sample file."""

from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np
import pygltflib
import pytest

from engine.formats.errors import LoadWarning, ParseError
from engine.formats.gltf import json_line, load_gltf, parse_gltf

DATA = Path(__file__).parent / "data" / "gltf"


# ---------------------------------------------------------------- independent maths


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = np.asarray(q, np.float64) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def node_local(node: dict, overrides: dict | None = None) -> np.ndarray:
    if "matrix" in node:
        return np.array(node["matrix"], np.float64).reshape(4, 4).T
    o = overrides or {}
    t = np.array(o.get("translation", node.get("translation", [0, 0, 0])), np.float64)
    r = np.array(o.get("rotation", node.get("rotation", [0, 0, 0, 1])), np.float64)
    s = np.array(o.get("scale", node.get("scale", [1, 1, 1])), np.float64)
    m = np.eye(4)
    m[:3, :3] = quat_to_matrix(r) @ np.diag(s)
    m[:3, 3] = t
    return m


def node_world(doc: dict, index: int, overrides: dict[int, dict] | None = None) -> np.ndarray:
    parent = {c: i for i, n in enumerate(doc["nodes"]) for c in n.get("children", [])}
    m = np.eye(4)
    i: int | None = index
    while i is not None:
        m = node_local(doc["nodes"][i], (overrides or {}).get(i)) @ m
        i = parent.get(i)
    return m


def spec_skin(positions, joints, weights, joint_worlds, ibms) -> np.ndarray:
    """The spec's skinned position: sum_i w_i * jointMatrix[j_i] @ v, float64."""
    out = np.zeros((len(positions), 3))
    for v in range(len(positions)):
        acc = np.zeros((4, 4))
        for j, w in zip(joints[v], weights[v], strict=True):
            acc += w * (joint_worlds[j] @ ibms[j])
        out[v] = (acc @ np.r_[positions[v], 1.0])[:3]
    return out


# ---------------------------------------------------------------- a file builder


class Builder:
    """Collects binary data and accessors for a glTF written with pygltflib."""

    def __init__(self) -> None:
        self.blob = bytearray()
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def view(self, data: bytes, stride: int | None = None) -> int:
        while len(self.blob) % 4:
            self.blob.append(0)
        v = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if stride:
            v["byteStride"] = stride
        self.blob += data
        self.views.append(v)
        return len(self.views) - 1

    def accessor(self, array: np.ndarray, kind: str, ctype: int, *, view: int | None = None,
                 offset: int = 0, normalized: bool = False, count: int | None = None) -> int:
        if view is None:
            view = self.view(np.ascontiguousarray(array).tobytes())
        a = {"bufferView": view, "byteOffset": offset, "componentType": ctype,
             "count": int(count if count is not None else len(array)), "type": kind}
        if normalized:
            a["normalized"] = True
        self.accessors.append(a)
        return len(self.accessors) - 1


def two_bone_doc(tmp_path: Path) -> tuple[dict, bytes, dict]:
    """Two primitives skinned to a chain root -> mid (node matrix) -> tip, interleaved
    positions/normals (byteStride 24), normalized uint8 weights, uint16 joints with a
    stride, a sparse POSITION, STEP and CUBICSPLINE channels."""
    b = Builder()
    rng = np.random.default_rng(1)
    nv = 12
    pos = np.c_[np.linspace(0, 2, nv), rng.uniform(-0.2, 0.2, (nv, 2))].astype(np.float32)
    nrm = np.tile(np.float32([0, 0, 1]), (nv, 1))
    inter = np.concatenate([pos, nrm], 1).astype(np.float32)
    iv = b.view(inter.tobytes(), stride=24)
    a_pos = b.accessor(None, "VEC3", 5126, view=iv, count=nv)
    a_nrm = b.accessor(None, "VEC3", 5126, view=iv, offset=12, count=nv)
    b.accessors[a_pos]["min"] = pos.min(0).tolist()
    b.accessors[a_pos]["max"] = pos.max(0).tolist()
    joints = np.zeros((nv, 4), np.uint16)
    joints[:, 1] = 1
    joints[:, 2] = 2
    w_float = np.zeros((nv, 4))
    t = np.linspace(0, 1, nv)
    w_float[:, 0] = (1 - t) ** 2
    w_float[:, 1] = 2 * t * (1 - t)
    w_float[:, 2] = t ** 2
    w_u8 = np.rint(w_float * 255).astype(np.uint8)
    w_u8[:, 0] = 255 - w_u8[:, 1:].sum(1)  # sums exactly to 255
    # joints with a byteStride of 12 (8 bytes used, 4 padding)
    jpad = np.zeros((nv, 6), np.uint16)
    jpad[:, :4] = joints
    jv = b.view(jpad.tobytes(), stride=12)
    a_j = b.accessor(None, "VEC4", 5123, view=jv, count=nv)
    a_w = b.accessor(w_u8, "VEC4", 5121, normalized=True)
    idx1 = np.array([0, 1, 2, 1, 3, 2, 2, 3, 4, 3, 5, 4], np.uint16)
    idx2 = np.array([6, 7, 8, 7, 9, 8, 8, 9, 10, 9, 11, 10], np.uint32)
    a_i1 = b.accessor(idx1, "SCALAR", 5123)
    a_i2 = b.accessor(idx2, "SCALAR", 5125)
    # sparse: a second POSITION that moves vertex 3 of the first primitive's copy
    sp_idx = np.array([3], np.uint8)
    sp_val = np.array([[0.5, 0.5, 0.5]], np.float32)
    a_sparse = b.accessor(None, "VEC3", 5126, view=iv, count=nv)
    b.accessors[a_sparse]["sparse"] = {
        "count": 1,
        "indices": {"bufferView": b.view(sp_idx.tobytes()), "componentType": 5121},
        "values": {"bufferView": b.view(sp_val.tobytes())},
    }
    mid_matrix = np.eye(4)
    mid_matrix[:3, :3] = quat_to_matrix([0, 0, np.sin(0.2), np.cos(0.2)])
    mid_matrix[:3, 3] = (1.0, 0.0, 0.0)
    nodes = [
        {"name": "root", "translation": [0, 0, 0], "children": [1]},
        {"name": "mid", "matrix": mid_matrix.T.reshape(-1).tolist(), "children": [2]},
        {"name": "tip", "translation": [1, 0, 0]},
        {"name": "body", "mesh": 0, "skin": 0, "translation": [50, 50, 50]},
        {"name": "sparse", "mesh": 1, "translation": [0, 3, 0]},
    ]
    doc = {"nodes": nodes}
    rest_world = [node_world(doc, i) for i in range(3)]
    ibm = np.array([np.linalg.inv(m) for m in rest_world])
    a_ibm = b.accessor(np.swapaxes(ibm, 1, 2).astype(np.float32), "MAT4", 5126)
    # animation: root rotation STEP, tip rotation CUBICSPLINE, tip translation LINEAR
    times = np.array([0.0, 0.5, 1.0], np.float32)
    a_t = b.accessor(times, "SCALAR", 5126)
    b.accessors[a_t].update(min=[0.0], max=[1.0])
    root_rot = np.array([[0, 0, 0, 1], [0, np.sin(0.3), 0, np.cos(0.3)],
                         [0, np.sin(0.6), 0, np.cos(0.6)]], np.float32)
    a_rr = b.accessor(root_rot, "VEC4", 5126)
    cub = np.zeros((3, 3, 4), np.float32)  # in-tangent, value, out-tangent
    cub[:, 1] = [[0, 0, 0, 1], [np.sin(0.4), 0, 0, np.cos(0.4)], [np.sin(0.8), 0, 0,
                                                                   np.cos(0.8)]]
    cub[:, 0] = [[0.1, 0, 0, 0], [0.2, 0, 0, -0.05], [0.1, 0, 0, 0]]
    cub[:, 2] = [[0.3, 0, 0, 0], [0.1, 0, 0, -0.1], [0.0, 0, 0, 0]]
    a_cub = b.accessor(cub.reshape(-1, 4), "VEC4", 5126)
    tip_t = np.array([[1, 0, 0], [1.2, 0, 0], [1.5, 0.1, 0]], np.float32)
    a_tt = b.accessor(tip_t, "VEC3", 5126)
    doc = {
        "asset": {"version": "2.0", "generator": "gpuskin tests"},
        "scene": 0,
        "scenes": [{"nodes": [0, 3, 4]}],
        "nodes": nodes,
        "meshes": [
            {"name": "body", "primitives": [
                {"attributes": {"POSITION": a_pos, "NORMAL": a_nrm, "JOINTS_0": a_j,
                                "WEIGHTS_0": a_w}, "indices": a_i1, "material": 0},
                {"attributes": {"POSITION": a_pos, "NORMAL": a_nrm, "JOINTS_0": a_j,
                                "WEIGHTS_0": a_w}, "indices": a_i2, "material": 1},
            ]},
            {"name": "sparse", "primitives": [
                {"attributes": {"POSITION": a_sparse}, "indices": a_i1}]},
        ],
        "materials": [
            {"name": "skin", "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.5, 0.4, 1.0],
                                                      "baseColorTexture": {"index": 0}},
             "emissiveFactor": [0.1, 0.0, 0.0]},
            {"name": "glass", "alphaMode": "BLEND",
             "pbrMetallicRoughness": {"baseColorFactor": [0.2, 0.3, 0.9, 0.5]}},
        ],
        "textures": [{"source": 0}],
        "images": [{"uri": "skin%20tex.png", "mimeType": "image/png"}],
        "skins": [{"joints": [0, 1, 2], "inverseBindMatrices": a_ibm, "skeleton": 0}],
        "animations": [{"name": "bend", "channels": [
            {"sampler": 0, "target": {"node": 0, "path": "rotation"}},
            {"sampler": 1, "target": {"node": 2, "path": "rotation"}},
            {"sampler": 2, "target": {"node": 2, "path": "translation"}},
        ], "samplers": [
            {"input": a_t, "output": a_rr, "interpolation": "STEP"},
            {"input": a_t, "output": a_cub, "interpolation": "CUBICSPLINE"},
            {"input": a_t, "output": a_tt, "interpolation": "LINEAR"},
        ]}],
        "accessors": b.accessors,
        "bufferViews": b.views,
        "buffers": [{"byteLength": len(b.blob)}],
    }
    extra = {"pos": pos, "w": w_u8.astype(np.float64) / 255.0, "joints": joints,
             "ibm": ibm, "cub": cub, "root_rot": root_rot, "tip_t": tip_t}
    return doc, bytes(b.blob), extra


def write(doc: dict, blob: bytes, path: Path, how: str) -> Path:
    d = json.loads(json.dumps(doc))
    if how == "glb":
        g = pygltflib.GLTF2.from_dict(d)
        g.set_binary_blob(blob)
        g.save_binary(str(path))
    elif how == "datauri":
        d["buffers"][0]["uri"] = ("data:application/octet-stream;base64,"
                                  + base64.b64encode(blob).decode())
        pygltflib.GLTF2.from_dict(d).save_json(str(path))
    else:
        (path.parent / "two bones.bin").write_bytes(blob)
        d["buffers"][0]["uri"] = "two%20bones.bin"
        pygltflib.GLTF2.from_dict(d).save_json(str(path))
    return path


def hermite(p0, m0, p1, m1, u, dt):
    return ((2 * u**3 - 3 * u**2 + 1) * p0 + (u**3 - 2 * u**2 + u) * dt * m0
            + (-2 * u**3 + 3 * u**2) * p1 + (u**3 - u**2) * dt * m1)


@pytest.mark.parametrize("how", ["glb", "datauri", "external"])
def test_written_file_posed_vertices_match_the_spec(tmp_path: Path, how: str) -> None:
    doc, blob, ex = two_bone_doc(tmp_path)
    path = write(doc, blob, tmp_path / ("two.glb" if how == "glb" else "two.gltf"), how)
    asset = load_gltf(path)
    m = asset.model
    nv = ex["pos"].shape[0]
    # two skinned primitives share one vertex accessor (kept per primitive) + the sparse mesh
    assert m.num_vertices == 3 * nv
    assert m.num_triangles == 12
    assert [p.material for p in m.parts] == ["skin", "glass", "default"]
    assert m.materials["skin"].kd == pytest.approx((0.8, 0.5, 0.4))
    assert m.materials["skin"].ke == pytest.approx((0.1, 0.0, 0.0))
    assert m.materials["skin"].map_kd == "skin tex.png"
    assert m.materials["glass"].d == pytest.approx(0.5)
    np.testing.assert_allclose(asset.weights[:nv, :3].sum(1), 1.0, atol=1e-6)
    # the sparse accessor moved vertex 3 of the third primitive only
    np.testing.assert_allclose(m.positions[2 * nv + 3], (0.5, 0.5, 0.5))
    np.testing.assert_allclose(m.positions[3], ex["pos"][3])
    clip = asset.clips[0]
    assert clip.name == "bend" and clip.duration == pytest.approx(1.0)
    for time in (0.0, 0.25, 0.6, 1.0, 2.0):
        u_t = min(time, 1.0)
        k = 0 if u_t < 0.5 else 1 if u_t < 1.0 else 2
        over: dict[int, dict] = {0: {"rotation": ex["root_rot"][k]}}
        if u_t >= 1.0:
            tip_r, tip_tr = ex["cub"][2, 1], ex["tip_t"][2]
        else:
            k0 = 0 if u_t < 0.5 else 1
            u = (u_t - 0.5 * k0) / 0.5
            c = ex["cub"].astype(np.float64)
            tip_r = hermite(c[k0, 1], c[k0, 2], c[k0 + 1, 1], c[k0 + 1, 0], u, 0.5)
            tip_r /= np.linalg.norm(tip_r)
            tip_tr = (1 - u) * ex["tip_t"][k0] + u * ex["tip_t"][k0 + 1]
        over[2] = {"rotation": tip_r, "translation": tip_tr}
        worlds = [node_world(doc, i, over) for i in range(3)]
        ref = spec_skin(ex["pos"].astype(np.float64), ex["joints"], ex["w"], worlds, ex["ibm"])
        sk = asset.skin_matrices(clip, time)
        got = np.einsum("vk,vkij->vij", asset.weights[:nv].astype(np.float64),
                        sk[asset.joints[:nv]])
        posed = np.einsum("vij,vj->vi", got, np.c_[m.positions[:nv], np.ones(nv)])[:, :3]
        assert np.abs(posed - ref).max() <= 1e-5, time
        # the unskinned mesh follows its node (translation (0, 3, 0))
        rigid = sk[asset.joints[2 * nv, 0]]
        np.testing.assert_allclose(rigid[:3, 3], (0, 3, 0), atol=1e-12)


def test_real_sample_simple_skin() -> None:
    """Khronos' SimpleSkin (CC0): data URIs, byteStride 16, uint16 joints, LINEAR rotation."""
    asset = load_gltf(DATA / "SimpleSkin.gltf")
    assert asset.model.num_vertices == 10 and asset.model.num_triangles == 8
    assert asset.skins == 1 and len(asset.clips) == 1
    doc = json.loads((DATA / "SimpleSkin.gltf").read_text())
    clip = asset.clips[0]
    assert clip.duration == pytest.approx(5.5)
    pos = asset.model.positions.astype(np.float64)
    # time 1.0 is a key: node 2 turns 90 degrees about z (quaternion 0, 0, .707, .707)
    over = {2: {"rotation": [0.0, 0.0, 0.7071067811865476, 0.7071067811865476]}}
    worlds = [node_world(doc, i, over) for i in (1, 2)]
    ibm = np.array([np.linalg.inv(node_world(doc, 1)), np.linalg.inv(node_world(doc, 2))])
    ibm_file = np.array(np.linalg.inv(ibm))  # identity check of the file's own IBMs below
    assert ibm_file.shape == (2, 4, 4)
    ref = spec_skin(pos, asset.joints[:, :2], asset.weights[:, :2].astype(np.float64),
                    worlds, asset.inverse_bind)
    sk = asset.skin_matrices(clip, 1.0)
    m = np.einsum("vk,vkij->vij", asset.weights.astype(np.float64), sk[asset.joints])
    posed = np.einsum("vij,vj->vi", m, np.c_[pos, np.ones(len(pos))])[:, :3]
    assert np.abs(posed - ref).max() <= 1e-5
    # the top vertices (weight 1 on joint 1, which sits at y = 1) turn about (0, 1, 0)
    np.testing.assert_allclose(posed[8], (-1.0, 0.5, 0.0), atol=1e-5)
    np.testing.assert_allclose(asset.inverse_bind, ibm, atol=1e-6)


def test_json_line_points_at_members() -> None:
    text = '{\n "a": [\n  1,\n  {"b":\n   2}\n ],\n "c": {}\n}'
    assert json_line(text, ("a",)) == 2
    assert json_line(text, ("a", 1, "b")) == 5
    assert json_line(text, ("c",)) == 7
    assert json_line(text, ("a", 9)) == 2


def broken(doc: dict, blob: bytes, mutate) -> bytes:
    d = json.loads(json.dumps(doc))
    d["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(
        blob).decode()
    mutate(d)
    return json.dumps(d, indent=2).encode()


@pytest.mark.parametrize("mutate, where, message", [
    (lambda d: d["accessors"][0].update(componentType=9999), ("accessors", 0, "componentType"),
     "componentType 9999"),
    (lambda d: d["meshes"][0]["primitives"][0].update(indices=999),
     ("meshes", 0, "primitives", 0, "indices"), "not an index into accessors"),
    (lambda d: d["bufferViews"][0].update(byteLength=10 ** 6), ("bufferViews", 0),
     "runs past the end"),
    (lambda d: d["animations"][0]["samplers"][1].update(interpolation="BOUNCY"),
     ("animations", 0, "samplers", 1, "interpolation"), "BOUNCY"),
    (lambda d: d["nodes"][2].update(children=[0]), ("nodes", 0), "cycle"),
    (lambda d: d["nodes"][4].update(children=[2]), ("nodes", 4, "children", 0), "two parents"),
    (lambda d: d["skins"][0].update(joints=[0, 1, 77]), ("skins", 0, "joints", 2),
     "not a node index"),
    (lambda d: d["nodes"][1].update(matrix=[1] * 16), ("nodes", 1, "matrix"), "not affine"),
])
def test_malformed_files_name_the_json_line(tmp_path: Path, mutate, where, message) -> None:
    doc, blob, _ = two_bone_doc(tmp_path)
    data = broken(doc, blob, mutate)
    with pytest.raises(ParseError, match=message) as info:
        parse_gltf(data, source="bad.gltf")
    assert info.value.line == json_line(data.decode(), where)
    assert info.value.line > 1
    assert str(info.value).startswith(f"bad.gltf:{info.value.line}: ")


def test_bad_json_and_glb_containers(tmp_path: Path) -> None:
    with pytest.raises(ParseError, match=r"bad JSON") as info:
        parse_gltf(b'{\n "asset": {"version": "2.0"},\n "nodes": [,]\n}', source="x.gltf")
    assert info.value.line == 3
    with pytest.raises(ParseError, match="truncated GLB"):
        parse_gltf(b"glTF\x02\x00\x00\x00\xff\x00\x00\x00" + b"\x00" * 8, source="x.glb")
    doc, blob, _ = two_bone_doc(tmp_path)
    path = write(doc, blob, tmp_path / "t.glb", "glb")
    data = path.read_bytes()
    with pytest.raises(ParseError, match="truncated"):
        parse_gltf(data[: len(data) // 2], source="t.glb")
    with pytest.raises(ParseError, match="asset.version"):
        parse_gltf(b"{}", source="e.gltf")
    with pytest.raises(ParseError, match="cannot read buffer"):
        d = json.loads(json.dumps(doc))
        d["buffers"][0]["uri"] = "missing.bin"
        parse_gltf(json.dumps(d).encode(), source="m.gltf", base_dir=str(tmp_path))


def test_warnings_are_one_line_per_kind(tmp_path: Path) -> None:
    doc, blob, _ = two_bone_doc(tmp_path)

    def two_point_prims(d: dict) -> None:
        prim = d["meshes"][1]["primitives"][0]
        d["meshes"][1]["primitives"] = [dict(prim, mode=0), dict(prim, mode=1), prim]
    data = broken(doc, blob, two_point_prims)
    with pytest.warns(LoadWarning) as rec:
        asset = parse_gltf(data, source="w.gltf")
    msgs = [str(r.message) for r in rec if "skipped" in str(r.message)]
    assert len(msgs) == 2  # one per mode, each its own kind
    assert asset.model.num_triangles == 12


def test_info_summarises_a_gltf(capsys) -> None:
    from engine.cli import main

    assert main(["info", str(DATA / "SimpleSkin.gltf"), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["type"] == "gltf" and s["vertices"] == 10 and s["triangles"] == 8
    assert s["skins"] == 1 and s["joints"] == ["node1", "node2"]
    assert s["influences"]["per_vertex_max"] == 2
    assert s["animations"] == [{"name": "animation0", "channels": 1, "start": 0.0,
                                "duration": 5.5, "interpolation": ["LINEAR"]}]
    assert main(["info", str(DATA / "SimpleSkin.gltf")]) == 0
    assert "glTF 2.0" in capsys.readouterr().out


@pytest.mark.parametrize("how", ["datauri"])
def test_the_scene_poses_a_gltf_like_the_spec(tmp_path: Path, how: str) -> None:
    from engine.commands.render import _step_to
    from engine.scene import Scene
    from engine.skinning.weighted import skin_weighted

    doc, blob, _ = two_bone_doc(tmp_path)
    asset = load_gltf(write(doc, blob, tmp_path / "two.gltf", how))
    scene = Scene()
    [ch] = scene.add_gltf(asset, fps=20.0)
    assert ch.player.track.num_frames == 21
    assert ch.player.track.frame_time == pytest.approx(0.05)
    for f in (0, 7, 13, 19, 20, 27):
        t = (f % 20) * 0.05  # the loop's period is the clip's end, 1 s: frame 20 is t = 0
        sk = asset.skin_matrices(asset.clips[0], t)
        _step_to(scene, f)
        np.testing.assert_allclose(ch.player.skin_matrices(), sk, atol=1e-9)
        batch = scene.batches()[0]
        p, _ = skin_weighted(batch.layout, batch.palettes()[0])
        m = np.einsum("vk,vkij->vij", asset.weights.astype(np.float64), sk[asset.joints])
        ref = np.einsum("vij,vj->vi", m, np.c_[asset.model.positions,
                                               np.ones(asset.model.num_vertices)])[:, :3]
        assert np.abs(p - ref).max() <= 1e-5


def retarget_doc() -> dict:
    """A glTF chain a -> B -> C (names to normalise) under a scaled armature, three
    vertices each bound to one joint at world x = 0.5, 1.5, 2.5."""
    b = Builder()
    pos = np.array([[0.5, 0, 0], [1.5, 0, 0], [2.5, 0.1, 0]], np.float32)
    a_pos = b.accessor(pos, "VEC3", 5126)
    b.accessors[a_pos].update(min=pos.min(0).tolist(), max=pos.max(0).tolist())
    a_j = b.accessor(np.array([[0, 0, 0, 0], [1, 0, 0, 0], [2, 0, 0, 0]], np.uint8), "VEC4",
                     5121)
    a_w = b.accessor(np.tile(np.float32([1, 0, 0, 0]), (3, 1)), "VEC4", 5126)
    a_i = b.accessor(np.array([0, 1, 2], np.uint16), "SCALAR", 5123)
    nodes = [{"name": "Armature", "scale": [0.5, 0.5, 0.5], "children": [1]},
             {"name": "mixamorig:a", "children": [2]},
             {"name": "b", "translation": [2, 0, 0], "children": [3]},
             {"name": "C_", "translation": [2, 0, 0]},
             {"name": "mesh", "mesh": 0, "skin": 0}]
    worlds = [node_world({"nodes": nodes}, i) for i in (1, 2, 3)]
    ibm = np.array([np.linalg.inv(w) for w in worlds])
    a_ibm = b.accessor(np.swapaxes(ibm, 1, 2).astype(np.float32), "MAT4", 5126)
    return {"asset": {"version": "2.0"}, "scenes": [{"nodes": [0, 4]}], "nodes": nodes,
            "meshes": [{"primitives": [{"attributes": {"POSITION": a_pos, "JOINTS_0": a_j,
                                                       "WEIGHTS_0": a_w}, "indices": a_i}]}],
            "skins": [{"joints": [1, 2, 3], "inverseBindMatrices": a_ibm}],
            "accessors": b.accessors, "bufferViews": b.views,
            "buffers": [{"byteLength": len(b.blob), "uri": "data:application/octet-stream;"
                         "base64," + base64.b64encode(bytes(b.blob)).decode()}]}


def test_bvh_retargeted_onto_a_gltf_skin_by_normalised_names() -> None:
    from anim_helpers import make_motion

    from engine.animation.name_retarget import retarget_by_name
    from engine.commands.render import _step_to
    from engine.formats.gltf import gltf_to_asset
    from engine.scene import Scene
    from engine.skinning.weighted import skin_weighted

    asset = parse_gltf(json.dumps(retarget_doc()).encode(), source="chain.gltf")
    # a BVH chain twice as long (2-unit bones), root moving 2 units in x at frame 2
    bvh = make_motion(["A", "B", "C"], [-1, 0, 1], [[0, 0, 0], [2, 0, 0], [2, 0, 0]],
                      [("Xposition", "Yposition", "Zposition", "Zrotation"), ("Zrotation",),
                       ("Zrotation",)],
                      [[0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 90, 0], [2, 0, 0, 0, 90, 0]])
    scene = Scene()
    [ch] = scene.add_gltf(asset, motions=[bvh])
    assert ch.player.track.num_frames == 3 and ch.player.num_joints == 3
    posed = []
    for f in range(3):
        _step_to(scene, f)
        batch = scene.batches()[0]
        posed.append(skin_weighted(batch.layout, batch.palettes()[0])[0])
    np.testing.assert_allclose(posed[0], asset.model.positions, atol=1e-6)  # rest = bind
    # B (at world x = 1) turns 90 degrees about z: C's vertex (2.5, 0.1) -> (0.9, 1.5)
    np.testing.assert_allclose(posed[1][0], (0.5, 0, 0), atol=1e-6)
    np.testing.assert_allclose(posed[1][1], (1.0, 0.5, 0), atol=1e-6)
    np.testing.assert_allclose(posed[1][2], (0.9, 1.5, 0), atol=1e-6)
    # the root's 2 BVH units move the half-size glTF skeleton by 1
    np.testing.assert_allclose(posed[2] - posed[1], np.tile([1.0, 0, 0], (3, 1)), atol=1e-6)
    a = gltf_to_asset(asset)
    with pytest.raises(ValueError, match="fewer than two"):
        retarget_by_name(a.skeletons[0], a.meshes[0].skin_joints,
                         make_motion(["X", "Y"], [-1, 0], [[0, 0, 0], [1, 0, 0]],
                                     [("Zrotation",), ()], [[0]]))


@pytest.mark.parametrize("names, split_same, clips", [
    ((None, None, None), False, 1),        # one motion split per node: played together
    (("bend", None, None), False, 3),      # a named animation: each its own clip
    ((None, None, None), True, 3),         # two animate the same property: separate clips
])
def test_unnamed_animations_of_disjoint_nodes_play_as_one_clip(tmp_path: Path, names,
                                                               split_same, clips) -> None:
    from engine.formats.gltf import load_gltf

    doc, blob, _ = two_bone_doc(tmp_path)
    [anim] = doc["animations"]
    parts = []
    for k, ch in enumerate(anim["channels"]):
        ch = dict(ch)
        if split_same and k == 2:  # the tip's rotation again instead of its translation
            ch = {"sampler": 0, "target": {"node": 2, "path": "rotation"}}
        sampler = anim["samplers"][ch["sampler"]]
        part = {"channels": [{**ch, "sampler": 0}], "samplers": [sampler]}
        if names[k]:
            part["name"] = names[k]
        parts.append(part)
    doc["animations"] = parts
    asset = load_gltf(write(doc, blob, tmp_path / "split.gltf", "datauri"))
    assert len(asset.clips) == clips
    assert sum(len(c.channels) for c in asset.clips) == 3
    if clips == 1:
        whole = load_gltf(write(two_bone_doc(tmp_path)[0], blob, tmp_path / "whole.gltf",
                                "datauri")).clips[0]
        for t in (0.0, 0.3, 0.77, 1.0):
            np.testing.assert_allclose(asset.skin_matrices(asset.clips[0], t),
                                       asset.skin_matrices(whole, t), atol=1e-12)
