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
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from engine.formats.errors import GpuskinError
from engine.skinning.palette import Form

if TYPE_CHECKING:
    import moderngl
    import numpy as np

    from engine.gpu.render import SceneRenderer
    from engine.scene import Scene

#: What a frame range is written as, and one frame.
VIDEO = (".mp4", ".gif")
IMAGE = (".png", ".jpg", ".jpeg")
#: The fastest video rate ``--fps`` takes, and a GIF's slowest (its delays are
#: 16-bit centiseconds: at most 655.35 s a frame).
MAX_FPS = 1000.0
MIN_GIF_FPS = 100 / 65535
#: The deformation forms ``render`` takes.
FORMS = ("absolute", "incremental")
#: How a clip's camera moves: ``path`` frames the whole path the characters walk
#: over the clip (as the viewer does), ``follow`` keeps its offset to them frame by
#: frame, ``fixed`` frames them as posed on the first frame and stays.
CAMERAS = ("path", "follow", "fixed")
#: The most frames :func:`path_bounds` poses to find the path (evenly spaced).
PATH_SAMPLES = 240


@dataclass
class RenderOptions:
    """How :func:`render_scene` draws.

    Attributes:
        size: (width, height) pixels.
        frame: the frame of a still image.
        frames: ``(a, b)``: frames a to b-1 into a video; ``"all"``: the whole clip;
            None: a still.
        clamp: a range running past the clip ends with the clip (else an error).
        fps: the video's rate (None: from the scene's frame time).
        form: ``absolute`` or ``incremental``.
        samples: MSAA samples (0: off).
        lod: fewer triangles for far characters.
        axes, skeleton: draw the axes, the skeletons.
        camera: one of :data:`CAMERAS`, or None: a scene file's ``[camera]`` where it
            has one, else ``path``.
        eye, target: an explicit camera (world units), both or neither; it wins over
            ``camera`` and the scene file's.
    """

    size: tuple[int, int] = (960, 540)
    frame: int = 0
    frames: tuple[int, int] | Literal["all"] | None = None
    clamp: bool = False
    fps: float | None = None
    form: Form = "absolute"
    samples: int = 4
    lod: bool = False
    axes: bool = False
    skeleton: bool = False
    camera: str | None = None
    eye: tuple[float, float, float] | None = None
    target: tuple[float, float, float] | None = None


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
    if options.fps is not None:
        if not (math.isfinite(options.fps) and 0 < options.fps <= MAX_FPS):
            raise GpuskinError(f"--fps: must be a finite number > 0 and <= {MAX_FPS:g}, got "
                               f"{options.fps:g}")
        if suffix == ".gif" and options.fps < MIN_GIF_FPS:
            raise GpuskinError(f"--fps: a GIF frame lasts at most 655.35 s, so a GIF's rate "
                               f"must be >= {MIN_GIF_FPS:.3g} fps, got {options.fps:g}")
    if options.form not in FORMS:
        raise GpuskinError(f"--form: expected one of {', '.join(FORMS)}, got {options.form!r}")
    if options.camera is not None and options.camera not in CAMERAS:
        raise GpuskinError(f"--camera: expected one of {', '.join(CAMERAS)}, got "
                           f"{options.camera!r}")
    if (options.eye is None) != (options.target is None):
        raise GpuskinError("--eye and --target: give both (or neither)")
    if options.eye is not None and options.target is not None:
        for name, v in (("--eye", options.eye), ("--target", options.target)):
            if len(v) != 3 or not all(math.isfinite(x) and abs(x) <= 1e9 for x in v):
                raise GpuskinError(f"{name}: expected three finite numbers X,Y,Z, got {v}")
        if max(abs(a - b) for a, b in zip(options.eye, options.target, strict=True)) == 0:
            raise GpuskinError("--eye and --target: must be different points")
    return out


def _simplest_between(lo: Fraction, hi: Fraction) -> Fraction:
    """The fraction of smallest denominator in ``[lo, hi]`` (0 < lo <= hi)."""
    whole = math.floor(lo)
    if whole == lo or whole + 1 <= hi:
        return Fraction(whole if whole == lo else whole + 1)
    # lo and hi share their integer part: recurse on the reciprocals of the rests
    return whole + 1 / _simplest_between(1 / (hi - whole), 1 / (lo - whole))


