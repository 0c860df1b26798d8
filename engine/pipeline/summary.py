"""What a file holds, as a JSON-able summary: ``gpuskin info`` prints it, ``gpuskin
batch info`` collects it.

The loader is chosen by the file's extension (:func:`engine.pipeline.files.kind_of`),
in any letter case. A malformed file raises :class:`engine.ParseError` (printed as
``path:line: what is wrong``).
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from typing import Any

import numpy as np

from engine.asset import Asset
from engine.formats.errors import GpuskinError
from engine.formats.model import Material, Model
from engine.formats.motion import Motion
from engine.pipeline.files import extensions, kind_of

#: The extensions ``summarize`` reads.
KINDS = extensions("model", "materials", "motion", "asset")


def summarize(path: str) -> dict[str, Any]:
    """Load ``path`` with the loader its extension names and return a JSON-able summary.

    Raises:
        ParseError: the file is malformed.
        GpuskinError: the extension is not one of :data:`KINDS`, or the file
            cannot be read for a reason other than not existing.
        FileNotFoundError: no such file (the CLI prints it as one line).
    """
    import engine

    kind = kind_of(path)
    if kind not in ("model", "materials", "motion", "asset"):
        ext = os.path.splitext(path)[1].lower()
        raise GpuskinError(f"{path}: unknown file type {ext or '(none)'!r}; "
                           f"expected {', '.join(KINDS)}")
    try:
        if kind == "motion":
            return summarize_bvh(engine.load_bvh(path), path)
        if kind == "model":
            return summarize_obj(engine.load_obj(path), path)
        if kind == "asset" and os.path.splitext(path)[1].lower() in (".gltf", ".glb"):
            from engine.formats.gltf import load_gltf

            return summarize_gltf(load_gltf(path), path)
        if kind == "asset":
            return summarize_asset(engine.load(path), path)
        return summarize_mtl(engine.load_mtl(path), path)
    except (FileNotFoundError, IsADirectoryError):
        raise
    except OSError as exc:
        raise GpuskinError(f"{path}: {exc.strerror or exc}") from None


# ---------------------------------------------------------------------------- BVH


def _axes(channels: Iterable[str], kind: str) -> str:
    return "".join(c[0] for c in channels if c.endswith(kind))


def channel_order(channels: tuple[str, ...]) -> str:
    """A joint's channels in short form: ``"pos XYZ rot ZYX"``, ``"rot ZYX"``, ``"none"``."""
    parts = []
    pos, rot = _axes(channels, "position"), _axes(channels, "rotation")
    if pos:
        parts.append(f"pos {pos}")
    if rot:
        parts.append(f"rot {rot}")
    return " ".join(parts) or "none"


