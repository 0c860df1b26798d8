"""The viewer's controls, without a window or a GL context.

:class:`Controls` turns abstract input events (a key with its modifiers, a mouse
button pressed or released, the cursor moving, the wheel, the window resized)
into changes of a :class:`ViewerState`. The window (:mod:`engine.viewer.window`)
translates glfw's callbacks into these calls; tests make the same calls with no
window at all, and the real-window tests check that both agree.

The seed's controls, exactly (``SEED_EN.md``, "The example"):

=======================  ===================================================
left button + drag       move in the XY plane (the screen plane)
Shift + left + drag      free look (turn the camera where it stands)
right button + drag      move along Z (towards / away from the scene)
middle button + drag     move the light in XY
Shift + middle + drag    move the light along Z
Page Up / Page Down      raise / lower the frame-rate limit
Home / Insert            raise / lower the animation speed
A / a                    show / hide the axes
=======================  ===================================================

"A" and "a" are the character the A key types: Shift+A (or A with Caps Lock
on) shows the axes, a plain A hides them; pressing either again changes nothing.
The rest of the keys are listed in :data:`HELP`.

Events that need the scene or the GL renderer (rewind, screenshot, ...) are not
done here: they are queued in :attr:`ViewerState.requests` as :class:`Request`
values and the window's loop carries them out once per frame.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

# Modifier bits, equal to glfw's GLFW_MOD_* so the window passes them through.
MOD_SHIFT = 0x0001
MOD_CONTROL = 0x0002
MOD_ALT = 0x0004
MOD_SUPER = 0x0008
MOD_CAPS_LOCK = 0x0010

#: The frame-rate limits Page Up / Page Down step through; 0 means no limit.
FPS_LIMITS: tuple[int, ...] = (5, 10, 15, 20, 24, 30, 45, 60, 75, 90, 120, 144, 165, 240, 0)
DEFAULT_FPS_LIMIT = 60

#: The animation speeds Home / Insert step through (1.0 = the file's frame time).
SPEEDS: tuple[float, ...] = (
    0.0625, 0.125, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0, 4.0, 8.0,
)

#: Length of the crossfade Shift+Tab asks for, in seconds.
CROSSFADE_SECONDS = 0.5

#: Closest the camera comes to the point it looks at, as a fraction of the scene's extent.
MIN_DISTANCE = 0.02

#: One wheel notch moves this fraction of the distance to the point looked at.
WHEEL_STEP = 0.1

#: Free look: radians per pixel of drag (a drag across 720 px turns ~180 degrees).
LOOK_RADIANS_PER_PIXEL = math.pi / 720.0


class Request(enum.Enum):
    """One-shot actions the window's loop carries out against the scene and renderer."""

    HELP = "help"
    PLAY = "play"  # leave a held rest pose when playback resumes
    STEP = "step"  # next frame
    REWIND = "rewind"
    REST_POSE = "rest_pose"
    NEXT_ANIMATION = "next_animation"
    NEXT_ANIMATION_CROSSFADE = "next_animation_crossfade"
    FRAME_SCENE = "frame_scene"
    SCREENSHOT = "screenshot"


class Camera(Protocol):
    """What the controls need of a camera (the renderer's camera has this).

    Distances are in world units, angles in radians.
    """

    fov_y: float  # vertical field of view, degrees
    eye: np.ndarray  # (3,) float64
    target: np.ndarray  # (3,) float64

    @property
    def distance(self) -> float: ...  # eye to target

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...  # right, up, forward

    def pan(self, dx: float, dy: float) -> None: ...  # move in the view's XY plane
    def dolly(self, dz: float) -> None: ...  # move along the view direction (+ = forward)
    def look(self, dyaw: float, dpitch: float) -> None: ...  # turn where it stands


