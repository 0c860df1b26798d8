"""``gpuskin retarget``: a clip of one skeleton onto another, with how well it fits."""

from __future__ import annotations

import json
import sys


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "retarget",
        help="retarget a clip (BVH, glTF) onto another skeleton and write it",
        description=(
            "Match the clip's skeleton to the target's (rig presets: CMU, Mixamo, Unreal, "
            "VRM, 3ds Max Biped, SMPL; the skeleton's shape where names say nothing; "
            "--map for the rest), correct for the two rest poses (a T-pose clip on an "
            "A-pose character keeps its arms where the source's are), scale the root "
            "motion by the legs' lengths and write the clip for the target's skeleton. "
            "Prints which joints matched how and, per mapped bone, its direction error "
            "against the source (max and 95th percentile over frames) and the feet's "
            "slide while planted."),
    )
    p.add_argument("source", metavar="SRC", help="the clip: a .bvh, .gltf or .glb")
    p.add_argument("--to", required=True, metavar="TARGET", dest="target",
                   help="the skeleton to drive: a .bvh (e.g. the one an OBJ is bound to), "
                        ".gltf or .glb")
    p.add_argument("-o", "--output", required=True, metavar="OUT.bvh|OUT.glb",
                   help="where to write the retargeted clip: .bvh (the target's skeleton, "
                        "its rest pose as the zero pose) or .glb/.gltf (the target's file "
                        "with the clip as its animation)")
    p.add_argument("--map", default=None, metavar="FILE",
                   help="a mapping file (TOML: [joints] target = source, [target] and "
                        "[source] role = joint)")
    p.add_argument("--feet", action="store_true",
                   help="hold planted feet in place (two-bone IK on the legs)")
    p.add_argument("--no-rest-correction", action="store_true",
                   help="apply the source's turns to the target's rest pose as they are "
                        "(to see what the correction does)")
    p.add_argument("--clip", default=None, metavar="NAME",
                   help="which animation of a glTF source (name or index; default the first)")
    p.add_argument("--fps", type=float, default=30.0,
                   help="samples per second for a glTF source (default 30)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    from engine.animation.retarget import retarget_files, write_result
    from engine.outputs import check_target

    check_target(args.output, quiet=True)
    res = retarget_files(args.source, args.target, map_path=args.map, feet=args.feet,
                         correct_rest=not args.no_rest_correction, clip=args.clip,
                         fps=args.fps)
    write_result(args.output, res, quiet=True)
    if args.json:
        out = res.result.to_dict()
        out["output"] = args.output
        json.dump(out, sys.stdout, indent=2)
        print()
    else:
        print(res.result.report())
        print(f"wrote {args.output}")
    return 0


def add_model_arguments(parser) -> None:
    """The options that say how an OBJ meets its BVH's skeleton (view, render, check,
    bake, batch): the bind pose and the model's own transform."""
    from engine.animation.bindpose import FORWARDS, UPS

    g = parser.add_argument_group(
        "model on skeleton (OBJ + BVH)",
        "the pose an OBJ is bound in and its placement on the skeleton, in the skeleton's "
        "units, before --unit-scale scales the whole character (skeleton and mesh) into "
        "the scene's; with no --model-scale or --model-offset a mesh off its bones is "
        "aligned automatically (one warning with the numbers)")
    g.add_argument("--bind-frame", default="auto", metavar="auto|rest|N",
                   help="the bind pose: auto (the zero pose or the frame nearest a T or A "
                        "pose), rest (the skeleton's zero pose) or frame N (default auto)")
    g.add_argument("--model-scale", default=None, metavar="S",
                   help="scale the mesh by S into the skeleton's units")
    g.add_argument("--model-offset", default=None, metavar="X,Y,Z",
                   help="then move it by X,Y,Z (skeleton units)")
    g.add_argument("--up", default="Y", type=str.upper, choices=UPS,
                   help="the mesh's up axis (default Y; Z is turned to Y)")
    g.add_argument("--forward", default="+Z", type=str.upper, choices=FORWARDS,
                   help="the way the mesh faces, turned to the skeleton's +Z (default +Z)")


def model_options_of(args):
    """:class:`~engine.animation.bindpose.ModelOptions` of parsed arguments."""
    from engine.animation.bindpose import parse_model_options

    return parse_model_options(bind_frame=getattr(args, "bind_frame", "auto"),
                               model_scale=getattr(args, "model_scale", None),
                               model_offset=getattr(args, "model_offset", None),
                               up=getattr(args, "up", "Y"),
                               forward=getattr(args, "forward", "+Z"))
