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
from engine.gpu.shaders import program
from engine.gpu.skin import DEFAULT_WORKGROUP_SIZE, SkinPass, pack_normals
from engine.gpu.textures import TextureCache
from engine.skinning.incremental import REANCHOR_EVERY, IncrementalPalettes
from engine.skinning.palette import FORMS, Form

log = logging.getLogger(__name__)

SKINNING_PATHS = ("gpu", "cpu")
DEFAULT_SAMPLES = 4
_DEFAULT_MATERIAL = Material("default")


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
    """One indexed draw: ``count`` indices from ``first`` of a VAO's index buffer."""

    material: Material
    first: int
    count: int
    # transparent parts only: rest-space centroid and the palette slot that moves it
    centroid: np.ndarray | None = None
    matrix: int = -1  # index into the skin pass's palette staging, -1 = fixed
    vao: int = 0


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
        scene: Any,
        size: tuple[int, int] = (960, 540),
        *,
        samples: int = DEFAULT_SAMPLES,
        workgroup_size: int = DEFAULT_WORKGROUP_SIZE,
        packed_normals: bool = False,
        slot_groups: bool = False,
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
        self._scene_version = getattr(scene, "version", None)
        self.skin = SkinPass(
            ctx,
            [b.layout for b in self.batches],
            [len(b.characters) for b in self.batches],
            workgroup_size=workgroup_size,
            packed_normals=packed_normals,
            slot_groups=slot_groups,
        ) if self.batches else None
        self.packed_normals = packed_normals
        self.textures = TextureCache(ctx)
        defines = {"PACKED_NORMALS": int(packed_normals)}
        self._mesh = self._own(program(ctx, "raster/mesh.vert", "raster/mesh.frag", defines))
        self._lines = self._own(program(ctx, "raster/lines.vert", "raster/lines.frag"))
        self._vaos: list[moderngl.VertexArray] = []
        self._opaque: list[_Draw] = []
        self._transparent: list[_Draw] = []
        self._build_skinned()
        for static in getattr(scene, "statics", []):
            self._build_static(static.model, placement_matrix(static.placement))
        self._line_buffer: moderngl.Buffer | None = None
        self._line_vao: moderngl.VertexArray | None = None
        self._line_capacity = 0
        self._target: moderngl.Framebuffer | None = None
        self._resolve: moderngl.Framebuffer | None = None
        self._cpu = None
        self._cpu_current = False
        self._incremental: IncrementalPalettes | None = None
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

    def _add_parts(self, parts, materials, triangles, base_vertices, vao_index, first,
                   mover=None) -> np.ndarray:
        """Index data of every part for each instance ``base_vertices[i]``; records draws.

        Part-major order, so one draw covers a part of all instances of a batch;
        transparent parts get one draw per instance, for sorting. ``first`` is the
        index these indices start at in the VAO's index buffer; ``mover(part, i)``
        gives a transparent part's rest centroid and its palette matrix.
        """
        chunks = []
        for part in parts:
            if part.count == 0:
                continue
            tris = np.asarray(triangles[part.first:part.first + part.count], np.uint32)
            material = materials.get(part.material, _DEFAULT_MATERIAL)
            blocks = [tris + np.uint32(base) for base in base_vertices]
            if material.transparent:
                for i, block in enumerate(blocks):
                    centroid, matrix = mover(part, i) if mover else (None, -1)
                    self._transparent.append(
                        _Draw(material, first, block.size, centroid, matrix, vao_index))
                    first += block.size
            else:
                count = sum(b.size for b in blocks)
                self._opaque.append(_Draw(material, first, count, vao=vao_index))
                first += count
            chunks.extend(blocks)
        if not chunks:
            return np.zeros(0, np.uint32)
        return np.concatenate([c.reshape(-1) for c in chunks])

    def _make_vao(self, vertex_buffer, uv_buffer, indices) -> int:
        if not indices.size:  # GL has no empty buffers; nothing will be drawn from it
            indices = np.zeros(3, np.uint32)
        ibo = self._own(self.ctx.buffer(indices.tobytes()))
        vao = self._own(self.ctx.vertex_array(
            self._mesh,
            [(vertex_buffer, self._fmt(), "in_position", "in_normal"),
             (uv_buffer, "2f", "in_uv")],
            index_buffer=ibo,
            index_element_size=4,
        ))
        self._vaos.append(vao)
        return len(self._vaos) - 1

    def _build_skinned(self) -> None:
        if self.skin is None:
            return
        uvs, chunks = [], []
        vao_index = len(self._vaos)
        first = 0
        palette_base = 0
        for b, batch in enumerate(self.batches):
            lay = batch.layout
            n = len(batch.characters)
            uvs.append(np.tile(np.asarray(lay.uvs, np.float32), (n, 1)))
            bases = [self.skin.batch_offsets[b] + i * lay.num_vertices for i in range(n)]

            def mover(part, i, lay=lay, base=palette_base):
                corners = lay.triangles[part.first:part.first + part.count].reshape(-1)
                slot = int(np.bincount(lay.bone_index[corners]).argmax())
                centroid = lay.rest_positions[corners].astype(np.float64).mean(axis=0)
                return centroid, base + i * lay.num_slots + slot

            chunk = self._add_parts(lay.parts, batch.materials, lay.triangles, bases,
                                    vao_index, first, mover)
            first += chunk.size
            chunks.append(chunk)
            palette_base += n * lay.num_slots
        uv = self._own(self.ctx.buffer(np.concatenate(uvs).tobytes()))
        self._make_vao(self.skin.output, uv, np.concatenate(chunks))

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

        def mover(part, i):
            corners = model.triangles[part.first:part.first + part.count].reshape(-1)
            return p[corners].mean(axis=0), -1

        indices = self._add_parts(model.parts, model.materials, model.triangles, [0],
                                  vao_index, 0, mover)
        self._make_vao(vbo, uv, indices)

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
        if getattr(self.scene, "version", None) != self._scene_version:
            raise ValueError("scene: characters or statics were added after this renderer "
                             "was built; build a new SceneRenderer")
        if self.skin is None:
            return
        views = self.skin.palette_views()
        if form == "incremental":
            if self._incremental is None:
                self._incremental = IncrementalPalettes(self.batches,
                                                        reanchor_every=self.reanchor_every)
                self._incremental.start(views)
                self._skin_with("absolute")
            self._skin_with(self._incremental.next(views))
            return
        self._incremental = None
        for batch, view in zip(self.batches, views, strict=True):
            batch.palettes(view)
        self._skin_with(form)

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

    def apply_scene_view(self, scene) -> bool:
        """Start from the camera and light a scene file gives (``[camera]``,
        ``[light]``, kept on the scene as ``view_hint`` / ``light_hint``).

        Returns whether a camera was given; when not, the caller frames the scene.
        """
        light = getattr(scene, "light_hint", None)
        if light is not None:
            self.light_position = np.asarray(light, np.float64)
        view = getattr(scene, "view_hint", None)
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
        boxes = [s.bounds() for s in getattr(self.scene, "statics", [])] if statics else []
        if self.skin is not None:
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
        return self._skin_or_raise().read_positions(batch)

    def read_normals(self, batch: int = 0) -> np.ndarray:
        """(N, V, 3) float32 skinned normals of batch ``batch``, read from the GPU."""
        return self._skin_or_raise().read_normals(batch)

    def _skin_or_raise(self) -> SkinPass:
        if self.skin is None:
            raise ValueError("batch: the scene has no animated characters")
        return self.skin

    def _aspect(self, fbo: moderngl.Framebuffer) -> float:
        w, h = fbo.viewport[2:] if fbo.viewport else fbo.size
        return w / max(h, 1)

    def _set_material(self, m: Material) -> None:
        prog = self._mesh
        prog["ka"].value = tuple(m.ka)
        prog["kd"].value = tuple(m.kd)
        prog["ks"].value = tuple(m.ks)
        prog["ke"].value = tuple(m.ke)
        prog["ns"].value = float(m.ns)
        prog["opacity"].value = float(m.d)
        tex = self.textures.get(m) or self.textures.white
        tex.use(bindings.TEXTURE_DIFFUSE)

    def _transparent_order(self) -> list[_Draw]:
        eye = self.camera.eye
        staging = self.skin.palette_staging if self.skin is not None else None

        def depth(d: _Draw) -> float:
            c = np.asarray(d.centroid, np.float64)
            if d.matrix >= 0 and staging is not None:
                m = staging[d.matrix].astype(np.float64)
                c = m[:3, :3] @ c + m[:3, 3]
            return float(np.dot(c - eye, c - eye))

        return sorted(self._transparent, key=depth, reverse=True)

    def draw(self, framebuffer: moderngl.Framebuffer | None = None) -> None:
        """Draw the scene into ``framebuffer`` (default: the offscreen target)."""
        fbo = framebuffer if framebuffer is not None else self._offscreen()
        ctx = self.ctx
        fbo.use()
        if framebuffer is not None:
            fbo.viewport = (0, 0, *self.size)
        fbo.clear(*self.background, 1.0, depth=1.0)
        vp = self.camera.view_projection(self.size[0] / self.size[1])
        vp_bytes = vp.T.astype(np.float32).tobytes()
        prog = self._mesh
        prog["view_projection"].write(vp_bytes)
        prog["eye"].value = tuple(self.camera.eye)
        prog["light_position"].value = tuple(np.asarray(self.light_position, np.float64))
        prog["light_color"].value = tuple(self.light_color)
        prog["ambient_light"].value = tuple(self.ambient_light)
        prog["diffuse_map"].value = bindings.TEXTURE_DIFFUSE

        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
        ctx.depth_mask = True
        ctx.wireframe = self.wireframe
        try:
            for d in self._opaque:
                self._set_material(d.material)
                self._vaos[d.vao].render(moderngl.TRIANGLES, vertices=d.count, first=d.first)
            if self._transparent:
                ctx.enable(moderngl.BLEND)
                ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
                ctx.depth_mask = False
                for d in self._transparent_order():
                    self._set_material(d.material)
                    self._vaos[d.vao].render(moderngl.TRIANGLES, vertices=d.count,
                                             first=d.first)
        finally:
            ctx.depth_mask = True
            ctx.disable(moderngl.BLEND)
            ctx.wireframe = False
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
