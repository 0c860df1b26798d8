"""The renderer's line overlays: the world axes and the characters' skeletons.

:func:`line_vertices` builds the lines as numpy (no GL); :class:`LineOverlay`
draws them with one dynamic buffer, grown when needed, which the renderer
releases with the rest of its GL objects.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import cast

import moderngl
import numpy as np

from engine.skinning.protocols import SkinnedBatch

YELLOW = np.array([1.0, 0.85, 0.1])


def axes_lines(length: float) -> np.ndarray:
    """(6, 6) float64 line vertices (position, colour): X red, Y green, Z blue."""
    out = np.zeros((6, 6))
    for axis in range(3):
        out[2 * axis + 1, axis] = float(length)
        out[2 * axis:2 * axis + 2, 3 + axis] = 1.0
    return out


def skeleton_lines(batches: Sequence[SkinnedBatch]) -> Iterator[np.ndarray]:
    """Joint-to-parent segments of every character's current pose (world space), as
    (6,) vertices (position, yellow) two by two."""
    for batch in batches:
        for ch in batch.characters:
            g = ch.G
            world = ch.world_matrices()[:, :3, 3] @ g[:3, :3].T + g[:3, 3]
            for j, parent in enumerate(ch.motions[0].parents):
                if parent >= 0:
                    yield np.r_[world[parent], YELLOW]
                    yield np.r_[world[j], YELLOW]


def line_vertices(batches: Sequence[SkinnedBatch], *, axes: float | None,
                  skeleton: bool) -> tuple[np.ndarray, int]:
    """(L, 6) float32 line vertices (position, colour) and how many of them are axes
    (``axes``: their length, None for none; ``skeleton``: every character's bones)."""
    parts = [axes_lines(axes)] if axes is not None else []
    if skeleton:
        bones = list(skeleton_lines(batches))
        if bones:
            parts.append(np.asarray(bones))
    if not parts:
        return np.zeros((0, 6), np.float32), 0
    return np.concatenate(parts).astype(np.float32), 6 if axes is not None else 0


class LineOverlay:
    """Draws line vertices with ``program`` (``raster/lines``); see the module docstring."""

    def __init__(self, ctx: moderngl.Context, program: moderngl.Program) -> None:
        self.ctx = ctx
        self.program = program
        self._buffer: moderngl.Buffer | None = None
        self._vao: moderngl.VertexArray | None = None
        self._capacity = 0

    def draw(self, data: np.ndarray, axes: int, vp_bytes: bytes) -> None:
        """Axes (the first ``axes`` vertices) depth-tested; the skeleton shows through
        the meshes it drives."""
        if not len(data):
            return
        if self._vao is None or self._buffer is None or data.nbytes > self._capacity:
            self.release()
            self._capacity = max(data.nbytes, 4096)
            self._buffer = self.ctx.buffer(reserve=self._capacity, dynamic=True)
            self._vao = self.ctx.vertex_array(
                self.program, [(self._buffer, "3f 3f", "in_position", "in_color")])
        self._buffer.write(data.tobytes())
        cast(moderngl.Uniform, self.program["view_projection"]).write(vp_bytes)
        self.ctx.enable(moderngl.DEPTH_TEST)
        if axes:
            self._vao.render(moderngl.LINES, vertices=axes)
        if len(data) > axes:
            self.ctx.disable(moderngl.DEPTH_TEST)
            self._vao.render(moderngl.LINES, vertices=len(data) - axes, first=axes)
            self.ctx.enable(moderngl.DEPTH_TEST)

    def release(self) -> None:
        if self._vao is not None:
            self._vao.release()
        if self._buffer is not None:
            self._buffer.release()
        self._vao = self._buffer = None
        self._capacity = 0
