"""glTF 2.0 writer: an :class:`~engine.asset.Asset` as ``.glb`` or ``.gltf``.

What is written (one buffer; in a ``.gltf`` it is a base64 data URI, so either
form is one self-contained file):

* every skeleton as a node tree (joints in parents-first order, rest TRS; a
  skeleton with several roots gets one identity root above them, so a skin's
  joints have the common root glTF asks for);
* every mesh as one glTF mesh, one primitive per part (material), each primitive
  with the vertices its triangles use (so a reader that keeps primitives apart,
  as gpuskin's does, gets no copies): POSITION (with min/max), NORMAL, TEXCOORD_0,
  JOINTS_0/WEIGHTS_0 (and _1 for 8 influences; an entry's duplicates merged, rows
  summing to 1), morph targets (POSITION/NORMAL deltas, default ``weights``,
  ``extras.targetNames``);
* a skin per skinned mesh: its palette entries as joints with their inverse bind
  matrices (an entry that repeats a node with another inverse bind matrix gets a
  child node of its own, identity, so the joint list stays unique);
* the mesh node at the root (glTF ignores a skinned mesh node's transform);
* materials as pbrMetallicRoughness (base colour = kd and d, emissive = ke, with
  KHR_materials_emissive_strength where ke exceeds 1; roughness from the Phong
  exponent), base colour textures embedded (PNG and JPEG as they are, other
  images converted to PNG) with their samplers;
* every clip as an animation: each :class:`~engine.asset.JointTrack` as one
  sampler and channel, keys as they are (rotations reordered to x, y, z, w);
  clips of the same name over several skeletons are one animation.

:func:`document` builds the JSON and the binary blob; :func:`write_gltf` writes them
through :mod:`engine.outputs` (a temporary file renamed over the target).
"""

from __future__ import annotations

import base64
import io
import json
import logging
import os
import struct
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from engine.asset import Asset, Clip, SkinnedMesh
from engine.asset import quat as quatmod
from engine.formats.errors import GpuskinError, LoadWarning
from engine.formats.model import Material, Model

log = logging.getLogger(__name__)

EXTENSIONS = (".glb", ".gltf")

_FLOAT, _UBYTE, _USHORT, _UINT = 5126, 5121, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_TYPE = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}


