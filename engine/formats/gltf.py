"""glTF 2.0 reader: ``.gltf`` (external or data-URI buffers) and ``.glb`` -> :class:`GltfAsset`.

Pure: no GL. The container (GLB chunks, data URIs) is read with pygltflib's
helpers; accessors are decoded with numpy (``byteStride``, normalized integer
components, sparse accessors). What comes out:

* ``model``: every mesh primitive reachable from the scene, one :class:`Model`
  (one ``Part`` per primitive, materials as our :class:`Material`);
* ``joints`` / ``weights``: up to 4 influences per vertex (8 with ``JOINTS_1``),
  indices into the *palette*: one entry per (node, inverse bind matrix) pair.
  A skin joint is an entry with the skin's inverse bind matrix; a mesh node
  without a skin is an entry with the identity, weight 1, so it follows its node;
* the node hierarchy (TRS or matrix) and the animations as :class:`Clip` s.

The posed vertex is the spec's ``v' = sum_i w_i * (W[node_i] @ IBM_i) @ v``
(:meth:`GltfAsset.skin_matrices` gives the matrices); the skinned mesh node's own
transform is ignored, as the spec says.

A malformed file raises :class:`ParseError` at the line of the JSON member at
fault (for ``.glb``, the line inside its JSON chunk).
"""

from __future__ import annotations

import json
import logging
import os
import re
import struct
import urllib.parse
import warnings
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from engine.asset import Asset, JointTrack, MorphTargets, Skeleton, SkinnedMesh, hierarchy, quat
from engine.asset import Clip as AssetClip
from engine.formats import gltf_ext
from engine.formats.errors import LoadWarning, ParseError
from engine.formats.model import (
    CLAMP_TO_EDGE,
    LINEAR,
    LINEAR_MIPMAP_LINEAR,
    MIRRORED_REPEAT,
    NEAREST,
    REPEAT,
    EmbeddedImage,
    Material,
    Model,
    Part,
    TextureSampler,
)
from engine.formats.text import OutsideFolder, confine, outside_allowed, read_bytes, short

log = logging.getLogger(__name__)

EXTENSIONS = (".gltf", ".glb")

_COMPONENT: dict[int, np.dtype[Any]] = {
    5120: np.dtype(np.int8),
    5121: np.dtype(np.uint8),
    5122: np.dtype("<i2"),
    5123: np.dtype("<u2"),
    5125: np.dtype("<u4"),
    5126: np.dtype("<f4"),
}
_NORMALIZE = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_PATH_WIDTH = {"translation": 3, "rotation": 4, "scale": 3}
INTERPOLATIONS = ("LINEAR", "STEP", "CUBICSPLINE")
_GLB_MAGIC = 0x46546C67
_CHUNK_JSON = 0x4E4F534A
_CHUNK_BIN = 0x004E4942
_DATA_URI = re.compile(r"^data:[^,]*?;base64,", re.IGNORECASE)


# ------------------------------------------------------------------ data


@dataclass(frozen=True)
class Channel:
    """One animated property of one node.

    Attributes:
        node: the node index.
        path: ``"translation"``, ``"rotation"`` (quaternion (w, x, y, z): the file's
            (x, y, z, w) reordered at load) or ``"scale"``.
        interpolation: ``"LINEAR"``, ``"STEP"`` or ``"CUBICSPLINE"``.
        times: (K,) float64 key times in seconds, increasing.
        values: (K, C) float64 key values; for CUBICSPLINE (K, 3, C): in-tangent,
            value, out-tangent per key.
    """

    node: int
    path: str
    interpolation: str
    times: np.ndarray
    values: np.ndarray


@dataclass(frozen=True)
class Clip:
    """A glTF animation: channels sampled at any time (clamped to [start, end])."""

    name: str
    channels: tuple[Channel, ...]
    start: float
    end: float

    @property
    def duration(self) -> float:
        return self.end - self.start


@dataclass
class GltfAsset:
    """A glTF file's meshes, skins, node hierarchy and animations.

    Attributes:
        model: the triangles of every mesh instance, positions in mesh (bind) space.
        joints: (V, K) int32 palette entry per influence, K = 4 or 8.
        weights: (V, K) float32, each row summing to 1.
        node_names: (N,) names (``node<i>`` where the file has none).
        node_parents: (N,) int32, parent node, -1 for a root.
        node_order: (N,) int32 node indices, parents before children.
        rest_translation, rest_rotation, rest_scale: (N, 3), (N, 4) (w, x, y, z), (N, 3)
            float64 rest TRS (identity where the node has a matrix).
        node_matrix: (N, 4, 4) float64 the node's ``matrix`` (identity when absent).
        has_matrix: (N,) bool.
        palette_nodes: (P,) int32 node of each palette entry.
        inverse_bind: (P, 4, 4) float64 inverse bind matrix of each entry.
        palette_names: (P,) the entries' node names.
        clips: the animations.
        source: the file path.
    """

    model: Model
    joints: np.ndarray
    weights: np.ndarray
    node_names: list[str]
    node_parents: np.ndarray
    node_order: np.ndarray
    rest_translation: np.ndarray
    rest_rotation: np.ndarray
    rest_scale: np.ndarray
    node_matrix: np.ndarray
    has_matrix: np.ndarray
    palette_nodes: np.ndarray
    inverse_bind: np.ndarray
    palette_names: list[str]
    clips: list[Clip] = field(default_factory=list)
    skins: int = 0
    source: str = "<gltf>"
    morph: MorphTargets | None = None
    morph_nodes: dict[int, tuple[int, int]] = field(default_factory=dict)

    def morph_weights(self, clip: Clip | None = None, time: float = 0.0) -> np.ndarray:
        """(T,) float64 weight of every morph target (:attr:`morph`) at ``time``: the
        defaults, overridden by ``clip``'s ``weights`` channels."""
        if self.morph is None:
            return np.zeros(0)
        w = np.array(self.morph.default_weights, np.float64)
        if clip is not None:
            for ch in clip.channels:
                if ch.path == "weights" and ch.node in self.morph_nodes:
                    first, count = self.morph_nodes[ch.node]
                    w[first:first + count] = sample_channel(ch, time)
        return w

    @property
    def num_nodes(self) -> int:
        return len(self.node_names)

    @property
    def num_influences(self) -> int:
        return int(self.joints.shape[1])

    def local_matrices(self, clip: Clip | None = None, time: float = 0.0) -> np.ndarray:
        """(N, 4, 4) float64 local transforms, the rest TRS overridden by ``clip`` at ``time``."""
        t = self.rest_translation.copy()
        r = self.rest_rotation.copy()
        s = self.rest_scale.copy()
        if clip is not None:
            for ch in clip.channels:
                if ch.path == "weights" or self.has_matrix[ch.node]:
                    continue
                v = sample_channel(ch, time)
                {"translation": t, "rotation": r, "scale": s}[ch.path][ch.node] = v
        local = trs_matrices(t, r, s)
        local[self.has_matrix] = self.node_matrix[self.has_matrix]
        return local

    def world_matrices(self, clip: Clip | None = None, time: float = 0.0) -> np.ndarray:
        """(N, 4, 4) float64 world transforms (parents first, W = W_parent @ L)."""
        local = self.local_matrices(clip, time)
        world = local.copy()
        for n in self.node_order:
            p = self.node_parents[n]
            if p >= 0:
                world[n] = world[p] @ local[n]
        return world

    def skin_matrices(self, clip: Clip | None = None, time: float = 0.0) -> np.ndarray:
        """(P, 4, 4) float64 ``W[node_k] @ IBM_k``, the matrices the vertices blend."""
        world = self.world_matrices(clip, time)
        return world[self.palette_nodes] @ self.inverse_bind


# ------------------------------------------------------------------ maths


