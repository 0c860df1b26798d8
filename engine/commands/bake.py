"""``gpuskin bake``: the posed meshes of a frame range, as arrays, for validation and other tools.

``gpuskin bake SCENE_OR_FILES --frames A:B[:STEP] [--fps F] [--skin rigid|smooth|dqs]
-o out.npz`` writes the arrays of :func:`engine.pipeline.bake.bake_files` (positions,
normals, rest positions, triangles, times) to an .npz, or one OBJ a frame.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from engine.commands._scene_args import model_options
from engine.formats.errors import GpuskinError
from engine.pipeline.bake import bake_files, write_npz, write_obj_sequence
from engine.pipeline.bake import bake_gltf as bake_gltf  # re-exported for older imports


def register(subparsers) -> None:
    from engine.commands._scene_args import add_scene_arguments

    p = subparsers.add_parser(
        "bake",
        help="write the posed meshes of a frame range to an .npz",
        description="Skin a frame range on the numpy path and write positions, normals, "
                    "rest positions, triangles and times to an .npz file.",
    )
    add_scene_arguments(p)
    p.add_argument("-o", "--output", required=True, metavar="OUT.npz",
                   help="the .npz to write, or DIR/frame_%%04d.obj for one OBJ a frame")
    p.add_argument("--frames", type=frame_range, required=True, metavar="A:B[:STEP]",
                   help="frames A to B-1, every STEP-th (default 1)")
    p.add_argument("--fps", type=float, default=30.0,
                   help="sampling rate of a glTF animation (default 30)")
    p.set_defaults(func=run)


def frame_range(text: str) -> tuple[int, int, int]:
    """``A:B[:STEP]`` -> (a, b, step) with 0 <= a < b and step >= 1 (an argparse ``type=``)."""
    try:
        parts = [int(v) for v in text.split(":")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected A:B[:STEP], e.g. 0:120:2, got {text!r}"
                                         ) from None
    if len(parts) not in (2, 3):
        raise argparse.ArgumentTypeError(f"expected A:B[:STEP], got {text!r}")
    a, b = parts[:2]
    step = parts[2] if len(parts) == 3 else 1
    if a < 0 or b <= a or step < 1:
        raise argparse.ArgumentTypeError(f"need 0 <= A < B and STEP >= 1, got {text!r}")
    return a, b, step


def run(args: argparse.Namespace) -> int:
    out = Path(args.output)
    sequence = out.suffix.lower() == ".obj"
    if sequence:
        try:
            if str(out) % 0 == str(out) % 1:
                raise TypeError
        except (TypeError, ValueError):
            raise GpuskinError(f"{out}: an OBJ sequence needs a frame number pattern, e.g. "
                               "out/frame_%04d.obj") from None
    elif out.suffix.lower() != ".npz":
        raise GpuskinError(f"{out}: bake writes an .npz file (or DIR/frame_%04d.obj)")
    if args.clip == "all":
        from engine.pipeline.files import clips_of

        names = clips_of(args.files)
        if not names:
            raise GpuskinError(f"--clip all: {args.files[0]} has no clips")
        jobs = [(name, _clip_output(out, name, sequence)) for name in names]
    else:
        jobs = [(args.clip, out)]
    for clip, target in jobs:
        arrays = bake_files(args.files, args.frames, fps=args.fps, skin=args.skin,
                            unit_scale=args.unit_scale, spacing=args.spacing,
                            model=model_options(args), clip=clip)
        if sequence:
            write_obj_sequence(str(target), arrays)
        else:
            write_npz(target, arrays)
        f, v = arrays["positions"].shape[:2]
        what = "" if args.clip != "all" else f"clip {clip!r}, "
        print(f"wrote {target} ({what}{f} frames, {v} vertices, "
              f"{arrays['triangles'].shape[0]} triangles)", file=sys.stderr)
    return 0


def _clip_output(out: Path, clip: str, sequence: bool) -> Path:
    """Where ``--clip all`` writes clip ``clip``: ``OUT.<clip>.npz``, or an OBJ sequence
    in a folder of the clip's name beside the pattern's."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in clip).strip(".") or "clip"
    if sequence:
        return out.parent / safe / out.name
    return out.with_name(f"{out.stem}.{safe}{out.suffix}")
