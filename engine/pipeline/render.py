"""Rendering a scene headless: one frame to a PNG/JPEG, a frame range to an MP4/GIF
(``gpuskin render``, ``gpuskin batch render``).

Frame ``N`` is the scene as the viewer shows it at time ``N`` times the frame time
(:class:`Clock`): every player starts where it started when loaded (its ``phase``)
and advances by the frame time times its ``speed``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from engine.formats.errors import GpuskinError
from engine.skinning.palette import Form

if TYPE_CHECKING:
    import moderngl

    from engine.gpu.render import SceneRenderer
    from engine.scene import Scene

#: What a frame range is written as, and one frame.
VIDEO = (".mp4", ".gif")
IMAGE = (".png", ".jpg", ".jpeg")
#: The deformation forms ``render`` takes.
FORMS = ("absolute", "incremental")


@dataclass
class RenderOptions:
    """How :func:`render_scene` draws.

    Attributes:
        size: (width, height) pixels.
        frame: the frame of a still image.
        frames: ``(a, b)``: frames a to b-1 into a video (None: a still).
        fps: the video's rate (None: from the scene's frame time).
        form: ``absolute`` or ``incremental``.
        samples: MSAA samples (0: off).
        lod: fewer triangles for far characters.
        axes, skeleton: draw the axes, the skeletons.
    """

    size: tuple[int, int] = (960, 540)
    frame: int = 0
    frames: tuple[int, int] | None = None
    fps: float | None = None
    form: Form = "absolute"
    samples: int = 4
    lod: bool = False
    axes: bool = False
    skeleton: bool = False


def check_output(out: str | Path, options: RenderOptions) -> Path:
    """The output's suffix must suit a still or a video; the options their ranges."""
    out = Path(out)
    suffix = out.suffix.lower()
    if options.frames is not None and suffix not in VIDEO:
        raise GpuskinError(f"{out}: --frames writes a video: use .mp4 or .gif")
    if options.frames is None and suffix not in IMAGE:
        raise GpuskinError(f"{out}: one frame is written as .png or .jpg (or use --frames A:B)")
    if options.frame < 0:
        raise GpuskinError(f"--frame: must be >= 0, got {options.frame}")
    if options.fps is not None and not (math.isfinite(options.fps) and 0 < options.fps <= 1e6):
        raise GpuskinError(f"--fps: must be a finite number > 0 and <= 1e6, got "
                           f"{options.fps:g}")
    if options.form not in FORMS:
        raise GpuskinError(f"--form: expected one of {', '.join(FORMS)}, got {options.form!r}")
    return out


def frame_time(scene: Scene) -> float:
    """The scene's frame time: its fastest motion's (1/30 s with no characters)."""
    times = [ch.player.motion.frame_time for ch in scene.characters]
    return min(times) if times else 1 / 30


def clip_frames(scene: Scene) -> int:
    """Frames of the scene's clip at its frame time (:func:`frame_time`): the longest
    character's first animation, at that character's speed (1 with no characters)."""
    ft = frame_time(scene)
    lengths = [1]
    for ch in scene.characters:
        m = ch.player.motion
        speed = abs(ch.player.speed) or 1.0
        lengths.append(max(1, round(m.num_frames * m.frame_time / (speed * ft))))
    return max(lengths)


def check_frames(scene: Scene, first: int, stop: int, option: str) -> None:
    """``first .. stop - 1`` must lie in the clip: else a GpuskinError with its length."""
    n = clip_frames(scene)
    if stop > n:
        what = f"frame {first}" if stop == first + 1 else f"frames {first}:{stop}"
        raise GpuskinError(f"{option}: {what} beyond the clip, which has {n} frames "
                           f"(0 to {n - 1})")


def step_to(scene: Scene, frame: int) -> None:
    """Every player at frame ``frame`` of its clip counted from the clip's start (the
    motions' own numbering, as ``gpuskin bake`` counts; ``phase`` and ``speed`` not
    applied: :class:`Clock` is how ``render`` poses a scene)."""
    scene.rewind()
    for _ in range(frame):
        scene.next_frame()


class Clock:
    """Puts the scene at frame N the way the viewer does at time N * frame time: every
    player starts where it started when loaded (its ``phase``) and advances by the
    frame time (times its ``speed``)."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.start = [ch.player.time for ch in scene.characters]
        self.dt = frame_time(scene)

    def restart(self) -> None:
        for ch, t in zip(self.scene.characters, self.start, strict=True):
            ch.player.rewind()
            ch.player.time = t

    def step(self) -> None:
        self.scene.advance(self.dt)


def go_to(clock: Clock, renderer: SceneRenderer, frame: int, form: Form) -> None:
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


def aim(scene: Scene, renderer: SceneRenderer) -> None:
    """The camera a scene file gives, else one framing the characters as posed now
    (ground planes and props would make them specks), or everything in a scene with
    no characters."""
    if not renderer.apply_scene_view(scene):
        renderer.camera.frame_bounds(*renderer.current_bounds(statics=not scene.characters))


def render_still(scene: Scene, renderer: SceneRenderer, options: RenderOptions,
                 out: Path) -> dict[str, Any]:
    """Frame ``options.frame`` to ``out`` (written to a temporary name, then renamed)."""
    from engine.outputs import save_image

    go_to(Clock(scene), renderer, options.frame, options.form)
    aim(scene, renderer)
    save_image(out, renderer.render_image())
    return {"output": str(out), "size": list(renderer.size), "frame": options.frame}


def render_video(scene: Scene, renderer: SceneRenderer, options: RenderOptions, out: Path,
                 progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Frames ``options.frames`` to an MP4 or GIF ``out`` (temporary name, renamed).

    Returns the figures: output, size, frames, fps, and for a GIF the frames kept
    (its delays are whole centiseconds of at least 2)."""
    from engine.outputs import GifStream, safe_output, write_mp4

    assert options.frames is not None
    a, b = options.frames
    clock = Clock(scene)
    fps = options.fps or 1.0 / clock.dt
    gif = out.suffix.lower() == ".gif"
    width, height = renderer.size
    if not gif:  # yuv420p needs even sizes
        width, height = width // 2 * 2, height // 2 * 2

    def frames() -> Iterator[int]:
        go_to(clock, renderer, a, options.form)
        aim(scene, renderer)
        for i in range(a, b):
            if i > a:
                clock.step()
                renderer.update(options.form)
            yield i - a
            if progress is not None:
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
    return {"output": str(out), "size": list(renderer.size), "frames": [a, b], "fps": fps,
            "kept": kept}


def render_scene(ctx: moderngl.Context, scene: Scene, out: str | Path,
                 options: RenderOptions,
                 progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Render ``scene`` to ``out`` on ``ctx`` as ``options`` say (a still, or a video of
    ``options.frames``); returns the figures of :func:`render_still` or
    :func:`render_video`. The frames must lie in the clip (:func:`check_frames`)."""
    from engine.gpu.render import SceneRenderer

    path = check_output(out, options)
    if options.frames is None:
        check_frames(scene, options.frame, options.frame + 1, "--frame")
    else:
        check_frames(scene, *options.frames, "--frames")
    renderer = SceneRenderer(ctx, scene, options.size, samples=options.samples,
                             lod=options.lod)
    try:
        renderer.show_axes = options.axes
        renderer.show_skeleton = options.skeleton
        if options.frames is None:
            return render_still(scene, renderer, options, path)
        return render_video(scene, renderer, options, path, progress)
    finally:
        renderer.release()