def rest_positions(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """Rest-pose positions (every rotation zero, each bone at its OFFSET).

    Returns:
        joints (J, 3) float64 and End Sites (E, 3) float64, in file units.
    """
    joints = np.zeros((motion.num_joints, 3))
    for j, parent in enumerate(motion.parents):
        joints[j] = motion.offsets[j] + (joints[parent] if parent >= 0 else 0.0)
    ends = joints[motion.end_site_parents] + motion.end_site_offsets
    return joints, ends.reshape(-1, 3)


def summarize_bvh(motion: Motion, path: str) -> dict[str, Any]:
    joints, ends = rest_positions(motion)
    points = np.concatenate([joints, ends])
    height = float(np.ptp(points[:, 1])) if len(points) else 0.0
    names = motion.joint_names
    return {
        "path": path,
        "type": "bvh",
        "joints": [
            {
                "name": name,
                "parent": None if motion.parents[j] < 0 else names[motion.parents[j]],
                "channels": list(motion.channels[j]),
                "order": channel_order(motion.channels[j]),
                "offset": motion.offsets[j].tolist(),
            }
            for j, name in enumerate(names)
        ],
        "num_joints": motion.num_joints,
        "roots": [names[j] for j in np.flatnonzero(motion.parents < 0)],
        "end_sites": [
            {"parent": names[p], "offset": o.tolist()}
            for p, o in zip(motion.end_site_parents, motion.end_site_offsets, strict=True)
        ],
        "num_end_sites": len(motion.end_site_parents),
        "num_channels": motion.num_channels,
        "frames": motion.num_frames,
        "frame_time": motion.frame_time,
        "fps": 1.0 / motion.frame_time,
        "duration": motion.duration,
        "rest_height": height,
        # A BVH is one clip, named after its file (``--clip``), from time 0.
        "animations": [{"name": os.path.splitext(os.path.basename(path))[0], "start": 0.0,
                        "duration": round(motion.duration, 6),
                        "channels": motion.num_channels}],
    }


# ---------------------------------------------------------------------------- OBJ


def summarize_obj(model: Model, path: str) -> dict[str, Any]:
    lo, hi = model.bounds()
    return {
        "path": path,
        "type": "obj",
        "vertices": model.num_vertices,
        "triangles": model.num_triangles,
        "groups": {name: int(len(tris)) for name, tris in model.groups.items()},
        "materials": [m.name for m in model.materials.values()],
        "parts": [{"material": p.material, "first": p.first, "count": p.count}
                  for p in model.parts],
        "bounds": {"min": np.asarray(lo, float).tolist(), "max": np.asarray(hi, float).tolist()},
    }


# ---------------------------------------------------------------------------- glTF


def summarize_gltf(asset: Any, path: str) -> dict[str, Any]:
    s = summarize_obj(asset.model, path)
    used = asset.weights > 0
    s.update({
        "type": "gltf",
        "nodes": asset.num_nodes,
        "skins": asset.skins,
        "joints": list(dict.fromkeys(asset.palette_names)),
        "influences": {"per_vertex_max": int(used.sum(axis=1).max(initial=0)),
                       "slots": asset.num_influences},
        "animations": [{"name": c.name, "channels": len(c.channels),
                        "start": round(c.start, 6), "duration": round(c.duration, 6),
                        "interpolation": sorted({ch.interpolation for ch in c.channels})}
                       for c in asset.clips],
        "textures": [_texture_json(m) for m in asset.model.materials.values()
                     if m.map_kd_image is not None or m.map_kd is not None],
    })
    return s


def summarize_asset(asset: Asset, path: str) -> dict[str, Any]:
    """Any other registry format (FBX, ...) from the neutral model, in the glTF
    summary's keys (``type`` is the extension) plus the unit and the blend shapes."""
    meshes = [m for m in asset.meshes if m.model.num_vertices]
    s = summarize_obj(meshes[0].model, path) if meshes else {
        "path": path, "vertices": 0, "triangles": 0, "groups": {}, "materials": [],
        "parts": [], "bounds": {"min": [0.0] * 3, "max": [0.0] * 3}}
    joints: list[str] = []
    per_vertex = slots = skins = 0
    for m in meshes:
        if m.weights is None or m.skeleton is None:
            continue
        skins += 1
        names = asset.skeletons[m.skeleton].names
        joints += [names[j] for j in m.skin_joints.tolist()]
        per_vertex = max(per_vertex, int((m.weights > 0).sum(axis=1).max(initial=0)))
        slots = max(slots, int(m.weights.shape[1]))
    s.update({
        "type": os.path.splitext(path)[1].lower().lstrip("."),
        "nodes": sum(sk.num_joints for sk in asset.skeletons),
        "skins": skins,
        "joints": list(dict.fromkeys(joints)),
        "influences": {"per_vertex_max": per_vertex, "slots": slots},
        "animations": [{"name": c.name, "channels": len(c.tracks),
                        "start": round(c.start, 6), "duration": round(c.duration, 6),
                        "interpolation": sorted({t.interpolation for t in c.tracks})}
                       for c in asset.clips],
        "textures": [_texture_json(m) for mesh in meshes for m in mesh.model.materials.values()
                     if m.map_kd_image is not None or m.map_kd is not None],
        "morph_targets": [n for m in meshes if m.morph is not None for n in m.morph.names],
        "meters_per_unit": asset.meters_per_unit,
    })
    return s


def _texture_json(m: Material) -> dict[str, Any]:
    """A material's base colour texture: an embedded image or a file."""
    image = m.map_kd_image
    if image is not None:
        return {"material": m.name, "embedded": True, "image": image.name,
                "mime_type": image.mime_type, "bytes": len(image.data), "file": None}
    return {"material": m.name, "embedded": False, "image": None, "mime_type": None,
            "bytes": None, "file": m.texture_path()}


# ---------------------------------------------------------------------------- MTL


def _materials(loaded: Any) -> list[Material]:
    if isinstance(loaded, dict):
        return list(loaded.values())
    return list(getattr(loaded, "materials", loaded))


def _material_json(m: Material) -> dict[str, Any]:
    return {
        "name": m.name,
        "ka": list(m.ka), "kd": list(m.kd), "ks": list(m.ks), "ke": list(m.ke),
        "ns": m.ns, "d": m.d, "illum": m.illum,
        "map_kd": m.map_kd,
        "map_kd_options": {k: list(v) for k, v in m.map_kd_options.items()},
        "texture": m.texture_path(),
    }


def summarize_mtl(loaded: Any, path: str) -> dict[str, Any]:
    return {"path": path, "type": "mtl",
            "materials": [_material_json(m) for m in _materials(loaded)]}
