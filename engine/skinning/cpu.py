"""The numpy CPU skinning path, on the shared :class:`~engine.skinning.layout.SkinLayout`.

Each slot's vertices are contiguous, so a frame is, per occupied slot, one
small matrix product over that slot's vertices for every instance
(``(n, 7) @ (N, 7, 6) -> (N, n, 6)``), written straight into a preallocated
interleaved ``(N, V, 6)`` float32 output: no allocation proportional to the
mesh per frame.

* absolute: ``p' = R p + t`` and ``n' = R n / cbrt(det R)`` from the rest pose
  (see :func:`~engine.skinning.palette.normal_matrices`);
* incremental (the seed's): ``v* = M_G v`` and, for the normals,
  ``N = v + n, N* = M_G N, n* = N* - v*``, applied to the previous frame's
  vertices in place.
"""

from __future__ import annotations

import numpy as np

from engine.skinning.layout import SkinLayout
from engine.skinning.palette import normal_matrices


def _check(name: str, a: np.ndarray, shape: tuple[int, ...]) -> None:
    if a.dtype != np.float32 or a.shape != shape:
        raise ValueError(f"{name}: expected {shape} float32, got {a.shape} {a.dtype}")


class CpuSkinner:
    """Skins ``num_instances`` copies of one layout, each with its own palette.

    The output is one interleaved ``vertices`` (N, V, 6) float32 buffer,
    ``[px py pz nx ny nz]`` per vertex: the GPU path's "3f 3f" vertex format,
    so it uploads as it is. The rest pose is kept as homogeneous rows
    ``[p, n, 1]`` (V, 7), so each slot range of every instance is a single
    ``(n, 7) @ (7, 6)`` product: rotation, translation and normal matrix at once,
    which runs close to the speed of a plain copy.

    Attributes:
        layout: the shared vertex layout.
        vertices: (N, V, 6) float32 interleaved skinned positions and normals (world space).
        positions: (N, V, 3) float32 view of ``vertices[..., :3]``.
        normals: (N, V, 3) float32 view of ``vertices[..., 3:]`` (unit length).
    """

    def __init__(self, layout: SkinLayout, num_instances: int = 1) -> None:
        if num_instances < 1:
            raise ValueError(f"num_instances: must be >= 1, got {num_instances}")
        self.layout = layout
        self.num_instances = int(num_instances)
        nv, ns = layout.num_vertices, layout.num_slots
        self.vertices = np.zeros((num_instances, nv, 6), np.float32)
        self.positions = self.vertices[..., :3]
        self.normals = self.vertices[..., 3:]
        from engine.skinning.weighted import WeightedLayout, WeightedSkinner

        # A weighted layout is blended (LBS or DQS) by its own skinner, into these arrays.
        self._weighted = (WeightedSkinner(layout, num_instances, out=self.vertices)
                          if isinstance(layout, WeightedLayout) else None)
        self._rest = np.empty((nv, 7), np.float32)
        self._rest[:, :3] = layout.rest_positions
        self._rest[:, 3:6] = layout.rest_normals
        self._rest[:, 6] = 1.0
        self._ranges = [
            (int(s), int(layout.bone_ranges[s, 0]), int(layout.bone_ranges[s, 1]))
            for s in layout.occupied_slots()
        ]
        # Per instance and slot, the (7, 6) matrix of the row-vector form
        # [p', n'] = [p, n, 1] @ M: rows 0-2 carry R^T (positions), rows 3-5 the
        # normal matrix, row 6 the translation. The zero blocks are written once.
        self._m = np.zeros((num_instances, ns, 7, 6), np.float32)
        self._inc = np.zeros((num_instances, ns, 7, 6), np.float32)
        longest = max((b - a for _, a, b in self._ranges), default=0)
        self._state = np.empty((num_instances, longest, 7), np.float32)
        self._state[..., 6] = 1.0

    def _palettes(self, palettes: np.ndarray) -> np.ndarray:
        pal = np.asarray(palettes)
        _check("palettes", pal, (self.num_instances, self.layout.num_slots, 4, 4))
        return pal

    def absolute(self, palettes: np.ndarray) -> None:
        """Skin the rest pose with absolute palettes (N, S, 4, 4) float32 into ``vertices``."""
        pal = self._palettes(palettes)
        if self._weighted is not None:
            self._weighted.skin(pal)
            return
        m = self._m
        m[..., :3, :3] = np.swapaxes(pal[..., :3, :3], -1, -2)
        m[..., 3:6, 3:6] = np.swapaxes(normal_matrices(pal), -1, -2)
        m[..., 6, :3] = pal[..., :3, 3]
        rest, out = self._rest, self.vertices
        for s, a, b in self._ranges:
            np.matmul(rest[a:b], m[:, s], out=out[:, a:b])

    def incremental(self, increments: np.ndarray) -> None:
        """Apply the seed's per-frame increments M_G (N, S, 4, 4) float32 to ``vertices``
        in place: ``v* = M_G v``; ``N = v + n, N* = M_G N, n* = N* - v*``.

        ``[v*, N*] = [v, n, 1] @ M`` is one product per slot range (``N = v + n``
        summed inside it), then ``n* = N* - v*``; ``vertices`` is the state, so a
        caller may overwrite it (e.g. with GPU results) between frames.
        """
        pal = self._palettes(increments)
        if self._weighted is not None:  # no incremental form: its palettes are absolute
            self._weighted.skin(pal)
            return
        m = self._inc
        rt = np.swapaxes(pal[..., :3, :3], -1, -2)
        m[..., :3, :3] = rt
        m[..., :3, 3:6] = rt
        m[..., 3:6, 3:6] = rt
        m[..., 6, :3] = pal[..., :3, 3]
        m[..., 6, 3:] = pal[..., :3, 3]
        out = self.vertices
        for s, a, b in self._ranges:
            st = self._state[:, : b - a]
            cur = out[:, a:b]
            st[..., :6] = cur  # [v, n, 1]
            np.matmul(st, m[:, s], out=cur)  # [v*, N*] = [M_G v, M_G (v + n)]
            np.subtract(cur[..., 3:], cur[..., :3], out=cur[..., 3:])  # n* = N* - v*

    def reset(self, palettes: np.ndarray) -> None:
        """Start incremental playback from the absolute pose of ``palettes``."""
        self.absolute(palettes)


def skin(
    layout: SkinLayout,
    palettes: np.ndarray,
    positions_out: np.ndarray | None = None,
    normals_out: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One-shot absolute skinning (allocates a skinner; use :class:`CpuSkinner` per frame).

    Args:
        layout: the vertex layout.
        palettes: (N, S, 4, 4) or (S, 4, 4) float32.
        positions_out, normals_out: optional (N, V, 3) float32 to copy into.

    Returns:
        positions, normals: (N, V, 3) float32 (or (V, 3) for a single palette).
    """
    pal = np.asarray(palettes, dtype=np.float32)
    single = pal.ndim == 3
    if single:
        pal = pal[None]
    sk = CpuSkinner(layout, pal.shape[0])
    sk.absolute(pal)
    p, n = sk.positions, sk.normals
    if positions_out is not None:
        _check("positions_out", positions_out, p.shape)
        positions_out[...] = p
        p = positions_out
    if normals_out is not None:
        _check("normals_out", normals_out, n.shape)
        normals_out[...] = n
        n = normals_out
    if single:
        return p[0], n[0]
    return p, n
