"""``gpuskin render``: headless rendering of a scene to a PNG, an MP4 or a GIF."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from engine.commands._scene_args import parse_size
from engine.formats.errors import GpuskinError

VIDEO = (".mp4", ".gif")
IMAGE = (".png", ".jpg", ".jpeg")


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
    frames.add_argument("--frames", type=_range, default=None, metavar="A:B",
                        help="render frames A to B-1 into a video")
    p.add_argument("--size", type=parse_size, default=(960, 540), metavar="WxH",
                   help="image size (default 960x540)")
    p.add_argument("--fps", type=float, default=None,
                   help="video frame rate (default: from the motion's frame time)")
    p.add_argument("--form", choices=("absolute", "incremental"), default="absolute",
                   help="deformation form (default absolute)")
    p.add_argument("--axes", action="store_true", help="draw the axes (X red, Y green, Z blue)")
    p.add_argument("--skeleton", action="store_true", help="draw the skeletons")
    p.add_argument("--samples", type=int, default=4, help="MSAA samples (default 4, 0 = off)")
    p.add_argument("--lod", choices=("on", "off"), default="off",
                   help="fewer triangles for far characters (default off: full detail)")
    p.set_defaults(func=run)


def _range(text: str) -> tuple[int, int]:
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


def _step_to(scene, frame: int) -> None:
    scene.rewind()
    for _ in range(frame):
        scene.next_frame()


def _frame_time(scene) -> float:
    times = [ch.player.motion.frame_time for ch in scene.characters]
    return min(times) if times else 1 / 30


def _framing(scene, renderer):
    """What the camera frames: the characters as posed now (ground planes and props
    would make them specks), or everything in a scene with no characters."""
    return renderer.current_bounds(statics=not scene.characters)


def run(args: argparse.Namespace) -> int:
    from engine.commands._scene_args import scene_from_args
    from engine.gpu.context import create_headless
    from engine.gpu.render import SceneRenderer

    out = Path(args.output)
    suffix = out.suffix.lower()
    if args.frames is not None and suffix not in VIDEO:
        raise GpuskinError(f"{out}: --frames writes a video: use .mp4 or .gif")
    if args.frames is None and suffix not in IMAGE:
        raise GpuskinError(f"{out}: one frame is written as .png or .jpg (or use --frames A:B)")
    if args.frame < 0:
        raise GpuskinError(f"--frame: must be >= 0, got {args.frame}")
    scene = scene_from_args(args)
    ctx = create_headless()
    try:
        renderer = SceneRenderer(ctx, scene, args.size, samples=args.samples,
                                 lod=args.lod == "on")
        try:
            renderer.show_axes = args.axes
            renderer.show_skeleton = args.skeleton
            if args.frames is None:
                _render_still(scene, renderer, args, out)
            else:
                _render_video(scene, renderer, args, out)
        finally:
            renderer.release()
    finally:
        ctx.release()
    return 0


def _render_still(scene, renderer, args, out: Path) -> None:
    from PIL import Image

    if args.form == "incremental":
        scene.rewind()
        renderer.update("incremental")
        for _ in range(args.frame):
            scene.next_frame()
            renderer.update("incremental")
    else:
        _step_to(scene, args.frame)
        renderer.update("absolute")
    if not renderer.apply_scene_view(scene):
        renderer.camera.frame_bounds(*_framing(scene, renderer))
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(renderer.render_image()).save(out)
    print(f"wrote {out} (frame {args.frame}, {renderer.size[0]}x{renderer.size[1]})",
          file=sys.stderr)


def _render_video(scene, renderer, args, out: Path) -> None:
    import imageio.v2 as imageio

    a, b = args.frames
    fps = args.fps or 1.0 / _frame_time(scene)
    if not fps > 0:
        raise GpuskinError(f"--fps: must be > 0, got {args.fps}")
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".gif":
        # GIF delays are whole hundredths of a second; imageio takes the duration in ms.
        writer = imageio.get_writer(out, mode="I", duration=1000.0 / fps, loop=0)
    else:
        writer = imageio.get_writer(out, fps=fps, codec="libx264", quality=8,
                                    macro_block_size=1, pixelformat="yuv420p")
    progress = Progress(b - a, f"render {out.name}")
    try:
        if args.form == "incremental":
            scene.rewind()
            renderer.update("incremental")
            for _ in range(a):
                scene.next_frame()
                renderer.update("incremental")
        else:
            _step_to(scene, a)
            renderer.update("absolute")
        if not renderer.apply_scene_view(scene):
            renderer.camera.frame_bounds(*_framing(scene, renderer))
        for i in range(a, b):
            if i > a:
                scene.next_frame()
            renderer.update(args.form)
            image = renderer.render_image()
            if out.suffix.lower() == ".mp4":  # yuv420p needs even sizes
                image = image[: image.shape[0] // 2 * 2, : image.shape[1] // 2 * 2]
            writer.append_data(image)
            progress(i - a + 1)
    finally:
        writer.close()
    print(f"wrote {out} (frames {a}:{b}, {fps:g} fps)", file=sys.stderr)
