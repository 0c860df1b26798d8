"""The scene renderer: compute skinning + raster pass, into any framebuffer.

The facade over its parts, and the one owner of every GL object they use:
:mod:`engine.gpu.drawlist` (draws, clusters and LOD index sets, built once, numpy),
:mod:`engine.gpu.visibility` (each frame's clusters and levels, numpy),
:mod:`engine.gpu.frames` (each frame's skinning: the palette stream, morph weights,
drawn-only and far updates, the CPU path), :mod:`engine.gpu.raster`,
:mod:`engine.gpu.targets` (with the static cache) and :mod:`engine.gpu.overlays`.

Usage (headless)::

    ctx = engine.gpu.context.create_headless()
    renderer = SceneRenderer(ctx, scene, (960, 540))
    renderer.camera.frame_bounds(*scene.bounds())
    scene.advance(1 / 30)
    renderer.update()                   # palettes -> one compute dispatch
    image = renderer.render_image()     # (540, 960, 3) uint8, top row first
    renderer.release()

A window drives the same object: ``resize(w, h)`` on a framebuffer-size event,
``update(form)`` after ``scene.advance(dt)``, ``draw(ctx.screen)`` (any
``moderngl.Framebuffer``; None: the offscreen target).

Attributes the caller may set any time: ``camera``, ``light_position`` (3,)
world units, ``light_color`` / ``ambient_light`` linear RGB, ``background`` sRGB;
``show_axes`` (``axes_length``), ``show_skeleton``, ``wireframe``; ``skinning``
(``"gpu"``, or ``"cpu"``: numpy written into the same VBO; flip it live);
``culling`` (back faces of parts closed and wound outward, and clusters whose
posed bounding sphere is outside the view: no pixel changes,
tests/test_culling.py); ``lod`` (when built with ``lod=True``: far instances
drawn with coarser index sets, ``lod_thresholds`` in pixels, ``lod_hysteresis``);
``shader_variants`` (untextured materials through a program that samples no
texture; the same pixels).

* ``update(form="absolute" | "incremental")``: every batch's palettes into one
  staging array, one upload, one dispatch, a barrier; incrementally the output
  buffer is the next call's input;
* ``draw``: opaque parts (one draw per material part and level, all instances of
  a batch in it, the visible clusters as few index ranges), the transparent
  parts back to front with depth writes off, then the lines; ``stats``:
  ``{"drawn", "submitted", "draws"}`` of the last draw;
* ``render_image() -> (H, W, 3) uint8`` (4x MSAA where the driver allows,
  resolved), ``read_depth()`` (no MSAA), ``read_positions(batch)`` /
  ``read_normals(batch)``, ``current_bounds(statics=True)``;
* the batches are read once: a scene that gains instances needs a new renderer;
  ``release()`` frees every GL object (Model, Motion and Scene hold none).

Colour: textures are sRGB8_ALPHA8 (sampled linear), lighting is linear and the
fragment shader encodes to sRGB, so offscreen RGBA8 targets and window default
framebuffers give the same picture. Transparent parts blend in that encoded space."""

from __future__ import annotations

import logging
from typing import Any

import moderngl
import numpy as np

from engine.gpu.camera import Camera
from engine.gpu.drawlist import Draw, build_draw_list, opaque_groups, placement_matrix
from engine.gpu.frames import SkinFrames
from engine.gpu.lod import HYSTERESIS, THRESHOLDS_PX
from engine.gpu.overlays import LineOverlay, line_vertices
from engine.gpu.raster import RasterPass
from engine.gpu.shaders import program
from engine.gpu.skin import DEFAULT_WORKGROUP_SIZE, SkinPass
from engine.gpu.targets import StaticCache, Targets
from engine.gpu.textures import TextureCache
from engine.gpu.visibility import Settings, View, Visibility
from engine.skinning.incremental import REANCHOR_EVERY
from engine.skinning.palette import FORMS, Form
from engine.skinning.protocols import SkinnableScene

