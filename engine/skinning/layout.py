"""The vertex layout both skinning paths share (numpy CPU path and GL compute pass).

A model is re-laid out once, after binding, so that

* every vertex is driven by exactly one palette *slot* (rigid, segmented
  skinning: a triangle follows one bone), vertices shared between triangles of
  different slots being split;
* each slot's vertices are contiguous (``bone_ranges``), so the CPU path does
  one small matrix product per slot range and the GPU reads the palette
  coherently;
* positions and normals are tightly packed float32 xyz (12 bytes each: the
  48-bytes-a-vertex floor of in + out), with ``bone_index`` beside them.

Palette slots: slot ``s < num_joints`` is joint ``s`` of the motion; the last
slot (``num_joints``) is the *static* slot, the identity-from-rest transform
(times the instance's G) that drives triangles whose group bound to no joint.

Palettes are ``(..., num_slots, 4, 4)`` float32 matrices that act on column
vectors (``p' = M @ [p, 1]``), row-major in numpy.

The CPU path (:class:`engine.skinning.cpu.CpuSkinner`) writes one interleaved
``(N, V, 6)`` float32 array per layout, ``[px py pz nx ny nz]``: the GPU's
"3f 3f" vertex format, instance after instance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from engine.formats.model import Model, Part
from engine.skinning.methods import LayoutKind


@dataclass
class SkinLayout:
    """A model's vertices laid out for skinning: what both kinds share.

    The two kinds are sibling types, told apart by :attr:`kind`:
    :class:`RigidLayout` (``"rigid"``: one palette slot a vertex) and
    :class:`~engine.skinning.weighted.WeightedLayout` (``"weighted"``: up to 4 or 8
    weighted slots a vertex). The skin methods table
    (:mod:`engine.skinning.methods`) says which kind each method needs.

    Attributes:
        rest_positions: (V, 3) float32, rest-pose positions, slot-contiguous.
        rest_normals: (V, 3) float32, rest-pose unit normals.
        uvs: (V, 2) float32.
        bone_index: (V,) uint32, the palette slot of each vertex (non-decreasing).
        bone_ranges: (S, 2) int64, ``[start, stop)`` of each slot's vertices.
        triangles: (T, 3) uint32, the model's triangles (same order, so the
            model's ``parts`` still apply) with indices into this layout.
        parts: the model's parts.
        vertex_source: (V,) int64, the model vertex each layout vertex came from.
        num_joints: J; the palette has ``num_slots = J + 1`` entries.
    """

    rest_positions: np.ndarray
    rest_normals: np.ndarray
    uvs: np.ndarray
    bone_index: np.ndarray
    bone_ranges: np.ndarray
    triangles: np.ndarray
    parts: list[Part]
    vertex_source: np.ndarray
    num_joints: int

    #: ``"rigid"`` or ``"weighted"`` (set by each subclass).
    kind: ClassVar[LayoutKind]

    def __post_init__(self) -> None:
        if not hasattr(self, "kind"):
            raise TypeError("SkinLayout is the layouts' base: make a RigidLayout "
                            "(build_layout) or a WeightedLayout (build_weighted_layout)")

    @property
    def weighted(self) -> bool:
        """Whether the vertices blend weighted slots (``kind == "weighted"``)."""
        return self.kind == "weighted"

    @property
    def num_vertices(self) -> int:
        return int(self.rest_positions.shape[0])

    @property
    def num_triangles(self) -> int:
        return int(self.triangles.shape[0])

    @property
    def num_slots(self) -> int:
        return self.num_joints + 1

    @property
    def static_slot(self) -> int:
        return self.num_joints

    def occupied_slots(self) -> np.ndarray:
        """(k,) int64 slots that drive at least one vertex."""
        return np.flatnonzero(self.bone_ranges[:, 1] > self.bone_ranges[:, 0])


@dataclass
class RigidLayout(SkinLayout):
    """The rigid (segmented) layout: every vertex follows exactly one palette slot
    (``bone_index``), each slot's vertices contiguous (``bone_ranges``)."""

    kind: ClassVar[LayoutKind] = "rigid"


def build_layout(model: Model, triangle_slot: np.ndarray, num_joints: int) -> RigidLayout:
    """Lay ``model`` out for skinning.

    Args:
        model: the mesh.
        triangle_slot: (T,) int, the palette slot of each triangle: a joint
            index in ``[0, num_joints)``, or ``num_joints`` (or -1) for static.
        num_joints: J, the motion's joint count.
    """
    if num_joints < 0:
        raise ValueError(f"num_joints: must be >= 0, got {num_joints}")
    tri = np.asarray(model.triangles)
    slot = np.asarray(triangle_slot, dtype=np.int64).copy()
    if slot.shape != (tri.shape[0],):
        raise ValueError(f"triangle_slot: expected shape ({tri.shape[0]},), got {slot.shape}")
    slot[slot < 0] = num_joints
    if slot.size and slot.max() > num_joints:
        raise ValueError(f"triangle_slot: slot {int(slot.max())} >= num_slots {num_joints + 1}")
    nv = max(model.num_vertices, 1)
    # One layout vertex per distinct (slot, model vertex); np.unique sorts by
    # slot first, which makes each slot's vertices contiguous.
    keys = np.repeat(slot, 3) * nv + tri.reshape(-1).astype(np.int64)
    uniq, inverse = np.unique(keys, return_inverse=True)
    src = uniq % nv
    bone = (uniq // nv).astype(np.uint32)
    starts = np.searchsorted(bone, np.arange(num_joints + 1), side="left")
    stops = np.searchsorted(bone, np.arange(num_joints + 1), side="right")
    return RigidLayout(
        rest_positions=np.ascontiguousarray(model.positions[src], dtype=np.float32),
        rest_normals=np.ascontiguousarray(model.normals[src], dtype=np.float32),
        uvs=np.ascontiguousarray(model.uvs[src], dtype=np.float32),
        bone_index=bone,
        bone_ranges=np.stack([starts, stops], axis=1).astype(np.int64),
        triangles=inverse.reshape(-1, 3).astype(np.uint32),
        parts=list(model.parts),
        vertex_source=src.astype(np.int64),
        num_joints=int(num_joints),
    )
