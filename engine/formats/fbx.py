"""FBX (binary and ASCII, 6.x and 7.x) into the neutral asset model, read by ufbx.

``load_fbx(path) -> Asset``: the node tree as one :class:`~engine.asset.Skeleton`,
every animation stack as a :class:`~engine.asset.Clip`, and the meshes as one
:class:`~engine.asset.SkinnedMesh` (a triangulated :class:`Model`, joints and
weights, inverse bind matrices, blend shapes as :class:`~engine.asset.MorphTargets`),
the same shape of asset the glTF reader gives.

The file is read by the ``ufbx`` library (https://github.com/ufbx/ufbx) in a child
process (:mod:`engine.formats.fbx_child`), which ships plain arrays back: the
Python binding can crash the process that uses it (see that module), and a
loader must not. The child also runs under a memory cap and a timeout, so a
hostile file costs a bounded amount of memory and time and ends as one error
line, ``path: reason``.

Conventions, converted at load by ufbx from the file's own settings:

* axes: right-handed, Y up (a Z-up file is turned); lengths in metres
  (``Asset.meters_per_unit = 1.0``; a centimetre file is scaled by 0.01, its
  geometry and translations, so a Mixamo character stands about 1.8 high);
* rotations: the node's full FBX transform (pre/post rotation, pivots, Euler
  order) as one local translation, unit quaternion ``(w, x, y, z)`` and scale;
* animation: every stack baked by ufbx (``ufbx_bake_anim``) to keys at the
  file's frame rate (the curves' own keys where they are linear), played back
  ``LINEAR`` (slerp for rotations); times absolute, as the stack has them;
* skinning: linear blend, at most 8 influences per vertex (the largest, then
  renormalised); a vertex that no cluster weights follows its mesh's node;
* a mesh with no skin follows its node (one palette entry, weight 1).
"""

from __future__ import annotations

import json
import logging
import os
import struct
import subprocess
import sys
import warnings
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from engine.asset import Asset, Clip, JointTrack, MorphTargets, Skeleton, SkinnedMesh, quat
from engine.asset.sample import world_matrices
from engine.formats.errors import LoadWarning, ParseError
from engine.formats.geometry import triangulate
from engine.formats.gltf import VALUE_LIMIT
from engine.formats.model import (
    CLAMP_TO_EDGE,
    DEFAULT_MATERIAL_NAME,
    MIRRORED_REPEAT,
    REPEAT,
    EmbeddedImage,
    Material,
    Model,
    Part,
    TextureSampler,
)
from engine.formats.text import inside, outside_allowed

__all__ = ["FbxError", "MAX_INFLUENCES", "load_fbx"]

log = logging.getLogger(__name__)

CHILD = Path(__file__).with_name("fbx_child.py")
MAGIC = b"GSFBX\x01\n"
#: Influences kept per vertex (the largest), then renormalised.
MAX_INFLUENCES = 8
#: Memory the child may map: this many times the file's size, at least MIN_MEMORY.
MEMORY_PER_BYTE = 64
MIN_MEMORY = 1 << 30
#: Seconds the child may take: this, plus a second per megabyte of file.
TIMEOUT_S = 120.0

_DTYPES = {"d": np.float64, "I": np.uint32, "B": np.uint8}
_WRAPS = {"REPEAT": REPEAT, "CLAMP": CLAMP_TO_EDGE, "MIRRORED_REPEAT": MIRRORED_REPEAT}


class FbxError(ParseError):
    """An FBX that cannot be read. A binary file has no lines, so it prints as
    ``path: reason`` (``line`` is 0)."""

    def __init__(self, source: str, message: str) -> None:
        super().__init__(source, 0, message)
        self.args = (f"{self.source}: {self.message}",)

    def __str__(self) -> str:
        return f"{self.source}: {self.message}"

    def __reduce__(self):  # keep pickling (multiprocessing) working
        return (type(self), (self.source, self.message))


# ------------------------------------------------------------------ the child process


