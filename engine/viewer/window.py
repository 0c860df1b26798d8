"""The desktop viewer: a glfw window with a GL 4.3 core context playing a scene.

One frame of :meth:`Viewer.step`::

    poll events -> controls change the ViewerState -> carry out its requests
    -> push the state into the renderer -> advance the scene by dt
    -> skin (compute pass, or numpy) -> draw -> HUD -> swap -> sleep to the FPS limit

A frame whose keys set the pose directly (rewind, next frame, rest pose, next
animation) does not advance, so that pose is what it shows.

``dt`` is wall time in the real loop; tests pass ``fixed_dt`` (and may pass
their own ``clock``/``sleep``), so a run of N frames is reproducible.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from collections.abc import Callable, Iterable
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import glfw
import numpy as np

from engine.formats.errors import GpuskinError
from engine.viewer.controls import (
    CROSSFADE_SECONDS,
    HELP,
    Controls,
    Request,
    ViewerState,
    help_text,
)
from engine.viewer.diagnostics import live_gl_objects, resident_memory
from engine.viewer.dynres import DynamicResolution
from engine.viewer.egl_current import SuspendedEGL
from engine.viewer.timing import FpsMeter, FrameLimiter

if TYPE_CHECKING:
    import moderngl

    from engine.gpu.render import SceneRenderer
    from engine.viewer.overlay import TextOverlay

log = logging.getLogger(__name__)

#: glfw key codes -> the names :meth:`Controls.key` takes.
KEY_NAMES: dict[int, str] = {
    glfw.KEY_PAGE_UP: "page_up",
    glfw.KEY_PAGE_DOWN: "page_down",
    glfw.KEY_HOME: "home",
    glfw.KEY_INSERT: "insert",
    glfw.KEY_SPACE: "space",
    glfw.KEY_RIGHT: "right",
    glfw.KEY_TAB: "tab",
    glfw.KEY_ESCAPE: "escape",
    glfw.KEY_F12: "f12",
    glfw.KEY_0: "0",
    glfw.KEY_KP_0: "0",
    **{getattr(glfw, f"KEY_{c}"): c.lower() for c in "AFGHKNPQRSW"},
}

#: The most animation time one frame may advance in the real loop, seconds.
MAX_DT = 0.25

#: Keys that act again while held (auto-repeat); toggles act once per press.
REPEATING = frozenset({"page_up", "page_down", "home", "insert", "right", "n"})

BUTTON_NAMES: dict[int, str] = {
    glfw.MOUSE_BUTTON_LEFT: "left",
    glfw.MOUSE_BUTTON_RIGHT: "right",
    glfw.MOUSE_BUTTON_MIDDLE: "middle",
}

#: An event for ``event_script``: ("key", name, mods), ("press", button, mods),
#: ("release", button), ("move", x, y), ("scroll", dy) or ("resize", w, h).
Event = tuple


def _count(n: int) -> str:
    """A triangle count for the title: 830, 83.1k, 1.04M."""
    if n >= 1_000_000:
        return f"{n / 1e6:.2f}M"
    if n >= 10_000:
        return f"{n / 1e3:.0f}k"
    if n >= 1000:
        return f"{n / 1e3:.1f}k"
    return str(n)


class ViewerError(GpuskinError):
    """The viewer cannot start (no display, no GL 4.3 window)."""


_last_glfw_error: list[str] = []


def _on_glfw_error(code: int, description: str | bytes) -> None:
    text = description.decode(errors="replace") if isinstance(description, bytes) else description
    _last_glfw_error[:] = [f"{text} (glfw error {code:#x})"]
    log.debug("glfw: %s", _last_glfw_error[0])


def _init_glfw() -> bool:
    glfw.set_error_callback(_on_glfw_error)
    _last_glfw_error.clear()
    return bool(glfw.init())


def display_available() -> bool:
    """Whether a window can be opened here (an X11 or Wayland display glfw can reach).

    Cheap: initialises and terminates glfw, opens no window. Do not call it while
    a :class:`Viewer` is open.
    """
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return False
    ok = _init_glfw()
    glfw.terminate()
    return ok


def no_display_message() -> str:
    """One line saying why no window can be opened, and what to use instead."""
    why = _last_glfw_error[0] if _last_glfw_error else "no DISPLAY or WAYLAND_DISPLAY is set"
    return (f"no display to open a window on ({why}); "
            f"`gpuskin render` draws the same scene to a PNG or a video without one")


class Viewer:
    """A window playing ``scene``; use as a context manager or call :meth:`close`.

    Args:
        scene: an :class:`engine.scene.Scene`.
        size: the window's size in screen coordinates (width, height).
        title: the window title's prefix; the status line follows it.
        fps_limit: the starting frame-rate limit (0 = none).
        fixed_dt: seconds of animation per frame; None = wall time between frames.
        clock, sleep: the time source and sleep used for pacing and the FPS meter.
        screenshot_dir: where ``S`` / ``F12`` write PNGs.
        lod: draw far characters with fewer triangles (see :mod:`engine.gpu.lod`).
        dynamic_resolution: when a frame misses the FPS limit's budget (60 fps when
            unlimited), draw the next ones smaller and scale them up; the title
            shows the scale while it is below 1.
        static_cache: keep the static models' picture while the view and the light
            stand still and draw only what moves over it (the same pixels).
        far_updates: re-pose and re-skin characters that are small on screen every
            2nd or 4th frame, staggered (see ``SceneRenderer.far_updates``).
        out: where ``H`` prints the key list and screenshots their paths (the
            CLI passes stdout); None prints nothing.
    """

    def __init__(
        self,
        scene,
        *,
        size: tuple[int, int] = (1280, 720),
        title: str = "gpuskin",
        fps_limit: int | None = None,
        fixed_dt: float | None = None,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
        screenshot_dir: str | os.PathLike = ".",
        out: TextIO | None = None,
        lod: bool = True,
        dynamic_resolution: bool = False,
        static_cache: bool = True,
        far_updates: bool = True,
    ) -> None:
        if len(size) != 2 or min(size) <= 0:
            raise ValueError(f"size must be (width, height) > 0, got {size!r}")
        self.scene = scene
        self.title = title
        self.fixed_dt = fixed_dt
        self.screenshot_dir = Path(screenshot_dir)
        self.out = out
        self.frames = 0
        self.lod = bool(lod)
        self.static_cache = bool(static_cache)
        self.far_updates = bool(far_updates)
        self._cached_frames = 0
        self._first_frame_end = 0.0
        self.dynamic = DynamicResolution() if dynamic_resolution else None
        self._rss_start = resident_memory()
        self._gl_objects_start: dict[str, int] = {}
        self._started = clock()
        self.screenshots: list[Path] = []
        self._clock = clock
        self._limiter = FrameLimiter(clock, sleep)
        self._meter = FpsMeter(clock)
        self._last_time: float | None = None
        self._show_help = False
        self._pending_after_draw: list[Request] = []
        self._glfw_up = False
        self._egl: SuspendedEGL | None = None
        self._window: Any = None  # a glfw window handle (ctypes pointer)
        self._fb_size = (0, 0)
        self._ctx: moderngl.Context | None = None
        self._renderer: SceneRenderer | None = None
        self._overlay: TextOverlay | None = None
        self._status = ""
        self._status_shown = ""
        self._status_key: tuple | None = None
        self.leftover_gl_objects: dict[str, int] = {}
        try:
            self._open(size)
        except BaseException:
            self.close()
            raise
        state = ViewerState(
            camera=self._r.camera,
            light=[float(v) for v in self._r.light_position],
            scale=float(scene.extent()),
            size=self.window_size,
        )
        if fps_limit is not None:
            state.fps_limit = int(fps_limit)
        state.speed = float(getattr(scene, "speed", 1.0))
        self.state = state
        self.controls = Controls(state)
        self._install_callbacks()
        self._push_state()

    # -- setup and teardown -------------------------------------------------------

    def _open(self, size: tuple[int, int]) -> None:
        from engine.gpu.context import wrap_current
        from engine.gpu.render import SceneRenderer
        from engine.viewer.overlay import TextOverlay

        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise ViewerError(no_display_message())
        if not _init_glfw():
            raise ViewerError(no_display_message())
        self._glfw_up = True
        self._egl = SuspendedEGL()  # else glXMakeCurrent fails (see egl_current)
        glfw.default_window_hints()
        glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 4)
        glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
        glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
        glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
        glfw.window_hint(glfw.DEPTH_BITS, 24)
        self._window = glfw.create_window(int(size[0]), int(size[1]), self.title, None, None)
        if not self._window:
            why = _last_glfw_error[0] if _last_glfw_error else "unknown reason"
            raise ViewerError(f"cannot open a window with an OpenGL 4.3 core context: {why}")
        glfw.make_context_current(self._window)
        glfw.swap_interval(0)  # pacing is the FPS limiter's job, not vsync's
        # Caps Lock arrives in mods, so "A" (the typed character) is exact.
        glfw.set_input_mode(self._window, glfw.LOCK_KEY_MODS, True)
        self._ctx = wrap_current()
        info = self._gl.info
        log.info("window context: %s, %s", info["GL_RENDERER"], info["GL_VERSION"])
        fb = self._fb_size = self.framebuffer_size
        self._gl.screen.viewport = (0, 0, *fb)
        self._renderer = SceneRenderer(self._gl, self.scene, fb, lod=self.lod)
        self._renderer.static_cache = self.static_cache
        self._renderer.far_updates = self.far_updates
        # Aim at the pose the first frame shows (the renderer aims at the rest
        # pose, where a BVH's root often is not: CMU files stand at y = 0 in
        # the rest pose and walk at hip height).
        if not self._r.apply_scene_view(self.scene):  # a scene file's [camera] first
            # Characters alone (a BVH on its bone mesh, OBJ+BVH files): frame the whole
            # path they walk, so that none walks out of view.
            lo, hi = (path_bounds(self.scene) if self.scene.characters and not
                      self.scene.statics else self._r.current_bounds())
            self._r.camera.frame_bounds(lo, hi)
        self._overlay = TextOverlay(self._gl)

    def close(self) -> None:
        """Release the renderer, the GL context and the window, and terminate glfw.

        Safe to call twice. What the renderer and the HUD left alive in the
        context just before it went is kept in :attr:`leftover_gl_objects`
        (zeros when nothing leaked, except up to two ``programs`` that Mesa
        still references from context state)."""
        if self._ctx is not None:
            # moderngl binds programs and never unbinds them, and a deleted program lives
            # on while it is current: unbound first, every program goes with its release.
            from engine.viewer.diagnostics import unbind_program

            try:
                unbind_program(glfw.get_proc_address)
            except Exception as exc:  # never block a clean close
                log.debug("cannot unbind the program at close: %s", exc)
        if self._overlay is not None:
            self._overlay.release()
            self._overlay = None
        if self.dynamic is not None:
            self.dynamic.release()
        if self._renderer is not None:
            self._renderer.release()
            self._renderer = None
        if self._ctx is not None:
            try:
                self.leftover_gl_objects = self.gl_objects()
            except Exception as exc:  # diagnostics must never block a clean close
                log.debug("cannot count GL objects at close: %s", exc)
            # Programs are left out: Mesa keeps the current program and the last
            # one drawn with referenced by context state after glDeleteProgram
            # (they go with the context); every other kind must be gone.
            leaked = {k: n for k, n in self.leftover_gl_objects.items() if n and k != "programs"}
            if leaked:
                log.warning("GL objects left alive at close: %s", leaked)
            self._ctx.release()
            self._ctx = None
        if self._window is not None:
            glfw.destroy_window(self._window)
            self._window = None
        if self._glfw_up:
            glfw.terminate()
            self._glfw_up = False
        if self._egl is not None:
            self._egl.restore()
            self._egl = None

    @property
    def ctx(self) -> moderngl.Context | None:
        """The window's GL context; None once closed."""
        return self._ctx

    @property
    def renderer(self) -> SceneRenderer | None:
        """The scene renderer drawing into the window; None once closed."""
        return self._renderer

    @property
    def _gl(self) -> moderngl.Context:
        if self._ctx is None:
            raise ViewerError("the viewer is closed")
        return self._ctx

    @property
    def _r(self) -> SceneRenderer:
        if self._renderer is None:
            raise ViewerError("the viewer is closed")
        return self._renderer

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- input ---------------------------------------------------------------------

    def _install_callbacks(self) -> None:
        w = self._window
        c = self.controls

        def on_key(_w, key, _scancode, action, mods):
            name = KEY_NAMES.get(key)
            if name is None:
                return
            if action == glfw.PRESS or (action == glfw.REPEAT and name in REPEATING):
                c.key(name, mods)

        def on_button(_w, button, action, mods):
            if button not in BUTTON_NAMES:
                return
            if action == glfw.PRESS:
                if c.cursor is None:  # no motion seen yet: the drag starts here
                    c.move(*glfw.get_cursor_pos(w))
                c.press(BUTTON_NAMES[button], mods)
            elif action == glfw.RELEASE:
                c.release(BUTTON_NAMES[button])

        def on_cursor(_w, x, y):
            c.move(x, y)

        def on_scroll(_w, _dx, dy):
            c.scroll(dy)

        def on_resize(_w, width, height):
            self._resize(width, height)
            c.resize(*glfw.get_window_size(w))  # the cursor's units (differ on HiDPI)

        def on_close(_w):
            self.state.quit = True

        #: The glfw callbacks installed, by event (tests call them as glfw would).
        #: Holding them also keeps them alive: glfw has only ctypes pointers.
        self.callbacks = {"key": on_key, "button": on_button, "cursor": on_cursor,
                          "scroll": on_scroll, "resize": on_resize, "close": on_close}
        glfw.set_key_callback(w, on_key)
        glfw.set_mouse_button_callback(w, on_button)
        glfw.set_cursor_pos_callback(w, on_cursor)
        glfw.set_scroll_callback(w, on_scroll)
        glfw.set_framebuffer_size_callback(w, on_resize)
        glfw.set_window_close_callback(w, on_close)

    def inject(self, event: Event) -> None:
        """Feed one abstract event (see :data:`Event`) to the controls, as glfw would."""
        kind, *args = event
        if kind == "resize":  # framebuffer and window alike (no HiDPI scaling)
            self._resize(*args)
            self.controls.resize(*args)
        elif kind in ("key", "press", "release", "move", "scroll"):
            getattr(self.controls, kind)(*args)
        else:
            raise ValueError(f"event kind must be key/press/release/move/scroll/resize, "
                             f"got {kind!r}")

    def _resize(self, width: int, height: int) -> None:
        """The framebuffer is now ``width`` x ``height`` pixels (0 x 0 when minimised)."""
        self._fb_size = (int(width), int(height))
        if width > 0 and height > 0:
            self._gl.screen.viewport = (0, 0, width, height)
            self._r.resize(width, height)

    # -- the frame -----------------------------------------------------------------

    @property
    def framebuffer_size(self) -> tuple[int, int]:
        """(width, height) of the window's framebuffer in pixels."""
        w, h = glfw.get_framebuffer_size(self._window)
        return int(w), int(h)

    @property
    def window_size(self) -> tuple[int, int]:
        """(width, height) of the window in screen coordinates (the cursor's units)."""
        w, h = glfw.get_window_size(self._window)
        return int(w), int(h)

    @property
    def window(self):
        """The glfw window handle."""
        return self._window

    @property
    def x11_window_id(self) -> int:
        """The X11 window id (for xdotool), or 0 when glfw is not on X11."""
        try:
            return int(glfw.get_x11_window(self._window))
        except Exception:  # not the X11 platform
            return 0

    def should_close(self) -> bool:
        return self.state.quit or bool(glfw.window_should_close(self._window))

    def step(self) -> bool:
        """Run one frame; False once the user asked to quit (nothing is drawn then)."""
        glfw.poll_events()
        if self.should_close():
            return False
        posed = self._carry_out_requests()
        self._push_state()
        now = self._clock()
        if self.fixed_dt is not None:
            dt = self.fixed_dt
        else:
            dt = 0.0 if self._last_time is None else now - self._last_time
            # A stall (window dragged, machine suspended) must not jump the
            # animation: at most MAX_DT of play per frame.
            dt = min(dt, MAX_DT)
        self._last_time = now
        self.scene.speed = self.state.speed
        # A frame that set the pose (rewind, step, rest, switch) shows that pose
        # as set: advancing first would skip the first frame or the rest pose.
        if not self.state.paused and not posed and dt > 0:
            self.scene.advance(dt)
        w, h = self._fb_size
        if w > 0 and h > 0:  # minimised: keep playing, draw nothing
            self._r.update()
            if self.dynamic is not None:
                self.dynamic.draw(self._r, self._gl, self._fb_size)
            else:
                self._r.draw(self._gl.screen)
            if Request.SCREENSHOT in self._pending_after_draw:
                self._pending_after_draw.remove(Request.SCREENSHOT)
                try:
                    self.screenshot()
                except GpuskinError as exc:  # an unwritable folder must not end the session
                    print(f"gpuskin view: {exc}", file=self.out or sys.stderr, flush=True)
            self._draw_hud()
            glfw.swap_buffers(self._window)
            self._cached_frames += self._r.stats.get("cached", 0) > 0
        self.frames += 1
        if self.frames == 1:
            self._first_frame_end = self._clock()
            # The baseline of a long run: after the first frame, when the
            # context, the renderer and the driver's caches all exist.
            self._rss_start = resident_memory()
            self._gl_objects_start = self.gl_objects()
        s = self.state
        # The title follows every change the user makes at once, and the
        # FPS and frame twice a second (not every frame: each is a round trip
        # to the window system).
        key = (s.fps_limit, s.speed, s.paused, s.skinning)
        if self.dynamic is not None:
            self.dynamic.frame_done(self._clock(), s.fps_limit)
        if self._meter.tick() or key != self._status_key:
            self._status_key = key
            self._update_status()
        self._limiter.wait(self.state.fps_limit)
        return True

    def _carry_out_requests(self) -> bool:
        """Do what the keys asked; True when the pose was set directly."""
        posing = (Request.STEP, Request.REWIND, Request.REST_POSE, Request.NEXT_ANIMATION)
        q = self.state.requests
        posed = any(r in posing for r in q)
        while q:
            r = q.popleft()
            if r is Request.HELP:
                self._show_help = not self._show_help
                if self._show_help and self.out is not None:
                    print("gpuskin view: keys\n" + help_text(), file=self.out, flush=True)
            elif r is Request.PLAY:
                self.scene.play()  # leave a held rest pose
            elif r is Request.STEP:
                self.scene.next_frame()
            elif r is Request.REWIND:
                self.scene.rewind()
            elif r is Request.REST_POSE:
                self.scene.rest_pose()
            elif r is Request.NEXT_ANIMATION:
                self.scene.next_animation()
            elif r is Request.NEXT_ANIMATION_CROSSFADE:
                self.scene.next_animation(crossfade=CROSSFADE_SECONDS)
            elif r is Request.FRAME_SCENE:
                # The animated characters as posed now (not the rest pose, where
                # they are not, nor the ground, which would make them specks).
                lo, hi = self._r.current_bounds(statics=not self.scene.characters)
                self._r.camera.frame_bounds(lo, hi)
            elif r is Request.SCREENSHOT:
                self._pending_after_draw.append(r)  # after the scene is drawn, before the HUD
        return posed

    def _push_state(self) -> None:
        s, r = self.state, self._r
        r.light_position = np.asarray(s.light, dtype=np.float64)
        r.show_axes = s.axes
        r.wireframe = s.wireframe
        r.show_skeleton = s.skeleton
        r.skinning = s.skinning

    # -- status, HUD, screenshots ----------------------------------------------------

    def status_text(self) -> str:
        """FPS, frame, speed, FPS limit and skinning path, as the title shows them."""
        s = self.state
        frame = "-"
        if self.scene.characters:
            player = self.scene.characters[0].player
            if getattr(player, "at_rest", False):
                frame = "rest"
            else:
                frame = f"{int(player.frame) + 1}/{player.track.num_frames}"
        state = f"{s.speed:g}x paused" if s.paused else f"{s.speed:g}x"
        stats = self._r.stats
        tris = f"{_count(stats['drawn'])}/{_count(stats['submitted'])} tris"
        if self.dynamic is not None and self.dynamic.scale < 1.0:
            tris += f" | res {self.dynamic.scale:.0%}"
        return (f"{self._meter.fps:.0f} fps | frame {frame} | speed {state} | "
                f"limit {s.fps_limit_text} | {s.skinning.upper()} skinning | {tris}")

    def _update_status(self) -> None:
        self._status = self.status_text()
        title = f"{self.title} - {self._status} | H: help"
        if title != self._status_shown:
            glfw.set_window_title(self._window, title)
            self._status_shown = title

    def _draw_hud(self) -> None:
        if self._show_help:
            text = "\n".join([self._status, "", *(f"{k}\t{what}" for k, what in HELP)])
        else:
            text = ""
        if self._overlay is not None:
            self._overlay.set_text(text)
            self._overlay.draw(self._gl.screen, self._fb_size)

    def read_pixels(self) -> np.ndarray:
        """The window's back buffer as (H, W, 3) uint8, top row first."""
        w, h = self._fb_size
        # Reading the default framebuffer directly makes moderngl select
        # GL_COLOR_ATTACHMENT0 as its read buffer, an error there: blit it into
        # an offscreen target and read that instead.
        color = self._gl.renderbuffer((w, h), 4)
        target = self._gl.framebuffer([color])
        try:
            self._gl.copy_framebuffer(target, self._gl.screen)
            raw = target.read(components=3, alignment=1)
        finally:
            target.release()  # a framebuffer's release leaves its attachments alive
            color.release()
        return np.frombuffer(raw, dtype=np.uint8).reshape(h, w, 3)[::-1].copy()

    def screenshot(self, path: str | os.PathLike | None = None) -> Path:
        """Write what the scene looks like now (no HUD) to a PNG; returns its path."""
        from engine.outputs import free_name, save_image

        if path is None:
            stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
            path = free_name(self.screenshot_dir / f"gpuskin-{stamp}-{self.frames:06d}.png")
        path = Path(path)
        save_image(path, self.read_pixels())  # temp file + rename
        self.screenshots.append(path)
        log.info("screenshot: %s", path)
        if self.out is not None:
            print(f"gpuskin view: wrote {path}", file=self.out, flush=True)
        return path

    # -- hygiene ---------------------------------------------------------------------

    def gl_objects(self) -> dict[str, int]:
        """Live GL objects in the window's context, by kind (see :mod:`.diagnostics`)."""
        return live_gl_objects(self._gl, glfw.get_proc_address)

    def report(self) -> dict:
        """Frames run, seconds open (on the viewer's clock), resident memory (bytes)
        and live GL objects after the first frame and now, the pending GL error."""
        r = self._r
        stats = r.stats
        now = self._clock()
        after_first = now - self._first_frame_end if self.frames > 1 else 0.0
        return {
            "frames": self.frames,
            "seconds": now - self._started,
            "fps": self._meter.fps,
            # frames after the first (which builds the caches) over their time
            "fps_mean": (self.frames - 1) / after_first if after_first > 0 else 0.0,
            "techniques": {
                "culling": r.culling, "lod": r.lod, "skin_drawn_only": r.skin_drawn_only,
                "shader_variants": r.shader_variants,
                "static_cache": r.static_cache, "static_cache_frames": self._cached_frames,
                "far_updates": r.far_updates, "far_updates_skipped": r.far_skipped,
                "dynamic_resolution": self.dynamic is not None,
            },
            "triangles_drawn": stats["drawn"],
            "triangles_submitted": stats["submitted"],
            "lod": self.lod,
            "rss_start": self._rss_start,
            "rss_now": resident_memory(),
            "gl_objects_start": self._gl_objects_start,
            "gl_objects": self.gl_objects(),
            "gl_error": self._gl.error,
        }

    # -- the loop ------------------------------------------------------------------

    def run(self, max_frames: int | None = None,
            event_script: Iterable[tuple[int, Event]] | None = None,
            max_seconds: float | None = None) -> int:
        """Play until the user quits, ``max_frames`` frames were drawn or
        ``max_seconds`` passed on the viewer's clock.

        ``event_script`` is (frame, event) pairs: each event is injected just
        before that frame (0-based). Returns the number of frames run.
        """
        script = sorted(event_script or (), key=lambda fe: fe[0])
        i = 0
        end = None if max_seconds is None else self._clock() + max_seconds
        while max_frames is None or self.frames < max_frames:
            if end is not None and self._clock() >= end:
                break
            while i < len(script) and script[i][0] <= self.frames:
                self.inject(script[i][1])
                i += 1
            if not self.step():
                break
        return self.frames


