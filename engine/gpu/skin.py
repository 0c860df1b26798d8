"""The compute pass: one dispatch skins every animated instance of a scene.

Buffers (all SSBOs, bindings in :mod:`engine.gpu.bindings`):

* ``rest``: every model's rest vertices once, (V, 4) uint32 = position float bits
  + palette slot, and ``rest_normals`` (V, 3) float32 (or one snorm 10:10:10:2
  word per vertex with ``packed_normals=True``);
* ``groups``: per workgroup ``(first rest vertex, vertex count, first output vertex,
  matrix)``, ``matrix`` being its instance's first palette matrix: a workgroup never
  straddles two instances, and carries the instance's offsets itself (one SSBO load
  a vertex fewer than a per-instance table); with ``slot_groups=True`` it never
  straddles two palette slots either, so its matrix is one uniform load
  (``matrix``) instead of a per-vertex gather, at the cost of idle threads at the
  end of each slot's range;
* ``palette``: the top three rows of (instances * slots) 4x4 float32 matrices,
  row-major (48 bytes a matrix: the last row of a rigid-times-scale matrix is
  (0, 0, 0, 1)), the only upload per frame;
* ``output``: the skinned vertices, which the raster pass binds as its VBO with
  :attr:`SkinPass.vertex_format` (``"3f 3f"``: position, normal; or ``"3f u4"``).

A pass may keep each layout's vertices in another order on the GPU (``orders``: the
renderer puts the vertices its coarsest level of detail draws first, then the next
level's), and may skin only a prefix of that order per instance
(:meth:`SkinPass.set_needed`: nothing for an instance out of view, the vertices of
its level for the rest): the groups of the vertices left out are dropped from the
table the dispatch reads, so the shader and every group it runs are the same.
Reading and writing vertices (:meth:`~SkinPass.read_positions`,
:meth:`~SkinPass.write_vertices`) always speaks the layout's own order.

After the dispatch a memory barrier (vertex-attrib, storage, buffer-update) makes
the writes visible to the draw, to the next incremental dispatch and to read-back.

Forms: ``"absolute"`` skins the rest pose with ``S = G W_j W_rest^-1``;
``"incremental"`` (the seed's) reads the output back as its input and applies the
frame's increment ``M_G`` in place, normals by ``N = v + n, N* = M_G N, n* = N* - v*``.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import cast

import moderngl
import numpy as np

from engine.asset import MorphTargets
from engine.gpu import bindings
from engine.gpu.shaders import compute_shader
from engine.skinning import methods as skin_methods
from engine.skinning.layout import SkinLayout
from engine.skinning.palette import FORMS, Form
from engine.skinning.weighted import (
    METHODS,
    WeightedLayout,
    dqs_rows,
    rigid_as_weighted,
    warn_scaled_palette,
)

log = logging.getLogger(__name__)

DEFAULT_WORKGROUP_SIZE = 64

#: The flag bit of a workgroup's vertex count that makes its instance blend dual
#: quaternions (from the skin methods table, injected into the shader).
DQS_FLAG = skin_methods.shader_flag("dqs")
COUNT_MASK = skin_methods.COUNT_MASK

#: moderngl's cap on one dispatch dimension is 65535 workgroups; larger scenes use y.
_MAX_GROUPS_X = 65535
#: Texels a row of the palette texture (``PALETTE_TEXTURE``), and its texture unit.
PALETTE_TEXTURE_WIDTH = 4096
PALETTE_TEXTURE_UNIT = 15

BARRIERS = (
    moderngl.VERTEX_ATTRIB_ARRAY_BARRIER_BIT
    | moderngl.SHADER_STORAGE_BARRIER_BIT
    | moderngl.BUFFER_UPDATE_BARRIER_BIT
)


def pack_normals(normals: np.ndarray) -> np.ndarray:
    """(..., 3) float -> (...,) uint32 snorm 10:10:10:2 words (x in the low bits)."""
    q = np.rint(np.clip(normals, -1.0, 1.0) * 511.0).astype(np.int32) & 0x3FF
    q = q.astype(np.uint32)
    return q[..., 0] | (q[..., 1] << 10) | (q[..., 2] << 20)


def unpack_normals(words: np.ndarray) -> np.ndarray:
    """(...,) uint32 snorm 10:10:10:2 words -> (..., 3) float32."""
    w = np.asarray(words, dtype=np.uint32)
    q = np.stack([(w >> s) & 0x3FF for s in (0, 10, 20)], axis=-1).astype(np.int32)
    out = np.where(q >= 512, q - 1024, q).astype(np.float32) / 511.0
    return np.maximum(out, -1.0)


def _interleaved_base(positions: np.ndarray, normals: np.ndarray) -> np.ndarray | None:
    """The C-contiguous (N, V, 6) float32 array whose ``[..., :3]`` is ``positions`` and
    ``[..., 3:]`` is ``normals`` (as :class:`~engine.skinning.cpu.CpuSkinner` lays them
    out), or None when they are not two such views of one array."""
    base = getattr(positions, "base", None)
    # (ids compared, not ``is``: mypy would narrow ``base`` to the other's type)
    if not isinstance(base, np.ndarray) or id(getattr(normals, "base", None)) != id(base):
        return None
    if (base.dtype != np.float32 or not base.flags.c_contiguous
            or base.shape != positions.shape[:-1] + (6,)):
        return None
    start = base.__array_interface__["data"][0]
    if (positions.__array_interface__["data"][0] != start
            or normals.__array_interface__["data"][0] != start + 12
            or positions.strides != base.strides or normals.strides != base.strides):
        return None
    return base


class SkinPass:
    """GPU skinning of ``counts[b]`` instances of each ``layouts[b]``, one dispatch.

    Output vertices are ordered batch by batch, instance by instance: instance
    ``i`` of batch ``b`` occupies output vertices
    ``batch_offsets[b] + i * layouts[b].num_vertices`` onwards.

    Args:
        ctx: a GL >= 4.3 context.
        layouts: one :class:`SkinLayout` per batch (model).
        counts: instances of each batch (>= 1).
        workgroup_size: threads per workgroup (``WORKGROUP_SIZE`` define).
        packed_normals: store normals as snorm 10:10:10:2 (fewer bytes, ~1e-3 error).
        slot_groups: workgroups split at slot boundaries (see the module docstring).
        methods: per batch ``"lbs"`` or ``"dqs"`` for :class:`WeightedLayout` batches
            (default: each layout's ``method``). When any batch is weighted the pass
            compiles the weighted variant (``WEIGHTED 1``) and rigid batches in it get
            one weight-1 influence; an all-rigid pass keeps the one-slot shader.
            Weighted passes skin the absolute form only (``dispatch("incremental")``
            runs the absolute one).
        orders: per batch ``None`` (the layout's order) or a permutation of its
            vertices: GPU vertex ``k`` of an instance is layout vertex ``orders[b][k]``
            (not with ``slot_groups``, whose groups follow the layout's slot ranges).
        morphs: per batch its morph targets (:class:`~engine.asset.MorphTargets`,
            deltas indexed by the layout's vertices) or None; weighted passes only.
            Each instance's weights are set with :meth:`set_morph_weights` (0 until
            then); the shader blends the targets of non-zero weight alone
            (``MORPH 1``, compiled only when a batch has targets).
        palette_texture: rigid passes read the palette rows (an RGBA32F texture) and
            the rest data (an RGBA32UI one, two texels a vertex) as texel fetches
            (``PALETTE_TEXTURE 1``): one gather a row on llvmpipe, where an SSBO load
            with an index per lane is a loop over the lanes, a component at a time
            (per-vertex slope 0.78x; ``bench/skin_slope.py``). False: from the SSBOs.
    """

    def __init__(
        self,
        ctx: moderngl.Context,
        layouts: Sequence[SkinLayout],
        counts: Sequence[int],
        *,
        workgroup_size: int = DEFAULT_WORKGROUP_SIZE,
        packed_normals: bool = False,
        slot_groups: bool = False,
        methods: Sequence[str] | None = None,
        names: Sequence[str] | None = None,
        orders: Sequence[np.ndarray | None] | None = None,
        morphs: Sequence[MorphTargets | None] | None = None,
        palette_texture: bool = True,
    ) -> None:
        if len(layouts) != len(counts):
            raise ValueError(f"counts: expected {len(layouts)} entries, got {len(counts)}")
        if any(int(c) < 1 for c in counts):
            raise ValueError(f"counts: every batch needs >= 1 instance, got {list(counts)}")
        if workgroup_size < 1 or workgroup_size > 1024:
            raise ValueError(f"workgroup_size: expected 1..1024, got {workgroup_size}")
        self.ctx = ctx
        self.layouts = list(layouts)
        self.counts = [int(c) for c in counts]
        self.workgroup_size = int(workgroup_size)
        self.packed_normals = bool(packed_normals)
        self.slot_groups = bool(slot_groups)
        self.weighted = any(lay.kind == "weighted" for lay in self.layouts)
        self.methods = [str(m) for m in (methods or [getattr(lay, "method", "lbs")
                                                      for lay in self.layouts])]
        if len(self.methods) != len(self.layouts) or any(m not in METHODS for m in
                                                         self.methods):
            raise ValueError(f"methods: expected {len(self.layouts)} of {METHODS}, got "
                             f"{list(methods or [])}")
        self.names = list(names or [f"batch {b}" for b in range(len(self.layouts))])
        if self.weighted and slot_groups:
            raise ValueError("slot_groups: not available with weighted layouts")
        if self.weighted and any(lay.num_slots > 0x10000 for lay in self.layouts):
            raise ValueError("layouts: a weighted layout's slots are 16-bit on the GPU "
                             "(at most 65536 palette entries)")
        self.orders = self._check_orders(orders)
        # the layouts kept in their own order (nothing to permute on read and write)
        self._identity = [bool(np.array_equal(o, np.arange(o.size))) for o in self.orders]
        self.influences = max((lay.num_influences for lay in self.layouts
                               if isinstance(lay, WeightedLayout)), default=4)
        self.stride_words = 4 if packed_normals else 6
        self.vertex_format = "3f u4" if packed_normals else "3f 3f"

        rest_base = np.cumsum([0] + [lay.num_vertices for lay in self.layouts])
        per_batch = [lay.num_vertices * n for lay, n in zip(self.layouts, self.counts, strict=True)]
        self.batch_offsets = [int(x) for x in np.cumsum([0] + per_batch)[:-1]]
        self.num_vertices = int(sum(per_batch))
        slots = [lay.num_slots * n for lay, n in zip(self.layouts, self.counts, strict=True)]
        palette_base = np.cumsum([0] + slots)
        self.num_matrices = int(palette_base[-1])

        groups: list[tuple[int, int, int, int]] = []
        inst_rows = [0]  # per instance (over all batches): its first row, then the end
        inst_dst: list[int] = []  # per instance: its first output vertex
        wg = self.workgroup_size
        for b, (lay, n) in enumerate(zip(self.layouts, self.counts, strict=True)):
            for i in range(n):
                src = int(rest_base[b])
                dst = self.batch_offsets[b] + i * lay.num_vertices
                first_matrix = int(palette_base[b]) + i * lay.num_slots
                if slot_groups:
                    for slot in lay.occupied_slots():
                        a, b_ = (int(x) for x in lay.bone_ranges[slot])
                        groups.extend((src + start, min(wg, b_ - start), dst + start,
                                       first_matrix + int(slot))
                                      for start in range(a, b_, wg))
                else:
                    flag = skin_methods.shader_flag(self.methods[b]) if self.weighted else 0
                    groups.extend((src + start, min(wg, lay.num_vertices - start) | flag,
                                   dst + start, first_matrix)
                                  for start in range(0, lay.num_vertices, wg))
                inst_rows.append(len(groups))
                inst_dst.append(dst)
        self.num_groups = len(groups)
        self._group_table = np.asarray(groups, np.uint32).reshape(-1, 4)
        #: groups the dispatch runs (all unless :meth:`set_needed` left some out)
        self.num_active_groups = self.num_groups
        self._needed: list[np.ndarray] | None = None
        # An instance's workgroups are rows inst_rows[g]:inst_rows[g + 1] of the table
        # (g counted over all batches, from the batch's first_instance).
        self._inst_rows = np.asarray(inst_rows, np.int64)
        self._first_instance = np.cumsum([0, *self.counts])[:-1]
        per_instance = np.diff(self._inst_rows)
        self._row_instance = np.repeat(np.arange(per_instance.size), per_instance)
        # each row's first vertex counted from its instance's first output vertex
        self._row_start = (self._group_table[:, 2].astype(np.int64)
                           - np.repeat(np.asarray(inst_dst, np.int64), per_instance))
        self._fallback = [np.zeros(n, bool) for n in self.counts]
        self._warned = [False] * len(self.counts)

        rest = np.zeros((int(rest_base[-1]), 4), dtype=np.uint32)
        normals = []
        start = 0
        for lay, order in zip(self.layouts, self.orders, strict=True):
            stop = start + lay.num_vertices
            rest[start:stop, :3] = np.ascontiguousarray(
                np.asarray(lay.rest_positions, np.float32)[order]).view(np.uint32)
            rest[start:stop, 3] = np.asarray(lay.bone_index)[order]
            n = np.asarray(lay.rest_normals, np.float32)[order]
            normals.append(pack_normals(n) if packed_normals else n.reshape(-1).view(np.uint32))
            start = stop
        normal_words = np.concatenate(normals) if normals else np.zeros(0, np.uint32)

        # A zero-sized buffer is invalid in GL; an empty scene keeps 16 bytes.
        def buffer(data: np.ndarray | None = None, reserve: int = 0) -> moderngl.Buffer:
            if data is not None and data.nbytes:
                return ctx.buffer(np.ascontiguousarray(data).tobytes())
            return ctx.buffer(reserve=max(reserve, 16))

        self.rest = buffer(rest)
        self.rest_normals = buffer(normal_words)
        self.groups = buffer(self._group_table)
        self.joints = self.weights = None
        if self.weighted:
            k = self.influences
            jw, ww = [], []
            for lay, order in zip(self.layouts, self.orders, strict=True):
                wl = lay if isinstance(lay, WeightedLayout) else rigid_as_weighted(lay, k)
                j = np.zeros((lay.num_vertices, k), np.uint32)
                w = np.zeros((lay.num_vertices, k), np.float32)
                j[:, : wl.num_influences] = np.asarray(wl.joints)[order]
                j[:, wl.num_influences:] = np.asarray(wl.joints)[order][:, :1]
                w[:, : wl.num_influences] = np.asarray(wl.weights)[order]
                jw.append(j[:, 0::2] | (j[:, 1::2] << 16))
                ww.append(w)
            self.joints = buffer(np.concatenate(jw) if jw else None)
            self.weights = buffer(np.concatenate(ww) if ww else None)
        self.palette = buffer(reserve=self.num_matrices * 48)
        # Rigid passes: the rows also go up as an RGBA32F texture, the rest data as an
        # RGBA32UI one (see texture_inputs), where the driver's size allows.
        tex_rows = -(-self.num_matrices * 3 // PALETTE_TEXTURE_WIDTH)
        rest_rows = -(-len(rest) * 2 // PALETTE_TEXTURE_WIDTH)
        self.palette_texture = (bool(palette_texture) and not self.weighted
                                and bool(self.num_matrices) and len(rest) > 0
                                and max(tex_rows, rest_rows)
                                <= int(ctx.info["GL_MAX_TEXTURE_SIZE"]))
        self._padded = np.zeros(tex_rows * PALETTE_TEXTURE_WIDTH * 4 if self.palette_texture
                                else self.num_matrices * 12, np.float32)
        self._rows = self._padded[:self.num_matrices * 12].reshape(self.num_matrices, 3, 4)
        self._texture: moderngl.Texture | None = None
        self._rest_texture: moderngl.Texture | None = None
        if self.palette_texture:
            self._texture = ctx.texture((PALETTE_TEXTURE_WIDTH, tex_rows), 4, dtype="f4")
            self._texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
            # texel 2v: position bits and slot, texel 2v + 1: the normal's words
            texels = np.zeros((rest_rows * PALETTE_TEXTURE_WIDTH // 2, 2, 4), np.uint32)
            texels[:len(rest), 0] = rest
            words = normal_words.reshape(len(rest), -1)
            texels[:len(rest), 1, :words.shape[1]] = words
            self._rest_texture = ctx.texture((PALETTE_TEXTURE_WIDTH, rest_rows), 4,
                                             texels.tobytes(), dtype="u4")
            self._rest_texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.output = buffer(reserve=self.num_vertices * self.stride_words * 4)
        #: (num_matrices, 4, 4) float32 staging array; :meth:`palette_views` slices it.
        self.palette_staging = np.zeros((self.num_matrices, 4, 4), np.float32)
        self._views = [
            self.palette_staging[palette_base[b]:palette_base[b + 1]].reshape(
                n, lay.num_slots, 4, 4)
            for b, (lay, n) in enumerate(zip(self.layouts, self.counts, strict=True))
        ]
        self._init_morphs(morphs, rest_base)
        defines = {"WORKGROUP_SIZE": wg, "PACKED_NORMALS": int(packed_normals),
                   "SLOT_GROUPS": int(slot_groups), "WEIGHTED": int(self.weighted),
                   "INFLUENCES": self.influences, "MORPH": int(self.morphing),
                   "PALETTE_TEXTURE": int(self.palette_texture),
                   "PALETTE_TEXTURE_WIDTH": PALETTE_TEXTURE_WIDTH,
                   **skin_methods.shader_defines()}
        if self.weighted:
            program = compute_shader(ctx, "compute/skin.comp", {**defines, "INCREMENTAL": 0})
            self._programs = {form: program for form in FORMS}
        else:
            self._programs = {
                form: compute_shader(ctx, "compute/skin.comp",
                                     {**defines, "INCREMENTAL": int(form == "incremental")})
                for form in FORMS
            }
        for prog in self._programs.values():  # a form may not read one of them
            for uniform, unit in (("palette_texture", PALETTE_TEXTURE_UNIT),
                                  ("rest_texture", PALETTE_TEXTURE_UNIT - 1)):
                member = prog.get(uniform, None) if self.palette_texture else None
                if isinstance(member, moderngl.Uniform):
                    member.value = unit
        self._copy: moderngl.ComputeShader | None = None
        log.info("skin pass: %d batches, %d vertices out, %d workgroups of %d",
                 len(self.layouts), self.num_vertices, self.num_groups, wg)

    def _check_orders(self, orders: Sequence[np.ndarray | None] | None) -> list[np.ndarray]:
        """Per layout its GPU vertex order as an int64 permutation (identity for None)."""
        if orders is None:
            orders = [None] * len(self.layouts)
        if len(orders) != len(self.layouts):
            raise ValueError(f"orders: expected {len(self.layouts)} entries, got {len(orders)}")
        out = []
        for b, (lay, order) in enumerate(zip(self.layouts, orders, strict=True)):
            v = lay.num_vertices
            if order is None:
                out.append(np.arange(v, dtype=np.int64))
                continue
            if self.slot_groups:
                raise ValueError("orders: not available with slot_groups")
            o = np.asarray(order, np.int64).reshape(-1)
            if o.shape != (v,) or not np.array_equal(np.sort(o), np.arange(v)):
                raise ValueError(f"orders[{b}]: expected a permutation of {v} vertices")
            out.append(o)
        return out

    def set_needed(self, needed: Sequence[np.ndarray] | None) -> None:
        """Skin only the first ``needed[b][i]`` vertices (in GPU order, see ``orders``) of
        instance ``i`` of batch ``b`` from the next dispatch on (0: none); ``None``: all.

        The output of the vertices left out keeps what it held. The groups that hold
        none of the needed vertices leave the table, and a group that holds some of
        them skins just those, so a dispatch costs what the needed vertices cost.
        """
        if needed is None:
            if self._needed is None:
                return
            self._needed = None
        else:
            if len(needed) != len(self.counts):
                raise ValueError(f"needed: expected {len(self.counts)} arrays, got "
                                 f"{len(needed)}")
            clean = []
            for b, (lay, n, need) in enumerate(zip(self.layouts, self.counts, needed,
                                                   strict=True)):
                a = np.clip(np.asarray(need, np.int64).reshape(-1), 0, lay.num_vertices)
                if a.shape != (n,):
                    raise ValueError(f"needed[{b}]: expected {n} counts, got {a.shape[0]}")
                clean.append(a)
            if self._needed is not None and all(
                    np.array_equal(x, y) for x, y in zip(clean, self._needed, strict=True)):
                return
            self._needed = clean
        self._write_groups()

    @property
    def needed(self) -> list[np.ndarray] | None:
        """What the last :meth:`set_needed` asked for (None: every vertex)."""
        return None if self._needed is None else [a.copy() for a in self._needed]

    @property
    def partial(self) -> bool:
        """Whether the last :meth:`set_needed` left some vertices out of the dispatch."""
        return self._needed is not None and any(
            (a < lay.num_vertices).any()
            for a, lay in zip(self._needed, self.layouts, strict=True))

    def _write_groups(self) -> None:
        """Upload the rows of the group table the dispatch runs (all, or the needed ones)."""
        table = self._group_table
        if self._needed is not None and self.num_groups:
            need = np.concatenate(self._needed)[self._row_instance]
            left = need - self._row_start
            keep = left > 0
            table = table[keep].copy()
            count = table[:, 1] & np.uint32(COUNT_MASK)
            table[:, 1] = (table[:, 1] & ~np.uint32(COUNT_MASK)) | np.minimum(
                count, left[keep].astype(np.uint32))
        self.num_active_groups = len(table)
        if len(table):
            self.groups.write(np.ascontiguousarray(table, np.uint32))
        if getattr(self, "morphing", False):
            self._group_instance = (self._row_instance[keep] if self._needed is not None
                                    and self.num_groups else self._row_instance)
            self._morph_dirty = True

    # -- morph targets -------------------------------------------------------------

    def _init_morphs(self, morphs: Sequence[MorphTargets | None] | None,
                     rest_base: np.ndarray) -> None:
        """The delta buffer (every batch's targets in GPU vertex order) and the state of
        the per-frame table."""
        self.morphs = list(morphs) if morphs is not None else [None] * len(self.layouts)
        if len(self.morphs) != len(self.layouts):
            raise ValueError(f"morphs: expected {len(self.layouts)} entries, got "
                             f"{len(self.morphs)}")
        self.morphing = any(m is not None and len(m.names) for m in self.morphs)
        self.morph_deltas: moderngl.Buffer | None = None
        self.morph_table: moderngl.Buffer | None = None
        if not self.morphing:
            return
        if not self.weighted:
            raise ValueError("morphs: morph targets need a weighted pass")
        blocks = []
        self._delta_off = np.zeros(len(self.layouts), np.int64)  # per batch, in entries
        at = 0
        for b, (lay, m, order) in enumerate(zip(self.layouts, self.morphs, self.orders,
                                                strict=True)):
            if m is None or not len(m.names):
                continue
            v = lay.num_vertices
            if m.positions.shape[1:] != (v, 3):
                raise ValueError(f"morphs[{b}]: expected (T, {v}, 3) deltas, got "
                                 f"{m.positions.shape}")
            d = np.zeros((len(m.names), v, 2, 4), np.float32)
            d[:, :, 0, :3] = np.asarray(m.positions, np.float32)[:, order]
            if m.normals is not None:
                d[:, :, 1, :3] = np.asarray(m.normals, np.float32)[:, order]
            self._delta_off[b] = at - int(rest_base[b])
            at += len(m.names) * v
            blocks.append(d.reshape(-1, 4))
        self.morph_deltas = self.ctx.buffer(np.concatenate(blocks).tobytes())
        self._morph_weights = [np.zeros((n, len(m.names) if m is not None else 0))
                               for n, m in zip(self.counts, self.morphs, strict=True)]
        self._group_instance = self._row_instance
        self._morph_dirty = True
        self.morph_table = self.ctx.buffer(reserve=16)

    def set_morph_weights(self, batch: int, weights: np.ndarray) -> None:
        """Batch ``batch``'s morph weights from the next dispatch on: (N_b, T) float,
        one row per instance (a (T,) row for every instance)."""
        m = self.morphs[batch] if 0 <= batch < len(self.morphs) else None
        t = 0 if m is None else len(m.names)
        w = np.asarray(weights, np.float64)
        if w.ndim == 1:
            w = np.broadcast_to(w, (self.counts[batch], w.shape[0]))
        if w.shape != (self.counts[batch], t):
            raise ValueError(f"weights: expected ({self.counts[batch]}, {t}), got {w.shape}")
        if not np.all(np.isfinite(w)):
            raise ValueError("weights: not finite")
        if not np.array_equal(w, self._morph_weights[batch]):
            self._morph_weights[batch] = w.copy()
            self._morph_dirty = True

    def _upload_morph_table(self) -> None:
        """[group instance ...][per instance: first, count, delta offset, V][entries]."""
        from engine.skinning.morph import active_targets

        groups = np.asarray(self._group_instance, np.uint32)
        n_inst = int(sum(self.counts))
        header = np.zeros((n_inst, 4), np.uint32)
        entries: list[np.ndarray] = []
        at = groups.size + 4 * n_inst
        g = 0
        for b, (lay, n) in enumerate(zip(self.layouts, self.counts, strict=True)):
            for i in range(n):
                if self.morphs[b] is not None:
                    idx, wa = active_targets(self._morph_weights[b][i])
                    e = np.empty((idx.size, 2), np.uint32)
                    e[:, 0] = idx
                    e[:, 1] = wa.astype(np.float32).view(np.uint32)
                    header[g] = (at, idx.size, int(self._delta_off[b]) % (1 << 32),
                                 lay.num_vertices)
                    entries.append(e.reshape(-1))
                    at += e.size
                g += 1
        table = np.concatenate([groups, header.reshape(-1), *entries]).astype(np.uint32)
        assert self.morph_table is not None
        if self.morph_table.size < max(table.nbytes, 16):
            self.morph_table.release()
            self.morph_table = self.ctx.buffer(reserve=max(table.nbytes, 16) * 2)
        self.morph_table.write(table.tobytes())
        self._morph_header_base = int(groups.size)
        self._morph_dirty = False

    # -- per frame ---------------------------------------------------------------

    def palette_views(self) -> list[np.ndarray]:
        """Per batch, a (N_b, S_b, 4, 4) float32 view into the staging palette,
        for ``SkinBatch.palettes(out=view)`` to fill without a copy."""
        return self._views

    def upload_palettes(self, palettes: Sequence[np.ndarray] | None = None) -> None:
        """Copy ``palettes`` (per batch (N_b, S_b, 4, 4)) into staging, then upload it.

        With ``None`` the staging array (filled through :meth:`palette_views`) goes up as is.
        """
        if palettes is not None:
            if len(palettes) != len(self._views):
                raise ValueError(f"palettes: expected {len(self._views)} arrays, got "
                                 f"{len(palettes)}")
            for b, (view, pal) in enumerate(zip(self._views, palettes, strict=True)):
                if pal.shape != view.shape:
                    raise ValueError(f"palettes[{b}]: expected shape {view.shape}, got "
                                     f"{pal.shape}")
                view[...] = pal
        if self.num_matrices:
            np.copyto(self._rows, self.palette_staging[:, :3])
            if self.weighted:
                self._dqs_rows()
            if self._texture is not None:  # the shader reads the texture alone then
                self._texture.write(self._padded)
            else:
                self.palette.write(self._rows)

    def _dqs_rows(self) -> None:
        """Overwrite DQS batches' rows with dual quaternions; an instance whose palette is
        not rigid times one scale falls back to LBS (its groups' flag cleared)."""
        changed = False
        start = 0
        for b, view in enumerate(self._views):
            n, ns = view.shape[0], view.shape[1]
            if skin_methods.by_blend(self.methods[b]).encoding == "dual_quaternion":
                rows, rigid = dqs_rows(view)
                block = self._rows[start:start + n * ns].reshape(n, ns, 3, 4)
                block[rigid] = rows[rigid]
                fallback = ~rigid
                if fallback.any() and not self._warned[b]:
                    self._warned[b] = True
                    warn_scaled_palette(self.names[b])
                for i in np.flatnonzero(fallback != self._fallback[b]):
                    g = self._first_instance[b] + i
                    rows_i = self._group_table[self._inst_rows[g]:self._inst_rows[g + 1], 1]
                    rows_i[:] = (rows_i & COUNT_MASK) | (0 if fallback[i] else DQS_FLAG)
                    changed = True
                self._fallback[b] = fallback
            start += n * ns
        if changed:
            self._write_groups()

    def dispatch(self, form: str = "absolute") -> None:
        """Run the compute pass on the uploaded palette, then the barrier."""
        if form not in FORMS:
            raise ValueError(f"form: expected one of {FORMS}, got {form!r}")
        if form == "incremental" and self._needed is not None and not self.weighted:
            # the incremental form reads its own last output: every vertex, every frame
            self.set_needed(None)
        if not self.num_groups:
            return
        self.rest.bind_to_storage_buffer(bindings.SSBO_REST)
        self.rest_normals.bind_to_storage_buffer(bindings.SSBO_REST_NORMALS)
        self.groups.bind_to_storage_buffer(bindings.SSBO_GROUPS)
        self.palette.bind_to_storage_buffer(bindings.SSBO_PALETTE)
        self.output.bind_to_storage_buffer(bindings.SSBO_OUT)
        if self.joints is not None and self.weights is not None:
            self.joints.bind_to_storage_buffer(bindings.SSBO_JOINTS)
            self.weights.bind_to_storage_buffer(bindings.SSBO_WEIGHTS)
            form = "absolute"
        if not self.num_active_groups:
            return
        program = self._programs[cast(Form, form)]
        if self._texture is not None:
            assert self._rest_texture is not None
            self._texture.use(PALETTE_TEXTURE_UNIT)
            self._rest_texture.use(PALETTE_TEXTURE_UNIT - 1)
        if self.morphing:
            if self._morph_dirty:
                self._upload_morph_table()
            assert self.morph_deltas is not None and self.morph_table is not None
            self.morph_deltas.bind_to_storage_buffer(bindings.SSBO_MORPH_DELTAS)
            self.morph_table.bind_to_storage_buffer(bindings.SSBO_MORPH_TABLE)
            program["morph_header_base"].value = self._morph_header_base
        gx = min(self.num_active_groups, _MAX_GROUPS_X)
        gy = -(-self.num_active_groups // gx)
        program.run(gx, gy, 1)
        # Without this the draw may read stale vertices (bgfx #3878, shadPS4 #4611).
        self.ctx.memory_barrier(BARRIERS)

    def dispatch_copy(self) -> None:
        """The benchmark floor (``gpu_copy``): the same workgroups, rest loads and output
        stores as the rigid absolute pass, with no palette and no arithmetic."""
        if self.packed_normals or self.weighted:
            raise ValueError("dispatch_copy: needs a rigid pass with unpacked normals")
        if self._copy is None:
            self._copy = compute_shader(self.ctx, "compute/copy.comp",
                                        {"WORKGROUP_SIZE": self.workgroup_size,
                                         **skin_methods.shader_defines()})
        if not self.num_active_groups:
            return
        self.rest.bind_to_storage_buffer(bindings.SSBO_REST)
        self.rest_normals.bind_to_storage_buffer(bindings.SSBO_REST_NORMALS)
        self.groups.bind_to_storage_buffer(bindings.SSBO_GROUPS)
        self.output.bind_to_storage_buffer(bindings.SSBO_OUT)
        gx = min(self.num_active_groups, _MAX_GROUPS_X)
        self._copy.run(gx, -(-self.num_active_groups // gx), 1)
        self.ctx.memory_barrier(BARRIERS)

    def run(self, palettes: Sequence[np.ndarray] | None = None, form: str = "absolute") -> None:
        """:meth:`upload_palettes` then :meth:`dispatch`."""
        self.upload_palettes(palettes)
        self.dispatch(form)

    # -- writing and reading the output -----------------------------------------

    def _batch_span(self, batch: int) -> tuple[int, int, int]:
        if not 0 <= batch < len(self.layouts):
            raise ValueError(f"batch: expected 0..{len(self.layouts) - 1}, got {batch}")
        n, v = self.counts[batch], self.layouts[batch].num_vertices
        return self.batch_offsets[batch], n, v

    def write_vertices(self, batch: int, positions: np.ndarray, normals: np.ndarray) -> None:
        """Overwrite batch ``batch``'s output with CPU results (the CPU path, or the
        starting state of the incremental form).

        Args:
            positions: (N, V, 3) float, normals: (N, V, 3) float.
        """
        first, n, v = self._batch_span(batch)
        for name, arr in (("positions", positions), ("normals", normals)):
            if np.shape(arr) != (n, v, 3):
                raise ValueError(f"{name}: expected shape {(n, v, 3)}, got {np.shape(arr)}")
        if not self._identity[batch]:
            order = self.orders[batch]
            positions = np.asarray(positions)[:, order]
            normals = np.asarray(normals)[:, order]
        interleaved = None if self.packed_normals else _interleaved_base(positions, normals)
        if interleaved is not None:
            # CpuSkinner's output is already this buffer's "3f 3f" layout: write it as
            # is (repacking cost as much as the skinning itself on the demo scene).
            self.output.write(interleaved, offset=first * self.stride_words * 4)
            return
        words = np.empty((n * v, self.stride_words), np.uint32)
        words[:, :3] = np.asarray(positions, np.float32).reshape(-1, 3).view(np.uint32)
        if self.packed_normals:
            words[:, 3] = pack_normals(np.asarray(normals).reshape(-1, 3))
        else:
            words[:, 3:] = np.asarray(normals, np.float32).reshape(-1, 3).view(np.uint32)
        self.output.write(words, offset=first * self.stride_words * 4)

    def _read_words(self, batch: int) -> tuple[np.ndarray, int, int]:
        first, n, v = self._batch_span(batch)
        size = n * v * self.stride_words * 4
        if not size:  # an empty model: nothing to map (GL cannot map 0 bytes)
            return np.zeros((n, v, self.stride_words), np.uint32), n, v
        raw = self.output.read(size=size, offset=first * self.stride_words * 4)
        words = np.frombuffer(raw, np.uint32).reshape(n, v, self.stride_words)
        if not self._identity[batch]:
            back = np.empty_like(words)
            back[:, self.orders[batch]] = words  # GPU vertex k is layout vertex orders[k]
            words = back
        return words, n, v

    def read_positions(self, batch: int = 0) -> np.ndarray:
        """(N, V, 3) float32 skinned positions of batch ``batch`` (reads the GPU buffer)."""
        words, _, _ = self._read_words(batch)
        return np.ascontiguousarray(words[..., :3]).view(np.float32)

    def read_normals(self, batch: int = 0) -> np.ndarray:
        """(N, V, 3) float32 skinned normals of batch ``batch`` (reads the GPU buffer)."""
        words, _, _ = self._read_words(batch)
        if self.packed_normals:
            return unpack_normals(words[..., 3])
        return np.ascontiguousarray(words[..., 3:]).view(np.float32)

    def fill_output(self, word: int) -> None:
        """Fill the whole output with one 32-bit pattern (tests poison it with NaN)."""
        data = np.full(self.num_vertices * self.stride_words, word, np.uint32)
        if data.size:
            self.output.write(data)

    def release(self) -> None:
        """Free every GL object this pass owns."""
        extra = [b for b in (self.joints, self.weights, self._copy, self.morph_deltas,
                             self.morph_table, self._texture, self._rest_texture)
                 if b is not None]
        for obj in (self.rest, self.rest_normals, self.groups, self.palette,
                    self.output, *extra, *{id(p): p for p in self._programs.values()}.values()):
            obj.release()
        self._programs = {}
        self._copy = None