#: (keys, what they do), in the order ``H`` prints them. Also the README's table.
HELP: tuple[tuple[str, str], ...] = (
    ("left drag", "move in the XY plane"),
    ("Shift + left drag", "free look"),
    ("right drag / wheel", "move along Z"),
    ("middle drag", "move the light in XY"),
    ("Shift + middle drag", "move the light along Z"),
    ("Page Up / Page Down", "raise / lower the frame-rate limit"),
    ("Home / Insert", "raise / lower the animation speed"),
    ("A / a", "show / hide the axes (Shift+A shows, A hides)"),
    ("Space", "play / pause (and leave the rest pose)"),
    ("Right / N", "next frame (pauses)"),
    ("R", "rewind to the first frame"),
    ("P / 0", "rest pose"),
    ("Tab", "next animation, through the rest pose"),
    ("Shift + Tab", f"next animation, {CROSSFADE_SECONDS:g} s crossfade"),
    ("G", "switch GPU / CPU skinning"),
    ("W", "wireframe"),
    ("K", "skeleton overlay"),
    ("F", "frame the scene"),
    ("S / F12", "screenshot to PNG"),
    ("H", "this help"),
    ("Esc / Q", "quit"),
)


def help_text() -> str:
    """The key list ``H`` prints, one key per line."""
    width = max(len(k) for k, _ in HELP)
    return "\n".join(f"  {k.ljust(width)}  {what}" for k, what in HELP)


@dataclass
class ViewerState:
    """Everything the user changes from the keyboard and mouse.

    Attributes:
        camera: the renderer's camera (moved by the mouse).
        light: (3,) world position of the point light.
        scale: the scene's extent in world units; light drags move by ``scale``
            per window height. Moving along Z (wheel, right drag) goes by the
            distance to the point looked at instead, and a pan keeps that point
            under the cursor.
        size: the window's size (width, height) in screen coordinates, the
            units of cursor positions (the framebuffer may be larger on HiDPI).
    """

    camera: Camera
    light: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    scale: float = 1.0
    size: tuple[int, int] = (1280, 720)
    fps_limit: int = DEFAULT_FPS_LIMIT
    speed: float = 1.0
    axes: bool = False
    paused: bool = False
    wireframe: bool = False
    skeleton: bool = False
    skinning: str = "gpu"  # "gpu" (compute shader) or "cpu" (numpy)
    quit: bool = False
    requests: deque[Request] = field(default_factory=deque)

    @property
    def fps_limit_text(self) -> str:
        return "unlimited" if self.fps_limit == 0 else f"{self.fps_limit}"


def _step(values: tuple, current, direction: int):
    """The value after ``current`` in ``values`` (ordered by rank), clamped at both ends.

    ``current`` need not be in ``values``: it moves to the nearest one in the
    requested direction.
    """
    if current in values:
        i = values.index(current) + direction
        return values[min(max(i, 0), len(values) - 1)]
    if direction > 0:
        above = [v for v in values if _rank(v) > _rank(current)]
        return above[0] if above else values[-1]
    below = [v for v in values if _rank(v) < _rank(current)]
    return below[-1] if below else values[0]


def _rank(fps: float) -> float:
    return math.inf if fps == 0 else fps