def video_rate(fps: float | None, frame_time: float) -> Fraction:
    """A video's exact frame rate: ``fps`` as written (``29.97`` is 2997/100), or else
    the simplest rate whose frame time rounds to ``frame_time`` as the file wrote it:
    a BVH's ``Frame Time: 0.008333`` is 120 fps, not 1/0.008333 = 120.0048 (which
    ffmpeg would store as 750003/6250); ``0.041708`` is 24000/1001."""
    if fps is not None:
        return Fraction(repr(float(fps))).limit_denominator(1_000_000)
    text = repr(float(frame_time))
    if "e" in text or "." not in text:
        return (1 / Fraction(text)).limit_denominator(1_000_000)
    # Frame times are written to at least 6 decimals (0.008333, 0.0333333); a shorter
    # one (0.01) is exact to that many.
    ft = Fraction(text)
    # (and a computed one, 1/7 in float, is within 1e-12 of what was meant)
    half_ulp = max(Fraction(1, 2 * 10 ** max(len(text.split(".")[1]), 6)),
                   ft / 10 ** 12)
    if ft - half_ulp <= 0:
        return (1 / ft).limit_denominator(1_000_000)
    lo, hi = 1 / (ft + half_ulp), 1 / (ft - half_ulp)
    best = _simplest_between(lo, hi)
    if best.denominator > 1:  # not a whole rate: an NTSC one (24000/1001 ...) if it fits
        for ntsc in (Fraction(k * 1000, 1001) for k in (24, 30, 48, 60, 120, 240)):
            if lo <= ntsc <= hi:
                return ntsc
    return best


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


def frame_range(scene: Scene, frames: tuple[int, int] | Literal["all"], *,
                clamp: bool = False, option: str = "--frames") -> tuple[int, int]:
    """The frames ``a .. b - 1`` a video renders: ``"all"`` is the whole clip; with
    ``clamp`` a range past the clip's end stops at it (one that starts past it is
    still an error); else it must lie in the clip (:func:`check_frames`)."""
    n = clip_frames(scene)
    if frames == "all":
        return 0, n
    a, b = int(frames[0]), int(frames[1])
    if clamp and a < n:
        return a, min(b, n)
    check_frames(scene, a, b, option)
    return a, b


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


def _roots(scene: Scene) -> np.ndarray:
    """(C, 3) float64 world position of each character's root joint as posed now."""
    import numpy as np

    out = np.zeros((len(scene.characters), 3))
    for i, ch in enumerate(scene.characters):
        w = ch.world_matrices()
        if len(w):
            out[i] = (np.asarray(ch.G, np.float64) @ w[0][:, 3])[:3]
    return out


def path_bounds(scene: Scene, renderer: SceneRenderer, clock: Clock, first: int,
                stop: int) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) world box holding every character over frames ``first .. stop - 1``:
    the characters' box as posed at ``first`` (read back from the renderer), made
    round about the vertical axis (a body turns as it goes), swept along the path
    of each character's root joint (posed at up to :data:`PATH_SAMPLES` frames).
    Leaves the scene posed at ``first``."""
    import numpy as np

    lo, hi = renderer.current_bounds(statics=False)
    centre, half = (lo + hi) / 2.0, (hi - lo) / 2.0
    r = float(np.hypot(half[0], half[2]))
    lo = centre - np.array([r, half[1], r])
    hi = centre + np.array([r, half[1], r])
    wanted = set(np.linspace(first, stop - 1, min(PATH_SAMPLES, stop - first)).astype(int))
    clock.restart()
    for _ in range(first):
        clock.step()
    start = _roots(scene)
    shift_lo = shift_hi = np.zeros(3)
    for f in range(first, stop):
        if f > first:
            clock.step()
        if f in wanted and len(start):
            d = _roots(scene) - start
            shift_lo = np.minimum(shift_lo, d.min(axis=0))
            shift_hi = np.maximum(shift_hi, d.max(axis=0))
    clock.restart()
    for _ in range(first):
        clock.step()
    return lo + shift_lo, hi + shift_hi


class Aim:
    """Where the camera looks, frame by frame, as :class:`RenderOptions` say."""

    def __init__(self, scene: Scene, renderer: SceneRenderer, options: RenderOptions,
                 clock: Clock, first: int, stop: int) -> None:
        """Aim the camera for frames ``first .. stop - 1``, the scene posed at ``first``
        and skinned (the scene is left so)."""
        import numpy as np

        self.scene, self.renderer = scene, renderer
        self.follow = False
        cam = renderer.camera
        if options.eye is not None and options.target is not None:
            renderer.apply_scene_view(scene)  # the scene file's light, if any
            cam.look_at(options.eye, options.target)
            lo, hi = renderer.current_bounds(statics=True)
            radius = max(float(np.linalg.norm(hi - lo)) / 2.0, 1e-3)
            dist = cam.distance
            cam.near = max(dist * 1e-3, 1e-4)
            cam.far = dist + float(np.linalg.norm(np.asarray(options.eye) - (lo + hi) / 2))
            cam.far += radius * 4.0
            return
        mode = options.camera
        if mode is None:
            if renderer.apply_scene_view(scene):  # a scene file's [camera]
                return
            mode = "path"
        else:
            renderer.apply_scene_view(scene)  # the light; the camera is ours
        if not scene.characters:  # nothing moves: frame everything
            cam.frame_bounds(*renderer.current_bounds(statics=True))
            return
        if mode == "path" and stop - first > 1:
            cam.frame_bounds(*path_bounds(scene, renderer, clock, first, stop))
            return
        cam.frame_bounds(*renderer.current_bounds(statics=False))
        if mode == "follow":
            self.follow = True
            self.start = _roots(scene).mean(axis=0)
            self.eye, self.target = cam.eye.copy(), cam.target.copy()

    def update(self) -> None:
        """After the scene moved on a frame: keep the camera's offset to the
        characters' roots (``follow``); the other modes stay where they are."""
        if not self.follow:
            return
        d = _roots(self.scene).mean(axis=0) - self.start
        self.renderer.camera.look_at(self.eye + d, self.target + d)


