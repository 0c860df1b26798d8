"""What the renderer draws, built once from a scene: numpy only, no GL.

:func:`build_draw_list` turns a scene's batches and statics into a
:class:`DrawList`:

* **buffers** (:class:`BufferData`): one index buffer over the skin pass's output
  (every instance of every batch) and, per static model, its world-space
  vertices, normals, UVs and indices; the renderer uploads them as they are;
* **draws** (:class:`Draw`): one per material part and LOD level, over a
  contiguous range of *clusters*; opaque draws in scene order (and
  ``opaque_by_state``: closed parts first), transparent ones with the centroid
  and palette row that place them for the back-to-front sort;
* **clusters** (:class:`ClusterTable`): a cluster is an index range of one draw
  (a part's triangles driven by one palette slot of one instance, or one group
  of a static part) with a bounding *sphere* (rest space, moved by its palette
  row, -1 for statics), its LOD level (-1: drawn at every level) and its LOD
  instance (characters, then dense static props; -1: none);
* **vertex orders**: with LOD, each batch's vertices sorted coarsest level
  first, so that a character at a coarse level is skinned by a short dispatch
  (``orders``, ``level_need``).

The triangles of a part are split by the palette slot of their first corner
(:func:`part_pieces`), the unit both the clusters and the LOD vertex order read.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from engine.formats.model import Material, Model
from engine.gpu.culling import bounding_sphere, closed_outward
from engine.gpu.lod import LEVEL_KEEP, simplify_cluster
from engine.skinning.layout import SkinLayout
from engine.skinning.protocols import SkinnedBatch, StaticModel

DEFAULT_MATERIAL = Material("default")
#: Static pieces (a group's triangles of one material) with fewer triangles than this
#: keep full detail at every LOD level (boxes and boards would only lose their shape).
STATIC_LOD_MIN = 200


def placement_matrix(placement: Any) -> np.ndarray:
    """(4, 4) float64 of a ``Placement`` (its ``matrix()``/``matrix``), or an array."""
    if placement is None:
        return np.eye(4)
    m = getattr(placement, "matrix", placement)
    m = m() if callable(m) else m
    m = np.asarray(m, np.float64)
    if m.shape != (4, 4):
        raise ValueError(f"placement: expected a (4, 4) matrix, got {m.shape}")
    return m


@dataclass
class Draw:
    """One material draw over clusters ``clusters`` (contiguous in its buffer's indices).

    Each frame the visible clusters' index runs are drawn; a run of adjacent
    visible clusters is one range, so a part seen whole, on every instance of a
    batch, is still one range.
    """

    material: Material
    vao: int  # index into DrawList.buffers
    clusters: slice
    cull: bool = False  # back faces culled (the part is closed and wound outward)
    level: int = 0  # LOD level of these indices; -1: drawn at every level
    # transparent parts only: rest-space centroid and the palette row that moves it
    centroid: np.ndarray | None = None
    matrix: int = -1  # index into the skin pass's palette staging, -1 = fixed


@dataclass
class BufferData:
    """The arrays of one vertex array: ``vertices is None`` for the skin pass's output.

    Attributes:
        positions, normals: (V, 3) float64 world space (statics), or None.
        uvs: (V, 2) float32.
        indices: (I,) uint32 triangle corners.
    """

    uvs: np.ndarray
    indices: np.ndarray
    positions: np.ndarray | None = None
    normals: np.ndarray | None = None

    @property
    def skinned(self) -> bool:
        return self.positions is None


@dataclass
class ClusterTable:
    """The clusters (C of them) and their bounding spheres (K), as flat arrays.

    Attributes:
        first, count: (C,) int64 index range in the draw's buffer.
        sphere: (C,) int64 the cluster's sphere.
        level: (C,) int64 LOD level, -1 for every level.
        instance: (C,) int64 LOD instance, -1 for none.
        centre: (K, 3) float64 rest-space (statics: world) sphere centres.
        radius: (K,) float64 (1e30: never culled, e.g. blended vertices).
        row: (K,) int64 palette row that moves the sphere, -1 for fixed.
    """

    first: np.ndarray
    count: np.ndarray
    sphere: np.ndarray
    level: np.ndarray
    instance: np.ndarray
    centre: np.ndarray
    radius: np.ndarray
    row: np.ndarray

    @property
    def num_instances(self) -> int:
        return int(self.instance.max()) + 1 if len(self.instance) else 0

    def triangles(self, draws: Sequence[Draw], visible: np.ndarray) -> int:
        """Triangles of ``draws`` in the clusters ``visible`` ((C,) bool)."""
        k = (np.concatenate([np.arange(d.clusters.start, d.clusters.stop) for d in draws])
             if draws else np.zeros(0, np.int64))
        return int(self.count[k[visible[k]]].sum()) // 3

    @property
    def full_triangles(self) -> int:
        """Triangles of the full-detail scene (level 0 and every-level clusters)."""
        full = np.isin(self.level, (-1, 0))
        return int(self.count[full].sum()) // 3


@dataclass
class DrawList:
    """See the module docstring."""

    buffers: list[BufferData]
    opaque: list[Draw]
    transparent: list[Draw]
    clusters: ClusterTable
    #: per batch: None (the layout's order) or the GPU order of its layout's vertices
    orders: list[np.ndarray | None]
    #: per batch, per LOD level: how many vertices of that order the level draws
    level_need: list[np.ndarray]
    #: per batch: the first output vertex of its first instance in the skin pass
    batch_offsets: list[int]

    @property
    def opaque_by_state(self) -> list[Draw]:
        """Closed (culled) parts first, open ones after: CULL_FACE changes once."""
        return sorted(self.opaque, key=lambda d: not d.cull)


class _Clusters:
    """Build-time lists of clusters (index ranges) and of their bounding spheres."""

    def __init__(self) -> None:
        self.first: list[int] = []
        self.count: list[int] = []
        self.sphere: list[int] = []
        self.level: list[int] = []
        self.instance: list[int] = []
        self.centre: list[np.ndarray] = []
        self.radius: list[float] = []
        self.row: list[int] = []

    def add_sphere(self, centre: np.ndarray, radius: float, row: int) -> int:
        self.centre.append(np.asarray(centre, np.float64))
        self.radius.append(float(radius))
        self.row.append(int(row))
        return len(self.centre) - 1

    def add(self, first: int, count: int, sphere: int, level: int, instance: int) -> int:
        self.first.append(int(first))
        self.count.append(int(count))
        self.sphere.append(int(sphere))
        self.level.append(int(level))
        self.instance.append(int(instance))
        return len(self.first) - 1

    def table(self) -> ClusterTable:
        return ClusterTable(
            np.asarray(self.first, np.int64), np.asarray(self.count, np.int64),
            np.asarray(self.sphere, np.int64), np.asarray(self.level, np.int64),
            np.asarray(self.instance, np.int64),
            np.asarray(self.centre, np.float64).reshape(-1, 3),
            np.asarray(self.radius, np.float64), np.asarray(self.row, np.int64))


def part_pieces(lay: SkinLayout) -> list[tuple[Any, np.ndarray, np.ndarray, list[np.ndarray]]]:
    """Per non-empty part of ``lay``: the part, its (T, 3) int64 triangles, the palette
    slots of their first corners and the triangles split by those slots (one piece a
    slot, a cluster's triangles)."""
    out = []
    for part in lay.parts:
        if part.count == 0:
            continue
        tris = np.asarray(lay.triangles[part.first:part.first + part.count], np.int64)
        slot_of = lay.bone_index[tris[:, 0]]
        slots = np.unique(slot_of)
        out.append((part, tris, slots, [tris[slot_of == s] for s in slots]))
    return out


def _indices(chunks: list[np.ndarray]) -> np.ndarray:
    return (np.concatenate([c.reshape(-1) for c in chunks]).astype(np.uint32)
            if chunks else np.zeros(0, np.uint32))


class _Builder:
    def __init__(self, lod: bool) -> None:
        self.lod = lod
        self.cl = _Clusters()
        self.buffers: list[BufferData] = []
        self.opaque: list[Draw] = []
        self.transparent: list[Draw] = []
        self.next_instance = 0  # LOD instances: characters, then static props
        self._lod_cache: dict[tuple[int, int], list[list[np.ndarray]]] = {}

    def levels_of(self, lay: SkinLayout, part: Any,
                  pieces: list[np.ndarray]) -> list[list[np.ndarray]]:
        """The part's pieces (one a palette slot) at every LOD level (level 0: as is)."""
        if not self.lod:
            return [pieces]
        key = (id(lay), part.first)
        if key not in self._lod_cache:
            levels = [pieces]
            for keep in LEVEL_KEEP[1:]:
                levels.append([simplify_cluster(lay.rest_positions, q, keep) for q in pieces])
            self._lod_cache[key] = levels
        return self._lod_cache[key]

    def vertex_orders(self, batches: Sequence[SkinnedBatch], slot_groups: bool
                      ) -> tuple[list[np.ndarray | None], list[np.ndarray]]:
        """Per batch the GPU order of its layout's vertices and, per LOD level, how many
        of them (a prefix of that order) the level's triangles use.

        A vertex's class is the coarsest level that draws it (transparent parts draw
        at every level): sorted by class, coarsest first, each level's vertices are a
        prefix. Without LOD (or with slot-aligned groups) the layout's order and one
        prefix: all.
        """
        orders: list[np.ndarray | None] = []
        needs: list[np.ndarray] = []
        levels = len(LEVEL_KEEP)
        for batch in batches:
            lay = batch.layout
            if not self.lod or slot_groups:
                orders.append(None)
                needs.append(np.array([lay.num_vertices], np.int64))
                continue
            cls = np.full(lay.num_vertices, -1, np.int64)
            for part, _, _, pieces in part_pieces(lay):
                material = batch.materials.get(part.material, DEFAULT_MATERIAL)
                if material.transparent:
                    for q in pieces:
                        cls[q.reshape(-1)] = levels - 1
                    continue
                for level, level_pieces in enumerate(self.levels_of(lay, part, pieces)):
                    for q in level_pieces:
                        used = q.reshape(-1)
                        cls[used] = np.maximum(cls[used], level)
            order = np.argsort(-cls, kind="stable")
            orders.append(order)
            needs.append(np.array([int((cls >= k).sum()) for k in range(levels)], np.int64))
        return orders, needs

    def skinned(self, batches: Sequence[SkinnedBatch], orders: list[np.ndarray | None],
                offsets: list[int]) -> None:
        uvs, chunks = [], []
        vao = len(self.buffers)
        first = palette_base = instance_base = 0
        cl = self.cl
        for b, batch in enumerate(batches):
            lay = batch.layout
            n = len(batch.characters)
            order = orders[b]
            gpu = np.argsort(order) if order is not None else None  # layout -> GPU place
            uv = np.asarray(lay.uvs, np.float32)
            uvs.append(np.tile(uv if order is None else uv[order], (n, 1)))
            bases = [offsets[b] + i * lay.num_vertices for i in range(n)]
            # A mirrored instance turns its parts inside out: no culling for its batch.
            upright = all(np.linalg.det(np.asarray(ch.G, np.float64)[:3, :3]) > 0
                          for ch in batch.characters)
            rest = lay.rest_positions
            # Blended vertices leave their heaviest slot's sphere: never culled, no LOD.
            weighted = batch.weighted
            for part, tris, slots, pieces in part_pieces(lay):
                material = batch.materials.get(part.material, DEFAULT_MATERIAL)
                # One rest sphere per piece, shared by the batch's instances (only the
                # palette slot differs): not n bounding-sphere searches of the same points.
                rest_spheres = [_sphere(rest, piece, weighted) for piece in pieces]
                spheres = [[cl.add_sphere(*sphere, palette_base + i * lay.num_slots + int(s))
                            for s, sphere in zip(slots, rest_spheres, strict=True)]
                           for i in range(n)]
                if material.transparent:
                    corners = tris.reshape(-1)
                    slot = int(np.bincount(lay.bone_index[corners]).argmax())
                    centroid = rest[corners].astype(np.float64).mean(axis=0)
                    for i in range(n):
                        c0 = len(cl.first)
                        for piece, sphere in zip(pieces, spheres[i], strict=True):
                            cl.add(first, piece.size, sphere, -1, instance_base + i)
                            chunks.append((piece if gpu is None else gpu[piece]) + bases[i])
                            first += piece.size
                        self.transparent.append(Draw(
                            material, vao, slice(c0, len(cl.first)), level=-1,
                            centroid=centroid, matrix=palette_base + i * lay.num_slots + slot))
                    continue
                for level, level_pieces in enumerate(self.levels_of(lay, part, pieces)):
                    cull = upright and all(closed_outward(rest, q) for q in level_pieces)
                    c0 = len(cl.first)
                    for i in range(n):
                        for piece, sphere in zip(level_pieces, spheres[i], strict=True):
                            cl.add(first, piece.size, sphere, level, instance_base + i)
                            local = piece if gpu is None else gpu[piece]
                            chunks.append(local.astype(np.uint32) + np.uint32(bases[i]))
                            first += piece.size
                    self.opaque.append(Draw(material, vao, slice(c0, len(cl.first)),
                                            cull, level))
            palette_base += n * lay.num_slots
            instance_base += n
        self.next_instance = instance_base
        self.buffers.append(BufferData(np.concatenate(uvs), _indices(chunks)))

    def static(self, model: Model, matrix: np.ndarray) -> None:
        p = model.positions.astype(np.float64) @ matrix[:3, :3].T + matrix[:3, 3]
        normal_matrix = np.linalg.inv(matrix[:3, :3]).T
        n = model.normals.astype(np.float64) @ normal_matrix.T
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
        vao = len(self.buffers)
        chunks: list[np.ndarray] = []
        first = 0
        cl = self.cl
        group_set = np.asarray(model.triangle_group_set)
        lod_of_group: dict[int, int] = {}
        for part in model.parts:
            if part.count == 0:
                continue
            span = np.arange(part.first, part.first + part.count)
            # One cluster per group of the part (a prop, a column), in file order.
            groups = group_set[span]
            order = np.argsort(groups, kind="stable")
            tris = np.asarray(model.triangles, np.int64)[span[order]]
            cuts = np.flatnonzero(np.diff(groups[order])) + 1
            pieces = np.split(tris, cuts)
            material = model.materials.get(part.material, DEFAULT_MATERIAL)
            piece_groups = groups[order][np.r_[0, cuts]]
            if self.lod and not material.transparent:
                # Dense closed pieces (a column, the fountain) get levels of their own,
                # chosen per group; the rest is drawn as it is at every level.
                dense = [len(q) >= STATIC_LOD_MIN and closed_outward(p, q) for q in pieces]
                first = self._static_levels(
                    p, [q for q, d in zip(pieces, dense, strict=True) if d],
                    [int(g) for g, d in zip(piece_groups, dense, strict=True) if d],
                    material, vao, first, chunks, lod_of_group)
                pieces = [q for q, d in zip(pieces, dense, strict=True) if not d]
                if not pieces:
                    continue
            c0 = len(cl.first)
            for piece in pieces:
                sphere = cl.add_sphere(*bounding_sphere(p[piece.reshape(-1)]), -1)
                cl.add(first, piece.size, sphere, -1, -1)
                chunks.append(piece)
                first += piece.size
            clusters = slice(c0, len(cl.first))
            if material.transparent:
                centroid = p[tris.reshape(-1)].mean(axis=0)
                self.transparent.append(Draw(material, vao, clusters, level=-1,
                                             centroid=centroid))
            else:
                cull = all(closed_outward(p, q) for q in pieces)
                self.opaque.append(Draw(material, vao, clusters, cull, -1))
        self.buffers.append(BufferData(np.ascontiguousarray(model.uvs, np.float32),
                                       _indices(chunks), p, n))

    def _static_levels(self, p: np.ndarray, pieces: list[np.ndarray], groups: list[int],
                       material: Material, vao: int, first: int, chunks: list[np.ndarray],
                       lod_of_group: dict[int, int]) -> int:
        """Clusters and draws of static ``pieces`` at every LOD level; returns ``first``."""
        if not pieces:
            return first
        cl = self.cl
        spheres = []
        for q, g in zip(pieces, groups, strict=True):
            if g not in lod_of_group:
                lod_of_group[g] = self.next_instance
                self.next_instance += 1
            spheres.append((cl.add_sphere(*bounding_sphere(p[q.reshape(-1)]), -1),
                            lod_of_group[g]))
        for level, keep in enumerate(LEVEL_KEEP):
            level_pieces = [simplify_cluster(p, q, keep) for q in pieces]
            c0 = len(cl.first)
            for q, (sphere, inst) in zip(level_pieces, spheres, strict=True):
                cl.add(first, q.size, sphere, level, inst)
                chunks.append(q)
                first += q.size
            cull = all(closed_outward(p, q) for q in level_pieces)
            self.opaque.append(Draw(material, vao, slice(c0, len(cl.first)), cull, level))
        return first


def _sphere(rest: np.ndarray, piece: np.ndarray, weighted: bool) -> tuple[np.ndarray, float]:
    centre, radius = bounding_sphere(rest[piece.reshape(-1)])
    return centre, (1e30 if weighted else radius)


def opaque_groups(dl: DrawList) -> dict[bool, list[list[Draw]]]:
    """The opaque draws as [statics, characters], without culling (False) in the
    list's order and with it (True) closed parts first in each group.

    Opaque statics first, then the characters, then the transparent parts: the order
    a cached frame (the statics' picture kept, the rest drawn over it) gives, so that
    the two are the same pixels, ties in depth included."""
    moving = {i for i, buf in enumerate(dl.buffers) if buf.skinned}
    return {by_state: [sorted(group, key=lambda d: not d.cull) if by_state else group
                       for group in ([d for d in dl.opaque if d.vao not in moving],
                                     [d for d in dl.opaque if d.vao in moving])]
            for by_state in (False, True)}


def build_draw_list(batches: Sequence[SkinnedBatch], statics: Sequence[StaticModel], *,
                    lod: bool = False, slot_groups: bool = False) -> DrawList:
    """The :class:`DrawList` of a scene's ``batches`` (skinned, in the skin pass's order)
    and ``statics``; ``lod``: every LOD level's index sets and the coarsest-first
    vertex orders (not with ``slot_groups``)."""
    builder = _Builder(bool(lod))
    orders, need = builder.vertex_orders(batches, slot_groups)
    per_batch = [b.layout.num_vertices * len(b.characters) for b in batches]
    offsets = [int(x) for x in np.cumsum([0] + per_batch)[:-1]]
    if batches:
        builder.skinned(batches, orders, offsets)
    for static in statics:
        builder.static(static.model, placement_matrix(static.placement))
    return DrawList(builder.buffers, builder.opaque, builder.transparent,
                    builder.cl.table(), orders, need, offsets)


__all__ = ["DEFAULT_MATERIAL", "STATIC_LOD_MIN", "BufferData", "ClusterTable", "Draw",
           "DrawList", "build_draw_list", "opaque_groups", "part_pieces", "placement_matrix"]
