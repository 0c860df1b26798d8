"""``gpuskin info PATH [--json]``: what an OBJ, MTL or BVH file holds.

The loader is chosen by the file's extension, in any letter case. A malformed
file raises :class:`engine.ParseError`, which the CLI prints as the one line
``path:line: what is wrong`` with exit status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Iterable
from typing import Any

import numpy as np

from engine.formats.errors import GpuskinError
from engine.formats.model import Material, Model
from engine.formats.motion import Motion

KINDS = (".obj", ".mtl", ".bvh", ".gltf", ".glb")
#: The text form lists this many joints (the JSON form lists all of them).
MAX_LISTED_JOINTS = 200
#: Deeper joints are not indented further; their depth is written instead.
MAX_INDENT = 24


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "info",
        help="summarise an OBJ, MTL, BVH or glTF file",
        description="Print what an OBJ (vertices, triangles, groups, materials, parts, bounds), "
        "MTL (materials, their values and textures) or BVH (joints, channel orders, End Sites, "
        "frames, frame time) file holds. The type is taken from the extension.",
    )
    p.add_argument("path", help="a .obj, .mtl, .bvh, .gltf or .glb file")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    summary = summarize(args.path)
    text = json.dumps(summary, indent=2) if args.json else format_text(summary)
    try:
        print(text, flush=True)
    except BrokenPipeError:
        # `gpuskin info big.bvh | head`: the reader left; say nothing more.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    return 0


def summarize(path: str) -> dict[str, Any]:
    """Load ``path`` with the loader its extension names and return a JSON-able summary.

    Raises:
        ParseError: the file is malformed.
        GpuskinError: the extension is not one of .obj, .mtl, .bvh, or the file
            cannot be read for a reason other than not existing.
        FileNotFoundError: no such file (the CLI prints it as one line).
    """
    import engine

    ext = os.path.splitext(path)[1].lower()
    if ext not in KINDS:
        raise GpuskinError(f"{path}: unknown file type {ext or '(none)'!r}; "
                           "expected .obj, .mtl, .bvh, .gltf or .glb")
    try:
        if ext == ".bvh":
            return summarize_bvh(engine.load_bvh(path), path)
        if ext == ".obj":
            return summarize_obj(engine.load_obj(path), path)
        if ext in (".gltf", ".glb"):
            from engine.formats.gltf import load_gltf

            return summarize_gltf(load_gltf(path), path)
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
    }


def _format_bvh(s: dict[str, Any]) -> list[str]:
    out = [
        f"{s['path']}: BVH motion",
        f"  joints:      {s['num_joints']} ({len(s['roots'])} root"
        f"{'s' if len(s['roots']) != 1 else ''}: {', '.join(s['roots'])}), "
        f"End Sites: {s['num_end_sites']}",
        f"  frames:      {s['frames']} at {s['frame_time']:g} s ({s['fps']:.4g} fps), "
        f"duration {s['duration']:.3f} s",
        f"  channels:    {s['num_channels']}",
        f"  rest height: {s['rest_height']:.4g} (Y extent of the rest skeleton, file units)",
    ]
    depths = _depths(s["joints"])
    levels = max(depths, default=-1) + 1
    out.append(f"  depth:       {levels} level{'' if levels == 1 else 's'}")
    listed = s["joints"][:MAX_LISTED_JOINTS]
    # Indentation stops at MAX_INDENT levels, so a chain of 100k joints
    # prints a bounded table, not lines of 200k spaces.
    shown = [("  " * min(d, MAX_INDENT) + ("" if d <= MAX_INDENT else f"[{d}] ") + j["name"],
              j["order"]) for j, d in zip(listed, depths, strict=False)]
    width = max([len("joint"), *(len(name) for name, _ in shown)])
    out.append(f"  {'joint'.ljust(width)}  channels")
    out += [f"  {name.ljust(width)}  {order}" for name, order in shown]
    if len(s["joints"]) > len(listed):
        out.append(f"  ... and {len(s['joints']) - len(listed)} more joints "
                   "(--json lists them all)")
    return out


def _depths(joints: list[dict[str, Any]]) -> list[int]:
    # Joints come parents first, so a parent's depth is always known.
    depth: dict[str, int] = {}
    out = []
    for j in joints:
        d = 0 if j["parent"] is None else depth[j["parent"]] + 1
        depth[j["name"]] = d
        out.append(d)
    return out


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


def _format_obj(s: dict[str, Any]) -> list[str]:
    lo, hi = s["bounds"]["min"], s["bounds"]["max"]
    out = [
        f"{s['path']}: OBJ model",
        f"  vertices:  {s['vertices']}",
        f"  triangles: {s['triangles']}",
        f"  bounds:    min ({', '.join(f'{v:.4g}' for v in lo)})"
        f"  max ({', '.join(f'{v:.4g}' for v in hi)})",
        f"  groups:    {len(s['groups'])}",
    ]
    out += [f"    {name}: {n} triangles" for name, n in s["groups"].items()]
    out.append(f"  materials: {len(s['materials'])}: {', '.join(s['materials'])}")
    out.append(f"  parts:     {len(s['parts'])}")
    out += [f"    {p['material']}: triangles {p['first']}..{p['first'] + p['count'] - 1}"
            f" ({p['count']})" for p in s["parts"]]
    return out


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
                        "duration": round(c.duration, 6),
                        "interpolation": sorted({ch.interpolation for ch in c.channels})}
                       for c in asset.clips],
        "textures": [_texture_json(m) for m in asset.model.materials.values()
                     if m.map_kd_image is not None or m.map_kd is not None],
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


def _format_gltf(s: dict[str, Any]) -> list[str]:
    out = _format_obj(s)
    out[0] = f"{s['path']}: glTF 2.0"
    out += [f"  nodes:     {s['nodes']}",
            f"  skins:     {s['skins']} ({len(s['joints'])} joints; up to "
            f"{s['influences']['per_vertex_max']} influences a vertex)"]
    if s["joints"]:
        out.append(f"    {', '.join(s['joints'][:MAX_LISTED_JOINTS])}")
    out.append(f"  textures:  {len(s['textures'])}")
    for t in s["textures"]:
        if t["embedded"]:
            out.append(f"    {t['material']}: embedded {t['image']} "
                       f"({t['mime_type'] or 'no mime type'}, {t['bytes']} bytes)")
        else:
            out.append(f"    {t['material']}: file {t['file']}")
    out.append(f"  animations: {len(s['animations'])}")
    out += [f"    {a['name']}: {a['channels']} channels, {a['duration']:g} s, "
            f"{'/'.join(a['interpolation'])}" for a in s["animations"]]
    return out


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


def _rgb(v: list[float]) -> str:
    return " ".join(f"{c:g}" for c in v)


def _format_mtl(s: dict[str, Any]) -> list[str]:
    out = [f"{s['path']}: MTL library, {len(s['materials'])} materials"]
    for m in s["materials"]:
        out.append(f"  {m['name']}: Kd {_rgb(m['kd'])}  Ka {_rgb(m['ka'])}  Ks {_rgb(m['ks'])}"
                   f"  Ke {_rgb(m['ke'])}  Ns {m['ns']:g}  d {m['d']:g}  illum {m['illum']}")
        if m["map_kd"] is not None:
            opts = " ".join(f"{k} {' '.join(v)}" for k, v in m["map_kd_options"].items())
            out.append(f"    map_Kd {m['map_kd']}{'  (' + opts + ')' if opts else ''}"
                       f" -> {m['texture']}")
    return out


def format_text(summary: dict[str, Any]) -> str:
    """The human-readable form of a :func:`summarize` result."""
    kind = summary["type"]
    lines = {"bvh": _format_bvh, "obj": _format_obj, "mtl": _format_mtl,
             "gltf": _format_gltf}[kind](summary)
    return "\n".join(lines)
