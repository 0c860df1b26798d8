"""``gpuskin render``: headless rendering of a scene to a PNG, an MP4 or a GIF."""

from __future__ import annotations

import argparse
import sys
import time

from engine.commands._scene_args import parse_size, sample_count
from engine.pipeline.render import CAMERAS, IMAGE, VIDEO, RenderOptions, check_output
from engine.pipeline.render import step_to as _step_to  # noqa: F401  (tests pose with it)

__all__ = ["IMAGE", "VIDEO", "Progress", "register", "run"]


def register(subparsers) -> None:
    from engine.commands._scene_args import add_scene_arguments

    p = subparsers.add_parser(
        "render",
        help="render a frame (PNG) or a frame range (MP4, GIF) headless",
        description="Skin the scene with the compute pass and draw it offscreen; needs no "
                    "display (EGL).",
    )
    add_scene_arguments(p)
    p.add_argument("-o", "--output", required=True, metavar="OUT",
                   help="out.png for one frame, out.mp4 or out.gif for --frames")
    frames = p.add_mutually_exclusive_group()
    frames.add_argument("--frame", type=int, default=0, metavar="N",
                        help="the frame to render (default 0)")
    frames.add_argument("--frames", type=_range, default=None, metavar="A:B|all",
                        help="render frames A to B-1 into a video; all: the whole clip")
    p.add_argument("--clamp", action="store_true",
                   help="with --frames A:B: a clip shorter than B frames ends the video at "
                        "its last frame (default: an error)")
    p.add_argument("--size", type=parse_size, default=(960, 540), metavar="WxH",
                   help="image size (default 960x540)")
    p.add_argument("--fps", type=float, default=None,
                   help="video frame rate (default: from the motion's frame time)")
    p.add_argument("--form", choices=("absolute", "incremental"), default="absolute",
                   help="deformation form (default absolute)")
    p.add_argument("--axes", action="store_true", help="draw the axes (X red, Y green, Z blue)")
    p.add_argument("--skeleton", action="store_true", help="draw the skeletons")
    p.add_argument("--samples", type=sample_count, default=4,
                   help="MSAA samples: 0 (off), 1, 2, 4, 8 ... up to the driver's limit "
                        "(default 4)")
    p.add_argument("--lod", choices=("on", "off"), default="off",
                   help="fewer triangles for far characters (default off: full detail)")
    add_camera_arguments(p)
    p.set_defaults(func=run)


def add_camera_arguments(p: argparse.ArgumentParser) -> None:
    """``--camera``, ``--eye``, ``--target`` (``render`` and ``batch render``)."""
    p.add_argument("--camera", choices=CAMERAS, default=None,
                   help="path: frame the whole path the characters walk over the frames "
                        "(the default, as the viewer does); follow: move with them, keeping "
                        "the first frame's view; fixed: frame the first frame and stay. A "
                        "scene file's [camera] is used when this is not given")
    p.add_argument("--eye", type=_point, default=None, metavar="X,Y,Z",
                   help="an explicit camera position (world units), with --target")
    p.add_argument("--target", type=_point, default=None, metavar="X,Y,Z",
                   help="the point the explicit camera looks at, with --eye")


def _point(text: str) -> tuple[float, float, float]:
    """``X,Y,Z`` -> three finite floats (an argparse ``type=``)."""
    import math

    try:
        x, y, z = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z, e.g. 0,1.5,6, got {text!r}"
                                         ) from None
    if not all(math.isfinite(v) and abs(v) <= 1e9 for v in (x, y, z)):
        raise argparse.ArgumentTypeError(f"expected finite numbers up to 1e9, got {text!r}")
    return x, y, z


def _range(text: str) -> tuple[int, int] | str:
    """``A:B`` -> (a, b) with 0 <= a < b, or ``all`` (an argparse ``type=``)."""
    if text.strip().lower() == "all":
        return "all"
    try:
        a, b = (int(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected A:B, e.g. 0:120, got {text!r}") from None
    if a < 0 or b <= a:
        raise argparse.ArgumentTypeError(f"need 0 <= A < B, got {text!r}")
    return a, b


class Progress:
    """A one-line text progress bar on stderr (redrawn in place on a terminal)."""

    def __init__(self, total: int, label: str, stream=None) -> None:
        self.total, self.label = max(total, 1), label
        self.stream = stream or sys.stderr
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self.start = time.perf_counter()
        self._last = -1

    def __call__(self, done: int, total: int | None = None) -> None:
        total = total or self.total
        percent = int(100 * done / max(total, 1))
        if not self.tty and percent // 10 == self._last // 10 and done != total:
            return
        self._last = percent
        width = 30
        fill = int(width * done / max(total, 1))
        rate = done / max(time.perf_counter() - self.start, 1e-9)
        line = (f"{self.label} [{'#' * fill}{'.' * (width - fill)}] {done}/{total} "
                f"{rate:.1f}/s")
        self.stream.write(("\r" + line) if self.tty else line + "\n")
        if self.tty and done == total:
            self.stream.write("\n")
        self.stream.flush()


def options_from_args(args: argparse.Namespace) -> RenderOptions:
    """The :class:`~engine.pipeline.render.RenderOptions` of ``render``'s arguments."""
    return RenderOptions(size=tuple(args.size), frame=args.frame, frames=args.frames,
                         clamp=args.clamp, fps=args.fps, form=args.form, samples=args.samples,
                         lod=args.lod == "on", axes=args.axes, skeleton=args.skeleton,
                         camera=args.camera, eye=args.eye, target=args.target)


def run(args: argparse.Namespace) -> int:
    from engine.commands._scene_args import scene_from_args
    from engine.gpu.context import create_headless
    from engine.outputs import check_target
    from engine.pipeline.render import frame_range, render_scene

    options = options_from_args(args)
    out = check_output(args.output, options)
    check_target(out)  # before loading and rendering: fail in a second, not an hour
    scene = scene_from_args(args)
    progress = None
    if options.frames is not None:
        a, b = frame_range(scene, options.frames, clamp=options.clamp)
        progress = Progress(b - a, f"render {out.name}")
    ctx = create_headless()
    try:
        figures = render_scene(ctx, scene, out, options, progress)
    finally:
        ctx.release()
    if options.frames is None:
        print(f"wrote {out} (frame {options.frame}, {figures['size'][0]}x{figures['size'][1]})",
              file=sys.stderr)
    else:
        a, b = figures["frames"]
        note = "" if figures["kept"] == b - a else (f", {figures['kept']} kept for GIF "
                                                    "delays of >= 2 cs")
        print(f"wrote {out} (frames {a}:{b}, {figures['fps']:g} fps{note})", file=sys.stderr)
    return 0
