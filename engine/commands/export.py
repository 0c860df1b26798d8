"""``gpuskin export INPUTS -o out.glb|out.gltf``: a rigged, animated glTF 2.0 of a scene
(:mod:`engine.pipeline.export`): skeletons, skins, clips, morph targets, materials and
textures in one file, written to a temporary name beside the target and renamed.
"""

from __future__ import annotations

import argparse
import sys


def register(subparsers) -> None:
    from engine.commands._scene_args import add_scene_arguments

    p = subparsers.add_parser(
        "export",
        help="write a rigged, animated glTF 2.0 (.glb or .gltf) of a scene",
        description="Export the characters of a scene (OBJ + BVH, a scene file, glTF) as "
                    "one glTF 2.0 file: skeletons, skins, animations, materials and "
                    "textures embedded, morph targets kept.",
    )
    add_scene_arguments(p)
    p.add_argument("-o", "--output", required=True, metavar="OUT.glb|OUT.gltf",
                   help="the file to write (.glb binary, .gltf JSON with the data inside)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from engine.pipeline.export import export_file

    asset, size = export_file([str(f) for f in args.files], args.output,
                              unit_scale=args.unit_scale, spacing=args.spacing, skin=args.skin)
    print(f"wrote {args.output} ({len(asset.meshes)} meshes, {len(asset.skeletons)} "
          f"skeletons, {len(asset.clips)} clips, {size} bytes)", file=sys.stderr)
    return 0
