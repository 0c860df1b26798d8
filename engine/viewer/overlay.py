"""On-screen text: the status line and the key help, drawn over the scene.

Text is laid out with Pillow into an RGBA image, uploaded to one texture and
drawn as a single alpha-blended quad in pixel coordinates. The image is only
redrawn when the text changes, so a steady HUD costs one textured quad a frame.
"""

from __future__ import annotations

from typing import Any

import moderngl
import numpy as np
from PIL import Image, ImageDraw, ImageFont

_VERT = """#version 430 core
uniform vec4 rect;  // x0, y0, x1, y1 in normalised device coordinates
out vec2 uv;
void main() {
    vec2 corner = vec2(gl_VertexID & 1, gl_VertexID >> 1);
    uv = vec2(corner.x, 1.0 - corner.y);
    gl_Position = vec4(mix(rect.xy, rect.zw, corner), 0.0, 1.0);
}
"""

_FRAG = """#version 430 core
uniform sampler2D text;
in vec2 uv;
out vec4 color;
void main() { color = texture(text, uv); }
"""

_PAD = 6


class TextOverlay:
    """Draws a block of text in the top-left corner of the framebuffer.

    Release with :meth:`release`.
    """

    def __init__(self, ctx: moderngl.Context, *, font_size: int = 14) -> None:
        self.ctx = ctx
        self._font: Any
        try:
            self._font = ImageFont.load_default(size=font_size)
        except TypeError:  # Pillow < 10.1: the fixed bitmap font only
            self._font = ImageFont.load_default()
        self._prog: Any = ctx.program(vertex_shader=_VERT, fragment_shader=_FRAG)
        self._vao = ctx.vertex_array(self._prog, [])
        self._texture: moderngl.Texture | None = None
        self._text: str | None = None
        # One scope for the life of the overlay: creating one a frame would
        # leak a moderngl object a frame (contexts here have no gc mode).
        self._scope: Any = None  # moderngl.Scope
        self._scope_fbo: moderngl.Framebuffer | None = None

    def set_text(self, text: str) -> None:
        """The text to show; "" shows nothing.

        Lines are separated by newlines, and columns within a line by tabs:
        each column starts where the widest cell of the one before it ends
        (the font is proportional, so spaces cannot line things up).
        """
        if text == self._text:
            return
        self._text = text
        if self._texture is not None:
            self._texture.release()
            self._texture = None
        if not text:
            return
        rows = [line.split("\t") for line in text.split("\n")]
        probe = ImageDraw.Draw(Image.new("L", (1, 1)))
        ncols = max(len(r) for r in rows)
        gap = probe.textlength("    ", font=self._font)
        # A line with one cell spans the columns: it does not widen the first.
        multi = [r for r in rows if len(r) > 1] or rows
        widths = [max((probe.textlength(r[c], font=self._font) for r in multi if len(r) > c),
                      default=0.0) for c in range(ncols)]
        starts = [_PAD + sum(widths[:c]) + gap * c for c in range(ncols)]
        spans = [probe.textlength(r[0], font=self._font) for r in rows if len(r) == 1]
        ascent, descent = self._font.getmetrics()
        line_h = ascent + descent + 2
        w = int(max(starts[-1] + widths[-1], _PAD + max(spans, default=0.0))) + _PAD
        h = line_h * len(rows) + 2 * _PAD
        image = Image.new("RGBA", (w, h), (0, 0, 0, 160))
        draw = ImageDraw.Draw(image)
        for i, row in enumerate(rows):
            for c, cell in enumerate(row):
                draw.text((starts[c], _PAD + i * line_h), cell, font=self._font,
                          fill=(255, 255, 255, 255))
        # Pillow's rows run top-down, GL's bottom-up: the quad's uv flips them.
        self._texture = self.ctx.texture((w, h), 4, np.asarray(image).tobytes())
        self._texture.filter = (moderngl.NEAREST, moderngl.NEAREST)

    def draw(self, framebuffer: moderngl.Framebuffer, size: tuple[int, int]) -> None:
        """Blend the text over ``framebuffer``, whose viewport is ``size`` (w, h) pixels."""
        if self._texture is None:
            return
        fw, fh = size
        if fw <= 0 or fh <= 0:
            return
        tw, th = self._texture.size
        x0, y1 = -1.0, 1.0
        x1 = -1.0 + 2.0 * tw / fw
        y0 = 1.0 - 2.0 * th / fh
        self._prog["rect"].value = (x0, y0, x1, y1)
        if self._scope_fbo is not framebuffer:
            if self._scope is not None:
                self._scope.release()
            self._scope = self.ctx.scope(framebuffer, enable_only=moderngl.BLEND)
            self._scope_fbo = framebuffer
        self._texture.use(0)
        self._prog["text"].value = 0
        with self._scope:
            self.ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
            self._vao.render(moderngl.TRIANGLE_STRIP, vertices=4)
            self.ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA  # default

    def release(self) -> None:
        if self._texture is not None:
            self._texture.release()
            self._texture = None
        if self._scope is not None:
            self._scope.release()
            self._scope = self._scope_fbo = None
        self._vao.release()
        self._prog.release()