def trs_matrices(t: np.ndarray, r: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(..., 4, 4) ``T @ R @ S`` from (..., 3) translations, (..., 4) (w, x, y, z)
    quaternions (normalised here) and (..., 3) scales: the asset model's composition
    (:func:`engine.asset.hierarchy.trs_matrices`) of the normalised rotations."""
    return hierarchy.trs_matrices(np.asarray(t, np.float64), quat.normalize(r),
                                  np.asarray(s, np.float64))


def sample_channel(ch: Channel, time: float) -> np.ndarray:
    """The channel's value at ``time`` seconds (clamped to its keys), as the spec defines
    LINEAR (slerp for rotations), STEP and CUBICSPLINE (Hermite, tangents times the key
    interval; rotations renormalised)."""
    times = ch.times
    cubic = ch.interpolation == "CUBICSPLINE"
    key = (lambda k: ch.values[k, 1]) if cubic else (lambda k: ch.values[k])
    if time <= times[0] or times.shape[0] == 1:
        return np.array(key(0), np.float64)
    if time >= times[-1]:
        return np.array(key(times.shape[0] - 1), np.float64)
    k = int(np.searchsorted(times, time, side="right")) - 1
    t0, t1 = float(times[k]), float(times[k + 1])
    u = (time - t0) / (t1 - t0)
    if ch.interpolation == "STEP":
        return np.array(key(k), np.float64)
    if cubic:
        dt = t1 - t0
        p0, m0 = ch.values[k, 1], ch.values[k, 2] * dt
        p1, m1 = ch.values[k + 1, 1], ch.values[k + 1, 0] * dt
        u2, u3 = u * u, u * u * u
        v = ((2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * m0
             + (-2 * u3 + 3 * u2) * p1 + (u3 - u2) * m1)
        if ch.path == "rotation":
            v = v / max(float(np.linalg.norm(v)), 1e-30)
        return np.asarray(v, np.float64)
    if ch.path == "rotation":
        return quat.normalize(quat.slerp(ch.values[k], ch.values[k + 1], u))
    return (1 - u) * ch.values[k] + u * ch.values[k + 1]


# ------------------------------------------------------------------ JSON places


_TOKEN = re.compile(r'"(?:[^"\\]|\\.)*"|[{}\[\]:,]|[^\s{}\[\]:,"]+')


#: Node and material values beyond this magnitude are refused (a node translation of
#: 1e300 or a scale of 1e200 would give world matrices of inf and NaN vertices).
VALUE_LIMIT = 1e9
#: Animation key times beyond this many seconds (a day) are refused.
MAX_KEY_TIME = 86400.0


_CLOSE = re.compile(r"\s*\]")


class _Found(Exception):
    pass


def json_line(text: str, path: tuple[str | int, ...]) -> int:
    """1-based line where the value at ``path`` (keys and list indices) starts in the JSON
    ``text``; the deepest existing prefix's line when the path does not exist. Only run when
    an error is reported, so it favours simplicity over speed."""
    tokens = _TOKEN.finditer(text)
    best = [1]

    def visit(here: tuple[str | int, ...]) -> None:
        m = next(tokens)
        tok = m.group()
        if here == path[: len(here)]:
            best[0] = text.count("\n", 0, m.start()) + 1
            if here == path:
                raise _Found
        if tok == "{":
            while True:
                key = next(tokens).group()
                if key == "}":
                    return
                if key == ",":
                    key = next(tokens).group()
                next(tokens)  # ':'
                visit(here + (json.loads(key),))
                end = next(tokens).group()
                if end == "}":
                    return
        elif tok == "[":
            i = 0
            while True:
                # peek: an empty array closes at once (a match at m.end(), not a copy of
                # the rest of the text per element, which made a long array quadratic)
                if i == 0 and _CLOSE.match(text, m.end()):
                    next(tokens)
                    return
                visit(here + (i,))
                i += 1
                m = next(tokens)
                if m.group() == "]":
                    return

    try:
        visit(())
    except (_Found, StopIteration, RecursionError, ValueError):
        pass
    return best[0]


class _Doc:
    """The JSON document, with errors that point at a member's line."""

    def __init__(self, root: dict[str, Any], text: str, source: str, line0: int = 0) -> None:
        self.root, self.text, self.source, self.line0 = root, text, source, line0
        self.counts: Counter[str] = Counter()
        self.allow_outside = False
        self.base_dir: str | None = None

    def error(self, path: tuple[str | int, ...], message: str) -> ParseError:
        return ParseError(self.source, self.line0 + json_line(self.text, path), message)

    def warn(self, kind: str) -> None:
        self.counts[kind] += 1

    def flush_warnings(self) -> None:
        for kind, n in self.counts.items():
            warnings.warn(f"{self.source}: {kind} ({n}x)" if n > 1 else f"{self.source}: {kind}",
                          LoadWarning, stacklevel=4)

    def list(self, name: str) -> list[Any]:
        v = self.root.get(name, [])
        if not isinstance(v, list):
            raise self.error((name,), f"'{name}' must be an array")
        return v

    def obj(self, name: str, i: int) -> dict[str, Any]:
        items = self.list(name)
        if not isinstance(i, int) or isinstance(i, bool) or not 0 <= i < len(items):
            raise IndexError(i)
        v = items[i]
        if not isinstance(v, dict):
            raise self.error((name, i), f"{name}[{i}] must be an object")
        return v

    def ref(self, path: tuple[str | int, ...], value: Any, name: str) -> dict[str, Any]:
        """The object ``name[value]`` that the member at ``path`` refers to."""
        try:
            return self.obj(name, value)
        except IndexError:
            raise self.error(path, f"{'.'.join(map(str, path))}: {value!r} is not an index "
                             f"into {name} ({len(self.list(name))} of them)") from None

    def integer(self, path: tuple[str | int, ...], d: dict[str, Any], key: str,
                default: int | None = None, minimum: int = 0) -> int:
        v = d.get(key, default)
        if v is None:
            raise self.error(path, f"{'.'.join(map(str, path))}: missing '{key}'")
        if not isinstance(v, int) or isinstance(v, bool) or v < minimum:
            raise self.error(path + (key,), f"{key}: expected an integer >= {minimum}, got {v!r}")
        return v

    def numbers(self, path: tuple[str | int, ...], d: dict[str, Any], key: str,
                count: int, default: tuple[float, ...]) -> np.ndarray:
        v = d.get(key)
        if v is None:
            return np.array(default, np.float64)
        if (not isinstance(v, list) or len(v) != count
                or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)):
            raise self.error(path + (key,), f"{key}: expected {count} numbers")
        a = np.array(v, np.float64)
        if not np.all(np.isfinite(a)):
            raise self.error(path + (key,), f"{key}: not finite")
        big = np.abs(a) > VALUE_LIMIT
        if big.any():
            # as BVH's OFFSETs: no chain of nodes can overflow its world matrices
            raise self.error(path + (key,), f"{key}: {a[big][0]:g} is beyond "
                             f"{VALUE_LIMIT:g} in magnitude")
        return a


# ------------------------------------------------------------------ container


def _split_glb(data: bytes, source: str) -> tuple[bytes, bytes | None, int]:
    """(JSON chunk, BIN chunk or None, the JSON chunk's first line number - 1)."""
    if len(data) < 20:
        raise ParseError(source, 1, "truncated GLB header")
    magic, version, length = struct.unpack_from("<III", data, 0)
    if magic != _GLB_MAGIC:
        raise ParseError(source, 1, "not a GLB file (bad magic)")
    if version != 2:
        raise ParseError(source, 1, f"GLB version {version}, only 2 is supported")
    if length > len(data):
        raise ParseError(source, 1, f"truncated GLB: header says {length} bytes, file has "
                         f"{len(data)}")
    pos, json_chunk, bin_chunk = 12, None, None
    while pos + 8 <= length:
        clen, ctype = struct.unpack_from("<II", data, pos)
        body = data[pos + 8: pos + 8 + clen]
        if len(body) != clen:
            raise ParseError(source, 1, "truncated GLB chunk")
        if ctype == _CHUNK_JSON and json_chunk is None:
            json_chunk = body
        elif ctype == _CHUNK_BIN and bin_chunk is None:
            bin_chunk = body
        pos += 8 + clen + (-clen % 4 if pos + 8 + clen < length and clen % 4 else 0)
    if json_chunk is None:
        raise ParseError(source, 1, "GLB without a JSON chunk")
    return json_chunk, bin_chunk, 0