def render_still(scene: Scene, renderer: SceneRenderer, options: RenderOptions,
                 out: Path) -> dict[str, Any]:
    """Frame ``options.frame`` to ``out`` (written to a temporary name, then renamed)."""
    from engine.outputs import save_image

    clock = Clock(scene)
    go_to(clock, renderer, options.frame, options.form)
    Aim(scene, renderer, options, clock, options.frame, options.frame + 1)
    save_image(out, renderer.render_image())
    return {"output": str(out), "size": list(renderer.size), "frame": options.frame}


def render_video(scene: Scene, renderer: SceneRenderer, options: RenderOptions, out: Path,
                 progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Frames ``options.frames`` to an MP4 or GIF ``out`` (temporary name, renamed).

    Returns the figures: output, size, frames, fps, and for a GIF the frames kept
    (its delays are whole centiseconds of at least 2)."""
    from engine.outputs import GifStream, safe_output, write_mp4

    assert options.frames is not None
    a, b = frame_range(scene, options.frames, clamp=options.clamp)
    clock = Clock(scene)
    rate = video_rate(options.fps, clock.dt)
    fps = float(rate)
    gif = out.suffix.lower() == ".gif"
    width, height = renderer.size
    if not gif:  # yuv420p needs even sizes
        width, height = width // 2 * 2, height // 2 * 2

    def frames() -> Iterator[int]:
        go_to(clock, renderer, a, options.form)
        aim = Aim(scene, renderer, options, clock, a, b)
        for i in range(a, b):
            if i > a:
                clock.step()
                renderer.update(options.form)
                aim.update()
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
            write_mp4(tmp, out, rate, ((renderer.render_image()[:height, :width])
                                       for _ in frames()))
            kept = b - a
    return {"output": str(out), "size": list(renderer.size), "frames": [a, b], "fps": fps,
            "rate": str(rate), "kept": kept}


def render_scene(ctx: moderngl.Context, scene: Scene, out: str | Path,
                 options: RenderOptions,
                 progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Render ``scene`` to ``out`` on ``ctx`` as ``options`` say (a still, or a video of
    ``options.frames``); returns the figures of :func:`render_still` or
    :func:`render_video`. The frames must lie in the clip (:func:`check_frames`)."""
    import moderngl

    from engine.gpu.render import SceneRenderer

    path = check_output(out, options)
    if options.frames is None:
        check_frames(scene, options.frame, options.frame + 1, "--frame")
    else:
        frame_range(scene, options.frames, clamp=options.clamp)  # before any GL work
    from engine.pipeline.limits import check_framebuffer, check_scene_memory

    check_framebuffer(ctx, options.size, options.samples)
    check_scene_memory(scene)
    try:
        renderer = SceneRenderer(ctx, scene, options.size, samples=options.samples,
                                 lod=options.lod)
    except moderngl.Error as exc:  # what the driver refuses beyond its stated limits
        w, h = options.size
        raise GpuskinError(f"--size {w}x{h} --samples {options.samples}: the driver cannot "
                           f"make this framebuffer ({exc})") from None
    try:
        renderer.show_axes = options.axes
        renderer.show_skeleton = options.skeleton
        if options.frames is None:
            return render_still(scene, renderer, options, path)
        return render_video(scene, renderer, options, path, progress)
    finally:
        renderer.release()
