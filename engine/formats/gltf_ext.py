"""glTF extensions and morph targets: the parts of the reader that one table decides.

:data:`SUPPORTED` lists the extensions the reader implements, so a file that
*requires* them loads; :data:`REFUSED` names the ones it cannot decode, each
with what to do instead, so a file requiring them is refused with that line:

* ``KHR_mesh_quantization`` (what gltfpack writes by default): POSITION, NORMAL,
  TANGENT and TEXCOORD_n as (normalised) 8/16-bit integers. The accessor reader
  already dequantises (normalised: ``c / (2^(b-1) - 1)`` clamped at -1, or
  ``c / (2^b - 1)``; plain integers as their value) and gltfpack puts the
  dequantisation scale and offset in the mesh node's transform or, for a skin,
  in the inverse bind matrices, so nothing else changes.
* ``KHR_texture_transform`` on the base colour texture: ``offset``,
  ``rotation``, ``scale`` and ``texCoord``. Only the base colour texture is read,
  and every primitive has vertices of its own, so the transform is applied to
  the primitive's texture coordinates at load: an affine map commutes with the
  rasteriser's barycentric interpolation, so this is exact.
* ``KHR_materials_emissive_strength``: the emissive factor times the strength.

Meshopt compression (``EXT_meshopt_compression``, ``KHR_meshopt_compression``)
and Draco are refused: the only decoder for meshopt on PyPI is an alpha, source-only
wrapper, and a bitstream decoder of our own would be a second implementation to
keep right. ``gltfpack -i in.glb -o out.glb`` (without ``-c``) writes the same file
uncompressed.

Morph targets (:func:`read_targets`): POSITION and NORMAL deltas per target
(TANGENT deltas are not used: the engine has no tangents), the mesh's default
``weights`` (a node's own ``weights`` win) and target names from
``mesh.extras.targetNames`` (Blender's and three.js's convention).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

#: Extensions this reader implements (a file may list them in ``extensionsRequired``).
SUPPORTED = ("KHR_mesh_quantization", "KHR_texture_transform",
             "KHR_materials_emissive_strength")

#: Extensions it refuses when required, with what the user can do instead.
REFUSED = {
    "KHR_draco_mesh_compression": "Draco-compressed meshes (KHR_draco_mesh_compression) are "
                                  "not supported; write the file without Draco compression",
    "EXT_meshopt_compression": "meshopt-compressed buffers (EXT_meshopt_compression) are not "
                               "supported; rewrite the file without -c "
                               "(gltfpack -i IN -o OUT)",
    "KHR_meshopt_compression": "meshopt-compressed buffers (KHR_meshopt_compression) are not "
                               "supported; rewrite the file without -c "
                               "(gltfpack -i IN -o OUT)",
}

MESHOPT = ("EXT_meshopt_compression", "KHR_meshopt_compression")

Path = tuple[str | int, ...]
ErrorFn = Callable[[Path, str], Exception]


def glTF1_message(root: dict[str, Any]) -> str | None:
    """"glTF 1.0 is not supported" where ``root`` is a glTF 1.0 document (its
    ``asset.version`` says 1, as a string or a number, or it has no version and
    keeps its objects in dictionaries, as 1.0 did), else None."""
    asset = root.get("asset")
    version = asset.get("version") if isinstance(asset, dict) else None
    if isinstance(version, bool):
        return None
    if isinstance(version, int | float) and math.isfinite(version) and int(version) == 1:
        return "glTF 1.0 is not supported (only glTF 2.0): convert the file to 2.0"
    if isinstance(version, str) and version.strip().split(".")[0] in ("1", "1.0"):
        return "glTF 1.0 is not supported (only glTF 2.0): convert the file to 2.0"
    if version is None and any(isinstance(root.get(k), dict)
                               for k in ("accessors", "meshes", "nodes", "buffers")):
        return "glTF 1.0 is not supported (only glTF 2.0): convert the file to 2.0"
    return None


def required_refusal(required: list[Any]) -> str | None:
    """The one-line refusal for an ``extensionsRequired`` list, or None when every
    required extension is one the reader implements."""
    names = [str(x) for x in required]
    for name in names:
        if name in REFUSED:
            return REFUSED[name]
    unknown = [n for n in names if n not in SUPPORTED]
    if unknown:
        return "required extensions are not supported: " + ", ".join(unknown)
    return None


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def texture_transform(tex: dict[str, Any], path: Path, error: ErrorFn
                      ) -> tuple[np.ndarray | None, int]:
    """(the (2, 3) affine map of ``tex``'s KHR_texture_transform on glTF texture
    coordinates, or None for none; the texture coordinate set it reads).

    The map is the extension's ``T(offset) · R(rotation) · S(scale)`` with its
    rotation matrix ``[[cos, sin], [-sin, cos]]`` (texture space has v down).
    """
    tex_coord = tex.get("texCoord", 0)
    if not isinstance(tex_coord, int) or isinstance(tex_coord, bool) or tex_coord < 0:
        raise error(path + ("texCoord",), f"texCoord: expected an integer >= 0, got "
                    f"{tex_coord!r}")
    ext = tex.get("extensions", {})
    if not isinstance(ext, dict):
        raise error(path + ("extensions",), "extensions must be an object")
    tt = ext.get("KHR_texture_transform")
    if tt is None:
        return None, tex_coord
    tpath = path + ("extensions", "KHR_texture_transform")
    if not isinstance(tt, dict):
        raise error(tpath, "KHR_texture_transform must be an object")

    def pair(key: str, default: tuple[float, float]) -> tuple[float, float]:
        v = tt.get(key)
        if v is None:
            return default
        if not isinstance(v, list) or len(v) != 2 or not all(_number(x) for x in v):
            raise error(tpath + (key,), f"KHR_texture_transform.{key}: expected 2 numbers")
        return float(v[0]), float(v[1])

    offset = pair("offset", (0.0, 0.0))
    scale = pair("scale", (1.0, 1.0))
    rot = tt.get("rotation", 0.0)
    if not _number(rot):
        raise error(tpath + ("rotation",), "KHR_texture_transform.rotation: expected a number")
    if "texCoord" in tt:
        tc = tt["texCoord"]
        if not isinstance(tc, int) or isinstance(tc, bool) or tc < 0:
            raise error(tpath + ("texCoord",), f"KHR_texture_transform.texCoord: expected an "
                        f"integer >= 0, got {tc!r}")
        tex_coord = tc
    c, s = math.cos(float(rot)), math.sin(float(rot))
    m = np.array([[c * scale[0], s * scale[1], offset[0]],
                  [-s * scale[0], c * scale[1], offset[1]]], np.float64)
    return m, tex_coord


def apply_uv_transform(uv: np.ndarray, m: np.ndarray | None) -> np.ndarray:
    """(V, 2) glTF texture coordinates through the (2, 3) map ``m`` (None: unchanged)."""
    if m is None:
        return uv
    return uv @ m[:, :2].T + m[:, 2]


def emissive_strength(material: dict[str, Any], path: Path, error: ErrorFn) -> float:
    """KHR_materials_emissive_strength's factor (1 where the material has none)."""
    ext = material.get("extensions", {})
    if not isinstance(ext, dict):
        raise error(path + ("extensions",), "extensions must be an object")
    es = ext.get("KHR_materials_emissive_strength")
    if es is None:
        return 1.0
    epath = path + ("extensions", "KHR_materials_emissive_strength")
    if not isinstance(es, dict):
        raise error(epath, "KHR_materials_emissive_strength must be an object")
    v = es.get("emissiveStrength", 1.0)
    if not _number(v) or v < 0:
        raise error(epath + ("emissiveStrength",), f"emissiveStrength: expected a number >= 0, "
                    f"got {v!r}")
    return float(v)


