"""The numpy CPU skinning path, on the shared :class:`~engine.skinning.layout.SkinLayout`.

Each slot's vertices are contiguous, so a frame is, per occupied slot, one
small matrix product over that slot's vertices *for every instance at once*
(``(n, 3) @ (N, 3, 3) -> (N, n, 3)``), written straight into preallocated
``(N, V, 3)`` float32 outputs: no allocation proportional to the mesh per frame.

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

    Attributes:
        layout: the shared vertex layout.
        positions: (N, V, 3) float32 skinned positions (world space).
        normals: (N, V, 3) float32 skinned unit normals.
    """

    def __init__(self, layout: SkinLayout, num_instances: int = 1) -> None:
        if num_instances < 1:
            raise ValueError(f"num_instances: must be >= 1, got {num_instances}")
        self.layout = layout
        self.num_instances = int(num_instances)
        nv = layout.num_vertices
        self.positions = np.zeros((num_instances, nv, 3), np.float32)
        self.normals = np.zeros((num_instances, nv, 3), np.float32)
        self._ranges = [
            (int(s), int(layout.bone_ranges[s, 0]), int(layout.bone_ranges[s, 1]))
            for s in layout.occupied_slots()
        ]
        self._rt = np.empty((num_instances, layout.num_slots, 3, 3), np.float32)
        self._nt = np.empty((num_instances, layout.num_slots, 3, 3), np.float32)
        self._t = np.empty((num_instances, layout.num_slots, 1, 3), np.float32)
        longest = max((b - a for _, a, b in self._ranges), default=0)
        self._scratch = np.empty((num_instances, longest, 3), np.float32)
        self._scratch2 = np.empty((num_instances, longest, 3), np.float32)

    def _split(self, palettes: np.ndarray, normals: bool) -> None:
        _check("palettes", palettes, (self.num_instances, self.layout.num_slots, 4, 4))
        # Row-vector form: p'^T = p^T R^T + t^T, so each range is (n, 3) @ (3, 3).
        self._rt[...] = np.swapaxes(palettes[..., :3, :3], -1, -2)
        self._t[...] = palettes[..., None, :3, 3]
        if normals:
            self._nt[...] = np.swapaxes(normal_matrices(palettes), -1, -2)

    def absolute(self, palettes: np.ndarray) -> None:
        """Skin the rest pose with absolute palettes (N, S, 4, 4) float32 into
        ``positions`` / ``normals``."""
        self._split(palettes, normals=True)
        rp, rn = self.layout.rest_positions, self.layout.rest_normals
        pos, nrm, rt, nt, t = self.positions, self.normals, self._rt, self._nt, self._t
        for s, a, b in self._ranges:
            out = pos[:, a:b]
            np.matmul(rp[a:b], rt[:, s], out=out)
            out += t[:, s]
            np.matmul(rn[a:b], nt[:, s], out=nrm[:, a:b])

    def incremental(self, increments: np.ndarray) -> None:
        """Apply the seed's per-frame increments (N, S, 4, 4) float32 to ``positions``
        and ``normals`` in place (normals through ``N = v + n``)."""
        self._split(increments, normals=False)
        pos, nrm, rt, t = self.positions, self.normals, self._rt, self._t
        for s, a, b in self._ranges:
            n = b - a
            v_new = self._scratch[:, :n]
            tip = self._scratch2[:, :n]
            np.matmul(pos[:, a:b], rt[:, s], out=v_new)
            v_new += t[:, s]  # v* = M_G v
            np.add(pos[:, a:b], nrm[:, a:b], out=tip)  # N = v + n
            np.matmul(tip, rt[:, s], out=nrm[:, a:b])
            nrm[:, a:b] += t[:, s]  # N* = M_G N
            nrm[:, a:b] -= v_new  # n* = N* - v*
            pos[:, a:b] = v_new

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