def path_bounds(scene) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) float64 world box holding every character over its whole first
    animation: its rest-pose box, made round about the vertical axis (the body turns
    as it goes), swept along the root's path (the root joints' position channels)."""
    los, his = [], []
    for ch in scene.characters:
        lo, hi = ch.bounds()
        centre = (lo + hi) / 2.0
        half = (hi - lo) / 2.0
        r = float(np.hypot(half[0], half[2]))
        lo = centre - np.array([r, half[1], r])
        hi = centre + np.array([r, half[1], r])
        m = ch.player.motion
        frames = np.asarray(m.frames, np.float64)
        shift = np.zeros((max(len(frames), 1), 3))
        for j in np.flatnonzero(np.asarray(m.parents) < 0):
            start = int(m.channel_start[j])
            for i, name in enumerate(m.channels[j]):
                axis = "XYZ".find(name[0])
                if name.endswith("position") and axis >= 0 and len(frames):
                    shift[:, axis] = frames[:, start + i] - float(m.offsets[j][axis])
            break  # the first root carries the figure
        world = shift @ np.asarray(ch.G, np.float64)[:3, :3].T
        los.append(lo + world.min(axis=0))
        his.append(hi + world.max(axis=0))
    if not los:
        return np.zeros(3), np.zeros(3)
    return np.min(los, axis=0), np.max(his, axis=0)


def run_viewer(scene, *, size: tuple[int, int] = (1280, 720), title: str = "gpuskin",
               max_frames: int | None = None,
               event_script: Iterable[tuple[int, Event]] | None = None,
               **options) -> int:
    """Open a window on ``scene``, play it until closed (or for ``max_frames``),
    release everything, and return the number of frames drawn.

    ``options`` go to :class:`Viewer` (``fps_limit``, ``fixed_dt``,
    ``screenshot_dir``, ``out``...). Raises :class:`ViewerError` when no
    window can be opened.
    """
    with Viewer(scene, size=size, title=title, **options) as viewer:
        return viewer.run(max_frames, event_script)