def _decode_data_uri(uri: str) -> bytes:
    import pygltflib

    m = _DATA_URI.match(uri)
    assert m is not None
    # pygltflib's decoder splits on its own header spelling; give it that spelling.
    return pygltflib.GLTF2.decode_data_uri(pygltflib.DATA_URI_HEADER + uri[m.end():])


def _buffers(doc: _Doc, base_dir: str | None, blob: bytes | None) -> list[bytes]:
    out = []
    for i, buf in enumerate(doc.list("buffers")):
        path: tuple[str | int, ...] = ("buffers", i)
        if not isinstance(buf, dict):
            raise doc.error(path, f"buffers[{i}] must be an object")
        length = doc.integer(path, buf, "byteLength")
        uri = buf.get("uri")
        if uri is None:
            ext = buf.get("extensions")
            if isinstance(ext, dict) and any(k in ext for k in gltf_ext.MESHOPT):
                name = next(k for k in gltf_ext.MESHOPT if k in ext)
                raise doc.error(path, gltf_ext.REFUSED[name])
            if blob is None or i != 0:
                raise doc.error(path, f"buffers[{i}] has no uri and there is no GLB BIN chunk")
            data = blob
        elif not isinstance(uri, str):
            raise doc.error(path + ("uri",), "uri must be a string")
        elif _DATA_URI.match(uri):
            try:
                data = _decode_data_uri(uri)
            except (ValueError, TypeError) as exc:
                raise doc.error(path + ("uri",), f"bad base64 data URI: {exc}") from None
        elif uri.startswith("data:"):
            raise doc.error(path + ("uri",), "data URI is not base64")
        else:
            name = urllib.parse.unquote(uri)
            full = name if base_dir is None or os.path.isabs(name) else os.path.join(base_dir,
                                                                                    name)
            try:
                if base_dir is not None:
                    confine(base_dir, full, doc.allow_outside)
                data = read_bytes(full, length + 1)  # a FIFO or a device is refused
            except OutsideFolder as exc:
                raise doc.error(path + ("uri",), f"buffer '{short(name)}' refused: {exc}"
                                ) from None
            except ParseError as exc:
                raise doc.error(path + ("uri",), f"buffer '{short(name)}': {exc.message}"
                                ) from None
            except OSError as exc:
                raise doc.error(path + ("uri",), f"cannot read buffer '{short(name)}': "
                                f"{exc.strerror or exc}") from None
        if len(data) < length:
            raise doc.error(path + ("byteLength",), f"buffer has {len(data)} bytes, "
                            f"byteLength says {length}")
        out.append(data[:length])
    return out


class _Accessors:
    def __init__(self, doc: _Doc, buffers: list[bytes]) -> None:
        self.doc, self.buffers = doc, buffers
        self.cache: dict[int, np.ndarray] = {}

    def _view(self, path: tuple[str | int, ...], index: Any) -> tuple[bytes, int, int,
                                                                      int | None]:
        doc = self.doc
        bv = doc.ref(path, index, "bufferViews")
        vpath: tuple[str | int, ...] = ("bufferViews", index)
        b = doc.integer(vpath, bv, "buffer")
        if b >= len(self.buffers):
            raise doc.error(vpath + ("buffer",), f"buffer {b} does not exist "
                            f"({len(self.buffers)} buffers)")
        off = doc.integer(vpath, bv, "byteOffset", 0)
        length = doc.integer(vpath, bv, "byteLength", minimum=1)
        stride = bv.get("byteStride")
        if stride is not None:
            stride = doc.integer(vpath, bv, "byteStride", minimum=4)
        if off + length > len(self.buffers[b]):
            raise doc.error(vpath, f"bufferViews[{index}] runs past the end of buffer {b} "
                            f"({off} + {length} > {len(self.buffers[b])})")
        return self.buffers[b], off, length, stride

    def _read(self, path: tuple[str | int, ...], view: Any, offset: int, count: int,
              dtype: np.dtype, width: int) -> np.ndarray:
        data, voff, vlen, stride = self._view(path, view)
        elem = dtype.itemsize * width
        step = stride or elem
        if stride is not None and stride < elem:
            raise self.doc.error(("bufferViews", view, "byteStride"),
                                 f"byteStride {stride} is smaller than an element ({elem})")
        need = offset + (count - 1) * step + elem if count else 0
        if need > vlen:
            raise self.doc.error(path, f"{'.'.join(map(str, path))}: {count} elements need "
                                 f"{need} bytes, bufferViews[{view}] has {vlen}")
        if offset % dtype.itemsize or (voff % dtype.itemsize):
            # misaligned: copy out so numpy can view it
            raw = bytes(data[voff + offset: voff + offset + need])
            base = 0
        else:
            raw, base = data, voff + offset
        arr = np.ndarray((count, width), dtype=dtype, buffer=raw, offset=base,
                         strides=(step, dtype.itemsize))
        return np.array(arr)

    def get(self, index: Any, where: tuple[str | int, ...]) -> np.ndarray:
        """(count, width) array of accessor ``index``: float64 for floats and normalized
        integers, int64 otherwise; MAT4 comes back (count, 4, 4), column-major resolved."""
        doc = self.doc
        acc = doc.ref(where, index, "accessors")
        if index in self.cache:
            return self.cache[index]
        path: tuple[str | int, ...] = ("accessors", index)
        ctype = doc.integer(path, acc, "componentType")
        if ctype not in _COMPONENT:
            raise doc.error(path + ("componentType",), f"componentType {ctype} is not one of "
                            f"{sorted(_COMPONENT)}")
        kind = acc.get("type")
        if not isinstance(kind, str) or kind not in _WIDTH:
            raise doc.error(path + ("type",), f"type {kind!r} is not one of {list(_WIDTH)}")
        count = doc.integer(path, acc, "count", minimum=1)
        if count > 1 << 28:
            raise doc.error(path + ("count",), f"count {count} is too large")
        width = _WIDTH[kind]
        dtype = _COMPONENT[ctype]
        if kind in ("MAT2", "MAT3") and dtype.itemsize < 4:
            raise doc.error(path, f"{kind} of {dtype} (column padding) is not supported")
        offset = doc.integer(path, acc, "byteOffset", 0)
        if "bufferView" in acc:
            raw = self._read(path + ("bufferView",), acc["bufferView"], offset, count, dtype,
                             width)
        else:
            raw = np.zeros((count, width), dtype)
        sparse = acc.get("sparse")
        if sparse is not None:
            raw = self._sparse(path + ("sparse",), sparse, raw, dtype, width)
        normalized = bool(acc.get("normalized", False))
        if dtype.kind == "f":
            out = raw.astype(np.float64)
            if not np.all(np.isfinite(out)):
                raise doc.error(path, f"accessors[{index}] holds NaN or infinite values")
        elif normalized:
            if ctype not in _NORMALIZE:
                raise doc.error(path + ("normalized",), "normalized on a 32-bit integer type")
            out = np.maximum(raw.astype(np.float64) / _NORMALIZE[ctype], -1.0)
        else:
            out = raw.astype(np.int64)
        if kind == "MAT4":
            out = np.swapaxes(out.reshape(count, 4, 4), 1, 2)
        self.cache[index] = out
        return out

    def _sparse(self, path: tuple[str | int, ...], sparse: Any, raw: np.ndarray,
                dtype: np.dtype, width: int) -> np.ndarray:
        doc = self.doc
        if not isinstance(sparse, dict):
            raise doc.error(path, "sparse must be an object")
        n = doc.integer(path, sparse, "count", minimum=1)
        ind, val = sparse.get("indices"), sparse.get("values")
        if not isinstance(ind, dict) or not isinstance(val, dict):
            raise doc.error(path, "sparse needs 'indices' and 'values' objects")
        ictype = doc.integer(path + ("indices",), ind, "componentType")
        if ictype not in (5121, 5123, 5125):
            raise doc.error(path + ("indices", "componentType"),
                            f"sparse index componentType {ictype} is not unsigned")
        idx = self._read(path + ("indices", "bufferView"), ind.get("bufferView"),
                         doc.integer(path + ("indices",), ind, "byteOffset", 0), n,
                         _COMPONENT[ictype], 1)[:, 0].astype(np.int64)
        vals = self._read(path + ("values", "bufferView"), val.get("bufferView"),
                          doc.integer(path + ("values",), val, "byteOffset", 0), n, dtype, width)
        if idx.size and (idx.max() >= raw.shape[0]):
            raise doc.error(path + ("indices",), f"sparse index {int(idx.max())} >= count "
                            f"{raw.shape[0]}")
        out = raw.copy()
        out[idx] = vals
        return out


