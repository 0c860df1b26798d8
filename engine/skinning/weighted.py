"""Weighted skinning on the CPU: linear blend (LBS) and dual quaternions (DQS).

A :class:`WeightedLayout` (kind ``"weighted"``) is the sibling of
:class:`~engine.skinning.layout.RigidLayout`: its vertices carry up to K = 4 (or 8)
palette slots and weights instead of one slot.
Vertices are the model's own (no splitting by slot), so vertices that coincide
at rest and have the same weights stay together when posed.

* **LBS**: ``p' = (sum_k w_k S_k) [p, 1]``; the normal is the blended 3x3 times
  ``n``, renormalised. As the palette is linear in the blend, a frame is one
  sparse product ``X @ P`` (X: (2V, 4S) weights times ``[p, 1]`` and ``[n, 0]``,
  P: (4S, 3N) the transposed top rows of every instance's palette), so the cost
  is ``V * K * 4`` multiply-adds per instance with no (V, 3, 4) temporaries.
* **DQS** (Kavan et al. 2007): each ``S_k`` as a unit dual quaternion, signs
  aligned to the vertex's first influence, blended, normalised, applied; the
  normal is rotated by the blended rotation. A palette that is rigid times one
  uniform scale per instance (``Placement.scale``) is handled exactly: the scale
  is applied to the rest vertex first. Any other scale (shear, non-uniform, or
  joints scaled differently, e.g. a glTF scale animation) falls back to LBS for
  that instance with one warning.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import scipy.sparse as sp

from engine.formats.errors import LoadWarning
from engine.formats.model import Model
from engine.skinning.layout import SkinLayout
from engine.skinning.methods import BLENDS, LayoutKind, by_blend

log = logging.getLogger(__name__)

#: The blends a weighted layout takes (``lbs``, ``dqs``), from the skin methods table.
METHODS = BLENDS


@dataclass
class WeightedLayout(SkinLayout):
    """A :class:`SkinLayout` with K influences per vertex.

    Attributes (beyond :class:`SkinLayout`'s):
        joints: (V, K) uint32 palette slots (slot ``num_joints`` is static).
        weights: (V, K) float32, rows summing to 1, unused influences 0.
        method: ``"lbs"`` or ``"dqs"``, how both paths blend this layout
            (:meth:`with_method` shares the arrays under another method).

    Weighted layouts have no incremental form: a blend of frame-to-frame steps is not
    the blend of the poses, so they are always skinned from the rest pose with
    absolute palettes.

    ``bone_index`` holds each vertex's heaviest slot (informational); vertices
    are not sorted by slot, so ``bone_ranges`` is the whole range for slot 0
    and the rigid per-slot CPU path does not apply.
    """

    joints: np.ndarray
    weights: np.ndarray
    method: str = "lbs"

    kind: ClassVar[LayoutKind] = "weighted"

    @property
    def num_influences(self) -> int:
        return int(self.joints.shape[1])

    def with_method(self, method: str) -> WeightedLayout:
        """The same layout (arrays shared) blended by ``method``."""
        if method not in METHODS:
            raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
        from dataclasses import replace

        return self if method == self.method else replace(self, method=method)


def build_weighted_layout(model: Model, joints: np.ndarray, weights: np.ndarray,
                          num_joints: int, max_influences: int = 4) -> WeightedLayout:
    """Lay ``model`` out for weighted skinning.

    Args:
        model: the mesh; its vertices are kept as they are (no split).
        joints: (V, k) int palette slots, ``num_joints`` (or -1) for static.
        weights: (V, k) float, >= 0; each row is limited to its ``max_influences``
            largest and renormalised (an all-zero row becomes static).
        num_joints: J; the palette has J + 1 slots.
        max_influences: 4 or 8.
    """
    if max_influences not in (4, 8):
        raise ValueError(f"max_influences: expected 4 or 8, got {max_influences}")
    nv = model.num_vertices
    j = np.asarray(joints, np.int64)
    w = np.asarray(weights, np.float64)
    if j.shape != w.shape or j.ndim != 2 or j.shape[0] != nv:
        raise ValueError(f"joints, weights: expected matching ({nv}, k), got {j.shape}, "
                         f"{w.shape}")
    if np.any(w < 0) or not np.all(np.isfinite(w)):
        raise ValueError("weights: must be finite and >= 0")
    j = np.where(j < 0, num_joints, j)
    if j.size and j.max() > num_joints:
        raise ValueError(f"joints: slot {int(j.max())} >= num_slots {num_joints + 1}")
    k = j.shape[1]
    if k > max_influences:
        top = np.argsort(-w, axis=1, kind="stable")[:, :max_influences]
        j = np.take_along_axis(j, top, 1)
        w = np.take_along_axis(w, top, 1)
    kk = max_influences if k > 4 else 4
    jj = np.full((nv, kk), num_joints, np.int64)
    ww = np.zeros((nv, kk))
    jj[:, : j.shape[1]] = j
    ww[:, : w.shape[1]] = w
    total = ww.sum(axis=1)
    empty = total <= 0
    jj[empty, 0] = num_joints
    ww[empty, 0] = 1.0
    ww /= ww.sum(axis=1, keepdims=True)
    jj = np.where(ww > 0, jj, jj[:, :1])  # unused influences point at a used slot
    heaviest = jj[np.arange(nv), np.argmax(ww, axis=1)] if nv else np.zeros(0, np.int64)
    ranges = np.zeros((num_joints + 1, 2), np.int64)
    ranges[0] = (0, nv)
    return WeightedLayout(
        rest_positions=np.ascontiguousarray(model.positions, np.float32),
        rest_normals=np.ascontiguousarray(model.normals, np.float32),
        uvs=np.ascontiguousarray(model.uvs, np.float32),
        bone_index=heaviest.astype(np.uint32),
        bone_ranges=ranges,
        triangles=np.ascontiguousarray(model.triangles, np.uint32),
        parts=list(model.parts),
        vertex_source=np.arange(nv, dtype=np.int64),
        num_joints=int(num_joints),
        joints=jj.astype(np.uint32),
        weights=ww.astype(np.float32),
    )


def rigid_as_weighted(layout: SkinLayout, num_influences: int = 4) -> WeightedLayout:
    """A rigid layout as a weighted one (weight 1 on its slot), for a mixed dispatch."""
    if layout.kind != "rigid":
        raise ValueError(f"layout: expected a rigid layout, got a {layout.kind} one")
    nv = layout.num_vertices
    j = np.zeros((nv, num_influences), np.uint32)
    j[:] = np.asarray(layout.bone_index, np.uint32)[:, None]
    w = np.zeros((nv, num_influences), np.float32)
    w[:, 0] = 1.0
    return WeightedLayout(
        rest_positions=layout.rest_positions, rest_normals=layout.rest_normals,
        uvs=layout.uvs, bone_index=layout.bone_index, bone_ranges=layout.bone_ranges,
        triangles=layout.triangles, parts=layout.parts, vertex_source=layout.vertex_source,
        num_joints=layout.num_joints, joints=j, weights=w)


# ------------------------------------------------------------------ dual quaternions


def _rotation_quaternions(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions (w, x, y, z)."""
    m = np.asarray(r, np.float64)
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    cand = np.stack([
        np.stack([1 + tr, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0],
                  m[..., 1, 0] - m[..., 0, 1]], -1),
        np.stack([m[..., 2, 1] - m[..., 1, 2], 1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2],
                  m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], -1),
        np.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0],
                  1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2], m[..., 1, 2] + m[..., 2, 1]],
                 -1),
        np.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0],
                  m[..., 1, 2] + m[..., 2, 1], 1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2]],
                 -1),
    ], -2)  # (..., 4 candidates, 4): candidate c has 4 q_c^2 as its c-th entry
    diag = np.stack([1 + tr, 1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2],
                     1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2],
                     1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2]], -1)
    best = np.argmax(diag, axis=-1)
    q = np.take_along_axis(cand, best[..., None, None], -2)[..., 0, :]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = (a[..., i] for i in range(4))
    bw, bx, by, bz = (b[..., i] for i in range(4))
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], -1)