class Controls:
    """Maps input events to :class:`ViewerState` changes (see the module docstring).

    Cursor positions are window coordinates in pixels, y down (glfw's).
    """

    def __init__(self, state: ViewerState) -> None:
        self.state = state
        self._drag: str | None = None  # "pan", "look", "dolly", "light_xy", "light_z"
        self._cursor: tuple[float, float] | None = None

    # -- keyboard ----------------------------------------------------------------

    def key(self, name: str, mods: int = 0) -> None:
        """A key pressed (or repeated). ``name`` is lower case: ``"a"``, ``"page_up"``,
        ``"space"``, ``"f12"``...; ``mods`` holds ``MOD_*`` bits."""
        s = self.state
        shift = bool(mods & MOD_SHIFT)
        if name == "a":
            s.axes = shift != bool(mods & MOD_CAPS_LOCK)  # the typed character is "A"
        elif name == "page_up":
            s.fps_limit = _step(FPS_LIMITS, s.fps_limit, +1)
        elif name == "page_down":
            s.fps_limit = _step(FPS_LIMITS, s.fps_limit, -1)
        elif name == "home":
            s.speed = _step(SPEEDS, s.speed, +1)
        elif name == "insert":
            s.speed = _step(SPEEDS, s.speed, -1)
        elif name == "space":
            s.paused = not s.paused
            if not s.paused:
                s.requests.append(Request.PLAY)
        elif name in ("right", "n"):
            s.paused = True
            s.requests.append(Request.STEP)
        elif name == "r":
            s.requests.append(Request.REWIND)
        elif name in ("p", "0"):
            # The rest pose is held as a pause, so the next Space plays (leaving it).
            s.paused = True
            s.requests.append(Request.REST_POSE)
        elif name == "tab":
            s.requests.append(Request.NEXT_ANIMATION_CROSSFADE if shift else Request.NEXT_ANIMATION)
        elif name == "g":
            s.skinning = "cpu" if s.skinning == "gpu" else "gpu"
        elif name == "w":
            s.wireframe = not s.wireframe
        elif name == "k":
            s.skeleton = not s.skeleton
        elif name == "f":
            s.requests.append(Request.FRAME_SCENE)
        elif name in ("s", "f12"):
            s.requests.append(Request.SCREENSHOT)
        elif name == "h":
            s.requests.append(Request.HELP)
        elif name in ("escape", "q"):
            s.quit = True

    # -- mouse -------------------------------------------------------------------

    def press(self, button: str, mods: int = 0) -> None:
        """A mouse button (``"left"``, ``"right"``, ``"middle"``) went down."""
        shift = bool(mods & MOD_SHIFT)
        if button == "left":
            self._drag = "look" if shift else "pan"
        elif button == "right":
            self._drag = "dolly"
        elif button == "middle":
            self._drag = "light_z" if shift else "light_xy"

    def release(self, button: str) -> None:
        """A mouse button went up; the drag it started ends."""
        owner = {"pan": "left", "look": "left", "dolly": "right",
                 "light_xy": "middle", "light_z": "middle"}
        if self._drag is not None and owner[self._drag] == button:
            self._drag = None

    @property
    def cursor(self) -> tuple[float, float] | None:
        """The last cursor position seen, or None before the first."""
        return self._cursor

    @property
    def dragging(self) -> str | None:
        """What the current drag does, or None."""
        return self._drag

    def move(self, x: float, y: float) -> None:
        """The cursor moved to (x, y)."""
        if self._cursor is None:
            self._cursor = (x, y)
            return
        dx, dy = x - self._cursor[0], y - self._cursor[1]
        self._cursor = (x, y)
        if self._drag is None or (dx == 0 and dy == 0):
            return
        s = self.state
        height = max(s.size[1], 1)
        # World units per pixel: one window height of drag moves one scene extent.
        unit = s.scale / height
        if self._drag == "pan":
            # The scene follows the cursor: the point the camera looks at stays
            # under it (the camera moves the other way, by what a pixel spans
            # at the target's distance).
            grab = 2.0 * s.camera.distance * math.tan(math.radians(s.camera.fov_y) / 2) / height
            s.camera.pan(-dx * grab, dy * grab)
        elif self._drag == "look":
            s.camera.look(-dx * LOOK_RADIANS_PER_PIXEL, -dy * LOOK_RADIANS_PER_PIXEL)
        elif self._drag == "dolly":
            # drag up = forward; one window height moves twice the distance to the
            # point looked at (a step that suits where the camera is, near or far)
            self._move_z(-dy / height * 2.0 * self._reach())
        elif self._drag == "light_xy":
            s.light[0] += dx * unit
            s.light[1] -= dy * unit
        elif self._drag == "light_z":
            s.light[2] += dy * unit  # drag down = towards the viewer (+Z)

    def scroll(self, dy: float) -> None:
        """The wheel turned by ``dy`` notches (+ = away from the user = forward): a
        notch moves a tenth of the distance to the point looked at."""
        self._move_z(dy * self._reach() * WHEEL_STEP)

    def _reach(self) -> float:
        """The distance Z moves scale with: to the point looked at (no less than the
        closest approach, so steps never shrink to nothing)."""
        s = self.state
        return max(float(s.camera.distance), MIN_DISTANCE * s.scale)

    def _move_z(self, dz: float) -> None:
        """Move the camera ``dz`` world units along its view axis (+ = forward).

        It closes in on the point it looks at (so pans get finer near it), and
        rather than stop there it carries that point along: moving along Z
        never gets stuck.
        """
        cam = self.state.camera
        room = cam.distance - MIN_DISTANCE * self.state.scale
        if dz <= room:
            cam.dolly(dz)
            return
        if room > 0:
            cam.dolly(room)
            dz -= room
        forward = cam.basis()[2]
        cam.eye = cam.eye + forward * dz
        cam.target = cam.target + forward * dz

    def resize(self, width: int, height: int) -> None:
        """The window is now ``width`` x ``height`` screen units (0 when minimised)."""
        self.state.size = (int(width), int(height))