# ------------------------------------------------------------------ nodes


def _nodes(doc: _Doc) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                               np.ndarray, np.ndarray, np.ndarray]:
    nodes = doc.list("nodes")
    n = len(nodes)
    names: list[str] = []
    parents = np.full(n, -1, np.int32)
    t = np.zeros((n, 3))
    r = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    s = np.ones((n, 3))
    mat = np.tile(np.eye(4), (n, 1, 1))
    has = np.zeros(n, bool)
    for i in range(n):
        node = doc.obj("nodes", i)
        path: tuple[str | int, ...] = ("nodes", i)
        name = node.get("name")
        names.append(name if isinstance(name, str) and name else f"node{i}")
        if "matrix" in node:
            m = doc.numbers(path, node, "matrix", 16, tuple(np.eye(4).reshape(-1)))
            mat[i] = m.reshape(4, 4).T
            has[i] = True
            if not np.allclose(mat[i, 3], (0, 0, 0, 1), atol=1e-6):
                raise doc.error(path + ("matrix",), "matrix is not affine (last row != 0 0 0 1)")
        t[i] = doc.numbers(path, node, "translation", 3, (0.0, 0.0, 0.0))
        rot = doc.numbers(path, node, "rotation", 4, (0.0, 0.0, 0.0, 1.0))
        if np.linalg.norm(rot) < 1e-6:
            raise doc.error(path + ("rotation",), "rotation has length 0 (a rotation is a "
                            "unit quaternion)")
        r[i] = quat.from_xyzw(rot)
        s[i] = doc.numbers(path, node, "scale", 3, (1.0, 1.0, 1.0))
        if np.linalg.norm(r[i]) < 1e-6:
            raise doc.error(path + ("rotation",), "rotation quaternion has zero length")
        children = node.get("children", [])
        if not isinstance(children, list):
            raise doc.error(path + ("children",), "children must be an array")
        for k, c in enumerate(children):
            if not isinstance(c, int) or isinstance(c, bool) or not 0 <= c < n:
                raise doc.error(path + ("children", k), f"child {c!r} is not a node index")
            if parents[c] != -1 or c == i:
                raise doc.error(path + ("children", k), f"node {c} has two parents (or is its "
                                "own child): the nodes must form a forest")
            parents[c] = i
    # parents-first order; a cycle leaves nodes unvisited
    order: list[int] = []
    kids: dict[int, list[int]] = {}
    for c, p in enumerate(parents):
        kids.setdefault(int(p), []).append(c)
    stack = list(reversed(kids.get(-1, [])))
    while stack:
        k = stack.pop()
        order.append(k)
        stack.extend(reversed(kids.get(k, [])))
    if len(order) != n:
        bad = sorted(set(range(n)) - set(order))[0]
        raise doc.error(("nodes", bad), f"node {bad} is part of a cycle of children")
    return names, parents, np.array(order, np.int32), t, r, s, mat, has


def _scene_nodes(doc: _Doc, parents: np.ndarray, order: np.ndarray) -> set[int]:
    scenes = doc.list("scenes")
    if not scenes:
        return set(int(i) for i in order)
    k = doc.root.get("scene", 0)
    scene = doc.ref(("scene",), k, "scenes")
    roots = scene.get("nodes", [])
    if not isinstance(roots, list):
        raise doc.error(("scenes", k, "nodes"), "nodes must be an array")
    keep: set[int] = set()
    for j, root in enumerate(roots):
        if not isinstance(root, int) or not 0 <= root < parents.shape[0]:
            raise doc.error(("scenes", k, "nodes", j), f"{root!r} is not a node index")
        keep.add(root)
    for i in order:  # parents first, so a parent is decided before its children
        if parents[i] >= 0 and int(parents[i]) in keep:
            keep.add(int(i))
    return keep


# ------------------------------------------------------------------ materials


def _materials(doc: _Doc, base_dir: str | None, acc: _Accessors
               ) -> tuple[list[Material], list[tuple[np.ndarray | None, int]]]:
    """The materials, and per material its base colour texture's (KHR_texture_transform
    map or None, texture coordinate set)."""
    out = []
    uv_maps: list[tuple[np.ndarray | None, int]] = []
    for i, m in enumerate(doc.list("materials")):
        path: tuple[str | int, ...] = ("materials", i)
        if not isinstance(m, dict):
            raise doc.error(path, f"materials[{i}] must be an object")
        name = m.get("name")
        name = f"{name}" if isinstance(name, str) and name else f"material{i}"
        pbr = m.get("pbrMetallicRoughness", {})
        if not isinstance(pbr, dict):
            raise doc.error(path + ("pbrMetallicRoughness",), "must be an object")
        base = doc.numbers(path + ("pbrMetallicRoughness",), pbr, "baseColorFactor", 4,
                           (1.0, 1.0, 1.0, 1.0))
        emissive = doc.numbers(path, m, "emissiveFactor", 3, (0.0, 0.0, 0.0))
        emissive = emissive * gltf_ext.emissive_strength(m, path, doc.error)
        alpha_mode = m.get("alphaMode", "OPAQUE")
        d = float(base[3]) if alpha_mode == "BLEND" else 1.0
        map_kd, image, sampler = None, None, None
        tex = pbr.get("baseColorTexture")
        uv_map: tuple[np.ndarray | None, int] = (None, 0)
        if isinstance(tex, dict) and "index" in tex:
            tpath = path + ("pbrMetallicRoughness", "baseColorTexture", "index")
            texture = doc.ref(tpath, tex["index"], "textures")
            uv_map = gltf_ext.texture_transform(tex, tpath[:-1], doc.error)
            sampler = _sampler(doc, texture, tex["index"])
            src = texture.get("source")
            if src is not None:
                map_kd, image = _image(doc, acc, src, ("textures", tex["index"], "source"))
        out.append(Material(name=name, kd=(float(base[0]), float(base[1]), float(base[2])),
                            ke=(float(emissive[0]), float(emissive[1]), float(emissive[2])),
                            d=d, ks=(0.04, 0.04, 0.04), ns=32.0, map_kd=map_kd,
                            base_dir=base_dir, map_kd_image=image, map_kd_sampler=sampler))
        uv_maps.append(uv_map)
    return out, uv_maps


_MAG_FILTERS = (NEAREST, LINEAR)
_MIN_FILTERS = (NEAREST, LINEAR, 9984, 9985, 9986, LINEAR_MIPMAP_LINEAR)
_WRAPS = (REPEAT, CLAMP_TO_EDGE, MIRRORED_REPEAT)


def _sampler(doc: _Doc, texture: dict[str, Any], t: int) -> TextureSampler | None:
    """The texture's sampler; values outside the spec's lists fall back, with a warning."""
    k = texture.get("sampler")
    if k is None:
        return None
    smp = doc.ref(("textures", t, "sampler"), k, "samplers")

    def pick(key: str, allowed: tuple[int, ...], default: int | None) -> int | None:
        v = smp.get(key, default)
        if v is None or (isinstance(v, int) and not isinstance(v, bool) and v in allowed):
            return v
        doc.warn(f"sampler {key} values outside the glTF list fall back to the default")
        return default

    wrap_s = pick("wrapS", _WRAPS, REPEAT) or REPEAT
    wrap_t = pick("wrapT", _WRAPS, REPEAT) or REPEAT
    return TextureSampler(mag_filter=pick("magFilter", _MAG_FILTERS, None),
                          min_filter=pick("minFilter", _MIN_FILTERS, None),
                          wrap_s=wrap_s, wrap_t=wrap_t)