def read_targets(prim: dict[str, Any], path: Path, num_vertices: int,
                 get: Callable[[Any, Path], np.ndarray], error: ErrorFn
                 ) -> tuple[np.ndarray, np.ndarray | None] | None:
    """A primitive's morph targets: ((T, V, 3) float64 position deltas, (T, V, 3)
    normal deltas or None), or None when it has none. ``get(accessor, where)`` reads
    an accessor as the reader does."""
    targets = prim.get("targets")
    if targets is None:
        return None
    if not isinstance(targets, list):
        raise error(path + ("targets",), "targets must be an array")
    if not targets:
        return None
    pos = np.zeros((len(targets), num_vertices, 3))
    nrm = np.zeros_like(pos)
    any_normal = False
    for t, target in enumerate(targets):
        tpath = path + ("targets", t)
        if not isinstance(target, dict):
            raise error(tpath, f"morph target {t} must be an object")
        for name, out in (("POSITION", pos), ("NORMAL", nrm)):
            if name not in target:
                continue
            a = get(target[name], tpath + (name,))
            if a.ndim != 2 or a.shape[1] != 3:
                raise error(tpath + (name,), f"morph target {t} {name} must be VEC3")
            if a.shape[0] != num_vertices:
                raise error(tpath + (name,), f"morph target {t} {name} has {a.shape[0]} "
                            f"deltas, the primitive has {num_vertices} vertices")
            out[t] = a
            any_normal = any_normal or name == "NORMAL"
    return pos, (nrm if any_normal else None)


def default_weights(mesh: dict[str, Any], node: dict[str, Any], count: int,
                    mesh_path: Path, node_path: Path, error: ErrorFn) -> np.ndarray:
    """(count,) float64 default weights: the node's ``weights``, else the mesh's, else 0."""
    for d, where in ((node, node_path), (mesh, mesh_path)):
        w = d.get("weights")
        if w is None:
            continue
        if not isinstance(w, list) or not all(_number(x) for x in w):
            raise error(where + ("weights",), "weights: expected an array of numbers")
        if len(w) != count:
            raise error(where + ("weights",), f"weights: {len(w)} of them for {count} morph "
                        "targets")
        return np.array(w, np.float64)
    return np.zeros(count)


def target_names(mesh: dict[str, Any], count: int, mesh_name: str) -> tuple[str, ...]:
    """``mesh.extras.targetNames`` where it names every target, else ``<mesh>.<t>``."""
    extras = mesh.get("extras")
    names = extras.get("targetNames") if isinstance(extras, dict) else None
    if (isinstance(names, list) and len(names) == count
            and all(isinstance(n, str) for n in names)):
        return tuple(names)
    return tuple(f"{mesh_name}.{t}" for t in range(count))