log = logging.getLogger(__name__)

SKINNING_PATHS = ("gpu", "cpu")
DEFAULT_SAMPLES = 4

__all__ = ["DEFAULT_SAMPLES", "SKINNING_PATHS", "SceneRenderer", "placement_matrix"]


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
        self._objects: list[Any] = []

        self.batches = list(scene.batches())
        self._scene_version = scene.version
        self._build_lod = bool(lod)
        self.draw_list = build_draw_list(self.batches, scene.statics, lod=self._build_lod,
                                         slot_groups=slot_groups)
        dl = self.draw_list
        self.skin = SkinPass(
            ctx,
            [b.layout for b in self.batches],
            [len(b.characters) for b in self.batches],
            workgroup_size=workgroup_size,
            packed_normals=packed_normals,
            slot_groups=slot_groups,
            names=[b.model.source for b in self.batches],
            orders=dl.orders,
            morphs=[getattr(b, "morph", None) for b in self.batches],
        ) if self.batches else None
        if self.skin is not None and self.skin.batch_offsets != dl.batch_offsets:
            raise AssertionError("draw list and skin pass disagree on the vertex offsets")
        self.visibility = Visibility(dl.clusters, self._build_lod)
        #: per-frame skinning: palette stream, CPU path, drawn-only, far updates
        self.frames = SkinFrames(self.skin, self.batches, self.visibility, dl.level_need,
                                 reanchor_every)
        #: skin only what the frame draws: nothing for a character out of view, the
        #: vertices of its level of detail for the rest (on with LOD; what is read
        #: back is always complete)
        self.skin_drawn_only = self._build_lod
        self.packed_normals = packed_normals
        self.textures = TextureCache(ctx)
        self.raster = RasterPass(ctx, dl, self.skin.output if self.skin is not None else None,
                                 self.textures, packed_normals=packed_normals)
        #: False: every material through the textured program (0.1's way)
        self.shader_variants = True
        self._lines = LineOverlay(ctx, self._own(program(ctx, "raster/lines.vert",
                                                         "raster/lines.frag")))
        self._opaque_groups = opaque_groups(dl)
        self._num_characters = sum(len(b.characters) for b in self.batches)
        #: re-skin characters small on screen every 2nd or 4th frame, staggered
        #: (:mod:`engine.gpu.far_updates`; off by default: the viewer turns it on)
        self.far_updates = False
        #: keep the opaque statics' picture (colour + depth) while the view, the light,
        #: the size and the settings stay the same, and draw only the characters and
        #: the transparent parts over it each frame: the same pixels (off by default;
        #: the viewer turns it on)
        self.static_cache = False
        self.cache = StaticCache(ctx)
        self._last_key: tuple | None = None
        self.culling = bool(culling)
        self.lod = self._build_lod
        self.lod_thresholds = THRESHOLDS_PX
        self.lod_hysteresis = HYSTERESIS
        self._full_triangles = dl.clusters.full_triangles
        #: triangles of the last ``draw``: ``drawn`` of ``submitted`` (the full scene)
        self.stats = {"drawn": 0, "submitted": self._full_triangles, "draws": 0, "cached": 0}
        self.targets = Targets(ctx, self.samples)
        self.size = (0, 0)
        self.resize(*size)
        if self.skin is not None:
            self.update("absolute")

    # -- construction -------------------------------------------------------------

    def _own(self, obj):
        self._objects.append(obj)
        return obj

    @property
    def far_skipped(self) -> int:
        """Character updates :attr:`far_updates` has left out so far."""
        return self.frames.far.skipped

    @property
    def reanchor_every(self) -> int | None:
        """The incremental form's re-anchoring (see :class:`PaletteStream`)."""
        return self.frames.stream.reanchor_every

    @reanchor_every.setter
    def reanchor_every(self, value: int | None) -> None:
        self.frames.stream.reanchor_every = value

    # -- per frame ---------------------------------------------------------------

    def resize(self, width: int, height: int) -> None:
        """Size of the offscreen target (and the aspect ratio of every draw)."""
        self.size = (max(int(width), 1), max(int(height), 1))
        self.targets.resize(self.size)

    def update(self, form: Form = "absolute") -> None:
        """Skin every batch for the scene's current pose, on the GPU or the CPU
        (``skinning``), into the VBO the draw reads.

        ``form="incremental"`` starts from the rest pose the first time (and after
        any absolute update), then applies one increment per call; this renderer
        owns that state (its :class:`PaletteStream`, re-anchored as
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
        if self.skin is not None:
            self.frames.update(form, self.skinning, self.skin_drawn_only, self.far_updates,
                               self._looking)

    def _looking(self) -> tuple[View, Settings, tuple]:
        view = self._view()
        return view, self._settings(), self._view_key(view)

    def _view(self) -> View:
        vp = self.camera.view_projection(self.size[0] / self.size[1])
        return View(vp, np.asarray(self.camera.eye, np.float64), float(self.camera.fov_y),
                    self.size[1])

    def _settings(self) -> Settings:
        return Settings(self.culling, self.lod, tuple(self.lod_thresholds),
                        float(self.lod_hysteresis))

    def _view_key(self, view: View) -> tuple:
        """What the clusters drawn depend on besides the pose: the view and the settings."""
        return (view.view_projection.tobytes(), self._settings().key(), self.size)

    def apply_scene_view(self, scene: SkinnableScene) -> bool:
        """Start from the camera and light a scene file gives (``[camera]``,
        ``[light]``, kept on the scene as ``view_hint`` / ``light_hint``).

        Returns whether a camera was given; when not, the caller frames the scene.
        """
        light = scene.light_hint
        if light is not None:
            self.light_position = np.asarray(light, np.float64)
        background = getattr(scene, "background_hint", None)  # [light] background
        if background is not None:
            self.background = (float(background[0]), float(background[1]),
                               float(background[2]))
        view = scene.view_hint
        if view is not None:
            self.camera.look_from(view.eye, view.target, view.fov, *scene.bounds())
        return view is not None

    def current_bounds(self, statics: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(min (3,), max (3,)) float64 of the skinned vertices as they are in the VBO
        now (read back), and of the static models unless ``statics=False``: for
        framing a posed scene."""
        return self.frames.bounds([s.bounds() for s in self.scene.statics] if statics else [])

    def read_positions(self, batch: int = 0) -> np.ndarray:
        """(N, V, 3) float32 skinned positions of batch ``batch``, read from the GPU."""
        skin = self._skin_or_raise()
        self.frames.complete()
        return skin.read_positions(batch)

    def read_normals(self, batch: int = 0) -> np.ndarray:
        """(N, V, 3) float32 skinned normals of batch ``batch``, read from the GPU."""
        skin = self._skin_or_raise()
        self.frames.complete()
        return skin.read_normals(batch)

    def _skin_or_raise(self) -> SkinPass:
        if self.skin is None:
            raise ValueError("batch: the scene has no animated characters")
        return self.skin

    def _begin(self, fbo: moderngl.Framebuffer, viewport: bool) -> None:
        fbo.use()
        if viewport:
            fbo.viewport = (0, 0, *self.size)
        fbo.clear(*self.background, 1.0, depth=1.0)

    def _pass(self, opaque: list[list[Draw]], visible: np.ndarray, view: View,
              transparent: bool) -> tuple[int, int]:
        """The ``opaque`` groups in turn, then (``transparent``) the transparent parts
        back to front; returns (indices drawn, draw calls)."""
        pose = self.frames.pose_palettes
        order = self.visibility.transparent_order(self.draw_list.transparent, view.eye,
                                                  pose) if transparent else None
        return self.raster.run(opaque, order, visible, culled=self.culling,
                               wireframe=self.wireframe, variants=self.shader_variants)

    def draw(self, framebuffer: moderngl.Framebuffer | None = None) -> None:
        """Draw the scene into ``framebuffer`` (default: the offscreen target)."""
        view = self._view()
        vp_bytes = view.view_projection.T.astype(np.float32).tobytes()
        self.raster.frame(vp_bytes, view.eye, self.light_position, self.light_color,
                          self.ambient_light)
        visible, level = self.frames.look(view, self._settings(), self._view_key(view),
                                          self.lod and self._build_lod)
        # Culling: closed parts first, open ones (ground planes, mostly behind the
        # rest) after them in each group. Without culling, 0.1's order in each group.
        statics, characters = self._opaque_groups[self.culling]
        own = framebuffer is None
        fbo = self.targets.pair()[0] if framebuffer is None else framebuffer
        cached = 0
        samples = self.samples if own else int(fbo.samples)
        # nothing to keep without opaque statics: no blits for nothing
        key = StaticCache.key_of(
            self.size, samples, view, (self.light_position, self.light_color,
                                       self.ambient_light), tuple(self.background),
            (self.wireframe, self.culling, self.shader_variants),
            level[self._num_characters:]) if self.static_cache and statics else None
        # Cache only once the view has stood still for a frame: while it moves, a cache
        # would be drawn every frame and never used.
        use = key is not None and (own or tuple(fbo.size) == self.size) and (
            key == self.cache.key or key == self._last_key)
        self._last_key = key
        # A framebuffer whose depth is not a renderbuffer like the cache's (a window's,
        # with stencil bits) cannot take the cache's depth: the frame is composed
        # aside and its colour copied.
        direct = own or StaticCache.takes_depth(fbo, samples)
        composed = use and not direct
        if key is not None:  # made at the first frame, so their count stays the same
            cache = self.cache.target(self.size, samples)
            if not direct:
                self.cache.compose(self.size, samples)
        if not use:
            self._begin(fbo, not own)
            drawn, draws = self._pass([statics, characters], visible, view, True)
        else:
            drawn = draws = 0
            if self.cache.key != key:
                self._begin(cache, False)
                drawn, draws = self._pass([statics], visible, view, False)
                self.cache.key = key
            else:
                cached = self.draw_list.clusters.triangles(statics, visible)
            target = self.cache.compose(self.size, samples) if composed else fbo
            self.ctx.copy_framebuffer(target, cache)  # colour and depth, sample by sample
            target.use()
            more, calls = self._pass([characters], visible, view, True)
            drawn, draws = drawn + more, draws + calls
        self.stats = {"drawn": drawn // 3, "submitted": self._full_triangles, "draws": draws,
                      "cached": cached}
        data, axes = line_vertices(self.batches, skeleton=self.show_skeleton,
                                   axes=float(self.axes_length) if self.show_axes else None)
        self._lines.draw(data, axes, vp_bytes)
        if composed:  # its colour alone: the window's depth format is not the cache's
            self.ctx.copy_framebuffer(fbo, self.cache.compose_color())
            fbo.use()

    def invalidate_static_cache(self) -> None:
        """Draw the statics again next frame (for a change the cache cannot see)."""
        self.cache.key = None

    def render_image(self) -> np.ndarray:
        """Draw into the offscreen target and read it: (H, W, 3) uint8, top row first."""
        self.draw(None)
        return self.targets.read_color()

    def read_depth(self) -> np.ndarray:
        """(H, W) float32 window-space depth in [0, 1] (1 = nothing drawn) of the last
        :meth:`render_image`, top row first; only without MSAA (``samples=0``)."""
        return self.targets.read_depth()

    def release(self) -> None:
        """Free every GL object the renderer owns (safe to call twice)."""
        self.targets.release()
        self.cache.release()
        self._lines.release()
        self.raster.release()
        for obj in reversed(self._objects):
            obj.release()
        self._objects = []
        self.textures.release()
        if self.skin is not None:
            self.skin.release()
            self.skin = self.frames.skin = None