def _image(doc: _Doc, acc: _Accessors, src: Any,
           where: tuple[str | int, ...]) -> tuple[str | None, EmbeddedImage | None]:
    """(external file name, None) or (None, the embedded bytes) of image ``src``;
    (None, None) with a warning where there is nothing to read."""
    image = doc.ref(where, src, "images")
    ipath: tuple[str | int, ...] = ("images", src)
    label = image.get("name")
    label = (f"images[{src}] {short(label)!r}" if isinstance(label, str) and label
             else f"images[{src}]")
    mime = image.get("mimeType")
    mime = mime if isinstance(mime, str) else ""
    uri = image.get("uri")
    if isinstance(uri, str) and not uri.startswith("data:"):
        name = urllib.parse.unquote(uri).replace("\\", "/")
        if doc.base_dir is not None:
            try:
                confine(doc.base_dir, os.path.join(doc.base_dir, name), doc.allow_outside)
            except OutsideFolder:
                doc.warn("image URIs outside the asset's folder are refused (allow_outside="
                         "True or --allow-outside-paths reads them); the base colour factor "
                         "is used")
                return None, None
        return name, None
    if isinstance(uri, str):
        m = _DATA_URI.match(uri)
        data = None
        if m is not None:
            try:
                data = _decode_data_uri(uri)
            except (ValueError, TypeError):
                data = None
        if m is None or not data:
            doc.warn("data-URI images that are not base64 (or empty) are ignored; the base "
                     "colour factor is used")
            return None, None
        mime = mime or uri[5:m.end()].split(";")[0]
        return None, EmbeddedImage(data, mime, label, doc.source)
    if "bufferView" in image:
        buf, off, length, _ = acc._view(ipath + ("bufferView",), image["bufferView"])
        return None, EmbeddedImage(bytes(buf[off:off + length]), mime, label, doc.source)
    doc.warn("images with neither a uri nor a bufferView are ignored; the base colour "
             "factor is used")
    return None, None


# ------------------------------------------------------------------ meshes


def _area_normals(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    n = np.zeros_like(p)
    if tri.size:
        c = np.cross(p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]])
        for k in range(3):
            np.add.at(n, tri[:, k], c)
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    return np.where(ln > 1e-30, n / np.where(ln > 1e-30, ln, 1.0), (0.0, 0.0, 1.0))


def _triangles(doc: _Doc, path: tuple[str | int, ...], mode: int,
               idx: np.ndarray) -> np.ndarray | None:
    if mode == 4:
        if idx.shape[0] % 3:
            raise doc.error(path, f"{idx.shape[0]} indices is not a multiple of 3 (TRIANGLES)")
        return idx.reshape(-1, 3)
    if mode == 5:  # strip: alternate the winding
        k = np.arange(max(idx.shape[0] - 2, 0))
        a, b = np.where(k % 2 == 0, k, k + 1), np.where(k % 2 == 0, k + 1, k)
        return np.stack([idx[a], idx[b], idx[k + 2]], axis=1)
    if mode == 6:
        k = np.arange(1, max(idx.shape[0] - 1, 1))
        return np.stack([np.full(k.shape, idx[0]), idx[k], idx[k + 1]], axis=1)
    return None


def parse_gltf(data: bytes, *, source: str = "<gltf>",
               base_dir: str | None = None, allow_outside: bool | None = None) -> GltfAsset:
    """Parse a ``.gltf`` (JSON text) or ``.glb`` (binary) file's bytes.

    Args:
        data: the file's bytes.
        source: the name errors and warnings give.
        base_dir: the folder relative buffer and image URIs resolve against
            (``None``: only data URIs and the GLB BIN chunk can be read).
        allow_outside: read buffers and images outside ``base_dir`` too (absolute
            URIs, ``..`` out of it, symlinks out of it); by default (None: the
            setting of :func:`engine.formats.text.allow_outside_paths`, False unless
            set) such a buffer is refused at its line and such an image is drawn in
            the base colour, with a warning.

    Raises:
        ParseError: the file is malformed (at the line of the member at fault; a value of
            a type no check foresaw is reported at line 1 with what was found).
    """
    try:
        return _parse_gltf(data, source, base_dir, outside_allowed(allow_outside))
    except ParseError:
        raise
    except (TypeError, ValueError, KeyError, IndexError, AttributeError, OverflowError,
            MemoryError) as exc:
        raise ParseError(source, 1, f"malformed glTF ({type(exc).__name__}: {exc})") from None


