"""Every real glTF file in tests/data/gltf: it loads, ``info`` summarises it, and its
posed vertices (``bake`` and the scene route) match the spec's formula, computed here
by a reader of its own (JSON, buffers, accessors, node transforms, the three
interpolations and the skinning sum, float64); ``check`` passes on it."""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np
import pytest
from test_gltf import node_local

DATA = Path(__file__).parent / "data"
CORPUS = sorted(p for p in (DATA / "gltf").iterdir() if p.suffix in (".gltf", ".glb"))
FPS = 24.0

_DTYPE = {5120: "<i1", 5121: "<u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_SCALE = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


# ---------------------------------------------------------------- an independent reader


class Ref:
    """A glTF document read with json, struct and numpy alone."""

    def __init__(self, path: Path) -> None:
        raw = path.read_bytes()
        blob = None
        if raw[:4] == b"glTF":
            length = struct.unpack_from("<I", raw, 12)[0]
            self.doc = json.loads(raw[20:20 + length])
            at = 20 + length
            if at + 8 <= len(raw):
                blob = raw[at + 8:at + 8 + struct.unpack_from("<I", raw, at)[0]]
        else:
            self.doc = json.loads(raw)
        self.buffers = []
        for b in self.doc.get("buffers", []):
            uri = b.get("uri")
            if uri is None:
                self.buffers.append(blob)
            elif uri.startswith("data:"):
                self.buffers.append(base64.b64decode(uri.split(",", 1)[1]))
            else:
                self.buffers.append((path.parent / uri).read_bytes())
        self.parent = {c: i for i, n in enumerate(self.doc["nodes"])
                       for c in n.get("children", [])}

    def accessor(self, i: int) -> np.ndarray:
        a = self.doc["accessors"][i]
        width, count = _WIDTH[a["type"]], a["count"]
        dt = np.dtype(_DTYPE[a["componentType"]])
        out = np.zeros((count, width))
        if "bufferView" in a:
            v = self.doc["bufferViews"][a["bufferView"]]
            data = self.buffers[v["buffer"]]
            start = v.get("byteOffset", 0) + a.get("byteOffset", 0)
            stride = v.get("byteStride", 0) or dt.itemsize * width
            for k in range(count):
                out[k] = np.frombuffer(data, dt, width, start + k * stride)
        if "sparse" in a:
            s = a["sparse"]
            iv, vv = self.doc["bufferViews"][s["indices"]["bufferView"]], \
                self.doc["bufferViews"][s["values"]["bufferView"]]
            idx = np.frombuffer(self.buffers[iv["buffer"]], _DTYPE[s["indices"]["componentType"]],
                                s["count"], iv.get("byteOffset", 0)
                                + s["indices"].get("byteOffset", 0))
            val = np.frombuffer(self.buffers[vv["buffer"]], dt, s["count"] * width,
                                vv.get("byteOffset", 0) + s["values"].get("byteOffset", 0))
            out[idx.astype(np.int64)] = val.reshape(-1, width)
        if a.get("normalized") and a["componentType"] in _SCALE:
            out = np.maximum(out / _SCALE[a["componentType"]], -1.0)
        return out

    def clip_range(self, anim: dict) -> tuple[float, float]:
        times = [self.accessor(s["input"])[:, 0] for s in anim["samplers"]]
        return min(float(t.min()) for t in times), max(float(t.max()) for t in times)

    def overrides(self, anim: dict | None, t: float) -> dict[int, dict]:
        """The animated TRS of each node at time ``t``, by the spec's interpolations."""
        over: dict[int, dict] = {}
        for ch in (anim or {}).get("channels", []):
            tgt = ch["target"]
            if tgt.get("path") not in ("translation", "rotation", "scale"):
                continue
            s = anim["samplers"][ch["sampler"]]
            times = self.accessor(s["input"])[:, 0]
            vals = self.accessor(s["output"])
            mode = s.get("interpolation", "LINEAR")
            rot = tgt["path"] == "rotation"
            if mode == "CUBICSPLINE":
                vals = vals.reshape(len(times), 3, -1)
            value = _interpolate(times, vals, t, mode, rot)
            over.setdefault(tgt["node"], {})[tgt["path"]] = value
        return over

    def world(self, i: int, over: dict[int, dict]) -> np.ndarray:
        m = np.eye(4)
        j: int | None = i
        while j is not None:
            m = node_local(self.doc["nodes"][j], over.get(j)) @ m
            j = self.parent.get(j)
        return m

    def mesh_nodes(self) -> list[int]:
        scene = self.doc["scenes"][self.doc.get("scene", 0)]
        out: list[int] = []

        def visit(n: int) -> None:
            if "mesh" in self.doc["nodes"][n]:
                out.append(n)
            for c in self.doc["nodes"][n].get("children", []):
                visit(c)

        for n in scene["nodes"]:
            visit(n)
        return out

    def primitives(self) -> list[tuple[int, dict]]:
        """(mesh node, primitive) of every triangle primitive in the scene, in order."""
        return [(n, prim) for n in self.mesh_nodes()
                for prim in self.doc["meshes"][self.doc["nodes"][n]["mesh"]]["primitives"]
                if prim.get("mode", 4) == 4]

    def positions(self) -> np.ndarray:
        """(V, 3) the POSITION values of :meth:`primitives` (mesh space)."""
        return np.concatenate([self.accessor(p["attributes"]["POSITION"])
                               for _, p in self.primitives()])

    def posed(self, anim: dict | None, t: float) -> np.ndarray:
        """(V, 3) float64 ``sum_i w_i (W[joint_i] IBM_i) v`` (a node's world matrix for an
        unskinned mesh) over every triangle primitive of every mesh node in the scene."""
        over = self.overrides(anim, t)
        out = []
        for n, prim in self.primitives():
            node = self.doc["nodes"][n]
            at = prim["attributes"]
            p = np.c_[self.accessor(at["POSITION"]), np.ones(self.doc["accessors"][
                at["POSITION"]]["count"])]
            if "skin" not in node or "JOINTS_0" not in at:
                out.append((p @ self.world(n, over).T)[:, :3])
                continue
            skin = self.doc["skins"][node["skin"]]
            ibm = (self.accessor(skin["inverseBindMatrices"]).reshape(-1, 4, 4)
                   .transpose(0, 2, 1) if "inverseBindMatrices" in skin
                   else np.tile(np.eye(4), (len(skin["joints"]), 1, 1)))
            mats = np.array([self.world(j, over) for j in skin["joints"]]) @ ibm
            j = np.concatenate([self.accessor(at[k]) for k in ("JOINTS_0", "JOINTS_1")
                                if k in at], 1).astype(np.int64)
            w = np.concatenate([self.accessor(at[k]) for k in ("WEIGHTS_0", "WEIGHTS_1")
                                if k in at], 1)
            w = w / w.sum(1, keepdims=True)
            blend = np.einsum("vk,vkij->vij", w, mats[j])
            out.append(np.einsum("vij,vj->vi", blend, p)[:, :3])
        return np.concatenate(out)


def _slerp(a: np.ndarray, b: np.ndarray, u: float) -> np.ndarray:
    d = float(a @ b)
    if d < 0:
        b, d = -b, -d
    th = np.arccos(min(d, 1.0))
    if th < 1e-9:
        q = a + u * (b - a)
    else:
        q = (np.sin((1 - u) * th) * a + np.sin(u * th) * b) / np.sin(th)
    return q / np.linalg.norm(q)


def _interpolate(times: np.ndarray, vals: np.ndarray, t: float, mode: str,
                 rot: bool) -> np.ndarray:
    cubic = mode == "CUBICSPLINE"
    key = (lambda k: vals[k, 1]) if cubic else (lambda k: vals[k])
    if t <= times[0]:
        return key(0)
    if t >= times[-1]:
        return key(len(times) - 1)
    k = int(np.flatnonzero(times <= t)[-1])
    dt = times[k + 1] - times[k]
    u = (t - times[k]) / dt
    if mode == "STEP":
        return key(k)
    if cubic:
        h = ((2 * u**3 - 3 * u**2 + 1) * vals[k, 1] + (u**3 - 2 * u**2 + u) * dt * vals[k, 2]
             + (-2 * u**3 + 3 * u**2) * vals[k + 1, 1] + (u**3 - u**2) * dt * vals[k + 1, 0])
        return h / np.linalg.norm(h) if rot else h
    if rot:
        return _slerp(vals[k], vals[k + 1], u)
    return (1 - u) * vals[k] + u * vals[k + 1]


def played(doc: dict) -> list[dict]:
    """The animations as clips: unnamed ones that animate disjoint (node, path) pairs
    (one animation per node, as COLLADA2GLTF writes them) are one clip, together."""
    anims = doc.get("animations", [])
    targets = [(c["target"].get("node"), c["target"].get("path"))
               for a in anims for c in a["channels"]]
    if len(anims) < 2 or any(a.get("name") for a in anims) or len(set(targets)) < len(targets):
        return anims
    merged: dict = {"samplers": [], "channels": []}
    for a in anims:
        base = len(merged["samplers"])
        merged["samplers"] += a["samplers"]
        merged["channels"] += [{**c, "sampler": c["sampler"] + base} for c in a["channels"]]
    return [merged]


def _frames(ref: Ref, anim: dict | None) -> list[int]:
    """A few sample frames across three loops of the clip, the wraps included."""
    if anim is None:
        return [0]
    _, b = ref.clip_range(anim)
    last = int(np.floor(b * FPS + 1e-9))  # the loop is [0, end): three.js's duration
    one = {0, 1, last // 3, (2 * last) // 3 + 1, last}
    return sorted({f + k * last for f in one for k in range(3)} | {3 * last + 1})


def three_time(ref: Ref, anim: dict | None, seconds: float) -> float:
    """The clip time three.js's ``LoopRepeat`` plays at ``seconds`` of playback: absolute
    key times (a clip may start after 0), looping with period = the last key time."""
    if anim is None:
        return 0.0
    end = ref.clip_range(anim)[1]
    return seconds % end


# ---------------------------------------------------------------- the tests


def test_the_corpus_is_there_and_each_file_has_its_provenance() -> None:
    assert len(CORPUS) >= 4
    rows = [r.split("|")[1] for r in (DATA / "PROVENANCE.md").read_text().splitlines()
            if r.startswith("| gltf/")]
    files = {f.strip() for r in rows for f in r.split(",")}
    for path in CORPUS:
        assert f"gltf/{path.name}" in files, path.name
        doc = Ref(path).doc
        for b in doc.get("buffers", []):
            uri = b.get("uri", "")
            if uri and not uri.startswith("data:"):
                assert f"gltf/{uri}" in files, uri  # its .bin has a row too


@pytest.mark.parametrize("path", CORPUS, ids=lambda p: p.name)
def test_loads_and_info_summarises_it(path: Path, capsys) -> None:
    from engine.cli import main

    ref = Ref(path)
    assert main(["info", str(path), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["type"] == "gltf" and s["vertices"] == len(ref.positions())
    tri = sum((ref.doc["accessors"][p["indices"]]["count"] if "indices" in p
               else ref.doc["accessors"][p["attributes"]["POSITION"]]["count"]) // 3
              for _, p in ref.primitives())
    assert s["triangles"] == tri
    assert s["skins"] == len(ref.doc.get("skins", []))
    anims = played(ref.doc)
    assert len(s["animations"]) == len(anims)
    for got, anim in zip(s["animations"], anims, strict=True):
        a, b = ref.clip_range(anim)
        assert got["duration"] == pytest.approx(b - a, abs=1e-6)
        assert got["channels"] == len(anim["channels"])


@pytest.mark.filterwarnings("ignore:.*renormalised")
@pytest.mark.parametrize("path", CORPUS, ids=lambda p: p.name)
def test_bake_and_the_scene_pose_it_as_the_spec_says(path: Path) -> None:
    from engine.commands.bake import bake_gltf
    from engine.commands.render import _step_to
    from engine.formats.gltf import load_gltf
    from engine.scene import Scene
    from engine.skinning.weighted import skin_weighted

    ref = Ref(path)
    anims = played(ref.doc) or [None]
    asset = load_gltf(path)
    # the same vertices in the same order (so the posed ones compare row by row)
    np.testing.assert_allclose(asset.model.positions, ref.positions(), rtol=0, atol=1e-7)
    scene = Scene()
    [ch] = scene.add_gltf(asset, fps=FPS)
    assert len(ch.player.motions) == len(anims)
    moved = 0.0
    for k, anim in enumerate(anims):
        frames = _frames(ref, anim)
        baked = bake_gltf(str(path), (0, frames[-1] + 1, 1), FPS) if k == 0 else None
        ch.player.switch(k)
        first = None
        for f in frames:
            want = ref.posed(anim, three_time(ref, anim, f * (1.0 / FPS)))
            extent = np.ptp(want, axis=0).max()
            _step_to(scene, f)
            batch = scene.batches()[0]
            got = skin_weighted(batch.layout, batch.palettes()[0])[0]
            assert np.abs(got - want).max() <= 1e-5 * extent, (k, f)
            if baked is not None:
                assert np.abs(baked["positions"][f] - want).max() <= 1e-5 * extent, f
            first = want if first is None else first
            moved = max(moved, float(np.abs(want - first).max() / extent))
    if ref.doc.get("animations"):
        assert moved > 1e-2  # the clips move the mesh: not rest poses alone


@pytest.mark.gl
@pytest.mark.parametrize("path", CORPUS, ids=lambda p: p.name)
def test_check_passes_on_it(path: Path, capsys) -> None:
    from engine.cli import main

    assert main(["check", str(path), "--frames", "8", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] is True



def test_a_motion_split_per_node_plays_as_one_clip() -> None:
    """RiggedFigure (COLLADA2GLTF) has 19 unnamed animations, one a joint: they are one
    walk, not 19 clips each moving one joint."""
    from engine.formats.gltf import load_gltf

    path = DATA / "gltf" / "RiggedFigure.gltf"
    doc = json.loads(path.read_text())
    assert len(doc["animations"]) == 19
    with pytest.warns(Warning):
        asset = load_gltf(path)
    [clip] = asset.clips
    assert len(clip.channels) == sum(len(a["channels"]) for a in doc["animations"])
    assert len({c.node for c in clip.channels}) == 19
