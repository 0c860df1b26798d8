"""``gpuskin view``: play a scene in a window."""

from __future__ import annotations

import argparse
import json
import sys

from engine.commands._scene_args import parse_size
from engine.viewer.controls import help_text


def register(subparsers) -> None:
    from engine.commands._scene_args import add_scene_arguments

    p = subparsers.add_parser(
        "view",
        help="play a scene (or OBJ and BVH files) in a window",
        description=(
            "Open a window (OpenGL 4.3 core) and play the scene with GPU skinning. "
            "A BVH on its own plays on a generated bone mesh; an OBJ on its own is "
            "shown as a static model."
        ),
        epilog="keys and mouse:\n" + help_text(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_scene_arguments(p)
    p.add_argument("--size", default="1280x720", type=parse_size, metavar="WxH",
                   help="window size (default 1280x720)")
    p.add_argument("--fps-limit", type=int, default=None, metavar="N",
                   help="starting frame-rate limit, 0 for none (default 60)")
    p.add_argument("--screenshot-dir", default=".", metavar="DIR",
                   help="where S / F12 write PNGs (default: the current directory)")
    p.add_argument("--frames", type=int, default=None, metavar="N",
                   help="close the window after N frames (default: when the user quits)")
    p.add_argument("--seconds", type=float, default=None, metavar="S",
                   help="close the window after S seconds")
    p.add_argument("--lod", choices=("on", "off"), default="on",
                   help="fewer triangles for far characters (default on)")
    p.add_argument("--static-cache", choices=("on", "off"), default="on",
                   help="keep the static models' picture while the camera and the light "
                        "stand still, draw only what moves over it (the same pixels; "
                        "default on)")
    p.add_argument("--far-updates", choices=("on", "off"), default="on",
                   help="re-pose and re-skin characters under 100 pixels tall every 2nd "
                        "frame, under 40 every 4th, staggered (their motion is steppier; "
                        "default on)")
    p.add_argument("--dynamic-resolution", action="store_true",
                   help="draw smaller and scale up while frames miss their budget (the title "
                        "shows the scale)")
    p.add_argument("--report", action="store_true",
                   help="at the end print JSON: frames, FPS (and the mean after the first "
                        "frame), which techniques were active (culling, LOD, static cache and "
                        "the frames that reused it, far updates and the updates they left out, "
                        "...), resident memory and live GL objects after the first frame and at "
                        "the end, GL error, triangles drawn of submitted")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from engine.commands._scene_args import scene_from_args
    from engine.formats.errors import GpuskinError
    from engine.viewer.window import Viewer, ViewerError, display_available, no_display_message

    for f in args.files:  # a missing file is the first thing to say
        if not Path(f).exists():
            raise GpuskinError(f"{f}: no such file")
    import math

    if args.frames is not None and args.frames < 1:
        raise GpuskinError(f"--frames: must be >= 1, got {args.frames}")
    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds > 0):
        raise GpuskinError(f"--seconds: must be a finite number > 0, got {args.seconds:g}")
    if args.fps_limit is not None and args.fps_limit < 0:
        raise GpuskinError(f"--fps-limit: must be >= 0 (0: none), got {args.fps_limit}")
    # Before loading: no point parsing a large scene only to fail on the window.
    if not display_available():
        raise ViewerError(no_display_message())
    scene = scene_from_args(args)
    from engine.pipeline.limits import check_memory, check_scene_memory, framebuffer_bytes

    check_scene_memory(scene)
    check_memory("--size", f"a {args.size[0]}x{args.size[1]} window",
                 framebuffer_bytes(args.size, 4))
    print("gpuskin view: H lists the keys", file=sys.stderr)
    with Viewer(scene, size=args.size, title="gpuskin view", fps_limit=args.fps_limit,
                screenshot_dir=args.screenshot_dir,
                out=sys.stderr if args.report else sys.stdout,  # --report: stdout is JSON
                lod=args.lod == "on",
                dynamic_resolution=args.dynamic_resolution,
                static_cache=args.static_cache == "on",
                far_updates=args.far_updates == "on") as viewer:
        viewer.run(args.frames, max_seconds=args.seconds)
        report = viewer.report()
    if args.report:
        report["gl_objects_left_at_close"] = viewer.leftover_gl_objects
        print(json.dumps(report, indent=2))
    seconds = report["seconds"]
    print(f"gpuskin view: {report['frames']} frames in {seconds:.1f} s", file=sys.stderr)
    return 0