def _parse_gltf(data: bytes, source: str, base_dir: str | None,
                allow_outside: bool = False) -> GltfAsset:
    blob = None
    line0 = 0
    if data[:4] == b"glTF":
        json_bytes, blob, line0 = _split_glb(data, source)
    else:
        json_bytes = data
    try:
        text = json_bytes.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ParseError(source, json_bytes.count(b"\n", 0, exc.start) + 1,
                         "JSON is not valid UTF-8") from None
    try:
        root = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ParseError(source, line0 + exc.lineno, f"bad JSON: {exc.msg}") from None
    except RecursionError:
        raise ParseError(source, 1, "bad JSON: nested too deeply") from None
    if not isinstance(root, dict):
        raise ParseError(source, 1, "a glTF document is a JSON object")
    doc = _Doc(root, text, source, line0)
    doc.allow_outside = allow_outside
    doc.base_dir = base_dir
    asset = root.get("asset")
    v1 = gltf_ext.glTF1_message(root)
    if v1 is not None:
        raise doc.error(("asset", "version"), v1)
    if not isinstance(asset, dict) or not isinstance(asset.get("version"), str):
        raise doc.error(("asset",), "missing asset.version")
    if not asset["version"].startswith("2."):
        raise doc.error(("asset", "version"), f"glTF version {asset['version']!r}, only 2.x "
                        "is supported")
    required = root.get("extensionsRequired", [])
    if not isinstance(required, list):
        raise doc.error(("extensionsRequired",), "extensionsRequired must be an array")
    refusal = gltf_ext.required_refusal(required)
    if refusal is not None:
        raise doc.error(("extensionsRequired",), refusal)
    buffers = _buffers(doc, base_dir, blob)
    acc = _Accessors(doc, buffers)
    names, parents, order, t, r, s, node_mat, has = _nodes(doc)
    visible = _scene_nodes(doc, parents, order)
    materials, uv_maps = _materials(doc, base_dir, acc)

    # palette entries: (node, inverse bind) pairs
    entry_of: dict[tuple[str, int, int], int] = {}
    p_nodes: list[int] = []
    p_ibm: list[np.ndarray] = []

    def entry(key: tuple[str, int, int], node: int, ibm: np.ndarray) -> int:
        if key not in entry_of:
            entry_of[key] = len(p_nodes)
            p_nodes.append(node)
            p_ibm.append(ibm)
        return entry_of[key]

    skin_entries: dict[int, np.ndarray] = {}

    def skin_palette(k: Any, where: tuple[str | int, ...]) -> np.ndarray:
        sk = doc.ref(where, k, "skins")
        if k in skin_entries:
            return skin_entries[k]
        path: tuple[str | int, ...] = ("skins", k)
        joints = sk.get("joints")
        if not isinstance(joints, list) or not joints:
            raise doc.error(path, f"skins[{k}] needs a non-empty 'joints' array")
        for j, node in enumerate(joints):
            if not isinstance(node, int) or not 0 <= node < len(names):
                raise doc.error(path + ("joints", j), f"joint {node!r} is not a node index")
        if "inverseBindMatrices" in sk:
            ibm = acc.get(sk["inverseBindMatrices"], path + ("inverseBindMatrices",))
            if ibm.ndim != 3 or ibm.shape[0] < len(joints):
                raise doc.error(path + ("inverseBindMatrices",),
                                f"inverseBindMatrices: expected {len(joints)} MAT4, got "
                                f"{ibm.shape}")
        else:
            ibm = np.tile(np.eye(4), (len(joints), 1, 1))
        ids = np.array([entry(("skin", int(k), j), int(node), ibm[j])
                        for j, node in enumerate(joints)], np.int64)
        skin_entries[k] = ids
        return ids

    positions, normals, uvs, joints_l, weights_l, tris, parts = [], [], [], [], [], [], []
    tri_group: list[np.ndarray] = []
    group_sets: list[tuple[str, ...]] = []
    used_materials: dict[str, Material] = {}
    base = 0
    n_tris = 0
    max_k = 4
    mesh_targets = 0
    # morph targets: node -> (its first target, count); per primitive (first vertex,
    # first target, position deltas, normal deltas)
    morph_nodes: dict[int, tuple[int, int]] = {}
    morph_names: list[str] = []
    morph_defaults: list[np.ndarray] = []
    morph_parts: list[tuple[int, int, np.ndarray, np.ndarray | None]] = []
    doc.list("meshes")  # validates the member before the nodes refer to it
    for ni in (int(i) for i in order):
        node = doc.obj("nodes", ni)
        if "mesh" not in node or ni not in visible:
            continue
        mesh = doc.ref(("nodes", ni, "mesh"), node["mesh"], "meshes")
        mi = node["mesh"]
        skin_ids = (skin_palette(node["skin"], ("nodes", ni, "skin"))
                    if "skin" in node else None)
        prims = mesh.get("primitives")
        if not isinstance(prims, list) or not prims:
            raise doc.error(("meshes", mi), f"meshes[{mi}] needs a non-empty 'primitives' array")
        mesh_name = mesh.get("name") if isinstance(mesh.get("name"), str) else f"mesh{mi}"
        for pi, prim in enumerate(prims):
            path: tuple[str | int, ...] = ("meshes", mi, "primitives", pi)
            if not isinstance(prim, dict):
                raise doc.error(path, "a primitive must be an object")
            attrs = prim.get("attributes")
            if not isinstance(attrs, dict) or "POSITION" not in attrs:
                raise doc.error(path, "primitive without a POSITION attribute")
            mode = prim.get("mode", 4)
            pos = acc.get(attrs["POSITION"], path + ("attributes", "POSITION"))
            if pos.shape[1] != 3:
                raise doc.error(path + ("attributes", "POSITION"), "POSITION must be VEC3")
            nv = pos.shape[0]
            if "indices" in prim:
                idx = acc.get(prim["indices"], path + ("indices",))
                if idx.shape[1] != 1:
                    raise doc.error(path + ("indices",), "indices must be SCALAR")
                idx = idx[:, 0]
                if idx.size and (idx.min() < 0 or idx.max() >= nv):
                    raise doc.error(path + ("indices",), f"index {int(idx.max())} >= vertex "
                                    f"count {nv}")
            else:
                idx = np.arange(nv, dtype=np.int64)
            tri = _triangles(doc, path, mode, idx) if isinstance(mode, int) else None
            if tri is None:
                doc.warn(f"primitives of mode {mode} (points or lines) are skipped")
                continue

            def attr(name: str, width: int, prim_path: tuple[str | int, ...] = path,
                     nv_: int = nv, attrs_: dict[str, Any] = attrs) -> np.ndarray | None:
                if name not in attrs_:
                    return None
                a = acc.get(attrs_[name], prim_path + ("attributes", name))
                if a.shape != (nv_, width) and not (a.ndim == 2 and a.shape[0] == nv_
                                                    and a.shape[1] == width):
                    raise doc.error(prim_path + ("attributes", name),
                                    f"{name}: expected {nv_} VEC{width}, got {a.shape}")
                return a

            nrm = attr("NORMAL", 3)
            if nrm is None:
                nrm = _area_normals(pos, tri)
            else:
                ln = np.linalg.norm(nrm, axis=1, keepdims=True)
                nrm = np.where(ln > 1e-12, nrm / np.where(ln > 1e-12, ln, 1.0), (0.0, 0.0, 1.0))
            mat_index = prim.get("material")
            if mat_index is not None:
                doc.ref(path + ("material",), mat_index, "materials")
            uv_map, uv_set = uv_maps[mat_index] if mat_index is not None else (None, 0)
            uv = attr(f"TEXCOORD_{uv_set}", 2)
            if uv is None and uv_set != 0:
                doc.warn("base colour textures on a missing TEXCOORD_n are read with "
                         "TEXCOORD_0")
                uv = attr("TEXCOORD_0", 2)
            if uv is None:
                uv = np.zeros((nv, 2))
            else:
                uv = gltf_ext.apply_uv_transform(uv, uv_map)
                uv = uv * (1.0, -1.0) + (0.0, 1.0)  # glTF's v runs down, OBJ's up
            morph = gltf_ext.read_targets(prim, path, nv, acc.get, doc.error)
            n_targets = 0 if morph is None else morph[0].shape[0]
            if pi == 0:
                mesh_targets = n_targets
            elif n_targets != mesh_targets:
                raise doc.error(path + ("targets",), f"{n_targets} morph targets, primitive 0 "
                                f"of the mesh has {mesh_targets}")
            j_sets, w_sets = [], []
            for k in range(4):
                jn, wn = f"JOINTS_{k}", f"WEIGHTS_{k}"
                if jn not in attrs and wn not in attrs:
                    break
                if k >= 2:
                    doc.warn("more than 8 influences per vertex: sets past JOINTS_1 ignored")
                    break
                ja, wa = attr(jn, 4), attr(wn, 4)
                if ja is None or wa is None:
                    raise doc.error(path + ("attributes",), f"{jn} and {wn} come in pairs")
                if ja.dtype.kind == "f":
                    raise doc.error(path + ("attributes", jn), f"{jn} must be unsigned integers")
                j_sets.append(ja)
                w_sets.append(wa)
            if skin_ids is not None and j_sets:
                jj = np.concatenate(j_sets, axis=1)
                ww = np.concatenate(w_sets, axis=1).astype(np.float64)
                if ww.min() < 0:
                    raise doc.error(path + ("attributes", "WEIGHTS_0"), "negative weight")
                used = ww > 0
                if jj[used].size and jj[used].max() >= skin_ids.shape[0]:
                    raise doc.error(path + ("attributes", "JOINTS_0"),
                                    f"joint {int(jj[used].max())} >= the skin's "
                                    f"{skin_ids.shape[0]} joints")
                jj = np.where(used, jj, 0)
                total = ww.sum(axis=1)
                empty = total <= 0
                if empty.any():
                    doc.warn("vertices with all-zero weights follow their skin's first joint")
                    ww[empty, 0] = 1.0
                    total = ww.sum(axis=1)
                if np.any(np.abs(total - 1.0) > 2e-3):
                    doc.warn("weights that do not sum to 1 are renormalised")
                ww /= ww.sum(axis=1, keepdims=True)
                pj = skin_ids[jj]
                max_k = max(max_k, pj.shape[1])
            else:
                if skin_ids is not None:
                    doc.warn("skinned primitives without JOINTS_0/WEIGHTS_0 follow their node")
                pj = np.full((nv, 1), entry(("node", ni, 0), ni, np.eye(4)), np.int64)
                ww = np.ones((nv, 1))
            if n_targets:
                if ni not in morph_nodes:
                    morph_nodes[ni] = (len(morph_names), n_targets)
                    morph_names.extend(gltf_ext.target_names(mesh, n_targets, str(mesh_name)))
                    morph_defaults.append(gltf_ext.default_weights(
                        mesh, node, n_targets, ("meshes", mi), ("nodes", ni), doc.error))
                assert morph is not None
                morph_parts.append((base, morph_nodes[ni][0], morph[0], morph[1]))
            positions.append(pos)
            normals.append(nrm)
            uvs.append(uv)
            joints_l.append(pj)
            weights_l.append(ww)
            tris.append(tri + base)
            if mat_index is None:
                material = Material(name="default")
            else:
                material = materials[mat_index]
            used_materials.setdefault(material.name, material)
            parts.append(Part(material.name, n_tris, tri.shape[0]))
            group_sets.append((f"{mesh_name}.{pi}" if len(prims) > 1 else str(mesh_name),))
            tri_group.append(np.full(tri.shape[0], len(group_sets) - 1, np.int32))
            base += nv
            n_tris += tri.shape[0]

    k = 8 if max_k > 4 else 4
    def pad(a: np.ndarray, fill: float) -> np.ndarray:
        out = np.full((a.shape[0], k), fill, a.dtype)
        out[:, : a.shape[1]] = a
        return out
    if positions:
        P = np.concatenate(positions).astype(np.float32)
        N = np.concatenate(normals).astype(np.float32)
        UV = np.concatenate(uvs).astype(np.float32)
        J = np.concatenate([pad(a, 0) for a in joints_l]).astype(np.int32)
        W = np.concatenate([pad(a, 0.0) for a in weights_l]).astype(np.float32)
        T = np.concatenate(tris).astype(np.uint32)
        TG = np.concatenate(tri_group)
    else:
        P = N = np.zeros((0, 3), np.float32)
        UV = np.zeros((0, 2), np.float32)
        J, W = np.zeros((0, k), np.int32), np.zeros((0, k), np.float32)
        T, TG = np.zeros((0, 3), np.uint32), np.zeros(0, np.int32)
    # Sort parts by material so each material's triangles are contiguous (Model's contract)
    order_t = np.argsort(np.concatenate([np.full(p.count, list(used_materials).index(p.material))
                                         for p in parts]) if parts else np.zeros(0, np.int64),
                         kind="stable")
    T, TG = T[order_t], TG[order_t]
    merged: list[Part] = []
    first = 0
    for name in used_materials:
        cnt = sum(p.count for p in parts if p.material == name)
        if cnt:
            merged.append(Part(name, first, cnt))
            first += cnt
    groups = {gs[0]: np.flatnonzero(TG == g).astype(np.int64) for g, gs in enumerate(group_sets)}
    model = Model(positions=P, normals=N, uvs=UV, triangles=T, groups=groups,
                  group_sets=group_sets, triangle_group_set=TG.astype(np.int32),
                  materials=dict(used_materials), parts=merged, source=source)
    morph_targets = _morph_targets(morph_names, morph_defaults, morph_parts, P.shape[0])
    clips = _clips(doc, acc, len(names), morph_nodes)
    doc.flush_warnings()
    ibm = np.array(p_ibm, np.float64).reshape(-1, 4, 4)
    log.info("%s: %d vertices, %d triangles, %d nodes, %d palette entries, %d clips", source,
             model.num_vertices, model.num_triangles, len(names), len(p_nodes), len(clips))
    return GltfAsset(
        model=model, joints=J, weights=W, node_names=names, node_parents=parents,
        node_order=order, rest_translation=t, rest_rotation=r, rest_scale=s, node_matrix=node_mat,
        has_matrix=has, palette_nodes=np.array(p_nodes, np.int32), inverse_bind=ibm,
        palette_names=[names[i] for i in p_nodes], clips=clips, skins=len(skin_entries),
        source=source, morph=morph_targets, morph_nodes=morph_nodes)


