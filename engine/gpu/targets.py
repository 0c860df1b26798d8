"""The renderer's offscreen framebuffers: the target a frame is drawn into (MSAA
where the driver allows) and the single-sample one it resolves into for reading.

:class:`Targets` creates them at first use for the current size and releases them
on a resize; the renderer releases it with the rest of its GL objects.
"""

from __future__ import annotations

import moderngl
import numpy as np


def release_framebuffer(ctx: moderngl.Context, fbo: moderngl.Framebuffer | None) -> None:
    """Release ``fbo`` and its attachments, leaving GL on the default framebuffer if
    ``fbo`` was current (moderngl rebinds its "current" framebuffer after creating
    one; it must not be one about to be deleted)."""
    if fbo is None:
        return
    if ctx.fbo is fbo:
        (ctx.screen or ctx.detect_framebuffer(0)).use()
    for att in (*fbo.color_attachments, fbo.depth_attachment):
        if att is not None:
            att.release()
    fbo.release()


class Targets:
    """Colour + depth renderbuffers of ``size`` with ``samples`` (0: none), and the
    resolve target (the target itself without MSAA)."""

    def __init__(self, ctx: moderngl.Context, samples: int) -> None:
        self.ctx = ctx
        self.samples = int(samples)
        self.size = (0, 0)
        self._target: moderngl.Framebuffer | None = None
        self._resolve: moderngl.Framebuffer | None = None

    def resize(self, size: tuple[int, int]) -> None:
        if size != self.size:
            self.release()
            self.size = size

    def pair(self) -> tuple[moderngl.Framebuffer, moderngl.Framebuffer]:
        """(the target, the one it resolves into), made at first use."""
        if self._target is None or self._resolve is None:
            self._target = self.ctx.framebuffer(
                [self.ctx.renderbuffer(self.size, 4, samples=self.samples)],
                self.ctx.depth_renderbuffer(self.size, samples=self.samples))
            if self.samples:
                self._resolve = self.ctx.framebuffer([self.ctx.renderbuffer(self.size, 4)])
            else:
                self._resolve = self._target
        return self._target, self._resolve

    def read_color(self) -> np.ndarray:
        """Resolve the target and read it: (H, W, 3) uint8, top row first."""
        target, resolve = self.pair()
        if resolve is not target:
            self.ctx.copy_framebuffer(resolve, target)
        raw = resolve.read(components=3, alignment=1)
        w, h = self.size
        return np.frombuffer(raw, np.uint8).reshape(h, w, 3)[::-1].copy()

    def read_depth(self) -> np.ndarray:
        """(H, W) float32 window-space depth of the target (no MSAA), top row first."""
        if self._target is None or self.samples:
            raise ValueError("read_depth: needs a render_image() with samples=0 first")
        raw = self._target.read(components=1, attachment=-1, dtype="f4", alignment=1)
        w, h = self.size
        return np.frombuffer(raw, np.float32).reshape(h, w)[::-1].copy()

    def release(self) -> None:
        resolve = self._resolve if self._resolve is not self._target else None
        release_framebuffer(self.ctx, self._target)
        release_framebuffer(self.ctx, resolve)
        self._target = self._resolve = None
