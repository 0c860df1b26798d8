"""The renderer's offscreen framebuffers: the target a frame is drawn into (MSAA
where the driver allows) and the single-sample one it resolves into for reading.

:class:`Targets` creates them at first use for the current size and releases them
on a resize; the renderer releases it with the rest of its GL objects.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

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


class StaticCache:
    """The opaque statics' colour and depth, kept while nothing they depend on changes.

    ``key`` is what the picture was drawn for (view, light, size, settings); the
    renderer compares it each frame and redraws the statics into :meth:`target` only
    when it differs. The cache has the sample count of the target it is blitted into:
    a multisample cache is copied sample for sample into a multisample target (a
    resolved one would give every sample the pixel's average and change the edges
    the characters later cover in part), and the final resolve happens once, as in a
    full draw.

    For a framebuffer the renderer does not own (a window's), the frame is composed
    in :meth:`compose` (its depth format is the cache's, so depth can be copied) and
    its colour alone blitted out (:meth:`compose_color`).
    """

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self.key: tuple | None = None
        self._shape: tuple[tuple[int, int], int] | None = None
        self._cache: moderngl.Framebuffer | None = None
        self._compose: moderngl.Framebuffer | None = None
        self._compose_color: moderngl.Framebuffer | None = None

    @staticmethod
    def key_of(size: tuple[int, int], samples: int, view: Any, lights: Sequence[Any],
               background: tuple, flags: tuple, levels: np.ndarray) -> tuple:
        """Everything the opaque statics' pixels depend on: the target's size and
        samples, the ``view`` (its view-projection and eye), the ``lights`` (position,
        colour, ambient), the ``background``, the draw's ``flags`` and the statics'
        ``levels``."""
        return (size, samples, view.view_projection.tobytes(), view.eye.tobytes(),
                *(np.asarray(x, np.float64).tobytes() for x in lights),
                background, *flags, levels.tobytes())

    @staticmethod
    def takes_depth(fbo: moderngl.Framebuffer, samples: int) -> bool:
        """Whether ``fbo``'s depth is a renderbuffer like the cache's, so that a blit
        copies the cache's depth into it (GL refuses the whole blit otherwise)."""
        att = fbo.depth_attachment
        return (isinstance(att, moderngl.Renderbuffer) and att.depth
                and att.samples == samples and att.dtype == "f4")

    def _fit(self, size: tuple[int, int], samples: int) -> None:
        if self._shape != (size, samples):
            self.release()
            self._shape = (size, samples)

    def _pair(self, size: tuple[int, int], samples: int) -> moderngl.Framebuffer:
        return self.ctx.framebuffer([self.ctx.renderbuffer(size, 4, samples=samples)],
                                    self.ctx.depth_renderbuffer(size, samples=samples))

    def target(self, size: tuple[int, int], samples: int) -> moderngl.Framebuffer:
        """The cache's framebuffer (colour + depth) for ``size`` and ``samples``."""
        self._fit(size, samples)
        if self._cache is None:
            self._cache = self._pair(size, samples)
        return self._cache

    def compose(self, size: tuple[int, int], samples: int) -> moderngl.Framebuffer:
        """A colour + depth framebuffer like the cache's, to compose a frame in."""
        self._fit(size, samples)
        if self._compose is None:
            self._compose = self._pair(size, samples)
            self._compose_color = self.ctx.framebuffer(self._compose.color_attachments)
        return self._compose

    def compose_color(self) -> moderngl.Framebuffer:
        """The compose framebuffer's colour alone (a blit from it copies no depth)."""
        if self._compose_color is None:
            raise ValueError("compose_color: call compose() first")
        return self._compose_color

    def release(self) -> None:
        if self._compose_color is not None:  # shares the compose target's colour
            if self.ctx.fbo is self._compose_color:
                (self.ctx.screen or self.ctx.detect_framebuffer(0)).use()
            self._compose_color.release()
        release_framebuffer(self.ctx, self._compose)
        release_framebuffer(self.ctx, self._cache)
        self._cache = self._compose = self._compose_color = None
        self._shape = None
        self.key = None