def _morph_targets(names: list[str], defaults: list[np.ndarray],
                   parts: list[tuple[int, int, np.ndarray, np.ndarray | None]],
                   num_vertices: int) -> MorphTargets | None:
    """Every mesh instance's targets as one list over the whole model's vertices (a
    target moves only its own instance's vertices)."""
    if not names:
        return None
    pos = np.zeros((len(names), num_vertices, 3), np.float32)
    nrm = np.zeros_like(pos) if any(p[3] is not None for p in parts) else None
    for first_v, first_t, dp, dn in parts:
        t, v = dp.shape[:2]
        pos[first_t:first_t + t, first_v:first_v + v] = dp
        if dn is not None and nrm is not None:
            nrm[first_t:first_t + t, first_v:first_v + v] = dn
    for a in (pos, nrm):
        if a is not None:
            a.flags.writeable = False
    w = np.concatenate(defaults)
    w.flags.writeable = False
    return MorphTargets(names=tuple(names), positions=pos, normals=nrm, default_weights=w)


def _clips(doc: _Doc, acc: _Accessors, num_nodes: int,
           morph_nodes: dict[int, tuple[int, int]] | None = None) -> list[Clip]:
    morph_nodes = morph_nodes or {}
    clips = []
    named: list[bool] = []
    for ai, anim in enumerate(doc.list("animations")):
        path: tuple[str | int, ...] = ("animations", ai)
        if not isinstance(anim, dict):
            raise doc.error(path, "an animation must be an object")
        samplers = anim.get("samplers", [])
        channels = anim.get("channels", [])
        if not isinstance(samplers, list) or not isinstance(channels, list):
            raise doc.error(path, "animation samplers and channels must be arrays")
        out = []
        for ci, ch in enumerate(channels):
            cpath = path + ("channels", ci)
            if not isinstance(ch, dict) or not isinstance(ch.get("target"), dict):
                raise doc.error(cpath, "a channel needs a 'target' object")
            tgt = ch["target"]
            tpath = tgt.get("path")
            if not isinstance(tpath, str):
                tpath = repr(tpath)
            if tpath not in _PATH_WIDTH and tpath != "weights":
                raise doc.error(cpath + ("target", "path"), f"target path {tpath!r} is not "
                                "translation, rotation, scale or weights")
            if "node" not in tgt:
                continue  # allowed by the spec (an extension targets something else)
            node = doc.integer(cpath + ("target",), tgt, "node")
            if node >= num_nodes:
                raise doc.error(cpath + ("target", "node"), f"node {node} does not exist")
            if tpath == "weights" and node not in morph_nodes:
                doc.warn("weights animations of nodes without morph targets (or not in the "
                         "scene) are ignored")
                continue
            si = doc.integer(cpath, ch, "sampler")
            if si >= len(samplers) or not isinstance(samplers[si], dict):
                raise doc.error(cpath + ("sampler",), f"sampler {si} does not exist")
            smp = samplers[si]
            spath = path + ("samplers", si)
            interp = smp.get("interpolation", "LINEAR")
            if not isinstance(interp, str) or interp not in INTERPOLATIONS:
                raise doc.error(spath + ("interpolation",), f"interpolation {interp!r} is not "
                                f"one of {INTERPOLATIONS}")
            times = acc.get(smp.get("input"), spath + ("input",))
            values = acc.get(smp.get("output"), spath + ("output",))
            if times.shape[1] != 1 or times.dtype != np.float64:
                raise doc.error(spath + ("input",), "sampler input must be float SCALAR")
            times = times[:, 0]
            if np.any(np.diff(times) <= 0):
                raise doc.error(spath + ("input",), "sampler input times must increase")
            if times.size and not np.all(np.abs(times) <= MAX_KEY_TIME):
                # a clip sampled or played frame by frame over 1e7 s would want GiBs
                bad = times[~(np.abs(times) <= MAX_KEY_TIME)][0]
                raise doc.error(spath + ("input",), f"key time {bad:g} s is beyond "
                                f"{MAX_KEY_TIME:g} s (a day)")
            per_key = 3 if interp == "CUBICSPLINE" else 1
            width = _PATH_WIDTH.get(tpath, 0)
            if tpath == "weights":
                width = morph_nodes[node][1]
                if (values.ndim != 2 or values.shape[1] != 1
                        or values.shape[0] != times.shape[0] * per_key * width):
                    raise doc.error(spath + ("output",), f"weights: {values.shape[0]} outputs "
                                    f"for {times.shape[0]} keys of {width} morph targets "
                                    f"({interp}: {per_key * width} a key)")
                values = values.reshape(-1, width)
            if values.ndim != 2 or values.shape[1] != width:
                raise doc.error(spath + ("output",), f"{tpath} needs VEC{width} output")
            if values.shape[0] != times.shape[0] * per_key:
                raise doc.error(spath + ("output",), f"{values.shape[0]} outputs for "
                                f"{times.shape[0]} keys ({interp} needs {per_key} per key)")
            if not np.all(np.isfinite(values)) or np.any(np.abs(values) > VALUE_LIMIT):
                raise doc.error(spath + ("output",), f"{tpath} keys must be finite and within "
                                f"{VALUE_LIMIT:g} in magnitude")
            if tpath == "rotation":
                # A rotation is a unit quaternion; a key of length 0 has no direction to
                # normalise to (it posed every vertex at NaN, or at the origin): refused.
                keys = values.reshape(-1, per_key, 4)[:, per_key // 2]
                zero = np.flatnonzero(np.linalg.norm(keys, axis=1) < 1e-6)
                if zero.size:
                    raise doc.error(spath + ("output",), f"rotation key {int(zero[0])} has "
                                    "length 0 (a rotation is a unit quaternion)")
                values = quat.from_xyzw(values)
            if per_key == 3:
                values = values.reshape(-1, 3, width)
            out.append(Channel(node, tpath, interp, times, values.astype(np.float64)))
        if not out:
            continue
        name = anim.get("name")
        named.append(isinstance(name, str) and bool(name))
        clips.append(Clip(name=name if isinstance(name, str) and name else f"animation{ai}",
                          channels=tuple(out), start=min(float(c.times[0]) for c in out),
                          end=max(float(c.times[-1]) for c in out)))
    return _merged_split_clips(clips, named)


def _merged_split_clips(clips: list[Clip], named: list[bool]) -> list[Clip]:
    """Several unnamed animations whose channels target disjoint (node, path) pairs are
    one motion split per node (COLLADA2GLTF writes one animation per animated node):
    they are played together, as one clip. Named animations, or ones that animate the
    same property, stay clips of their own."""
    if len(clips) < 2 or any(named):
        return clips
    targets = [(c.node, c.path) for clip in clips for c in clip.channels]
    if len(set(targets)) != len(targets):
        return clips
    channels = tuple(c for clip in clips for c in clip.channels)
    return [Clip(name=clips[0].name, channels=channels,
                 start=min(clip.start for clip in clips), end=max(clip.end for clip in clips))]


def load_gltf(path: str | os.PathLike[str], *, allow_outside: bool | None = None
              ) -> GltfAsset:
    """Read a ``.gltf`` or ``.glb`` file (see :func:`parse_gltf`): a regular file (a FIFO
    or a device is refused before a byte is read); its buffers and images are read
    from its own folder only, unless ``allow_outside``."""
    p = os.fspath(path)
    try:
        data = read_bytes(p)
    except OSError as exc:
        raise ParseError(p, 1, f"cannot read: {exc.strerror or exc}") from None
    return parse_gltf(data, source=p, base_dir=os.path.dirname(os.path.abspath(p)),
                      allow_outside=allow_outside)


# ------------------------------------------------------------------ the neutral model


def _decompose(m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """A node ``matrix`` as translation, unit quaternion, scale, and whether it had a
    shear that TRS cannot hold (then the nearest rotation is kept)."""
    a = m[:3, :3]
    s = np.linalg.norm(a, axis=0)
    if np.linalg.det(a) < 0:
        s[0] = -s[0]
    r = a / np.where(s != 0.0, s, 1.0)
    u, _, vt = np.linalg.svd(r)
    nearest = u @ vt
    sheared = not np.allclose(r, nearest, atol=1e-6)
    return m[:3, 3].copy(), quat.from_matrices(nearest if sheared else r), s, sheared


def gltf_to_asset(g: GltfAsset) -> Asset:
    """A parsed glTF in the neutral model: the node tree as one :class:`Skeleton`
    (joints in parents-first order, a node's ``matrix`` decomposed into TRS), each
    animation as a :class:`~engine.asset.Clip` (channels one to one, rotations already
    (w, x, y, z)), and the meshes as one :class:`SkinnedMesh` whose palette entries
    (``skin_joints``, ``inverse_bind``) are the skins' joints and the nodes that carry
    unskinned meshes (identity inverse bind, so such a mesh follows its node)."""
    n = g.num_nodes
    order = np.asarray(g.node_order, np.int64)
    joint_of = np.empty(n, np.int64)
    joint_of[order] = np.arange(n)
    node_parents = np.asarray(g.node_parents, np.int64)[order]
    parents = np.where(node_parents >= 0, joint_of[np.maximum(node_parents, 0)], -1)
    seen: Counter[str] = Counter(g.node_names)
    names = tuple(g.node_names[i] if seen[g.node_names[i]] == 1 else f"{g.node_names[i]}#{i}"
                  for i in order.tolist())
    t, r, s = g.rest_translation.copy(), g.rest_rotation.copy(), g.rest_scale.copy()
    for i in np.flatnonzero(g.has_matrix).tolist():
        t[i], r[i], s[i], sheared = _decompose(g.node_matrix[i])
        if sheared:
            warnings.warn(f"{g.source}: node {i}'s matrix has a shear, played as its "
                          "nearest rotation and scale", LoadWarning, stacklevel=2)
    skeleton = Skeleton(names=names, parents=parents, translation=t[order],
                        rotation=quat.normalize(r[order]), scale=s[order], source=g.source)
    clips = []
    for c in g.clips:
        tracks = tuple(JointTrack(int(joint_of[ch.node]), ch.path,  # type: ignore[arg-type]
                                  ch.interpolation,  # type: ignore[arg-type]
                                  ch.times, ch.values)
                       for ch in c.channels
                       if ch.path != "weights" and not g.has_matrix[ch.node])
        weights = _weights_track(g, c)
        if weights is not None:
            tracks += (weights,)
        clips.append(AssetClip(name=c.name, skeleton=0, tracks=tracks, start=c.start, end=c.end))
    meshes = []
    if g.model.num_vertices:
        meshes.append(SkinnedMesh(model=g.model, skeleton=0, joints=g.joints, weights=g.weights,
                                  skin_joints=joint_of[g.palette_nodes].astype(np.int32),
                                  inverse_bind=g.inverse_bind, morph=g.morph,
                                  name=os.path.basename(g.source)))
    return Asset(source=g.source, meshes=meshes, skeletons=[skeleton], clips=clips,
                 meters_per_unit=1.0)


def _weights_track(g: GltfAsset, clip: Clip) -> JointTrack | None:
    """The clip's ``weights`` channels as one track of every morph target of the one
    mesh (joint 0): a single channel as it is; several (morph targets on several mesh
    nodes) sampled together at the union of their key times, exact for LINEAR and
    STEP keys (a CUBICSPLINE one is sampled there, linear in between)."""
    chans = [ch for ch in clip.channels if ch.path == "weights" and ch.node in g.morph_nodes]
    if not chans or g.morph is None:
        return None
    total = len(g.morph.names)
    if len(chans) == 1 and g.morph_nodes[chans[0].node] == (0, total):
        ch = chans[0]
        return JointTrack(0, "weights", ch.interpolation,  # type: ignore[arg-type]
                          ch.times, ch.values)
    times = np.unique(np.concatenate([ch.times for ch in chans]))
    step = all(ch.interpolation == "STEP" for ch in chans)
    values = np.array([g.morph_weights(clip, float(t)) for t in times])
    return JointTrack(0, "weights", "STEP" if step else "LINEAR", times, values)


def load_gltf_asset(path: str | os.PathLike[str], *, allow_outside: bool | None = None
                    ) -> Asset:
    """Read a ``.gltf`` / ``.glb`` into the neutral model (:func:`gltf_to_asset`)."""
    return gltf_to_asset(load_gltf(path, allow_outside=allow_outside))
