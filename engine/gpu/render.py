"""The scene renderer: compute skinning + raster pass, into any framebuffer.

Usage (headless)::

    ctx = engine.gpu.context.create_headless()
    renderer = SceneRenderer(ctx, scene, (960, 540))
    renderer.camera.frame_bounds(*scene.bounds())
    scene.advance(1 / 30)
    renderer.update()                   # palettes -> one compute dispatch
    image = renderer.render_image()     # (540, 960, 3) uint8, top row first
    renderer.release()

The viewer drives the same object with a window::

    renderer = SceneRenderer(ctx, scene, window_size)     # ctx from wrap_current()
    renderer.resize(w, h)               # on a framebuffer-size event
    renderer.update(form)               # once a frame after scene.advance(dt)
    renderer.draw(ctx.screen)           # any moderngl.Framebuffer; None = offscreen target

API (attributes are plain values the caller may set any time):

* ``camera`` (:class:`engine.gpu.camera.Camera`), ``light_position`` (3,) float64
  world units, ``light_color`` / ``ambient_light`` linear RGB, ``background`` sRGB;
* ``show_axes`` (X red, Y green, Z blue, ``axes_length`` world units, default
  half the scene's extent), ``show_skeleton`` (joint-to-parent lines, yellow),
  ``wireframe``;
* ``skinning``: ``"gpu"`` (the compute pass) or ``"cpu"`` (the numpy path, its
  result written into the same VBO with ``buffer.write``): flip it live;
* ``update(form="absolute" | "incremental")``: reads every batch's palette into one
  staging array, uploads it, dispatches once, memory barrier. In the
  incremental form the output buffer is the input of the next call;
* ``draw(framebuffer=None)``: opaque parts (one draw per material part, all
  instances of a batch in it), then the transparent parts (``d < 1``) back to
  front with depth writes off, then the lines;
* ``culling`` (default True): back faces of parts found closed and wound outward
  at load are culled (open parts stay two-sided), and clusters (a part's
  triangles driven by one palette slot, or one group of a static model) whose
  bounding sphere, moved by the current pose, is outside the view are not
  drawn; the visible clusters of a draw go in as few index ranges as they
  make; neither changes a pixel (tests/test_culling.py);
* ``lod``: built when the renderer is made with ``lod=True`` (off by default:
  offline renders keep full detail), far instances are drawn with coarser
  index sets over the same vertices (:mod:`engine.gpu.lod`;
  ``lod_thresholds`` in pixels of the view's height, ``lod_hysteresis``);
* ``shader_variants`` (default True): untextured materials go through a
  program that samples no texture (the same pixels); False draws every
  material with the textured program, as 0.1 did;
* ``stats``: ``{"drawn", "submitted", "draws"}`` of the last ``draw``: triangles
  sent to GL, triangles of the full-detail scene, draw calls;
* ``read_depth()``: the depth of the last ``render_image`` (no MSAA);
* ``render_image() -> (H, W, 3) uint8``: draw into the offscreen target (4x MSAA
  where the driver allows), resolve, read back;
* ``read_positions(batch) / read_normals(batch) -> (N, V, 3) float32``: the GPU output;
  ``current_bounds(statics=True)``: bounds of what the VBOs hold now (frame a posed scene);
* the scene's batches are read once, at construction: a scene that gains
  characters or statics later needs a new renderer (``update`` says so);
* ``release()``: frees every GL object the renderer created. It owns them all;
  Model, Motion and Scene hold no GL handles.

Colour: textures are sRGB8_ALPHA8 (sampled linear), lighting is linear and the
fragment shader encodes to sRGB, so offscreen RGBA8 targets and window default
framebuffers give the same picture. Transparent parts blend in that encoded space.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import moderngl
import numpy as np

from engine.formats.model import Material, Model
from engine.gpu import bindings
from engine.gpu.camera import Camera
from engine.gpu.culling import (
    bounding_sphere,
    closed_outward,
    frustum_planes,
    runs,
    spheres_visible,
)
from engine.gpu.lod import (
    HYSTERESIS,
    LEVEL_KEEP,
    THRESHOLDS_PX,
    choose_level,
    projected_height,
    simplify_cluster,
)
from engine.gpu.shaders import program
from engine.gpu.skin import DEFAULT_WORKGROUP_SIZE, SkinPass, pack_normals
from engine.gpu.textures import TextureCache, mirrored
from engine.skinning.incremental import REANCHOR_EVERY, IncrementalPalettes
from engine.skinning.palette import FORMS, Form
from engine.skinning.protocols import SkinnableScene

log = logging.getLogger(__name__)

SKINNING_PATHS = ("gpu", "cpu")
DEFAULT_SAMPLES = 4
_DEFAULT_MATERIAL = Material("default")
#: Static pieces (a group's triangles of one material) with fewer triangles than this
#: keep full detail at every LOD level (boxes and boards would only lose their shape).
STATIC_LOD_MIN = 200


def _scale_of(m: np.ndarray) -> float:
    """The largest axis scale of a (4, 4) affine matrix."""
    a = np.asarray(m, np.float64)[:3, :3]
    return float(np.sqrt((a * a).sum(axis=0).max()))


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
class _Draw:
    """One material draw over clusters ``clusters`` (contiguous in its VAO's indices).

    Each frame the visible clusters' index runs are drawn; a run of adjacent
    visible clusters is one range, so a part seen whole, on every instance of a
    batch, is still one range.
    """

    material: Material
    vao: int
    clusters: slice
    cull: bool = False  # back faces culled (the part is closed and wound outward)
    level: int = 0  # LOD level of these indices; -1: drawn at every level
    # transparent parts only: rest-space centroid and the palette slot that moves it
    centroid: np.ndarray | None = None
    matrix: int = -1  # index into the skin pass's palette staging, -1 = fixed


class _Clusters:
    """Build-time lists of clusters (index ranges) and of their bounding spheres.

    A *sphere* belongs to one instance's part and palette slot (or one static
    part and group); clusters of every LOD level of that piece share it.
    """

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


def _sphere(rest: np.ndarray, piece: np.ndarray, weighted: bool) -> tuple[np.ndarray, float]:
    centre, radius = bounding_sphere(rest[piece.reshape(-1)])
    return centre, (1e30 if weighted else radius)


class SceneRenderer:
    """Draws a :class:`engine.scene.Scene` with the GPU path; see the module docstring.

    Args:
        ctx: a GL >= 4.3 context (headless or a window's).
        scene: the scene; its batches are skinned, its statics uploaded once.
        size: (width, height) of the offscreen target, in pixels.
        samples: MSAA samples of the offscreen target (clamped to what the driver allows).
        workgroup_size: the compute pass's ``WORKGROUP_SIZE``.
        packed_normals: snorm 10:10:10:2 normals in the skinned VBO.
        slot_groups: workgroups aligned to palette slots (see :mod:`engine.gpu.skin`).
        reanchor_every: the incremental form re-anchors from the rest pose at every
            loop wrap and at least every this many frames; None: the seed's pure form.
    """

    def __init__(
        self,
        ctx: moderngl.Context,
        scene: SkinnableScene,
        size: tuple[int, int] = (960, 540),
        *,
        samples: int = DEFAULT_SAMPLES,
        workgroup_size: int = DEFAULT_WORKGROUP_SIZE,
        packed_normals: bool = False,
        slot_groups: bool = False,
        culling: bool = True,
        lod: bool = False,
        reanchor_every: int | None = REANCHOR_EVERY,
    ) -> None:
        self.ctx = ctx
        self.scene = scene
        self.samples = max(0, min(int(samples), int(ctx.max_samples)))
        self.camera = Camera()
        lo, hi = (np.asarray(a, np.float64) for a in scene.bounds())
        extent = float(np.max(hi - lo)) if np.all(np.isfinite([lo, hi])) else 1.0
        extent = extent if extent > 0 else 1.0
        self.camera.frame_bounds(lo, hi)
        self.light_position = (lo + hi) / 2 + np.array([0.6, 1.2, 0.9]) * extent
        self.light_color = np.array([1.0, 1.0, 1.0])
        self.ambient_light = np.array([0.12, 0.12, 0.12])
        self.background = (0.16, 0.17, 0.2)
        self.show_axes = False
        self.axes_length = 0.5 * extent
        self.show_skeleton = False
        self.wireframe = False
        self.skinning = "gpu"
        #: The incremental form's re-anchoring (see :class:`IncrementalPalettes`).
        self.reanchor_every = reanchor_every
        self._objects: list[Any] = []

        self.batches = list(scene.batches())
        self._scene_version = scene.version
        self._build_lod = bool(lod)
        self._lod_cache: dict[tuple[int, int], list[list[np.ndarray]]] = {}
        # Per batch: the GPU vertex order (the coarsest level's vertices first) and, per
        # LOD level, how many vertices of that order the level draws.
        orders, self._level_need = self._vertex_orders(slot_groups)
        self.skin = SkinPass(
            ctx,
            [b.layout for b in self.batches],
            [len(b.characters) for b in self.batches],
            workgroup_size=workgroup_size,
            packed_normals=packed_normals,
            slot_groups=slot_groups,
            names=[b.model.source for b in self.batches],
            orders=orders,
        ) if self.batches else None
        self._gpu_index = [np.argsort(o) if o is not None else None for o in orders]
        #: skin only what the frame draws: nothing for a character out of view, the
        #: vertices of its level of detail for the rest (on with LOD; what is read
        #: back is always complete)
        self.skin_drawn_only = self._build_lod
        self.packed_normals = packed_normals
        self.textures = TextureCache(ctx)
        defines = {"PACKED_NORMALS": int(packed_normals)}
        # One program per textured-or-not: an untextured material samples no texture
        # (the same pixels: its white texel is exactly 1.0).
        self._programs = {
            tex: self._own(program(ctx, "raster/mesh.vert", "raster/mesh.frag",
                                   {**defines, "TEXTURED": int(tex)}))
            for tex in (True, False)}
        self._mesh = self._programs[True]
        #: False: every material through the textured program (0.1's way)
        self.shader_variants = True
        self._lines = self._own(program(ctx, "raster/lines.vert", "raster/lines.frag"))
        self._vaos: list[moderngl.VertexArray] = []  # with the textured program
        self._vaos_by: dict[bool, list[moderngl.VertexArray]] = {
            True: self._vaos, False: []}
        self._opaque: list[_Draw] = []
        self._transparent: list[_Draw] = []
        self._cl = _Clusters()
        self._next_instance = 0  # LOD instances: characters, then static props
        self._build_skinned()
        for static in scene.statics:
            self._build_static(static.model, placement_matrix(static.placement))
        self._finish_clusters()
        self._lod_cache.clear()
        self._opaque_by_state = sorted(self._opaque, key=lambda d: not d.cull)
        self.culling = bool(culling)
        self.lod = self._build_lod
        self.lod_thresholds = THRESHOLDS_PX
        self.lod_hysteresis = HYSTERESIS
        #: triangles of the last ``draw``: ``drawn`` of ``submitted`` (the full scene)
        self.stats = {"drawn": 0, "submitted": self._full_triangles, "draws": 0}
        self._line_buffer: moderngl.Buffer | None = None
        self._line_vao: moderngl.VertexArray | None = None
        self._line_capacity = 0
        self._target: moderngl.Framebuffer | None = None
        self._resolve: moderngl.Framebuffer | None = None
        self._cpu = None
        self._cpu_current = False
        self._incremental: IncrementalPalettes | None = None
        self._pose_palettes: np.ndarray | None = None  # (rows, 4, 4) of the pose drawn
        self._lookahead: tuple | None = None  # update()'s view key, clusters and levels
        self._absolute: np.ndarray | None = None
        self.size = (0, 0)
        self.resize(*size)
        if self.skin is not None:
            self.update("absolute")

    # -- construction -------------------------------------------------------------

    def _own(self, obj):
        self._objects.append(obj)
        return obj

    def _fmt(self) -> str:
        return "3f u4" if self.packed_normals else "3f 3f"

    def _finish_clusters(self) -> None:
        cl = self._cl
        self._cl_first = np.asarray(cl.first, np.int64)
        self._cl_count = np.asarray(cl.count, np.int64)
        self._cl_sphere = np.asarray(cl.sphere, np.int64)
        self._cl_level = np.asarray(cl.level, np.int64)
        self._cl_instance = np.asarray(cl.instance, np.int64)
        self._sp_centre = np.asarray(cl.centre, np.float64).reshape(-1, 3)
        self._sp_radius = np.asarray(cl.radius, np.float64)
        self._sp_row = np.asarray(cl.row, np.int64)
        self._sp_skinned = np.flatnonzero(self._sp_row >= 0)
        # the instance each sphere belongs to (for the instance's centre, for LOD)
        owner = np.full(len(self._sp_radius), -1, np.int64)
        owner[self._cl_sphere] = self._cl_instance
        self._sp_owned = np.flatnonzero(owner >= 0)
        self._sp_owner = owner[self._sp_owned]
        self._num_instances = int(self._cl_instance.max()) + 1 if len(self._cl_instance) else 0
        self._inst_level = np.zeros(self._num_instances, np.int64)
        full = np.isin(self._cl_level, (-1, 0))
        self._full_triangles = int(self._cl_count[full].sum()) // 3
        self._cl = _Clusters()

    def _make_vao(self, vertex_buffer, uv_buffer, indices) -> int:
        if not indices.size:  # GL has no empty buffers; nothing will be drawn from it
            indices = np.zeros(3, np.uint32)
        ibo = self._own(self.ctx.buffer(indices.tobytes()))
        for key, prog in self._programs.items():
            vaos = self._vaos_by[key]
            content = [(vertex_buffer, self._fmt(), "in_position", "in_normal")]
            if "in_uv" in prog:  # the untextured program has no use for UVs
                content.append((uv_buffer, "2f", "in_uv"))
            vaos.append(self._own(self.ctx.vertex_array(
                prog, content, index_buffer=ibo, index_element_size=4)))
        return len(self._vaos) - 1

    def _build_skinned(self) -> None:
        if self.skin is None:
            return
        uvs, chunks = [], []
        vao_index = len(self._vaos)
        first = 0
        palette_base = 0
        instance_base = 0
        for b, batch in enumerate(self.batches):
            lay = batch.layout
            n = len(batch.characters)
            gpu = self._gpu_index[b]  # layout vertex -> its place in the GPU's order
            uv = np.asarray(lay.uvs, np.float32)
            uvs.append(np.tile(uv if gpu is None else uv[self.skin.orders[b]], (n, 1)))
            bases = [self.skin.batch_offsets[b] + i * lay.num_vertices for i in range(n)]
            # A mirrored instance turns its parts inside out: no culling for its batch.
            upright = all(np.linalg.det(np.asarray(ch.G, np.float64)[:3, :3]) > 0
                          for ch in batch.characters)
            rest = lay.rest_positions
            # Blended vertices leave their heaviest slot's sphere: never culled, no LOD.
            weighted = hasattr(lay, "weights")
            for part, tris, slots, pieces in self._part_pieces(lay):
                material = batch.materials.get(part.material, _DEFAULT_MATERIAL)
                spheres = [[self._cl.add_sphere(*_sphere(rest, piece, weighted),
                                                palette_base + i * lay.num_slots + int(s))
                            for s, piece in zip(slots, pieces, strict=True)]
                           for i in range(n)]
                if material.transparent:
                    corners = tris.reshape(-1)
                    slot = int(np.bincount(lay.bone_index[corners]).argmax())
                    centroid = rest[corners].astype(np.float64).mean(axis=0)
                    for i in range(n):
                        c0 = len(self._cl.first)
                        for piece, sphere in zip(pieces, spheres[i], strict=True):
                            self._cl.add(first, piece.size, sphere, -1, instance_base + i)
                            chunks.append((piece if gpu is None else gpu[piece]) + bases[i])
                            first += piece.size
                        self._transparent.append(_Draw(
                            material, vao_index, slice(c0, len(self._cl.first)), level=-1,
                            centroid=centroid, matrix=palette_base + i * lay.num_slots + slot))
                    continue
                levels = self._levels_of(lay, part, pieces)
                for level, level_pieces in enumerate(levels):
                    cull = upright and all(closed_outward(rest, q) for q in level_pieces)
                    c0 = len(self._cl.first)
                    for i in range(n):
                        for piece, sphere in zip(level_pieces, spheres[i], strict=True):
                            self._cl.add(first, piece.size, sphere, level, instance_base + i)
                            local = piece if gpu is None else gpu[piece]
                            chunks.append(local.astype(np.uint32) + np.uint32(bases[i]))
                            first += piece.size
                    self._opaque.append(_Draw(material, vao_index,
                                              slice(c0, len(self._cl.first)), cull, level))
            palette_base += n * lay.num_slots
            instance_base += n
        self._next_instance = instance_base
        uv = self._own(self.ctx.buffer(np.concatenate(uvs).tobytes()))
        indices = (np.concatenate([c.reshape(-1) for c in chunks]).astype(np.uint32)
                   if chunks else np.zeros(0, np.uint32))
        self._make_vao(self.skin.output, uv, indices)

    def _part_pieces(self, lay) -> list[tuple[Any, np.ndarray, np.ndarray, list[np.ndarray]]]:
        """Per non-empty part of ``lay``: the part, its (T, 3) triangles, the palette slots
        of their first corners and the triangles split by those slots (one piece a slot,
        a cluster's triangles)."""
        out = []
        for part in lay.parts:
            if part.count == 0:
                continue
            tris = np.asarray(lay.triangles[part.first:part.first + part.count], np.int64)
            slot_of = lay.bone_index[tris[:, 0]]
            slots = np.unique(slot_of)
            out.append((part, tris, slots, [tris[slot_of == s] for s in slots]))
        return out

    def _vertex_orders(self, slot_groups: bool) -> tuple[list[np.ndarray | None],
                                                         list[np.ndarray]]:
        """Per batch the GPU order of its layout's vertices and, per LOD level, how many
        of them (a prefix of that order) the level's triangles use.

        A vertex's class is the coarsest level that draws it (transparent parts draw
        at every level): sorted by class, coarsest first, each level's vertices are a
        prefix, so a character at a coarse level is skinned by a short dispatch.
        Without LOD (or with slot-aligned groups) the layout's order and one prefix: all.
        """
        orders: list[np.ndarray | None] = []
        needs: list[np.ndarray] = []
        levels = len(LEVEL_KEEP)
        for batch in self.batches:
            lay = batch.layout
            if not self._build_lod or slot_groups:
                orders.append(None)
                needs.append(np.array([lay.num_vertices], np.int64))
                continue
            cls = np.full(lay.num_vertices, -1, np.int64)
            for part, _, _, pieces in self._part_pieces(lay):
                material = batch.materials.get(part.material, _DEFAULT_MATERIAL)
                if material.transparent:
                    for q in pieces:
                        cls[q.reshape(-1)] = levels - 1
                    continue
                for level, level_pieces in enumerate(self._levels_of(lay, part, pieces)):
                    for q in level_pieces:
                        used = q.reshape(-1)
                        cls[used] = np.maximum(cls[used], level)
            order = np.argsort(-cls, kind="stable")
            orders.append(order)
            needs.append(np.array([int((cls >= k).sum()) for k in range(levels)], np.int64))
        return orders, needs

    def _levels_of(self, lay, part, pieces: list[np.ndarray]) -> list[list[np.ndarray]]:
        """The part's pieces (one a palette slot) at every LOD level (level 0: as is)."""
        if not self._build_lod:
            return [pieces]
        key = (id(lay), part.first)
        if key not in self._lod_cache:
            levels = [pieces]
            for keep in LEVEL_KEEP[1:]:
                levels.append([simplify_cluster(lay.rest_positions, q, keep) for q in pieces])
            self._lod_cache[key] = levels
        return self._lod_cache[key]

    def _build_static(self, model: Model, matrix: np.ndarray) -> None:
        p = model.positions.astype(np.float64) @ matrix[:3, :3].T + matrix[:3, 3]
        normal_matrix = np.linalg.inv(matrix[:3, :3]).T
        n = model.normals.astype(np.float64) @ normal_matrix.T
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
        if self.packed_normals:
            words = np.empty((model.num_vertices, 4), np.uint32)
            words[:, :3] = p.astype(np.float32).view(np.uint32)
            words[:, 3] = pack_normals(n)
            data = words
        else:
            data = np.hstack([p, n]).astype(np.float32)
        vbo = self._own(self.ctx.buffer(np.ascontiguousarray(data).tobytes()))
        uv = self._own(self.ctx.buffer(np.ascontiguousarray(model.uvs, np.float32).tobytes()))
        vao_index = len(self._vaos)
        chunks = []
        first = 0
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
            material = model.materials.get(part.material, _DEFAULT_MATERIAL)
            piece_groups = groups[order][np.r_[0, cuts]]
            if self._build_lod and not material.transparent:
                # Dense closed pieces (a column, the fountain) get levels of their own,
                # chosen per group; the rest is drawn as it is at every level.
                dense = [len(q) >= STATIC_LOD_MIN and closed_outward(p, q) for q in pieces]
                first = self._static_levels(
                    p, [q for q, d in zip(pieces, dense, strict=True) if d],
                    [g for g, d in zip(piece_groups, dense, strict=True) if d],
                    material, vao_index, first, chunks, lod_of_group)
                pieces = [q for q, d in zip(pieces, dense, strict=True) if not d]
                if not pieces:
                    continue
            c0 = len(self._cl.first)
            for piece in pieces:
                sphere = self._cl.add_sphere(*bounding_sphere(p[piece.reshape(-1)]), -1)
                self._cl.add(first, piece.size, sphere, -1, -1)
                chunks.append(piece)
                first += piece.size
            clusters = slice(c0, len(self._cl.first))
            if material.transparent:
                centroid = p[tris.reshape(-1)].mean(axis=0)
                self._transparent.append(_Draw(material, vao_index, clusters, level=-1,
                                               centroid=centroid))
            else:
                cull = all(closed_outward(p, q) for q in pieces)
                self._opaque.append(_Draw(material, vao_index, clusters, cull, -1))
        indices = (np.concatenate([c.reshape(-1) for c in chunks]).astype(np.uint32)
                   if chunks else np.zeros(0, np.uint32))
        self._make_vao(vbo, uv, indices)

    def _static_levels(self, p: np.ndarray, pieces: list[np.ndarray], groups: list[int],
                       material: Material, vao_index: int, first: int, chunks: list,
                       lod_of_group: dict[int, int]) -> int:
        """Clusters and draws of static ``pieces`` at every LOD level; returns ``first``."""
        if not pieces:
            return first
        spheres = []
        for q, g in zip(pieces, groups, strict=True):
            if int(g) not in lod_of_group:
                lod_of_group[int(g)] = self._next_instance
                self._next_instance += 1
            spheres.append((self._cl.add_sphere(*bounding_sphere(p[q.reshape(-1)]), -1),
                            lod_of_group[int(g)]))
        for level, keep in enumerate(LEVEL_KEEP):
            level_pieces = [simplify_cluster(p, q, keep) for q in pieces]
            c0 = len(self._cl.first)
            for q, (sphere, inst) in zip(level_pieces, spheres, strict=True):
                self._cl.add(first, q.size, sphere, level, inst)
                chunks.append(q)
                first += q.size
            cull = all(closed_outward(p, q) for q in level_pieces)
            self._opaque.append(_Draw(material, vao_index, slice(c0, len(self._cl.first)),
                                      cull, level))
        return first

    # -- per frame ---------------------------------------------------------------

    def resize(self, width: int, height: int) -> None:
        """Size of the offscreen target (and the aspect ratio of every draw)."""
        width, height = max(int(width), 1), max(int(height), 1)
        if (width, height) == self.size:
            return
        self.size = (width, height)
        self._release_targets()

    def _release_targets(self) -> None:
        # moderngl rebinds its "current" framebuffer after creating one; leave it on
        # the default framebuffer, not on one about to be deleted.
        if self._target is not None and self.ctx.fbo in (self._target, self._resolve):
            screen = self.ctx.screen or self.ctx.detect_framebuffer(0)
            screen.use()
        fbos = [self._target]
        if self._resolve is not self._target:
            fbos.append(self._resolve)
        for fbo in fbos:
            if fbo is not None:
                for att in (*fbo.color_attachments, fbo.depth_attachment):
                    if att is not None:
                        att.release()
                fbo.release()
        self._target = self._resolve = None

    def _offscreen(self) -> moderngl.Framebuffer:
        if self._target is None:
            size = self.size
            rb = self.ctx.renderbuffer(size, 4, samples=self.samples)
            depth = self.ctx.depth_renderbuffer(size, samples=self.samples)
            self._target = self.ctx.framebuffer([rb], depth)
            if self.samples:
                color = self.ctx.renderbuffer(size, 4)
                self._resolve = self.ctx.framebuffer([color])
            else:
                self._resolve = self._target
        return self._target

    def update(self, form: Form = "absolute") -> None:
        """Skin every batch for the scene's current pose, on the GPU or the CPU
        (``skinning``), into the VBO the draw reads.

        ``form="incremental"`` starts from the rest pose the first time (and after
        any absolute update), then applies one increment per call; this renderer
        owns that state (:class:`~engine.scene.IncrementalPalettes`, re-anchored as
        ``reanchor_every`` says).
        """
        if form not in FORMS:
            raise ValueError(f"form: expected one of {FORMS}, got {form!r}")
        if self.skinning not in SKINNING_PATHS:
            raise ValueError(f"skinning: expected one of {SKINNING_PATHS}, got "
                             f"{self.skinning!r}")
        if self.scene.version != self._scene_version:
            raise ValueError("scene: characters or statics were added after this renderer "
                             "was built; build a new SceneRenderer")
        if self.skin is None:
            return
        if self.skin.weighted:  # weighted layouts have no incremental form (SkinPass)
            form = "absolute"
        # Only an absolute GPU pose may leave out what the frame does not draw: the
        # incremental form and the CPU path read or write every vertex.
        drawn_only = form == "absolute" and self.skinning == "gpu" and self.skin_drawn_only
        if not drawn_only:
            self.skin.set_needed(None)
        views = self.skin.palette_views()
        applied: Form = form
        if form == "incremental":
            if self._incremental is None:
                self._incremental = IncrementalPalettes(self.batches,
                                                        reanchor_every=self.reanchor_every)
                self._incremental.start(views)
                self._skin_with("absolute")
            applied = self._incremental.next(views)
        else:
            self._incremental = None
            for batch, view in zip(self.batches, views, strict=True):
                batch.palettes(view)
        self._lookahead = None
        if drawn_only:
            self._pose_palettes = self.skin.palette_staging
            vp = self._view_projection()
            visible, level = self._visible(vp, commit=False)
            self.skin.set_needed(self._needs(visible, level))
            # what draw() would compute again for the same view and settings
            self._lookahead = (self._view_key(vp), visible, level)
        self._skin_with(applied)
        if applied == "absolute":
            self._pose_palettes = self.skin.palette_staging
        else:  # the staging holds frame-to-frame steps: culling needs the pose itself
            if self._absolute is None:
                self._absolute = np.zeros_like(self.skin.palette_staging)
            start = 0
            for batch in self.batches:
                rows = batch.num_instances * batch.layout.num_slots
                view = self._absolute[start:start + rows].reshape(
                    batch.num_instances, batch.layout.num_slots, 4, 4)
                batch.palettes(view)
                start += rows
            self._pose_palettes = self._absolute

    def _view_projection(self) -> np.ndarray:
        return self.camera.view_projection(self.size[0] / self.size[1])

    def _view_key(self, vp: np.ndarray) -> tuple:
        """What the clusters drawn depend on besides the pose: the view and the settings."""
        return (vp.tobytes(), self.culling, self.lod, tuple(self.lod_thresholds),
                float(self.lod_hysteresis), self.size)

    def _needs(self, visible: np.ndarray, level: np.ndarray) -> list[np.ndarray]:
        """Per batch, per character: how many vertices (of the skin pass's order) the
        clusters ``visible`` draw: 0 for a character none of whose clusters is in view,
        else the count of its ``level``."""
        inst = self._cl_instance[visible]
        shown = np.bincount(inst[inst >= 0], minlength=self._num_instances) > 0
        out = []
        k = 0
        for batch, per_level in zip(self.batches, self._level_need, strict=True):
            n = len(batch.characters)
            need = per_level[np.minimum(level[k:k + n], len(per_level) - 1)]
            out.append(np.where(shown[k:k + n], need, 0))
            k += n
        return out

    def _complete(self) -> None:
        """Skin every vertex when the last dispatch left some out (before a read-back)."""
        if self.skin is not None and self.skin.partial:
            self.skin.set_needed(None)
            self.skin.dispatch("absolute")  # the staging holds the absolute pose then

    def _skin_with(self, form: str) -> None:
        if self.skinning == "gpu":
            self.skin.upload_palettes()
            self.skin.dispatch(form)
            self._cpu_current = False
            return
        from engine.skinning.cpu import CpuSkinner

        if self._cpu is None:
            self._cpu = [CpuSkinner(b.layout, len(b.characters)) for b in self.batches]
        for b, (sk, view) in enumerate(zip(self._cpu, self.skin.palette_views(), strict=True)):
            if form == "incremental":
                if not self._cpu_current:  # the last frame was skinned on the GPU
                    sk.positions[...] = self.skin.read_positions(b)
                    sk.normals[...] = self.skin.read_normals(b)
                sk.incremental(view)
            else:
                sk.absolute(view)
            self.skin.write_vertices(b, sk.positions, sk.normals)
        self._cpu_current = True

    def apply_scene_view(self, scene: SkinnableScene) -> bool:
        """Start from the camera and light a scene file gives (``[camera]``,
        ``[light]``, kept on the scene as ``view_hint`` / ``light_hint``).

        Returns whether a camera was given; when not, the caller frames the scene.
        """
        light = scene.light_hint
        if light is not None:
            self.light_position = np.asarray(light, np.float64)
        view = scene.view_hint
        if view is None:
            return False
        self.camera.look_at(view.eye, view.target)
        self.camera.fov_y = float(view.fov)
        lo, hi = scene.bounds()
        radius = max(float(np.linalg.norm(np.asarray(hi) - np.asarray(lo))) / 2.0, 1e-6)
        dist = self.camera.distance
        self.camera.near = max(dist * 1e-3, 1e-4)
        self.camera.far = dist + radius * 4.0
        return True

    def current_bounds(self, statics: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(min (3,), max (3,)) float64 of the skinned vertices as they are in the VBO
        now (read back), and of the static models unless ``statics=False``: for
        framing a posed scene."""
        boxes = [s.bounds() for s in self.scene.statics] if statics else []
        if self.skin is not None:
            self._complete()
            for b in range(len(self.batches)):
                p = self.skin.read_positions(b).reshape(-1, 3)
                if len(p):
                    boxes.append((p.min(axis=0), p.max(axis=0)))
        if not boxes:
            return np.zeros(3), np.zeros(3)
        lo = np.min([b[0] for b in boxes], axis=0).astype(np.float64)
        hi = np.max([b[1] for b in boxes], axis=0).astype(np.float64)
        return lo, hi

    def read_positions(self, batch: int = 0) -> np.ndarray:
        """(N, V, 3) float32 skinned positions of batch ``batch``, read from the GPU."""
        skin = self._skin_or_raise()
        self._complete()
        return skin.read_positions(batch)

    def read_normals(self, batch: int = 0) -> np.ndarray:
        """(N, V, 3) float32 skinned normals of batch ``batch``, read from the GPU."""
        skin = self._skin_or_raise()
        self._complete()
        return skin.read_normals(batch)

    def _skin_or_raise(self) -> SkinPass:
        if self.skin is None:
            raise ValueError("batch: the scene has no animated characters")
        return self.skin

    def _aspect(self, fbo: moderngl.Framebuffer) -> float:
        w, h = fbo.viewport[2:] if fbo.viewport else fbo.size
        return w / max(h, 1)

    def _set_material(self, m: Material) -> list[moderngl.VertexArray]:
        """Set ``m``'s uniforms and texture; returns the VAOs of the program it needs."""
        tex = self.textures.get(m)
        textured = tex is not None or not self.shader_variants
        prog = self._programs[textured]
        prog["ka"].value = tuple(m.ka)
        prog["kd"].value = tuple(m.kd)
        prog["ks"].value = tuple(m.ks)
        prog["ke"].value = tuple(m.ke)
        prog["ns"].value = float(m.ns)
        prog["opacity"].value = float(m.d)
        if textured:
            (tex or self.textures.white).use(bindings.TEXTURE_DIFFUSE)
            prog["mirror"].value = mirrored(m.map_kd_sampler) if tex is not None else (
                False, False)
        return self._vaos_by[textured]

    def _transparent_order(self) -> list[_Draw]:
        eye = self.camera.eye
        staging = self._pose_palettes

        def depth(d: _Draw) -> float:
            c = np.asarray(d.centroid, np.float64)
            if d.matrix >= 0 and staging is not None:
                m = staging[d.matrix].astype(np.float64)
                c = m[:3, :3] @ c + m[:3, 3]
            return float(np.dot(c - eye, c - eye))

        return sorted(self._transparent, key=depth, reverse=True)

    def _render_runs(self, vao: moderngl.VertexArray, d: _Draw, starts: np.ndarray,
                     stops: np.ndarray) -> tuple[int, int]:
        """Draw the clusters ``starts[k]:stops[k]`` (relative to ``d.clusters``) of ``d``
        with ``vao``; returns (indices drawn, draw calls)."""
        c0 = d.clusters.start
        total = 0
        for a, b in zip(starts.tolist(), stops.tolist(), strict=True):
            first = int(self._cl_first[c0 + a])
            last = c0 + b - 1
            count = int(self._cl_first[last] + self._cl_count[last]) - first
            vao.render(moderngl.TRIANGLES, vertices=count, first=first)
            total += count
        return total, len(starts)

    def _visible(self, vp: np.ndarray, commit: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(C,) bool: the clusters to draw this frame (in view, at the instance's level),
        and (instances + 1,) each LOD instance's level (the last: statics).

        ``commit=False`` leaves the levels' hysteresis state as it was (a look ahead)."""
        n = len(self._cl_first)
        centre = self._sp_centre
        radius = self._sp_radius
        staging = self._pose_palettes
        if staging is not None and len(self._sp_skinned) and (self.culling or self.lod):
            centre = centre.copy()
            radius = radius.copy()
            k = self._sp_skinned
            m = staging[self._sp_row[k]].astype(np.float64)
            centre[k] = np.einsum("kij,kj->ki", m[:, :3, :3], centre[k]) + m[:, :3, 3]
            radius[k] = radius[k] * np.sqrt((m[:, :3, :3] ** 2).sum(axis=1).max(axis=1))
        if self.culling:
            sphere_in = spheres_visible(frustum_planes(vp), centre, radius)
            visible = sphere_in[self._cl_sphere]
        else:
            visible = np.ones(n, bool)
        level = np.zeros(self._num_instances + 1, np.int64)  # [-1]: statics
        if self.lod and self._build_lod and self._num_instances:
            level[:-1] = self._choose_levels(centre, radius, commit)
        return visible & ((self._cl_level == -1) | (self._cl_level == level[self._cl_instance])
                          ), level

    def _choose_levels(self, centre: np.ndarray, radius: np.ndarray,
                       commit: bool = True) -> np.ndarray:
        """(instances,) LOD level of each instance from its projected size, with hysteresis."""
        k = self._sp_owned
        owner = self._sp_owner
        count = np.maximum(np.bincount(owner, minlength=self._num_instances), 1)
        mid = np.stack([np.bincount(owner, centre[k, a], self._num_instances)
                        for a in range(3)], axis=1) / count[:, None]
        reach = np.linalg.norm(centre[k] - mid[owner], axis=1) + radius[k]
        r = np.zeros(self._num_instances)
        np.maximum.at(r, owner, reach)
        dist = np.linalg.norm(mid - self.camera.eye, axis=1)
        size = projected_height(r, dist, self.camera.fov_y, self.size[1])
        levels = len(LEVEL_KEEP)
        chosen = np.minimum(choose_level(size, self._inst_level, self.lod_thresholds[:levels - 1],
                                         self.lod_hysteresis), levels - 1)
        if commit:
            self._inst_level = chosen
        return chosen

    def draw(self, framebuffer: moderngl.Framebuffer | None = None) -> None:
        """Draw the scene into ``framebuffer`` (default: the offscreen target)."""
        fbo = framebuffer if framebuffer is not None else self._offscreen()
        ctx = self.ctx
        fbo.use()
        if framebuffer is not None:
            fbo.viewport = (0, 0, *self.size)
        fbo.clear(*self.background, 1.0, depth=1.0)
        vp = self._view_projection()
        vp_bytes = vp.T.astype(np.float32).tobytes()
        for prog in self._programs.values():
            prog["view_projection"].write(vp_bytes)
            prog["eye"].value = tuple(self.camera.eye)
            prog["light_position"].value = tuple(np.asarray(self.light_position, np.float64))
            prog["light_color"].value = tuple(self.light_color)
            prog["ambient_light"].value = tuple(self.ambient_light)
        self._programs[True]["diffuse_map"].value = bindings.TEXTURE_DIFFUSE

        ahead, self._lookahead = self._lookahead, None
        reused = ahead is not None and ahead[0] == self._view_key(vp)
        if reused:
            # update() looked at this very view: its clusters, and its levels committed
            _, visible, level = ahead
            if self.lod and self._build_lod and self._num_instances:
                self._inst_level = level[:-1].copy()
        else:
            visible, level = self._visible(vp)
        if not reused and self.skin is not None and self.skin.partial:
            # The view may have changed since update(): skin what this draw needs too.
            need = self._needs(visible, level)
            have = self.skin.needed or need
            if any((n > h).any() for n, h in zip(need, have, strict=True)):
                self.skin.set_needed([np.maximum(n, h) for n, h in zip(need, have,
                                                                       strict=True)])
                self.skin.dispatch("absolute")
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
        ctx.depth_mask = True
        ctx.wireframe = self.wireframe
        culling = None
        material = None
        drawn = draws = 0
        try:
            # Culling: closed parts first, open ones (ground planes, mostly behind
            # the rest) after them, so depth rejects more of their pixels and
            # CULL_FACE changes once. Without culling, 0.1's order.
            for d in self._opaque_by_state if self.culling else self._opaque:
                starts, stops = runs(visible[d.clusters])
                if not len(starts):
                    continue
                cull = d.cull and self.culling and not self.wireframe
                if cull is not culling:
                    (ctx.enable if cull else ctx.disable)(moderngl.CULL_FACE)
                    culling = cull
                if d.material is not material:
                    vaos = self._set_material(d.material)
                    material = d.material
                drawn_now, draws_now = self._render_runs(vaos[d.vao], d, starts, stops)
                drawn += drawn_now
                draws += draws_now
            ctx.disable(moderngl.CULL_FACE)
            if self._transparent:
                ctx.enable(moderngl.BLEND)
                ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
                ctx.depth_mask = False
                for d in self._transparent_order():
                    starts, stops = runs(visible[d.clusters])
                    if not len(starts):
                        continue
                    vaos = self._set_material(d.material)
                    drawn_now, draws_now = self._render_runs(vaos[d.vao], d, starts, stops)
                    drawn += drawn_now
                    draws += draws_now
        finally:
            ctx.depth_mask = True
            ctx.disable(moderngl.BLEND | moderngl.CULL_FACE)
            ctx.wireframe = False
        self.stats = {"drawn": drawn // 3, "submitted": self._full_triangles, "draws": draws}
        self._draw_lines(vp_bytes)

    def _lines_data(self) -> tuple[np.ndarray, int]:
        """(L, 6) float32 line vertices (position, colour) and how many are axes."""
        lines = []
        if self.show_axes:
            a = float(self.axes_length)
            for axis in range(3):
                color = np.zeros(3)
                color[axis] = 1.0
                tip = np.zeros(3)
                tip[axis] = a
                lines += [np.r_[np.zeros(3), color], np.r_[tip, color]]
        axes = len(lines)
        if self.show_skeleton:
            lines += list(self._skeleton_lines())
        if not lines:
            return np.zeros((0, 6), np.float32), 0
        return np.asarray(lines, np.float32), axes

    def _skeleton_lines(self):
        """Joint-to-parent segments of every character's current pose (world space)."""
        yellow = np.array([1.0, 0.85, 0.1])
        for batch in self.batches:
            for ch in batch.characters:
                g = ch.G
                world = ch.world_matrices()[:, :3, 3] @ g[:3, :3].T + g[:3, 3]
                for j, parent in enumerate(ch.motions[0].parents):
                    if parent >= 0:
                        yield np.r_[world[parent], yellow]
                        yield np.r_[world[j], yellow]

    def _draw_lines(self, vp_bytes: bytes) -> None:
        data, axes = self._lines_data()
        if not len(data):
            return
        if data.nbytes > self._line_capacity:
            if self._line_vao is not None:
                self._line_vao.release()
                self._line_buffer.release()
            self._line_capacity = max(data.nbytes, 4096)
            self._line_buffer = self.ctx.buffer(reserve=self._line_capacity, dynamic=True)
            self._line_vao = self.ctx.vertex_array(
                self._lines, [(self._line_buffer, "3f 3f", "in_position", "in_color")])
        self._line_buffer.write(data.tobytes())
        self._lines["view_projection"].write(vp_bytes)
        self.ctx.enable(moderngl.DEPTH_TEST)
        if axes:
            self._line_vao.render(moderngl.LINES, vertices=axes)
        if len(data) > axes:  # the skeleton shows through the meshes it drives
            self.ctx.disable(moderngl.DEPTH_TEST)
            self._line_vao.render(moderngl.LINES, vertices=len(data) - axes, first=axes)
            self.ctx.enable(moderngl.DEPTH_TEST)

    def render_image(self) -> np.ndarray:
        """Draw into the offscreen target and read it: (H, W, 3) uint8, top row first."""
        target = self._offscreen()
        self.draw(None)
        if self._resolve is not target:
            self.ctx.copy_framebuffer(self._resolve, target)
        raw = self._resolve.read(components=3, alignment=1)
        w, h = self.size
        return np.frombuffer(raw, np.uint8).reshape(h, w, 3)[::-1].copy()

    def read_depth(self) -> np.ndarray:
        """(H, W) float32 window-space depth in [0, 1] (1 = nothing drawn) of the last
        :meth:`render_image`, top row first; only without MSAA (``samples=0``)."""
        if self._target is None or self.samples:
            raise ValueError("read_depth: needs a render_image() with samples=0 first")
        raw = self._target.read(components=1, attachment=-1, dtype="f4", alignment=1)
        w, h = self.size
        return np.frombuffer(raw, np.float32).reshape(h, w)[::-1].copy()

    def release(self) -> None:
        """Free every GL object the renderer owns (safe to call twice)."""
        self._release_targets()
        if self._line_vao is not None:
            self._line_vao.release()
            self._line_buffer.release()
            self._line_vao = self._line_buffer = None
        for obj in reversed(self._objects):
            obj.release()
        self._objects = []
        self.textures.release()
        if self.skin is not None:
            self.skin.release()
            self.skin = None
