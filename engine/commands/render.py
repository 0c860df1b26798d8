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
    """Every player at frame ``frame`` of its clip counted from the clip's start (the
    motions' own numbering, as ``gpuskin bake`` counts; ``phase`` and ``speed`` not
    applied: :class:`_Clock` is how ``render`` poses a scene)."""
    scene.rewind()
    for _ in range(frame):
        scene.next_frame()


def _frame_time(scene) -> float:
    times = [ch.player.motion.frame_time for ch in scene.characters]
    return min(times) if times else 1 / 30


def clip_frames(scene) -> int:
    """Frames of the scene's clip at its frame time (:func:`_frame_time`): the longest
    character's first animation, at that character's speed (1 with no characters)."""
    ft = _frame_time(scene)
    lengths = [1]
    for ch in scene.characters:
        m = ch.player.motion
        speed = abs(ch.player.speed) or 1.0
        lengths.append(max(1, round(m.num_frames * m.frame_time / (speed * ft))))
    return max(lengths)


def check_frames(scene, first: int, stop: int, option: str) -> None:
    """``first .. stop - 1`` must lie in the clip: else a GpuskinError with its length."""
    n = clip_frames(scene)
    if stop > n:
        what = f"frame {first}" if stop == first + 1 else f"frames {first}:{stop}"
        raise GpuskinError(f"{option}: {what} beyond the clip, which has {n} frames "
                           f"(0 to {n - 1})")


class _Clock:
    """Puts the scene at frame N the way the viewer does at time N * frame time: every
    player starts where it started when loaded (its ``phase``) and advances by the
    frame time (times its ``speed``)."""

    def __init__(self, scene) -> None:
        self.scene = scene
        self.start = [ch.player.time for ch in scene.characters]
        self.dt = _frame_time(scene)

    def restart(self) -> None:
        for ch, t in zip(self.scene.characters, self.start, strict=True):
            ch.player.rewind()
            ch.player.time = t

    def step(self) -> None:
        self.scene.advance(self.dt)


def _go_to(clock: _Clock, renderer, frame: int, form: str) -> None:
    """Pose the scene at ``frame`` and skin it (the incremental form frame by frame)."""
    clock.restart()
    if form == "incremental":
        renderer.update("incremental")  # a fresh renderer starts from the rest pose
        for _ in range(frame):
            clock.step()
            renderer.update("incremental")
    else:
        for _ in range(frame):
            clock.step()
        renderer.update("absolute")


def _framing(scene, renderer):
    """What the camera frames: the characters as posed now (ground planes and props
    would make them specks), or everything in a scene with no characters."""
    return renderer.current_bounds(statics=not scene.characters)


def run(args: argparse.Namespace) -> int:
    from engine.commands._scene_args import scene_from_args
    from engine.gpu.context import create_headless
    from engine.gpu.render import SceneRenderer
    from engine.outputs import check_target

    out = Path(args.output)
    suffix = out.suffix.lower()
    if args.frames is not None and suffix not in VIDEO:
        raise GpuskinError(f"{out}: --frames writes a video: use .mp4 or .gif")
    if args.frames is None and suffix not in IMAGE:
        raise GpuskinError(f"{out}: one frame is written as .png or .jpg (or use --frames A:B)")
    if args.frame < 0:
        raise GpuskinError(f"--frame: must be >= 0, got {args.frame}")
    if args.fps is not None and not args.fps > 0:
        raise GpuskinError(f"--fps: must be > 0, got {args.fps:g}")
    check_target(out)  # before loading and rendering: fail in a second, not an hour
    scene = scene_from_args(args)
    if args.frames is None:
        check_frames(scene, args.frame, args.frame + 1, "--frame")
    else:
        check_frames(scene, *args.frames, "--frames")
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
    from engine.outputs import save_image

    _go_to(_Clock(scene), renderer, args.frame, args.form)
    if not renderer.apply_scene_view(scene):
        renderer.camera.frame_bounds(*_framing(scene, renderer))
    save_image(out, renderer.render_image())
    print(f"wrote {out} (frame {args.frame}, {renderer.size[0]}x{renderer.size[1]})",
          file=sys.stderr)


def _render_video(scene, renderer, args, out: Path) -> None:
    from engine.outputs import GifStream, safe_output, write_mp4

    a, b = args.frames
    clock = _Clock(scene)
    fps = args.fps or 1.0 / clock.dt
    gif = out.suffix.lower() == ".gif"
    progress = Progress(b - a, f"render {out.name}")
    width, height = renderer.size
    if not gif:  # yuv420p needs even sizes
        width, height = width // 2 * 2, height // 2 * 2

    def frames():
        _go_to(clock, renderer, a, args.form)
        if not renderer.apply_scene_view(scene):
            renderer.camera.frame_bounds(*_framing(scene, renderer))
        for i in range(a, b):
            if i > a:
                clock.step()
                renderer.update(args.form)
            yield i - a
            progress(i - a + 1)

    with safe_output(out) as tmp:
        if gif:
            with open(tmp, "wb") as f:
                stream = GifStream(f, (width, height), b - a, fps)
                for k in frames():
                    if stream.wants(k):
                        stream.add(k, renderer.render_image())
                stream.close()
            kept = stream.frames_written
        else:
            write_mp4(tmp, out, fps, ((renderer.render_image()[:height, :width])
                                       for _ in frames()))
            kept = b - a
    note = "" if kept == b - a else f", {kept} kept for GIF delays of >= 2 cs"
    print(f"wrote {out} (frames {a}:{b}, {fps:g} fps{note})", file=sys.stderr)