class _Blob:
    """The one binary buffer, its views and accessors."""

    def __init__(self) -> None:
        self.data = bytearray()
        self.views: list[dict[str, Any]] = []
        self.accessors: list[dict[str, Any]] = []

    def view(self, raw: bytes, target: int | None = None) -> int:
        self.data.extend(b"\0" * (-len(self.data) % 4))
        v: dict[str, Any] = {"buffer": 0, "byteOffset": len(self.data), "byteLength": len(raw)}
        if target is not None:
            v["target"] = target
        self.data.extend(raw)
        self.views.append(v)
        return len(self.views) - 1

    def accessor(self, a: np.ndarray, ctype: int, *, target: int | None = None,
                 minmax: bool = False, normalized: bool = False, kind: str | None = None
                 ) -> int:
        dtype = {_FLOAT: "<f4", _UBYTE: "u1", _USHORT: "<u2", _UINT: "<u4"}[ctype]
        arr = np.ascontiguousarray(a, dtype=dtype)
        width = 1 if arr.ndim == 1 else int(np.prod(arr.shape[1:]))
        flat = arr.reshape(arr.shape[0], width)
        acc: dict[str, Any] = {"bufferView": self.view(flat.tobytes(), target),
                               "componentType": ctype, "count": int(flat.shape[0]),
                               "type": kind or _TYPE[width]}
        if normalized:
            acc["normalized"] = True
        if minmax and flat.shape[0]:
            cast = float if ctype == _FLOAT else int
            acc["min"] = [cast(x) for x in flat.min(axis=0)]
            acc["max"] = [cast(x) for x in flat.max(axis=0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1


def _xyzw(q: np.ndarray) -> np.ndarray:
    return np.asarray(quatmod.to_xyzw(np.asarray(q, np.float64)), np.float64)


def _trs(node: dict[str, Any], t: np.ndarray, r: np.ndarray, s: np.ndarray) -> None:
    if np.any(t != 0):
        node["translation"] = [float(x) for x in t]
    q = _xyzw(quatmod.normalize(r))
    if not np.allclose(q, (0, 0, 0, 1), atol=0):
        node["rotation"] = [float(x) for x in q]
    if np.any(s != 1):
        node["scale"] = [float(x) for x in s]


def _merged_influences(j: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(V, K) joints and weights with each vertex's repeated joints merged into their
    first entry, unused entries joint 0 weight 0, rows renormalised (float32 sums)."""
    j = np.array(j, np.int64)
    w = np.array(w, np.float64)
    w = np.where(w > 0, w, 0.0)
    k = j.shape[1]
    for a in range(k):
        for b in range(a + 1, k):
            same = (j[:, b] == j[:, a]) & (w[:, a] > 0) & (w[:, b] > 0)
            w[same, a] += w[same, b]
            w[same, b] = 0.0
    total = w.sum(axis=1, keepdims=True)
    empty = total[:, 0] <= 0
    w[empty, 0], total[empty] = 1.0, 1.0
    w = w / total
    j = np.where(w > 0, j, 0)
    w32 = w.astype(np.float32)
    # float32 rounding: put the residual on each row's largest weight
    top = np.argmax(w32, axis=1)
    rows = np.arange(w32.shape[0])
    w32[rows, top] += np.float32(1.0) - w32.sum(axis=1, dtype=np.float32)
    return j, w32


def _image_bytes(m: Material) -> tuple[bytes, str] | None:
    """The base colour texture's bytes and MIME type (PNG or JPEG; others converted)."""
    if m.map_kd_image is not None:
        data, mime = m.map_kd_image.data, m.map_kd_image.mime_type
    elif m.map_kd:
        p = Path(m.map_kd.replace("\\", "/"))
        if not p.is_absolute() and m.base_dir:
            p = Path(m.base_dir) / p
        try:
            data = p.read_bytes()
        except OSError:
            warnings.warn(f"{m.map_kd}: texture not found; material {m.name!r} exported "
                          "without it", LoadWarning, stacklevel=4)
            return None
        mime = ""
    else:
        return None
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return data, "image/png"
    if data[:3] == b"\xff\xd8\xff":
        return data, "image/jpeg"
    try:
        from PIL import Image

        with Image.open(io.BytesIO(data)) as im:
            out = io.BytesIO()
            im.convert("RGBA" if im.mode in ("RGBA", "LA", "P") else "RGB").save(out, "PNG")
        return out.getvalue(), "image/png"
    except Exception:  # noqa: BLE001 - any undecodable image: export without it
        warnings.warn(f"{m.name}: texture ({mime or 'unknown format'}) cannot be read; "
                      "exported without it", LoadWarning, stacklevel=4)
        return None


class _Writer:
    def __init__(self, asset: Asset) -> None:
        self.asset = asset
        self.blob = _Blob()
        self.nodes: list[dict[str, Any]] = []
        self.roots: list[int] = []
        self.materials: list[dict[str, Any]] = []
        self.material_of: dict[int, int] = {}
        self.textures: list[dict[str, Any]] = []
        self.images: list[dict[str, Any]] = []
        self.samplers: list[dict[str, Any]] = []
        self.meshes: list[dict[str, Any]] = []
        self.skins: list[dict[str, Any]] = []
        self.extensions: set[str] = set()
        self.joint_nodes: list[np.ndarray] = []  # per skeleton: node of each joint
        self.mesh_nodes: list[int] = []  # per asset mesh: its node

    # -- skeletons -------------------------------------------------------------------

    def skeletons(self) -> None:
        for sk in self.asset.skeletons:
            base = len(self.nodes)
            roots = np.flatnonzero(sk.parents < 0)
            top = None
            if roots.size > 1:
                top = base
                self.nodes.append({"name": f"{Path(sk.source).stem or 'skeleton'}_root",
                                   "children": []})
                base += 1
            nodes = np.arange(sk.num_joints) + base
            for j in range(sk.num_joints):
                node: dict[str, Any] = {"name": sk.names[j]}
                _trs(node, sk.translation[j], sk.rotation[j], sk.scale[j])
                self.nodes.append(node)
            for j, p in enumerate(sk.parents.tolist()):
                if p >= 0:
                    self.nodes[int(nodes[p])].setdefault("children", []).append(int(nodes[j]))
                elif top is not None:
                    self.nodes[top]["children"].append(int(nodes[j]))
                else:
                    self.roots.append(int(nodes[j]))
            if top is not None:
                self.roots.append(top)
            self.joint_nodes.append(nodes)

    # -- materials -------------------------------------------------------------------

    def material(self, m: Material) -> int:
        if id(m) in self.material_of:
            return self.material_of[id(m)]
        ke = np.array(m.ke, np.float64)
        strength = float(ke.max()) if ke.max() > 1.0 else 1.0
        roughness = float(np.clip(np.sqrt(2.0 / (max(m.ns, 0.0) + 2.0)), 0.0, 1.0))
        pbr: dict[str, Any] = {
            "baseColorFactor": [float(np.clip(c, 0, 1)) for c in (*m.kd, m.d)],
            "metallicFactor": 0.0, "roughnessFactor": roughness}
        out: dict[str, Any] = {"name": m.name, "pbrMetallicRoughness": pbr}
        if ke.any():
            out["emissiveFactor"] = [float(np.clip(c / strength, 0, 1)) for c in ke]
            if strength > 1.0:
                out["extensions"] = {"KHR_materials_emissive_strength": {
                    "emissiveStrength": strength}}
                self.extensions.add("KHR_materials_emissive_strength")
        if m.d < 1.0:
            out["alphaMode"] = "BLEND"
        img = _image_bytes(m)
        if img is not None:
            data, mime = img
            self.images.append({"bufferView": self.blob.view(data), "mimeType": mime,
                                "name": Path(m.map_kd or m.name).stem})
            tex: dict[str, Any] = {"source": len(self.images) - 1}
            smp = m.map_kd_sampler
            sampler: dict[str, Any] = {"wrapS": smp.wrap_s if smp else 10497,
                                       "wrapT": smp.wrap_t if smp else 10497}
            if smp is not None and smp.mag_filter is not None:
                sampler["magFilter"] = smp.mag_filter
            if smp is not None and smp.min_filter is not None:
                sampler["minFilter"] = smp.min_filter
            self.samplers.append(sampler)
            tex["sampler"] = len(self.samplers) - 1
            self.textures.append(tex)
            pbr["baseColorTexture"] = {"index": len(self.textures) - 1}
        self.materials.append(out)
        self.material_of[id(m)] = len(self.materials) - 1
        return self.material_of[id(m)]

    # -- meshes ----------------------------------------------------------------------

    def mesh(self, mi: int, sm: SkinnedMesh, shared: dict[tuple, int]) -> int:
        """The glTF mesh of ``sm`` (one already written for the same model, influences
        and targets is reused)."""
        key = (id(sm.model), id(sm.joints), id(sm.weights), id(sm.morph))
        if key in shared:
            return shared[key]
        model: Model = sm.model
        prims = []
        joints = weights = None
        if sm.kind == "skin":
            assert sm.joints is not None and sm.weights is not None
            joints, weights = _merged_influences(sm.joints, sm.weights)
        normals = np.asarray(model.normals, np.float64)
        ln = np.linalg.norm(normals, axis=1, keepdims=True)
        normals = np.where(ln > 1e-12, normals / np.where(ln > 1e-12, ln, 1.0), (0.0, 1.0, 0.0))
        uvs = np.asarray(model.uvs, np.float64) * (1.0, -1.0) + (0.0, 1.0)
        for part in model.parts:
            tri = np.asarray(model.triangles[part.first:part.first + part.count], np.int64)
            if not tri.size:
                continue
            used, local = np.unique(tri, return_inverse=True)
            b = self.blob
            attrs = {"POSITION": b.accessor(model.positions[used], _FLOAT, minmax=True,
                                            target=_ARRAY_BUFFER),
                     "NORMAL": b.accessor(normals[used], _FLOAT, target=_ARRAY_BUFFER)}
            if np.any(model.uvs[used]):
                attrs["TEXCOORD_0"] = b.accessor(uvs[used], _FLOAT, target=_ARRAY_BUFFER)
            if joints is not None and weights is not None:
                jt = _USHORT if joints.max(initial=0) > 255 else _UBYTE
                for s in range(0, joints.shape[1], 4):
                    jj = np.zeros((used.size, 4), np.int64)
                    ww = np.zeros((used.size, 4), np.float32)
                    width = min(4, joints.shape[1] - s)
                    jj[:, :width] = joints[used, s:s + width]
                    ww[:, :width] = weights[used, s:s + width]
                    attrs[f"JOINTS_{s // 4}"] = b.accessor(jj, jt, target=_ARRAY_BUFFER)
                    attrs[f"WEIGHTS_{s // 4}"] = b.accessor(ww, _FLOAT, target=_ARRAY_BUFFER)
            n = int(local.max()) + 1
            it = _UINT if n > 65535 else _USHORT
            prim: dict[str, Any] = {
                "attributes": attrs,
                "indices": b.accessor(local.reshape(-1), it, target=_ELEMENT_ARRAY_BUFFER),
                "mode": 4}
            mat = model.materials.get(part.material)
            if mat is not None:
                prim["material"] = self.material(mat)
            if sm.morph is not None:
                targets = []
                for t in range(len(sm.morph.names)):
                    tgt = {"POSITION": b.accessor(sm.morph.positions[t][used], _FLOAT,
                                                  minmax=True, target=_ARRAY_BUFFER)}
                    if sm.morph.normals is not None:
                        tgt["NORMAL"] = b.accessor(sm.morph.normals[t][used], _FLOAT,
                                                   target=_ARRAY_BUFFER)
                    targets.append(tgt)
                prim["targets"] = targets
            prims.append(prim)
        mesh: dict[str, Any] = {"name": sm.name, "primitives": prims}
        if sm.morph is not None:
            mesh["weights"] = [float(x) for x in sm.morph.default_weights]
            mesh["extras"] = {"targetNames": list(sm.morph.names)}
        self.meshes.append(mesh)
        shared[key] = len(self.meshes) - 1
        return shared[key]

    def skin(self, sm: SkinnedMesh) -> int:
        assert sm.skeleton is not None
        nodes = self.joint_nodes[sm.skeleton]
        ibm = np.asarray(sm.inverse_bind, np.float64)
        joint_list: list[int] = []
        seen: dict[int, int] = {}
        for k, j in enumerate(np.asarray(sm.skin_joints, np.int64).tolist()):
            node = int(nodes[j])
            if node in seen and not np.allclose(ibm[seen[node]], ibm[k], atol=1e-9):
                # the same joint with another inverse bind: a child node of its own
                self.nodes.append({"name": f"{self.nodes[node].get('name', 'joint')}#{k}"})
                child = len(self.nodes) - 1
                self.nodes[node].setdefault("children", []).append(child)
                node = child
            seen.setdefault(node, k)
            joint_list.append(node)
        if len(set(joint_list)) != len(joint_list):
            raise GpuskinError(f"{self.asset.source}: a skin lists one joint twice")
        mats = np.swapaxes(ibm, 1, 2).reshape(-1, 16)  # column-major
        skin = {"joints": joint_list,
                "inverseBindMatrices": self.blob.accessor(mats, _FLOAT, kind="MAT4")}
        roots = np.flatnonzero(self.asset.skeletons[sm.skeleton].parents < 0)
        top = int(nodes[roots[0]]) if roots.size == 1 else int(nodes[0]) - 1
        skin["skeleton"] = top
        self.skins.append(skin)
        return len(self.skins) - 1

    # -- animations ------------------------------------------------------------------

    def animations(self) -> list[dict[str, Any]]:
        by_name: dict[str, list[Clip]] = {}
        for clip in self.asset.clips:
            by_name.setdefault(clip.name, []).append(clip)
        out = []
        for name, clips in by_name.items():
            samplers: list[dict[str, Any]] = []
            channels: list[dict[str, Any]] = []
            for clip in clips:
                for tr in clip.tracks:
                    if tr.path == "weights":
                        if not 0 <= tr.joint < len(self.mesh_nodes):
                            continue
                        node = self.mesh_nodes[tr.joint]
                    else:
                        node = int(self.joint_nodes[clip.skeleton][tr.joint])
                    times = np.asarray(tr.times, np.float32)
                    values = np.asarray(tr.values, np.float64)
                    keep = np.r_[True, np.diff(times) > 0]  # keys that float32 merged
                    times, values = times[keep], values[keep]
                    if tr.path == "rotation":
                        values = values.reshape(values.shape[:-1] + (4,))
                        if tr.interpolation != "CUBICSPLINE":
                            values = quatmod.normalize(values)
                        values = _xyzw(values)
                    flat = values.reshape(-1, 1 if tr.path == "weights" else values.shape[-1])
                    s_in = self.blob.accessor(times, _FLOAT, minmax=True)
                    s_out = self.blob.accessor(flat, _FLOAT)
                    samplers.append({"input": s_in, "output": s_out,
                                     "interpolation": tr.interpolation})
                    channels.append({"sampler": len(samplers) - 1,
                                     "target": {"node": node, "path": tr.path}})
            if channels:
                out.append({"name": name, "samplers": samplers, "channels": channels})
        return out

    # -- the document ----------------------------------------------------------------

    def document(self) -> dict[str, Any]:
        self.skeletons()
        shared: dict[tuple, int] = {}
        for mi, sm in enumerate(self.asset.meshes):
            node: dict[str, Any] = {"name": sm.name, "mesh": self.mesh(mi, sm, shared)}
            if sm.kind == "skin":
                node["skin"] = self.skin(sm)
            elif sm.kind == "rigid":
                raise GpuskinError(f"{self.asset.source}: a rigidly bound mesh must be "
                                   "given as a skin to export it")
            self.nodes.append(node)
            self.mesh_nodes.append(len(self.nodes) - 1)
            self.roots.append(len(self.nodes) - 1)
        animations = self.animations()
        from engine import __version__

        doc: dict[str, Any] = {"asset": {"version": "2.0", "generator": f"gpuskin {__version__}"},
                               "scene": 0, "scenes": [{"nodes": self.roots}],
                               "nodes": self.nodes}
        for key, value in (("meshes", self.meshes), ("materials", self.materials),
                           ("textures", self.textures), ("images", self.images),
                           ("samplers", self.samplers), ("skins", self.skins),
                           ("animations", animations)):
            if value:
                doc[key] = value
        if self.extensions:
            doc["extensionsUsed"] = sorted(self.extensions)
        self.blob.data.extend(b"\0" * (-len(self.blob.data) % 4))
        doc["accessors"] = self.blob.accessors
        doc["bufferViews"] = self.blob.views
        doc["buffers"] = [{"byteLength": len(self.blob.data)}]
        return doc


def document(asset: Asset) -> tuple[dict[str, Any], bytes]:
    """The glTF JSON (buffer 0 without a uri) and its binary buffer for ``asset``."""
    w = _Writer(asset)
    doc = w.document()
    return doc, bytes(w.blob.data)


def encode(doc: dict[str, Any], blob: bytes, binary: bool) -> bytes:
    """The file's bytes: a GLB (JSON and BIN chunks) or a ``.gltf`` whose buffer is a
    base64 data URI."""
    if not binary:
        d = dict(doc)
        d["buffers"] = [{"byteLength": len(blob), "uri": "data:application/octet-stream;"
                         "base64," + base64.b64encode(blob).decode("ascii")}]
        return (json.dumps(d, indent=1) + "\n").encode("utf-8")
    js = json.dumps(doc, separators=(",", ":")).encode("utf-8")
    js += b" " * (-len(js) % 4)
    bin_ = blob + b"\0" * (-len(blob) % 4)
    total = 12 + 8 + len(js) + (8 + len(bin_) if bin_ else 0)
    out = struct.pack("<III", 0x46546C67, 2, total) + struct.pack("<II", len(js), 0x4E4F534A)
    out += js
    if bin_:
        out += struct.pack("<II", len(bin_), 0x004E4942) + bin_
    return out


def write_gltf(asset: Asset, path: str | os.PathLike[str], *, quiet: bool = False) -> int:
    """Write ``asset`` to ``path`` (``.glb`` or ``.gltf`` by its suffix) through a
    temporary file renamed over it; the number of bytes written.

    Raises:
        GpuskinError: an unknown suffix, or an asset that cannot be written;
            :class:`~engine.outputs.OutputError` (one line) when the target cannot be.
    """
    from engine.outputs import write_bytes

    suffix = Path(path).suffix.lower()
    if suffix not in EXTENSIONS:
        raise GpuskinError(f"{path}: export writes .glb or .gltf")
    doc, blob = document(asset)
    data = encode(doc, blob, suffix == ".glb")
    write_bytes(path, data, quiet=quiet)
    log.info("%s: %d nodes, %d meshes, %d skins, %d animations, %d bytes", path,
             len(doc["nodes"]), len(doc.get("meshes", [])), len(doc.get("skins", [])),
             len(doc.get("animations", [])), len(data))
    return len(data)
