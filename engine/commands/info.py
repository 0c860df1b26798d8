"""``gpuskin info PATH [--json]``: what an OBJ, MTL, BVH, glTF or FBX file holds.

The summary is :func:`engine.pipeline.summary.summarize`'s; this module prints it
as text or JSON. A malformed file raises :class:`engine.ParseError`, which the CLI
prints as the one line ``path:line: what is wrong`` with exit status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

from engine.pipeline.summary import summarize

#: The text form lists this many joints (the JSON form lists all of them).
MAX_LISTED_JOINTS = 200
#: Deeper joints are not indented further; their depth is written instead.
MAX_INDENT = 24


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "info",
        help="summarise an OBJ, MTL, BVH, glTF or FBX file",
        description="Print what an OBJ (vertices, triangles, groups, materials, parts, bounds), "
        "MTL (materials, their values and textures), BVH (joints, channel orders, End Sites, "
        "frames, frame time, its clip), glTF/GLB or FBX (meshes, skins, joints, textures, "
        "each clip's index, name, start, duration and channels: what --clip takes) file "
        "holds. The type is taken from the extension.",
    )
    p.add_argument("path", help="a .obj, .mtl, .bvh, .gltf, .glb or .fbx file")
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


# ---------------------------------------------------------------------------- BVH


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
    out += [f"  clip:        {a['name']} (from {a['start']:g} s for {a['duration']:g} s, "
            f"{a['channels']} channels)" for a in s["animations"]]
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
    out.append(f"  animations: {len(s['animations'])} (--clip NAME or INDEX plays one)")
    out += [f"    {i}: {a['name']}: {a['channels']} channels, from {a['start']:g} s for "
            f"{a['duration']:g} s, {'/'.join(a['interpolation'])}"
            for i, a in enumerate(s["animations"])]
    return out


def _format_asset(s: dict[str, Any]) -> list[str]:
    """Another registry format (FBX, ...): the glTF form, its unit and blend shapes."""
    out = _format_gltf(s)
    out[0] = f"{s['path']}: {s['type'].upper()}"
    if s["meters_per_unit"] is not None:
        out.insert(1, f"  unit:      {s['meters_per_unit']:g} m (Y up)")
    if s["morph_targets"]:
        out.append(f"  blend shapes: {len(s['morph_targets'])}: "
                   f"{', '.join(s['morph_targets'][:MAX_LISTED_JOINTS])}")
    return out


# ---------------------------------------------------------------------------- MTL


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
             "gltf": _format_gltf}.get(kind, _format_asset)(summary)
    return "\n".join(lines)