def _run_child(path: str, memory: int, timeout: float, rate: float = 0.0
               ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The child's header and arrays for ``path``; :class:`FbxError` for whatever
    ended it otherwise (an error from ufbx, a crash, the memory cap, the timeout)."""
    # -I: no PYTHON* variables, no user site, nothing prepended to sys.path (the
    # child imports ufbx and the standard library, never a file beside the FBX)
    cmd = [sys.executable, "-I", str(CHILD), path, str(memory), repr(float(rate))]
    try:
        done = subprocess.run(cmd, capture_output=True, timeout=timeout,
                              stdin=subprocess.DEVNULL, check=False)
    except subprocess.TimeoutExpired:
        raise FbxError(path, f"the FBX reader took longer than {timeout:.0f} s") from None
    data = done.stdout
    if done.returncode != 0 or not data.startswith(MAGIC):
        err = done.stderr.decode("utf-8", "replace")
        log.debug("%s: FBX reader child failed: %s", path, err[-2000:])
        if done.returncode == 0:
            raise FbxError(path, "the FBX reader gave no result")
        why = (f"killed by signal {-done.returncode}" if done.returncode < 0
               else f"exit status {done.returncode}")
        if "MemoryError" in err or "Cannot allocate memory" in err:
            why += f", out of memory (its cap: {memory >> 20} MiB)"
        raise FbxError(path, f"the FBX reader failed ({why})")
    (n,) = struct.unpack_from("<Q", data, len(MAGIC))
    at = len(MAGIC) + 8
    head: dict[str, Any] = json.loads(data[at:at + n].decode("utf-8"))
    at += n
    if "error" in head:
        if head.get("kind") == "memory":
            raise FbxError(path, f"the FBX reader ran out of memory (its cap: {memory >> 20} MiB)")
        if head.get("kind") == "import":
            raise FbxError(path, f"reading FBX needs the ufbx package ({head['error']}); "
                                 "pip install ufbx")
        raise FbxError(path, _reason(str(head["error"])))
    arrays: dict[str, np.ndarray] = {}
    for name, code, shape, nbytes in head.pop("arrays"):
        a = np.frombuffer(data, _DTYPES[code], count=nbytes // np.dtype(_DTYPES[code]).itemsize,
                          offset=at)
        arrays[name] = a.reshape(shape)
        at += nbytes
    return head, arrays


def _reason(text: str) -> str:
    """ufbx's error description as a reason (first letter lower case, as ours are)."""
    text = text.strip() or "unknown error"
    return "not a readable FBX file: " + text[0].lower() + text[1:]


def _finite(source: str, what: str, a: np.ndarray) -> np.ndarray:
    """``a``, refused (FbxError) if a number is not finite or beyond VALUE_LIMIT in
    magnitude (as the glTF and BVH readers refuse them): no pose of it may overflow."""
    if a.size and not (np.isfinite(a).all() and np.abs(a).max() <= VALUE_LIMIT):
        raise FbxError(source, f"{what}: numbers must be finite and within "
                               f"{VALUE_LIMIT:g} in magnitude")
    return a


# ------------------------------------------------------------------ the skeleton


def _skeleton(head: dict[str, Any], source: str) -> tuple[Skeleton, np.ndarray]:
    """The node tree (ufbx's synthetic root left out) in parents-first order, and
    the joint of each ufbx node (-1 for the root)."""
    nodes = head["nodes"]
    children: dict[int, list[int]] = {}
    roots = []
    for i, n in enumerate(nodes):
        if n["root"]:
            continue
        p = int(n["parent"])
        if p < 0 or nodes[p]["root"]:
            roots.append(i)
        else:
            children.setdefault(p, []).append(i)
    order: list[int] = []
    stack = roots[::-1]
    while stack:  # depth first, children in file order
        i = stack.pop()
        order.append(i)
        stack.extend(children.get(i, [])[::-1])
    joint_of = np.full(len(nodes), -1, np.int64)
    joint_of[order] = np.arange(len(order))
    parents = np.array([joint_of[nodes[i]["parent"]] if nodes[i]["parent"] >= 0 else -1
                        for i in order], np.int64)
    raw = [str(nodes[i]["name"]) or f"node{i}" for i in order]
    seen = Counter(raw)
    names = tuple(nm if seen[nm] == 1 else f"{nm}#{i}" for nm, i in zip(raw, order, strict=True))
    local = _finite(source, "node transforms",
                    np.array([nodes[i]["local"] for i in order], np.float64).reshape(-1, 10))
    for i in order:
        _finite(source, f"node {nodes[i]['name']!r}",
                np.array(nodes[i]["node_to_world"] + nodes[i]["geometry_to_node"]))
    skeleton = Skeleton(names=names, parents=parents, translation=local[:, 0:3],
                        rotation=quat.normalize(local[:, 3:7]), scale=local[:, 7:10],
                        source=source)
    # A node that inherits its parent's scale otherwise than T·R·S down the tree
    # (Maya's segment scale compensation, 3ds Max's non-uniform inheritance) has a
    # world matrix its local TRS cannot give: say so, it is played approximately.
    want = np.array([_matrix(nodes[i]["node_to_world"]) for i in order]).reshape(-1, 4, 4)
    off = np.abs(world_matrices(skeleton) - want).max(axis=(1, 2)) if order else np.zeros(0)
    bad = np.flatnonzero(off > 1e-6 * max(1.0, float(np.abs(want[:, :3, 3]).max(initial=0))))
    if bad.size:
        warnings.warn(f"{source}: {bad.size} nodes (first {names[int(bad[0])]!r}) inherit "
                      "their parents' scale in a way one translation, rotation and scale "
                      "cannot hold; they are posed approximately", LoadWarning, stacklevel=3)
    return skeleton, joint_of


def _matrix(rows: list[float]) -> np.ndarray:
    m = np.eye(4)
    m[:3, :] = np.asarray(rows, np.float64).reshape(3, 4)
    return m


# ------------------------------------------------------------------ materials


def _sniff(data: bytes) -> str:
    if data.startswith(b"\x89PNG"):
        return "image/png"
    if data.startswith(b"\xff\xd8"):
        return "image/jpeg"
    return ""


def _materials(head: dict[str, Any], arrays: dict[str, np.ndarray], source: str
               ) -> list[Material]:
    base_dir = os.path.dirname(os.path.abspath(source))
    names = Counter(str(m["name"]) for m in head["materials"])
    out = []
    for i, m in enumerate(head["materials"]):
        name = str(m["name"]) or f"material{i}"
        if names[str(m["name"])] > 1 or name == DEFAULT_MATERIAL_NAME:
            name = f"{name}#{i}"
        dc, df = m["diffuse_color"], m["diffuse_factor"]
        colour = dc if dc["has_value"] else m["base_color"]
        factor = float(df["value"][0]) if df["has_value"] else 1.0
        kd = tuple(float(np.clip(c * factor, 0.0, 1.0)) for c in colour["value"][:3])
        ks = tuple(float(np.clip(c, 0.0, 1.0)) for c in m["specular_color"]["value"][:3])
        ke = tuple(float(np.clip(c, 0.0, 1.0)) for c in m["emission_color"]["value"][:3])
        ns = float(m["specular_exponent"]["value"][0]) or 10.0
        d = 1.0
        if m["opacity"]["has_value"]:
            d = float(np.clip(m["opacity"]["value"][0], 0.0, 1.0))
        map_kd, image, sampler = None, None, None
        tex = dc["texture"] if dc["texture"] is not None else m["base_color"]["texture"]
        if tex is not None:
            t = head["textures"][tex]
            label = str(t["name"] or t["relative_filename"] or f"textures[{tex}]")
            if t["content"] is not None:
                data = arrays[t["content"]].tobytes()
                image = EmbeddedImage(data, _sniff(data), label, source)
            else:
                map_kd, outside = _texture_file(t, base_dir)
                if outside:
                    warnings.warn(f"{source}: texture {label!r} of material {name!r} is "
                                  "outside the FBX's folder and refused (allow_outside=True "
                                  "or --allow-outside-paths reads it); its colour is used",
                                  LoadWarning, stacklevel=3)
                elif map_kd is None:
                    warnings.warn(f"{source}: texture {label!r} of material {name!r} not "
                                  "found (looked for "
                                  f"{t['relative_filename'] or t['filename']!r})",
                                  LoadWarning, stacklevel=3)
            sampler = TextureSampler(wrap_s=_WRAPS.get(t["wrap_u"], REPEAT),
                                     wrap_t=_WRAPS.get(t["wrap_v"], REPEAT))
        out.append(Material(name=name, kd=kd, ks=ks, ke=ke, ns=ns, d=d,  # type: ignore[arg-type]
                            map_kd=map_kd, base_dir=base_dir, map_kd_image=image,
                            map_kd_sampler=sampler))
    return out


def _texture_file(t: dict[str, Any], base_dir: str) -> tuple[str | None, bool]:
    """The texture's file: its relative name beside the FBX, its absolute name, or its
    base name beside the FBX (exporters write the artist's own absolute paths); and
    whether the only one found is outside the FBX's folder, which is not read unless
    allowed (:func:`engine.formats.text.allow_outside_paths`), as glTF's images."""
    candidates = []
    for key in ("relative_filename", "filename", "absolute_filename"):
        f = str(t[key]).replace("\\", "/")
        if f:
            candidates.append(f if os.path.isabs(f) else os.path.join(base_dir, f))
            candidates.append(os.path.join(base_dir, os.path.basename(f)))
    found = [os.path.normpath(c) for c in candidates if os.path.isfile(c)]
    allowed = outside_allowed()
    for c in found:
        if allowed or inside(base_dir, c):
            return c, False
    return None, bool(found)


# ------------------------------------------------------------------ meshes


def _triangulate(faces: np.ndarray, verts: np.ndarray, vi: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, int]:
    """(T, 3) corner indices of the faces' triangles, the face of each triangle and
    how many faces were cut as fans for crossing themselves, by the triangulation
    the OBJ reader uses (:func:`engine.formats.geometry.triangulate`: quads along
    their convex diagonal, larger polygons ear-clipped or swept). Faces of fewer
    than 3 corners (points, lines) give none. ``faces`` is (F, 2) (first corner,
    count), ``vi`` each corner's vertex."""
    keep = np.flatnonzero(faces[:, 1] >= 3)
    counts = faces[keep, 1].astype(np.int64)
    begin = faces[keep, 0].astype(np.int64)
    corners = np.repeat(begin - (np.cumsum(counts) - counts), counts) + np.arange(
        int(counts.sum()))
    tri, fanned = triangulate(verts, vi[corners], counts)
    return corners[tri], np.repeat(keep, counts - 2), int(fanned.size)


class _Builder:
    """Collects the meshes' vertices, triangles, parts, skin and blend shapes."""

    def __init__(self, joint_of: np.ndarray, materials: list[Material], source: str) -> None:
        self.joint_of, self.source = joint_of, source
        self.materials = materials
        self.positions: list[np.ndarray] = []
        self.normals: list[np.ndarray] = []
        self.uvs: list[np.ndarray] = []
        self.triangles: list[np.ndarray] = []
        self.tri_material: list[np.ndarray] = []
        self.tri_group: list[np.ndarray] = []
        self.group_sets: list[tuple[str, ...]] = []
        self.joints: list[np.ndarray] = []
        self.weights: list[np.ndarray] = []
        self.palette: list[int] = []
        self.inverse_bind: list[np.ndarray] = []
        self.morph_names: list[str] = []
        self.morph_channels: list[int] = []  # ufbx element id of each target's channel
        self.morph_defaults: list[float] = []
        # (first vertex, position deltas, normal deltas) of each target
        self.morph_deltas: list[tuple[int, np.ndarray, np.ndarray | None]] = []
        self.nv = 0

    def entry(self, joint: int, inverse_bind: np.ndarray) -> int:
        self.palette.append(joint)
        self.inverse_bind.append(inverse_bind)
        return len(self.palette) - 1

    def add(self, mesh: dict[str, Any], node: int, arrays: dict[str, np.ndarray],
            head: dict[str, Any]) -> None:
        nodes = head["nodes"]
        what = f"mesh {mesh['name']!r}"
        verts = _finite(self.source, f"{what} vertices", arrays[mesh["vertices"]])
        vi = arrays[mesh["vertex_indices"]].astype(np.int64)
        faces = arrays[mesh["faces"]]
        if verts.shape[0] == 0 or faces.shape[0] == 0:
            return
        end = faces[:, 0].astype(np.int64) + faces[:, 1]
        if (vi.size and vi.max() >= verts.shape[0]) or int(end.max()) > vi.shape[0]:
            raise FbxError(self.source, f"mesh {mesh['name']!r}: an index is out of range")
        corners, face_of_tri, fanned = _triangulate(faces, verts, vi)
        if corners.shape[0] == 0:
            return
        if fanned:
            warnings.warn(f"{self.source}: mesh {mesh['name']!r}: {fanned} polygons that "
                          "cross or touch themselves were cut as fans", LoadWarning,
                          stacklevel=3)
        if mesh["normals"] is not None:
            nvals, nidx = arrays[mesh["normals"][0]], arrays[mesh["normals"][1]]
            corner_n = _finite(self.source, f"{what} normals", nvals)[nidx.astype(np.int64)]
        else:
            corner_n = np.zeros((vi.shape[0], 3))
        if mesh["uvs"] is not None:
            uvals, uidx = arrays[mesh["uvs"][0]], arrays[mesh["uvs"][1]]
            corner_uv = _finite(self.source, f"{what} uvs", uvals)[uidx.astype(np.int64)]
        else:
            corner_uv = np.zeros((vi.shape[0], 2))
        used = np.unique(corners.ravel())
        key = np.column_stack([vi[used].astype(np.float64), corner_n[used], corner_uv[used]])
        key = np.ascontiguousarray(key)
        _, first, inv = np.unique(key.view(np.dtype((np.void, key.dtype.itemsize * 6))).ravel(),
                                  return_index=True, return_inverse=True)
        corner_to_vertex = np.empty(vi.shape[0], np.int64)
        corner_to_vertex[used] = inv.ravel()
        rep = used[first]  # one corner per output vertex
        control = vi[rep]  # the control point of each output vertex
        n = rep.shape[0]
        to_world = self.to_world(node, nodes)
        lin = to_world[:3, :3]
        self.positions.append(verts[control] @ lin.T + to_world[:3, 3])
        normals = corner_n[rep] @ np.linalg.inv(lin)
        length = np.linalg.norm(normals, axis=1, keepdims=True)
        self.normals.append(np.where(length > 1e-12, normals / np.maximum(length, 1e-12),
                                     (0.0, 1.0, 0.0)))
        self.uvs.append(corner_uv[rep])
        self.triangles.append(corner_to_vertex[corners] + self.nv)
        fm = arrays[mesh["face_material"]].astype(np.int64)
        mats = mesh["materials"]
        per_face = (np.asarray(mats, np.int64)[np.clip(fm, 0, len(mats) - 1)]
                    if mats and fm.size == faces.shape[0] else np.full(faces.shape[0], -1))
        self.tri_material.append(per_face[face_of_tri])
        group = str(mesh["name"]) or nodes[node]["name"] or f"mesh{node}"
        if any(gs[0] == group for gs in self.group_sets):  # an instance, a repeated name
            group = f"{group}#{len(self.group_sets)}"
        self.group_sets.append((group,))
        self.tri_group.append(np.full(corners.shape[0], len(self.group_sets) - 1, np.int32))
        self._skin(mesh, node, control, arrays, nodes, np.linalg.inv(to_world))
        self._blend(mesh, control, arrays, lin)
        self.nv += n

    def to_world(self, node: int, nodes: list[dict[str, Any]]) -> np.ndarray:
        """(4, 4) the mesh's geometry to world at rest: its vertices are stored where the
        file's rest pose puts them (Y up, metres), and each palette entry's inverse
        bind takes them back to the geometry's own space first. A singular node
        (a zero scale) keeps the geometry's space."""
        m = _matrix(nodes[node]["node_to_world"]) @ _matrix(nodes[node]["geometry_to_node"])
        det = float(np.linalg.det(m[:3, :3]))
        return m if np.isfinite(det) and abs(det) > 1e-12 else np.eye(4)

    def _skin(self, mesh: dict[str, Any], node: int, control: np.ndarray,
              arrays: dict[str, np.ndarray], nodes: list[dict[str, Any]],
              from_world: np.ndarray) -> None:
        n = control.shape[0]
        own = -1  # the mesh node's entry, made where a vertex has no weight
        joints = np.full((n, MAX_INFLUENCES), own, np.int64)
        weights = np.zeros((n, MAX_INFLUENCES))
        weights[:, 0] = 1.0
        if mesh["skins"]:
            if len(mesh["skins"]) > 1:
                warnings.warn(f"{self.source}: mesh {mesh['name']!r} has "
                              f"{len(mesh['skins'])} skin deformers; the first is played",
                              LoadWarning, stacklevel=4)
            skin = mesh["skins"][0]
            if skin["method"] not in ("LINEAR", "RIGID"):
                warnings.warn(f"{self.source}: mesh {mesh['name']!r} asks for "
                              f"{skin['method'].lower()} skinning; played as linear blend",
                              LoadWarning, stacklevel=4)
            cv, ce, cw = [], [], []
            for c in skin["clusters"]:
                if c["bone"] < 0 or self.joint_of[c["bone"]] < 0:
                    continue
                v = arrays[c["vertices"]].astype(np.int64)
                w = arrays[c["weights"]]
                if v.shape != w.shape:
                    continue
                bind = _finite(self.source, f"cluster {c['name']!r}",
                               _matrix(c["geometry_to_bone"]))
                e = self.entry(int(self.joint_of[c["bone"]]), bind @ from_world)
                cv.append(v)
                cw.append(w)
                ce.append(np.full(v.shape[0], e, np.int64))
            if cv:
                self._weights(np.concatenate(cv), np.concatenate(ce), np.concatenate(cw),
                              control, joints, weights)
        if (joints[:, 0] == own).any():
            joints[joints == own] = self.entry(
                int(self.joint_of[node]), _matrix(nodes[node]["geometry_to_node"]) @ from_world)
        self.joints.append(joints)
        self.weights.append(weights)

    def _weights(self, cv: np.ndarray, ce: np.ndarray, cw: np.ndarray, control: np.ndarray,
                 joints: np.ndarray, weights: np.ndarray) -> None:
        """Each output vertex's largest MAX_INFLUENCES (entry, weight) of its control
        point, renormalised; vertices with no positive finite weight keep their node."""
        ok = np.isfinite(cw) & (cw > 0.0)
        cv, ce, cw = cv[ok], ce[ok], cw[ok]
        if cv.size == 0:
            return
        npoints = int(max(cv.max(), control.max())) + 1
        order = np.lexsort((-cw, cv))  # by control point, then weight descending
        cv, ce, cw = cv[order], ce[order], cw[order]
        start = np.searchsorted(cv, np.arange(npoints))
        rank = np.arange(cv.shape[0]) - start[cv]
        keep = rank < MAX_INFLUENCES
        pj = np.zeros((npoints, MAX_INFLUENCES), np.int64)
        pw = np.zeros((npoints, MAX_INFLUENCES))
        pj[cv[keep], rank[keep]] = ce[keep]
        pw[cv[keep], rank[keep]] = cw[keep]
        total = pw.sum(axis=1)
        has = total > 0.0
        vj, vw, vhas = pj[control], pw[control], has[control]
        vw = vw / np.where(vhas, total[control], 1.0)[:, None]
        joints[vhas] = vj[vhas]
        weights[vhas] = vw[vhas]

    def _blend(self, mesh: dict[str, Any], control: np.ndarray,
               arrays: dict[str, np.ndarray], lin: np.ndarray) -> None:
        for blend in mesh["blends"]:
            for ch in blend["channels"]:
                if not ch["keys"]:
                    continue
                if len(ch["keys"]) > 1:
                    warnings.warn(f"{self.source}: blend shape channel {ch['name']!r} has "
                                  "in-between shapes; its full-weight shape is played "
                                  "linearly", LoadWarning, stacklevel=4)
                k = max(ch["keys"], key=lambda k: k["target_weight"])
                npoints = int(control.max()) + 1
                dense = np.zeros((npoints, 3))
                dense_n = np.zeros((npoints, 3)) if k["normals"] is not None else None
                v = arrays[k["vertices"]].astype(np.int64)
                inside = v < npoints
                what = f"blend shape channel {ch['name']!r}"
                dense[v[inside]] = _finite(self.source, what, arrays[k["positions"]])[inside]
                if dense_n is not None:
                    dense_n[v[inside]] = _finite(self.source, what, arrays[k["normals"]])[inside]
                self.morph_names.append(f"{mesh['name']}.{ch['name']}" if mesh["name"]
                                        else str(ch["name"]))
                self.morph_channels.append(int(ch["element"]))
                self.morph_defaults.append(float(ch["weight"]))
                self.morph_deltas.append((self.nv, dense[control] @ lin.T,
                                          None if dense_n is None
                                          else dense_n[control] @ np.linalg.inv(lin)))

    def finish(self) -> SkinnedMesh | None:
        if not self.positions:
            return None
        P = np.concatenate(self.positions).astype(np.float32)
        N = np.concatenate(self.normals).astype(np.float32)
        UV = np.concatenate(self.uvs).astype(np.float32)
        T = np.concatenate(self.triangles)
        TM = np.concatenate(self.tri_material)
        TG = np.concatenate(self.tri_group)
        names = [m.name for m in self.materials]
        used = [int(i) for i in np.unique(TM)]
        mats: dict[str, Material] = {}
        for i in used:
            if i < 0:
                mats[DEFAULT_MATERIAL_NAME] = Material(DEFAULT_MATERIAL_NAME)
            else:
                mats[names[i]] = self.materials[i]
        order = np.argsort(TM, kind="stable")
        T, TM, TG = T[order], TM[order], TG[order]
        parts, first = [], 0
        for i in used:
            count = int((TM == i).sum())
            parts.append(Part(DEFAULT_MATERIAL_NAME if i < 0 else names[i], first, count))
            first += count
        groups = {gs[0]: np.flatnonzero(TG == g).astype(np.int64)
                  for g, gs in enumerate(self.group_sets)}
        model = Model(positions=P, normals=N, uvs=UV, triangles=T.astype(np.uint32),
                      groups=groups, group_sets=self.group_sets,
                      triangle_group_set=TG.astype(np.int32), materials=mats, parts=parts,
                      source=self.source)
        J = np.concatenate(self.joints)
        W = np.concatenate(self.weights)
        k = MAX_INFLUENCES if np.any(W[:, 4:] > 0.0) else 4
        morph = None
        if self.morph_deltas:
            t = len(self.morph_deltas)
            dp = np.zeros((t, P.shape[0], 3), np.float32)
            with_normals = all(d[2] is not None for d in self.morph_deltas)
            dn = np.zeros((t, P.shape[0], 3), np.float32) if with_normals else None
            for i, (at, d, nd) in enumerate(self.morph_deltas):
                dp[i, at:at + d.shape[0]] = d
                if dn is not None and nd is not None:
                    dn[i, at:at + nd.shape[0]] = nd
            morph = MorphTargets(names=tuple(self.morph_names), positions=dp, normals=dn,
                                 default_weights=np.asarray(self.morph_defaults, np.float64))
        return SkinnedMesh(model=model, skeleton=0, joints=J[:, :k].astype(np.int32),
                           weights=W[:, :k].astype(np.float32),
                           skin_joints=np.asarray(self.palette, np.int32),
                           inverse_bind=np.asarray(self.inverse_bind, np.float64).reshape(-1, 4, 4),
                           morph=morph, name=os.path.basename(self.source))


# ------------------------------------------------------------------ clips


def _unique_times(times: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Keys with strictly increasing times (of keys at one time, the last kept)."""
    keep = np.append(np.diff(times) > 0.0, True)
    return times[keep], values[keep]


def _clips(head: dict[str, Any], arrays: dict[str, np.ndarray], joint_of: np.ndarray,
           skeleton: Skeleton, morph_channels: list[int], morph_defaults: list[float],
           source: str) -> list[Clip]:
    rest = {"translation": skeleton.translation, "rotation": skeleton.rotation,
            "scale": skeleton.scale}
    clips = []
    for si, st in enumerate(head["stacks"]):
        tracks = []
        lo, hi = _finite(source, f"stack {st['name']!r} time span",
                         np.array([st["time_begin"], st["time_end"]], np.float64)).tolist()
        for tr in st["tracks"]:
            j = int(joint_of[tr["node"]])
            if j < 0:
                continue
            what = f"stack {st['name']!r} keys"
            times, values = _unique_times(_finite(source, what, arrays[tr["times"]]),
                                          _finite(source, what, arrays[tr["values"]]))
            if times.size == 0:
                continue
            if times.size == 1 and np.allclose(values[0], rest[tr["path"]][j], atol=1e-9):
                continue  # held at its rest value
            if tr["path"] == "rotation":
                values = quat.normalize(values)
            tracks.append(JointTrack(j, tr["path"], "LINEAR", times, values))
            lo, hi = min(lo, float(times[0])), max(hi, float(times[-1]))
        by_channel = {int(p["element"]): p for p in st["props"]}
        animated = [i for i, e in enumerate(morph_channels) if e in by_channel]
        if animated:
            what = f"stack {st['name']!r} blend shape keys"
            keyed = [_unique_times(
                _finite(source, what, arrays[by_channel[morph_channels[i]]["times"]]),
                _finite(source, what, arrays[by_channel[morph_channels[i]]["values"]]))
                for i in animated]
            times = np.unique(np.concatenate([t for t, _ in keyed]))
            w = np.tile(np.asarray(morph_defaults, np.float64), (times.size, 1))
            for i, (t, v) in zip(animated, keyed, strict=True):
                w[:, i] = np.interp(times, t, v) / 100.0
            tracks.append(JointTrack(0, "weights", "LINEAR", times, w))
            lo, hi = min(lo, float(times[0])), max(hi, float(times[-1]))
        if st["time_end"] > st["time_begin"]:
            lo, hi = float(st["time_begin"]), float(st["time_end"])
        clips.append(Clip(name=str(st["name"]) or f"clip{si}", skeleton=0,
                          tracks=tuple(tracks), start=lo, end=max(hi, lo)))
    return clips


# ------------------------------------------------------------------ the loader


def load_fbx(path: str | os.PathLike[str], *, rate: float | None = None,
             memory: int | None = None, timeout: float | None = None) -> Asset:
    """Read an ``.fbx`` into the neutral model (see the module docstring).

    Args:
        path: the file.
        rate: keys per second the stacks are baked to (default: the file's frame
            rate); more keys follow FBX's Euler interpolation closer between frames.
        memory: bytes the reader process may map (default: 64 times the file's
            size, at least 1 GiB).
        timeout: seconds the reader may take (default: 120 plus one per MB).

    Raises:
        FbxError: ``path: reason`` for a file that cannot be read, a reader that
            crashed, ran out of memory or time.
    """
    p = os.fspath(path)
    try:
        size = os.stat(p).st_size
        if not os.path.isfile(p):
            raise FbxError(p, "cannot read: not a regular file")
        with open(p, "rb"):
            pass
    except OSError as exc:
        raise FbxError(p, f"cannot read: {exc.strerror or exc}") from None
    if size == 0:
        raise FbxError(p, "empty file")
    if memory is None:
        memory = max(MIN_MEMORY, MEMORY_PER_BYTE * size)
    if timeout is None:
        timeout = TIMEOUT_S + size / 1e6
    if rate is not None and not (0.0 < rate <= 1000.0):
        raise ValueError(f"rate: keys per second in (0, 1000], got {rate!r}")
    head, arrays = _run_child(p, memory, timeout, rate or 0.0)
    for w in head["warnings"]:
        warnings.warn(f"{p}: {w}", LoadWarning, stacklevel=2)
    skeleton, joint_of = _skeleton(head, p)
    materials = _materials(head, arrays, p)
    builder = _Builder(joint_of, materials, p)
    for mesh in head["meshes"]:
        instances = [i for i in mesh["instances"] if joint_of[i] >= 0]
        if mesh["skins"]:
            instances = instances[:1]
        for node in instances:
            builder.add(mesh, node, arrays, head)
    mesh_out = builder.finish()
    clips = _clips(head, arrays, joint_of, skeleton, builder.morph_channels,
                   builder.morph_defaults, p)
    log.info("%s: %s, %d nodes, %d vertices, %d clips", p, head["creator"],
             skeleton.num_joints, 0 if mesh_out is None else mesh_out.model.num_vertices,
             len(clips))
    return Asset(source=p, meshes=[] if mesh_out is None else [mesh_out], skeletons=[skeleton],
                 clips=clips, meters_per_unit=1.0)
