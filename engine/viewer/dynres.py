"""Dynamic resolution: when frames miss their budget, draw smaller and scale up.

Off by default (``gpuskin view --dynamic-resolution``). The budget is the FPS
limit's frame time (1/60 s when the limit is off). A smoothed frame time over
the budget lowers the scale by one step, one well under it (70%) raises it
again; the scene is then drawn into an offscreen target of the scaled size
and stretched onto the window (linear filtering). At scale 1 the scene is drawn
straight into the window, exactly as without this.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: The scales tried, full size first.
SCALES = (1.0, 0.85, 0.7, 0.6, 0.5)
#: Smoothing of the frame time (weight of the newest frame).
SMOOTHING = 0.25
#: Frames to wait after a change before judging again.
SETTLE_FRAMES = 8


class DynamicResolution:
    """Chooses the render scale from frame times and draws at it."""

    def __init__(self, scales: tuple[float, ...] = SCALES) -> None:
        if not scales or scales[0] != 1.0 or np.any(np.diff(scales) >= 0):
            raise ValueError(f"scales: must start at 1.0 and decrease, got {scales!r}")
        self.scales = scales
        self.step = 0
        self.frame_time: float | None = None
        self._last: float | None = None
        self._settle = 0
        self._fbo: Any = None
        self._size: tuple[int, int] = (0, 0)

    @property
    def scale(self) -> float:
        return self.scales[self.step]

    def frame_done(self, now: float, fps_limit: int) -> None:
        """Record that a frame ended at ``now`` (seconds) and adapt the scale."""
        if self._last is not None:
            dt = now - self._last
            ft = self.frame_time
            self.frame_time = dt if ft is None else ft + SMOOTHING * (dt - ft)
        self._last = now
        if self.frame_time is None:
            return
        if self._settle > 0:
            self._settle -= 1
            return
        budget = 1.0 / (fps_limit if fps_limit and fps_limit > 0 else 60)
        if self.frame_time > budget * 1.05 and self.step < len(self.scales) - 1:
            self.step += 1
            self._settle = SETTLE_FRAMES
        elif self.frame_time < budget * 0.7 and self.step > 0:
            self.step -= 1
            self._settle = SETTLE_FRAMES

    def draw(self, renderer: Any, ctx: Any, window_size: tuple[int, int]) -> None:
        """Draw ``renderer``'s scene onto ``ctx.screen`` at the current scale."""
        w, h = window_size
        if self.step == 0:
            renderer.resize(w, h)
            renderer.draw(ctx.screen)
            return
        size = (max(1, round(w * self.scale)), max(1, round(h * self.scale)))
        if size != self._size:
            self.release()
            color = ctx.renderbuffer(size, 4)
            depth = ctx.depth_renderbuffer(size)
            self._fbo = ctx.framebuffer([color], depth)
            self._size = size
        renderer.resize(*size)
        renderer.draw(self._fbo)
        screen = ctx.screen
        screen.viewport = (0, 0, w, h)
        _blit(ctx, self._fbo, screen, size, (w, h))
        screen.use()

    def release(self) -> None:
        if self._fbo is not None:
            for att in (*self._fbo.color_attachments, self._fbo.depth_attachment):
                if att is not None:
                    att.release()
            self._fbo.release()
            self._fbo = None
            self._size = (0, 0)


def _address(pointer: Any) -> int:
    """A function pointer (glfw returns a ``c_void_p`` or an int) as an int."""
    value = getattr(pointer, "value", pointer)
    if not value:
        raise RuntimeError("GL function not found")
    return int(value)


def _blit(ctx: Any, src: Any, dst: Any, src_size: tuple[int, int],
          dst_size: tuple[int, int]) -> None:
    """Stretch ``src`` onto ``dst`` with linear filtering (glBlitFramebuffer)."""
    import ctypes

    import glfw

    blit = ctypes.CFUNCTYPE(None, *([ctypes.c_int] * 8), ctypes.c_uint, ctypes.c_uint)(
        _address(glfw.get_proc_address("glBlitFramebuffer")))
    bind = ctypes.CFUNCTYPE(None, ctypes.c_uint, ctypes.c_uint)(
        _address(glfw.get_proc_address("glBindFramebuffer")))
    read_fb, draw_fb = 0x8CA8, 0x8CA9
    bind(read_fb, src.glo)
    bind(draw_fb, dst.glo)
    blit(0, 0, src_size[0], src_size[1], 0, 0, dst_size[0], dst_size[1],
         0x00004000, 0x2601)  # GL_COLOR_BUFFER_BIT, GL_LINEAR
    bind(read_fb, 0)
    bind(draw_fb, 0)