def palette_scales(palettes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per instance, the uniform scale of (N, S, 4, 4) palettes and whether it is one.

    Returns:
        scale: (N,) float64, the cube root of the first slot's determinant;
        rigid: (N,) bool, every slot is a rotation times that scale (to 1e-4).
    """
    r = np.asarray(palettes[..., :3, :3], np.float64)
    gram = np.swapaxes(r, -1, -2) @ r  # s^2 I for rotation times scale s
    s2 = np.trace(gram, axis1=-2, axis2=-1) / 3.0
    scale = np.sqrt(s2[:, 0]) if s2.size else np.ones(r.shape[0])
    dev = np.abs(gram - s2[..., None, None] * np.eye(3)).max(axis=(-1, -2)) / np.maximum(
        s2, 1e-30)
    same = np.abs(np.sqrt(s2) - scale[:, None]) <= 1e-4 * np.maximum(scale[:, None], 1e-30)
    det_ok = np.linalg.det(r) > 0
    rigid = np.all((dev <= 1e-4) & same & det_ok, axis=1) & (scale > 0)
    return scale, rigid


def dual_quaternions(palettes: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """(N, S, 4, 4) palettes of rotation times ``scale[n]`` -> (N, S, 8) float64 unit dual
    quaternions ``[real (w, x, y, z), dual (w, x, y, z)]`` of their rigid part."""
    pal = np.asarray(palettes, np.float64)
    r = pal[..., :3, :3] / scale[:, None, None, None]
    q = _rotation_quaternions(r)
    t = np.zeros(pal.shape[:-2] + (4,))
    t[..., 1:] = pal[..., :3, 3]
    d = 0.5 * _qmul(t, q)
    return np.concatenate([q, d], -1)


def dqs_rows(palettes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Palette rows for the GPU's DQS path: (N, S, 3, 4) float32 ``[real, dual, (s, 0, 0, 0)]``
    per slot, and (N,) bool, the instances that are rigid-times-uniform-scale (the others
    must use LBS)."""
    scale, rigid = palette_scales(palettes)
    safe = np.where(rigid, scale, 1.0)
    out = np.zeros(palettes.shape[:-2] + (3, 4), np.float32)
    if palettes.size:
        dq = dual_quaternions(np.where(rigid[:, None, None, None], palettes,
                                       np.eye(4, dtype=palettes.dtype)), safe)
        out[..., 0, :] = dq[..., :4]
        out[..., 1, :] = dq[..., 4:]
        out[..., 2, 0] = safe[:, None]
    return out, rigid


def warn_scaled_palette(what: str) -> None:
    """The warning that DQS fell back to LBS for ``what`` (callers warn once each)."""
    warnings.warn(f"{what}: palette has non-uniform or per-joint scale; dual "
                  "quaternion skinning falls back to linear blend", LoadWarning,
                  stacklevel=3)


# ------------------------------------------------------------------ the skinner


class WeightedSkinner:
    """Skins ``num_instances`` copies of a :class:`WeightedLayout` with LBS or DQS.

    Attributes:
        vertices: (N, V, 6) float32 ``[px py pz nx ny nz]`` (the GPU's "3f 3f" format).
        positions, normals: (N, V, 3) float32 views of it.
    """

    def __init__(self, layout: WeightedLayout, num_instances: int = 1,
                 method: str | None = None, name: str = "model",
                 out: np.ndarray | None = None) -> None:
        method = layout.method if method is None else method
        if method not in METHODS:
            raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
        if num_instances < 1:
            raise ValueError(f"num_instances: must be >= 1, got {num_instances}")
        self.layout, self.num_instances, self.method, self.name = (
            layout, int(num_instances), method, name)
        nv, ns, k = layout.num_vertices, layout.num_slots, layout.num_influences
        if out is not None and (out.shape != (num_instances, nv, 6) or out.dtype != np.float32):
            raise ValueError(f"out: expected ({num_instances}, {nv}, 6) float32, got "
                             f"{out.shape} {out.dtype}")
        self.vertices = np.zeros((num_instances, nv, 6), np.float32) if out is None else out
        self.positions = self.vertices[..., :3]
        self.normals = self.vertices[..., 3:]
        j = layout.joints.astype(np.int64)
        w = layout.weights.astype(np.float32)
        p = layout.rest_positions.astype(np.float32)
        n = layout.rest_normals.astype(np.float32)
        # X (2V, 4S): row v = sum_k w_k [p_v, 1] in slot j_k's 4 columns, row V + v the same
        # with [n_v, 0]; zero weights dropped.
        rows = np.repeat(np.arange(nv), k * 4).reshape(nv, k, 4)
        cols = (j[:, :, None] * 4 + np.arange(4)).astype(np.int64)
        hp = np.concatenate([p, np.ones((nv, 1), np.float32)], 1)
        hn = np.concatenate([n, np.zeros((nv, 1), np.float32)], 1)
        vp = w[:, :, None] * hp[:, None, :]
        vn = w[:, :, None] * hn[:, None, :]
        keep = np.broadcast_to((w > 0)[:, :, None], vp.shape)
        data = np.concatenate([vp[keep], vn[keep]])
        r_all = np.concatenate([rows[keep], rows[keep] + nv])
        c_all = np.concatenate([cols[keep], cols[keep]])
        self._x = sp.csr_matrix((data, (r_all, c_all)), shape=(2 * nv, 4 * ns), dtype=np.float32)
        self._pal = np.zeros((4 * ns, 3 * num_instances), np.float32)
        self._j, self._w = j, w.astype(np.float64)
        self._p, self._n = p.astype(np.float64), n.astype(np.float64)
        self._warned = False

    def skin(self, palettes: np.ndarray) -> None:
        """Skin the rest pose with (N, S, 4, 4) float32 absolute palettes into ``vertices``."""
        pal = np.asarray(palettes)
        shape = (self.num_instances, self.layout.num_slots, 4, 4)
        if pal.shape != shape:
            raise ValueError(f"palettes: expected {shape}, got {pal.shape}")
        if by_blend(self.method).encoding == "dual_quaternion":
            scale, rigid = palette_scales(pal)
            if not rigid.all() and not self._warned:
                self._warned = True
                warn_scaled_palette(self.name)
            self._lbs(pal, np.flatnonzero(~rigid))
            idx = np.flatnonzero(rigid)
            if idx.size:
                self._dqs(pal[idx], scale[idx], idx)
        else:
            self._lbs(pal, np.arange(self.num_instances))

    def _lbs(self, pal: np.ndarray, instances: np.ndarray) -> None:
        if not instances.size:
            return
        ns, nv = self.layout.num_slots, self.layout.num_vertices
        # P[4s + c, 3i + r] = palette[i, s, r, c]
        top = pal[instances, :, :3, :]  # (n, S, 3, 4)
        m = np.ascontiguousarray(top.transpose(1, 3, 0, 2)).reshape(4 * ns, 3 * instances.size)
        out = np.asarray(self._x @ m)  # (2V, 3n)
        res = out.reshape(2, nv, instances.size, 3).transpose(2, 1, 0, 3).reshape(
            instances.size, nv, 6)
        nrm = res[..., 3:]
        ln = np.sqrt(np.einsum("...i,...i->...", nrm, nrm))
        nrm /= np.maximum(ln, 1e-30)[..., None]
        self.vertices[instances] = res

    def _dqs(self, pal: np.ndarray, scale: np.ndarray, instances: np.ndarray) -> None:
        dq = dual_quaternions(pal, scale)  # (n, S, 8)
        res = dqs_blend(dq, self._j, self._w, self._p * scale[:, None, None], self._n)
        self.vertices[instances] = res


def dqs_blend(dq: np.ndarray, joints: np.ndarray, weights: np.ndarray, points: np.ndarray,
              normals: np.ndarray) -> np.ndarray:
    """DQS of (V, 3) ``normals`` and (n, V, 3) (or (V, 3)) ``points`` with (n, S, 8) unit dual
    quaternions, (V, K) slots and weights -> (n, V, 6) float32 positions and normals."""
    d = dq[:, joints]  # (n, V, K, 8)
    sign = np.where(np.einsum("nvkc,nvc->nvk", d[..., :4], d[:, :, 0, :4]) < 0, -1.0, 1.0)
    b = np.einsum("nvk,nvkc->nvc", weights[None] * sign, d)
    ln = np.linalg.norm(b[..., :4], axis=-1, keepdims=True)
    b /= np.maximum(ln, 1e-30)
    w0, v = b[..., 0:1], b[..., 1:4]
    we, ve = b[..., 4:5], b[..., 5:8]
    p = np.broadcast_to(points, v.shape)
    pos = p + 2 * np.cross(v, np.cross(v, p) + w0 * p) + 2 * (w0 * ve - we * v + np.cross(v, ve))
    n = np.broadcast_to(normals, v.shape)
    nrm = n + 2 * np.cross(v, np.cross(v, n) + w0 * n)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=-1, keepdims=True), 1e-30)
    return np.concatenate([pos, nrm], -1).astype(np.float32)


def skin_weighted(layout: WeightedLayout, palettes: np.ndarray,
                  method: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One-shot weighted skinning of (N, S, 4, 4) or (S, 4, 4) palettes.

    Returns:
        positions, normals: (N, V, 3) float32 (or (V, 3) for one palette).
    """
    pal = np.asarray(palettes, np.float32)
    single = pal.ndim == 3
    if single:
        pal = pal[None]
    sk = WeightedSkinner(layout, pal.shape[0], method)
    sk.skin(pal)
    if single:
        return sk.positions[0].copy(), sk.normals[0].copy()
    return sk.positions.copy(), sk.normals.copy()
