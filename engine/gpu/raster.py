"""The raster pass: the mesh programs, one vertex array per draw-list buffer and
program, materials, and the draw of a frame's visible clusters.

:class:`RasterPass` uploads a :class:`~engine.gpu.drawlist.DrawList`'s buffers
once (the skinned one reads the skin pass's output VBO) and owns what it
creates; the renderer releases it with the rest of its GL objects.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import moderngl
import numpy as np

from engine.formats.model import Material
from engine.gpu import bindings
from engine.gpu.culling import runs
from engine.gpu.drawlist import BufferData, Draw, DrawList
from engine.gpu.shaders import program
from engine.gpu.skin import pack_normals
from engine.gpu.textures import TextureCache, mirrored


class RasterPass:
    """Draws ``draw_list``'s draws; see the module docstring.

    Args:
        ctx: the GL context.
        draw_list: what is drawn.
        skinned: the skin pass's output buffer (None when nothing is skinned).
        textures: the materials' textures (owned by the caller).
        packed_normals: vertices carry snorm 10:10:10:2 normals.
    """

    def __init__(self, ctx: moderngl.Context, draw_list: DrawList, skinned: Any,
                 textures: TextureCache, *, packed_normals: bool = False) -> None:
        self.ctx = ctx
        self.draw_list = draw_list
        self.textures = textures
        self.packed_normals = bool(packed_normals)
        self._objects: list[Any] = []
        defines = {"PACKED_NORMALS": int(packed_normals)}
        # One program per textured-or-not: an untextured material samples no texture
        # (the same pixels: its white texel is exactly 1.0).
        self.programs: dict[bool, Any] = {
            tex: self._own(program(ctx, "raster/mesh.vert", "raster/mesh.frag",
                                   {**defines, "TEXTURED": int(tex)}))
            for tex in (True, False)}
        self._vaos_by: dict[bool, list[moderngl.VertexArray]] = {True: [], False: []}
        for buf in draw_list.buffers:
            self._upload(buf, skinned)

    def _own(self, obj: Any) -> Any:
        self._objects.append(obj)
        return obj

    def _buffer(self, data: np.ndarray) -> Any:
        """A GL buffer of ``data``; 16 bytes for an empty array (an empty model), as GL
        has no empty buffers and nothing is drawn from it."""
        if not data.nbytes:
            return self.ctx.buffer(reserve=16)
        return self.ctx.buffer(np.ascontiguousarray(data).tobytes())

    def _upload(self, buf: BufferData, skinned: Any) -> None:
        """One VAO per program over ``buf`` (the skin pass's output when skinned)."""
        if buf.skinned:
            assert skinned is not None
            vbo = skinned
        else:
            assert buf.positions is not None and buf.normals is not None
            if self.packed_normals:
                words = np.empty((len(buf.positions), 4), np.uint32)
                words[:, :3] = buf.positions.astype(np.float32).view(np.uint32)
                words[:, 3] = pack_normals(buf.normals)
                data = words
            else:
                data = np.hstack([buf.positions, buf.normals]).astype(np.float32)
            vbo = self._own(self._buffer(data))
        uv = self._own(self._buffer(np.asarray(buf.uvs, np.float32)))
        indices = buf.indices
        if not indices.size:  # GL has no empty buffers; nothing will be drawn from it
            indices = np.zeros(3, np.uint32)
        ibo = self._own(self.ctx.buffer(indices.tobytes()))
        fmt = "3f u4" if self.packed_normals else "3f 3f"
        for key, prog in self.programs.items():
            content: list[tuple[Any, ...]] = [(vbo, fmt, "in_position", "in_normal")]
            if "in_uv" in prog:  # the untextured program has no use for UVs
                content.append((uv, "2f", "in_uv"))
            self._vaos_by[key].append(self._own(self.ctx.vertex_array(
                prog, content, index_buffer=ibo, index_element_size=4)))

    def frame(self, vp_bytes: bytes, eye: np.ndarray, light_position: Any,
              light_color: Any, ambient_light: Any) -> None:
        """The frame's uniforms: view-projection (column-major float32), eye, light."""
        for prog in self.programs.values():
            prog["view_projection"].write(vp_bytes)
            prog["eye"].value = tuple(eye)
            prog["light_position"].value = tuple(np.asarray(light_position, np.float64))
            prog["light_color"].value = tuple(light_color)
            prog["ambient_light"].value = tuple(ambient_light)
        self.programs[True]["diffuse_map"].value = bindings.TEXTURE_DIFFUSE

    def set_material(self, m: Material, variants: bool = True) -> list[moderngl.VertexArray]:
        """Set ``m``'s uniforms and texture; returns the VAOs of the program it needs
        (``variants=False``: the textured program for every material, 0.1's way)."""
        tex = self.textures.get(m)
        textured = tex is not None or not variants
        prog = self.programs[textured]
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

    def draw_parts(self, draws: Sequence[Draw], visible: np.ndarray, culled: bool,
                   variants: bool = True) -> tuple[int, int]:
        """Draw the visible clusters of ``draws`` (back faces culled where a draw may
        be, when ``culled``); returns (indices drawn, draw calls)."""
        ctx = self.ctx
        first, count = self.draw_list.clusters.first, self.draw_list.clusters.count
        culling: bool | None = None
        material = None
        vaos: list[moderngl.VertexArray] = []
        drawn = calls = 0
        for d in draws:
            starts, stops = runs(visible[d.clusters])
            if not len(starts):
                continue
            cull = d.cull and culled
            if cull is not culling:
                (ctx.enable if cull else ctx.disable)(moderngl.CULL_FACE)
                culling = cull
            if d.material is not material:
                vaos = self.set_material(d.material, variants)
                material = d.material
            c0 = d.clusters.start
            for a, b in zip(starts.tolist(), stops.tolist(), strict=True):
                start = int(first[c0 + a])
                last = c0 + b - 1
                n = int(first[last] + count[last]) - start
                vaos[d.vao].render(moderngl.TRIANGLES, vertices=n, first=start)
                drawn += n
            calls += len(starts)
        ctx.disable(moderngl.CULL_FACE)
        return drawn, calls

    def run(self, opaque: Sequence[Sequence[Draw]], transparent: Sequence[Draw] | None,
            visible: np.ndarray, *, culled: bool, wireframe: bool,
            variants: bool = True) -> tuple[int, int]:
        """Draw the ``opaque`` groups in turn, then ``transparent`` (back to front,
        blended, depth writes off); returns (indices drawn, draw calls)."""
        ctx = self.ctx
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
        ctx.depth_mask = True  # type: ignore[attr-defined]
        ctx.wireframe = wireframe
        drawn = calls = 0
        try:
            for group in opaque:
                more, n = self.draw_parts(group, visible, culled and not wireframe, variants)
                drawn, calls = drawn + more, calls + n
            if transparent:
                ctx.enable(moderngl.BLEND)
                ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
                ctx.depth_mask = False  # type: ignore[attr-defined]
                more, n = self.draw_parts(transparent, visible, False, variants)
                drawn, calls = drawn + more, calls + n
        finally:
            ctx.depth_mask = True  # type: ignore[attr-defined]
            ctx.disable(moderngl.BLEND | moderngl.CULL_FACE)
            ctx.wireframe = False
        return drawn, calls

    def release(self) -> None:
        for obj in reversed(self._objects):
            obj.release()
        self._objects = []
        self._vaos_by = {True: [], False: []}
