"""The runtime scene: animated characters and static models placed in the world.

* :class:`Placement` gives an instance its world matrix G (translate · rotate · scale).
* :class:`Character` is a model driven by a player of one skeleton's motions.
* :class:`SkinBatch` groups the characters that share one model and one
  binding, hence one :class:`~engine.skinning.layout.SkinLayout`: the GPU
  path uploads the layout once and one palette per character,
  ``palettes() -> (N, S, 4, 4) float32``.
* :class:`Scene` owns them, steps playback and answers bounds. Asking any batch
  for its palettes poses every character whose playback state or placement
  changed in one vectorised pass (:func:`~engine.animation.track.compose_poses`),
  whatever model or motion it has.
* :class:`IncrementalPalettes` is one consumer's state for the seed's incremental
  form; :class:`CpuSceneSkinner` skins every batch with numpy.

Palette forms (:data:`~engine.skinning.palette.Form`): ``'absolute'``
(``G · W · W_rest^-1``, applied to rest vertices) and ``'incremental'`` (the
seed's ``G · W_j · W_{j-1}^-1 · G^-1``, applied to the previous frame's vertices).
The incremental state belongs to the consumer that applies it (a renderer, a CPU
skinner), never to the scene: two consumers cannot corrupt each other.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from engine.animation.autobind import bind_or_autobind
from engine.animation.binding import Binding, bind
from engine.animation.clock import Player
from engine.animation.track import Track, compose_poses
from engine.animation.units import detect_unit_scale
from engine.asset import Asset, Clip, MorphTargets, SkinnedMesh
from engine.formats import load_bvh, load_obj
from engine.formats.model import Material, Model
from engine.formats.motion import Motion
from engine.skinning import methods as skin_methods
from engine.skinning.cpu import CpuSkinner
from engine.skinning.incremental import REANCHOR_EVERY, IncrementalPalettes, PaletteStream
from engine.skinning.layout import SkinLayout, build_layout
from engine.skinning.palette import Form

if TYPE_CHECKING:
    from engine.skinning.protocols import SkinnableScene

log = logging.getLogger(__name__)

__all__ = [
    "REANCHOR_EVERY",
    "Character",
    "CpuSceneSkinner",
    "IncrementalPalettes",
    "Placement",
    "Scene",
    "SkinBatch",
    "SkinnedBatch",
    "StaticInstance",
    "ViewHint",
    "euler_xyz",
    "skin_scene_cpu",
]


def euler_xyz(degrees: Sequence[float]) -> np.ndarray:
    """(3, 3) float64 ``R_X(a) · R_Y(b) · R_Z(c)`` for ``degrees = (a, b, c)``."""
    a, b, c = (math.radians(float(d)) for d in degrees)
    ca, sa, cb, sb, cc, sc = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(c), \
        math.sin(c)
    rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    rz = np.array([[cc, -sc, 0], [sc, cc, 0], [0, 0, 1]])
    return rx @ ry @ rz


@dataclass
class Placement:
    """Where an instance stands: ``G = T(position) · R · scale``.

    Attributes:
        position: (3,) world translation.
        rotation: (3,) degrees, ``R = R_X · R_Y · R_Z`` (column vectors).
        scale: uniform scale factor (> 0).
    """

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: float = 1.0

    def __post_init__(self) -> None:
        if len(tuple(self.position)) != 3:
            raise ValueError(f"position: expected 3 numbers, got {self.position!r}")
        if len(tuple(self.rotation)) != 3:
            raise ValueError(f"rotation: expected 3 numbers, got {self.rotation!r}")
        if not float(self.scale) > 0:
            raise ValueError(f"scale: must be > 0, got {self.scale}")

    def matrix(self) -> np.ndarray:
        """(4, 4) float64 G."""
        g = np.eye(4)
        g[:3, :3] = euler_xyz(self.rotation) * float(self.scale)
        g[:3, 3] = np.asarray(self.position, dtype=np.float64)
        return g


def _transformed_bounds(positions: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if positions.shape[0] == 0:
        return G[:3, 3].copy(), G[:3, 3].copy()
    p = positions.astype(np.float64) @ G[:3, :3].T + G[:3, 3]
    return p.min(axis=0), p.max(axis=0)


@dataclass
class StaticInstance:
    """A model that does not animate, placed in the world."""

    model: Model
    placement: Placement = field(default_factory=Placement)

    @property
    def G(self) -> np.ndarray:
        """(4, 4) float64 world matrix."""
        return self.placement.matrix()

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return _transformed_bounds(self.model.positions, self.G)


def _morph_source(mesh: int) -> Callable[[Player], np.ndarray | None]:
    """The morph weights of an asset's mesh ``mesh`` in a player's pose: its clip's
    ``weights`` track at the pose's clip time (:meth:`Player.morph_weights`)."""

    def weights(player: Player) -> np.ndarray | None:
        return player.morph_weights(mesh)

    return weights


class Character:
    """A skinned model playing a skeleton's motions.

    Attributes:
        model: the mesh.
        motions: the animations (one skeleton).
        binding: which slot drives each triangle.
        layout: the skinning layout (shared with the other characters of its batch).
        player: the playback state.
        placement: where it stands.
        unit_scale: extra uniform scale applied with G (e.g. 0.01 for centimetres).
    """

    def __init__(
        self,
        model: Model,
        motions: Sequence[Motion],
        binding: Binding,
        layout: SkinLayout,
        player: Player,
        placement: Placement,
        unit_scale: float = 1.0,
        name: str = "",
    ) -> None:
        self.model = model
        self.motions = list(motions)
        self.binding = binding
        self.layout = layout
        self.player = player
        self.placement = placement
        self.unit_scale = float(unit_scale)
        self.name = name
        self._g_key: tuple | None = None
        self._g = np.eye(4)
        # The pose memo: (playback state, G) it was posed for, and its G · W · W_rest^-1.
        self._posed: tuple[tuple, np.ndarray] | None = None
        self._skin = np.empty((0, 4, 4))
        #: Morph targets of the model (deltas by layout vertex), or None; their weights
        #: at the current pose come from ``morph_source`` (see :meth:`morph_weights`).
        self.morph: MorphTargets | None = None
        self.morph_source: Callable[[Player], np.ndarray | None] | None = None

    def morph_weights(self) -> np.ndarray:
        """(T,) float64 morph weights of the current pose (T = 0 without targets)."""
        if self.morph is None:
            return np.zeros(0)
        w = None if self.morph_source is None or self.player.at_rest else \
            self.morph_source(self.player)
        return np.asarray(self.morph.default_weights if w is None else w, np.float64)

    @property
    def G(self) -> np.ndarray:
        """(4, 4) float64 world matrix: placement times the unit scale (read-only; one
        array until the placement or unit scale changes)."""
        pl = self.placement
        key = (tuple(pl.position), tuple(pl.rotation), float(pl.scale), self.unit_scale)
        if key != self._g_key:
            g = pl.matrix()
            if self.unit_scale != 1.0:
                g[:3, :3] *= self.unit_scale
            g.flags.writeable = False
            self._g_key, self._g = key, g
        return self._g

    @property
    def num_joints(self) -> int:
        return self.player.num_joints

    def world_matrices(self) -> np.ndarray:
        """(J, 4, 4) float64 world matrices of the current pose (file units, before G)."""
        return self.player.world_matrices()

    def skin_matrices(self) -> np.ndarray:
        """(J, 4, 4) float64 ``W · W_rest^-1`` of the current pose."""
        return self.player.skin_matrices()

    def palette(self, out: np.ndarray | None = None, *, rest: bool = False) -> np.ndarray:
        """(S, 4, 4) float32 absolute palette ``[G · W · W_rest^-1 ..., G]`` of the current
        pose (``rest``: of the rest pose, every slot G)."""
        nj = self.num_joints
        if out is None:
            out = np.empty((nj + 1, 4, 4), np.float32)
        g = self.G
        if rest:
            out[:] = g
        else:
            out[:nj] = g @ self.player.skin_matrices()
            out[nj] = g
        return out

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """World bounds of the rest-posed model; for a weighted layout (a glTF skin,
        automatic weights), of the vertices as the current pose skins them: a glTF mesh
        is in its bind space (RiggedFigure's is Z-up under a Y-up root), which only the
        joint matrices place."""
        weights = getattr(self.layout, "weights", None)
        if weights is None or self.layout.num_vertices == 0:
            return _transformed_bounds(self.model.positions, self.G)
        from engine.skinning.weighted import skin_weighted

        p, _ = skin_weighted(self.layout, self.palette(), method="lbs")  # type: ignore[arg-type]
        return p.min(axis=0).astype(np.float64), p.max(axis=0).astype(np.float64)


def _stale(c: Character) -> tuple[tuple, np.ndarray] | None:
    """The (playback state, G) to pose ``c`` for, or None when its pose memo holds."""
    key, g = c.player.state_key(), c.G
    posed = c._posed
    if posed is not None and posed[1] is g and posed[0] == key:
        return None
    return key, g


def _pose(characters: Sequence[Character]) -> None:
    """Refresh the pose memo of every character whose playback state or G changed,
    all together (:func:`~engine.animation.track.compose_poses`)."""
    stale = [(c, m) for c in characters if (m := _stale(c)) is not None]
    if not stale:
        return
    skins = compose_poses([c.player for c, _ in stale], np.stack([m[1] for _, m in stale]))
    for (c, memo), skin in zip(stale, skins, strict=True):
        c._posed, c._skin = memo, skin


#: How a character is skinned (``Scene.add_character(skin=...)``).
SKINS = skin_methods.NAMES


class SkinBatch:
    """Characters sharing one model and binding, hence one layout.

    Attributes:
        model: the shared mesh.
        binding: the shared binding.
        layout: the shared :class:`SkinLayout`.
        characters: N characters, in the order of the palette rows.
    """

    def __init__(self, model: Model, binding: Binding, layout: SkinLayout,
                 pose: Callable[[], None] | None = None) -> None:
        self.model = model
        self.binding = binding
        self.layout = layout
        self.characters: list[Character] = []
        self._pose = pose if pose is not None else lambda: _pose(self.characters)

    @property
    def materials(self) -> dict[str, Material]:
        """Material name -> Material, for ``layout.parts``."""
        return self.model.materials

    @property
    def num_instances(self) -> int:
        return len(self.characters)

    @property
    def morph(self) -> MorphTargets | None:
        """The model's morph targets (deltas by layout vertex), or None."""
        return self.characters[0].morph if self.characters else None

    def morph_weights(self) -> np.ndarray:
        """(N, T) float64 every character's morph weights at its current pose."""
        t = 0 if self.morph is None else len(self.morph.names)
        if not t:
            return np.zeros((len(self.characters), 0))
        return np.stack([c.morph_weights() for c in self.characters])

    @property
    def weighted(self) -> bool:
        """Whether the layout blends weights (smooth, dqs, glTF skins)."""
        return self.layout.kind == "weighted"

    @property
    def method(self) -> str | None:
        """``"lbs"`` or ``"dqs"`` for a weighted batch, None for a rigid one."""
        return getattr(self.layout, "method", None) if self.weighted else None

    def _out(self, out: np.ndarray | None) -> np.ndarray:
        shape = (len(self.characters), self.layout.num_slots, 4, 4)
        if out is None:
            return np.empty(shape, np.float32)
        if out.shape != shape or out.dtype != np.float32:
            raise ValueError(f"out: expected {shape} float32, got {out.shape} {out.dtype}")
        return out

    def palettes(self, out: np.ndarray | None = None, *, rest: bool = False) -> np.ndarray:
        """(N, S, 4, 4) float32 absolute palettes ``[G · W · W_rest^-1 ..., G]`` of every
        character's current pose (``rest``: of the rest pose, where incremental
        playback starts).

        ``out``: optional preallocated (N, S, 4, 4) float32.
        """
        out = self._out(out)
        nj = self.layout.num_joints
        if rest:
            for i, c in enumerate(self.characters):
                out[i] = c.G
            return out
        if any(_stale(c) is not None for c in self.characters):
            self._pose()
        for i, c in enumerate(self.characters):
            out[i, :nj] = c._skin
            out[i, nj] = c._g
        return out

    def transforms(self, *, rest: bool = False) -> np.ndarray:
        """(N, S, 4, 4) float64 ``[G · W ..., G]`` of the current pose (``rest``: of the
        rest pose): the incremental form's increments are their ratios from one frame
        to the next."""
        if not rest and any(_stale(c) is not None for c in self.characters):
            self._pose()
        nj = self.layout.num_joints
        out = np.empty((len(self.characters), nj + 1, 4, 4))
        for i, c in enumerate(self.characters):
            out[i, :nj] = c.G @ c.player.rest_world if rest else c._skin @ c.player.rest_world
            out[i, nj] = c.G
        return out

    def epochs(self) -> list[int]:
        """Per character, its player's :attr:`~engine.animation.clock.Player.epoch`."""
        return [c.player.epoch for c in self.characters]


@dataclass(frozen=True)
class ViewHint:
    """Where a viewer or renderer starts looking from (world units, degrees)."""

    eye: tuple[float, float, float] = (0.0, 1.0, 5.0)
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)
    fov: float = 45.0


class Scene:
    """Animated characters and static models.

    Attributes:
        characters: every character, in the order added.
        statics: every static instance, in the order added.
        speed: global playback speed factor (times each character's own).
        view_hint: where a viewer starts looking from (a scene file's ``[camera]``),
            or None to frame the scene.
        light_hint: (3,) world position of the light (a scene file's ``[light]``),
            or None for the renderer's default.
        background_hint: (3,) sRGB clear colour (``[light] background``), or None.
    """

    def __init__(self) -> None:
        self.characters: list[Character] = []
        self.statics: list[StaticInstance] = []
        self.speed = 1.0
        self.view_hint: ViewHint | None = None
        self.light_hint: tuple[float, float, float] | None = None
        self.background_hint: tuple[float, float, float] | None = None
        self._version = 0
        self._batches: list[SkinBatch] | None = None
        # Per model (held here, so compared by identity): its bindings and layouts.
        self._models: list[tuple[Model, dict[tuple, Binding], dict[tuple, SkinLayout]]] = []
        # Given weighted layouts, with the blend method's copy of each.
        self._given_layouts: dict[tuple, list[tuple[SkinLayout, SkinLayout]]] = {}

    @property
    def version(self) -> int:
        """Bumped whenever characters or statics are added (batches change)."""
        return self._version

    def add_character(
        self,
        model: Model,
        motions: Motion | Track | Sequence[Motion | Track],
        placement: Placement | None = None,
        *,
        speed: float = 1.0,
        phase: float = 0.0,
        mapping: dict[str, str | None] | None = None,
        binding: Binding | None = None,
        mode: str = "loop",
        interpolate: bool = True,
        rest_frame: int | None = None,
        root_motion: bool = True,
        unit_scale: float | str = 1.0,
        name: str = "",
        skin: str = "rigid",
        layout: SkinLayout | None = None,
    ) -> Character:
        """Add a character: ``model`` bound to the skeleton of ``motions``.

        Args:
            motions: one motion or several with the same skeleton.
            placement: where it stands (default: the origin).
            speed, phase: its own speed factor and start offset (fraction of a period).
            mapping: explicit ``{group: joint}`` for :func:`bind`.
            binding: a ready binding (e.g. nearest-bone), instead of binding by name.
            mode, interpolate, rest_frame, root_motion: see :class:`Player`.
            unit_scale: a number, or ``'auto'`` (0.01 for centimetre skeletons).
            skin: ``"rigid"`` (each triangle follows its group's joint), ``"smooth"``
                (automatic bone-heat weights, linear blend) or ``"dqs"`` (the same
                weights, dual quaternions); see :mod:`engine.skinning.autoweights`.
            layout: a ready layout (e.g. a glTF skin's weighted layout) instead of one
                made from the binding; ``skin`` then picks its blend method.
        """
        if skin not in SKINS:
            raise ValueError(f"skin: expected one of {SKINS}, got {skin!r}")
        if isinstance(motions, (Motion, Track)):
            motions = [motions]
        played = list(motions)
        if not played:
            raise ValueError("motions: need at least one motion")
        first = played[0]
        motion0 = first.motion if isinstance(first, Track) else first
        entries = first.num_entries if isinstance(first, Track) else first.num_joints
        bindings, layouts = self._model_caches(model)
        if binding is None:
            key = (tuple(motion0.joint_names), tuple(sorted((mapping or {}).items(), key=str)))
            binding = bindings.get(key)
            if binding is None and (skin != "rigid" or layout is not None):
                # weights, not groups, drive a smooth character: no group binding to report
                binding = Binding(triangle_slot=np.full(model.num_triangles, entries, np.int32),
                                  num_joints=entries, note="weights")
            elif binding is None:
                binding = bindings[key] = bind(model, motion0, mapping)
        if binding.num_joints != entries:
            raise ValueError(
                f"binding: made for {binding.num_joints} joints, motion has {entries}")
        lkey = binding.key() + (skin, rest_frame)
        if layout is not None:
            from engine.skinning.weighted import WeightedLayout

            if isinstance(layout, WeightedLayout) and skin != "rigid":
                given = layout
                gkey = (skin, rest_frame)
                hit = self._given_layouts.get(gkey, [])
                found = [derived for src, derived in hit if src is given]
                if not found:  # held with its source, compared by identity
                    found = [given.with_method(skin_methods.blend_of(skin))]
                    self._given_layouts.setdefault(gkey, []).append((given, found[0]))
                layout = found[0]
        else:
            layout = layouts.get(lkey)
        if layout is None:
            if skin == "rigid":
                layout = build_layout(model, binding.triangle_slot, binding.num_joints)
            else:
                from engine.skinning.autoweights import smooth_layout

                smooth = layouts.get(lkey[:-2] + ("smooth", rest_frame))
                if smooth is None:
                    smooth = smooth_layout(model, motion0, rest_frame)
                layout = smooth.with_method(skin_methods.blend_of(skin))  # type: ignore[attr-defined]
            layouts[lkey] = layout
        if unit_scale == "auto":
            unit_scale = detect_unit_scale(motion0)
        player = Player(
            played,
            speed=speed,
            phase=phase,
            mode=mode,
            interpolate=interpolate,
            rest_frame=rest_frame,
            root_motion=root_motion,
        )
        ch = Character(
            model,
            player.motions,
            binding,
            layout,
            player,
            placement if placement is not None else Placement(),
            unit_scale=float(unit_scale),
            name=name or f"character{len(self.characters)}",
        )
        self.characters.append(ch)
        self._changed()
        return ch

    def _model_caches(self, model: Model) -> tuple[dict[tuple, Binding],
                                                   dict[tuple, SkinLayout]]:
        for m, bindings, layouts in self._models:
            if m is model:
                return bindings, layouts
        self._models.append((model, {}, {}))
        return self._models[-1][1], self._models[-1][2]

    def add_static(self, model: Model, placement: Placement | None = None) -> StaticInstance:
        """Add a model that does not animate."""
        st = StaticInstance(model, placement if placement is not None else Placement())
        self.statics.append(st)
        self._changed()
        return st

    def _changed(self) -> None:
        self._version += 1
        self._batches = None

    def batches(self) -> list[SkinBatch]:
        """Characters grouped by shared layout, in order of first appearance (cached)."""
        if self._batches is None:
            groups: dict[int, SkinBatch] = {}  # by layout; the layouts live on meanwhile
            for ch in self.characters:
                b = groups.get(id(ch.layout))
                if b is None:
                    b = groups[id(ch.layout)] = SkinBatch(ch.model, ch.binding, ch.layout,
                                                          self.pose)
                b.characters.append(ch)
            self._batches = list(groups.values())
        return self._batches

    def pose(self) -> None:
        """Pose every character whose playback state or placement changed since it was
        last posed, all in one vectorised pass (the batches' palettes read the result)."""
        _pose(self.characters)

    # -- playback ------------------------------------------------------------------------

    def advance(self, dt: float) -> None:
        """Advance every character by ``dt`` seconds of caller time times ``speed``."""
        step = float(dt) * self.speed
        for ch in self.characters:
            ch.player.advance(step)

    def next_frame(self) -> None:
        for ch in self.characters:
            ch.player.next_frame()

    def rewind(self) -> None:
        for ch in self.characters:
            ch.player.rewind()

    def rest_pose(self) -> None:
        for ch in self.characters:
            ch.player.rest_pose()

    def play(self) -> None:
        for ch in self.characters:
            ch.player.play()

    def next_animation(self, crossfade: float = 0.0) -> None:
        """Every character switches to its next animation (through the rest pose, or a
        crossfade of ``crossfade`` seconds)."""
        for ch in self.characters:
            ch.player.next_animation(crossfade)

    # -- sizes ---------------------------------------------------------------------------

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(min (3,), max (3,)) float64 world bounds of the rest-posed characters and statics."""
        boxes = [c.bounds() for c in self.characters] + [s.bounds() for s in self.statics]
        if not boxes:
            return np.zeros(3), np.zeros(3)
        lo = np.min([b[0] for b in boxes], axis=0)
        hi = np.max([b[1] for b in boxes], axis=0)
        return lo, hi

    def extent(self) -> float:
        """Length of the bounds' diagonal (the scale GPU-vs-CPU errors are measured against)."""
        lo, hi = self.bounds()
        return float(np.linalg.norm(hi - lo))

    @property
    def num_triangles(self) -> int:
        return sum(c.layout.num_triangles for c in self.characters) + sum(
            s.model.num_triangles for s in self.statics
        )

    @property
    def num_vertices(self) -> int:
        """Vertices drawn: skinning-layout vertices of characters plus static model vertices."""
        return sum(c.layout.num_vertices for c in self.characters) + sum(
            s.model.num_vertices for s in self.statics
        )

    def add_gltf(self, asset: Any, placement: Placement | None = None, *,
                 skin: str = "smooth", fps: float = 30.0, name: str = "",
                 motions: Sequence[Motion] = ()) -> list[Character]:
        """:meth:`add_asset` of a parsed glTF (a :class:`~engine.formats.gltf.GltfAsset`,
        converted by :func:`~engine.formats.gltf.gltf_to_asset`, or an Asset)."""
        if not isinstance(asset, Asset):
            from engine.formats.gltf import gltf_to_asset

            asset = gltf_to_asset(asset)
        return self.add_asset(asset, placement, skin=skin, fps=fps, name=name, motions=motions)

    def add_asset(self, asset: Asset, placement: Placement | None = None, *,
                  skin: str = "smooth", fps: float = 30.0, name: str = "",
                  motions: Sequence[Motion] = (), clips: Sequence[int] | None = None,
                  retarget_map: str | None = None, **play: Any) -> list[Character]:
        """Add an asset's skinned meshes as characters and its other meshes as statics.

        A skin's palette is ``G · W[skin_joints](t) · inverse_bind``, its skeleton posed
        by the asset's clips (all of that skeleton's, or the indices ``clips``) at
        absolute time, looping as three.js's ``LoopRepeat`` (``fps``: the frame step of
        ``next_frame`` and of frame counts), or by BVH ``motions`` retargeted onto it by
        joint name or, two humanoids, by the general retargeting
        (:func:`~engine.animation.name_retarget.retarget_onto`). A skin
        without clips stands in its rest pose (``retarget_map``: a mapping file for the
        retargeting, :func:`engine.animation.retarget.read_map`). ``skin``: ``"smooth"``
        (linear blend), ``"dqs"``, or ``"rigid"`` (each vertex on its heaviest influence). ``play``:
        :meth:`add_character`'s playback options (speed, phase, mode, root_motion,
        unit_scale).
        """
        from engine.animation import retarget as rt
        from engine.animation.name_retarget import retarget_onto

        if not fps > 0:
            raise ValueError(f"fps: must be > 0, got {fps}")
        out = []
        for index, mesh in enumerate(asset.meshes):
            if mesh.kind != "skin" or mesh.skeleton is None:
                self.add_static(mesh.model, placement)
                continue
            sk = asset.skeletons[mesh.skeleton]
            played: list[Clip | None]
            made: list[Any] = []
            if motions:
                played = []
                for m in motions:
                    clip, record = retarget_onto(sk, mesh.skin_joints, m, skeleton=mesh.skeleton,
                                                 meters_per_unit=asset.meters_per_unit,
                                                 map_path=retarget_map)
                    played.append(clip)
                    made.append(record)
            else:
                chosen = asset.clips if clips is None else [asset.clips[i] for i in clips]
                played = [c for c in chosen if c.skeleton == mesh.skeleton] or [None]
            tracks = [Track(skeleton=sk, clip=c, skin_joints=mesh.skin_joints,
                            inverse_bind=mesh.inverse_bind, frame_time=1.0 / fps)
                      for c in played]
            for tr, record in zip(tracks, made, strict=False):
                if record is not None:  # check prints the retargeting's figures
                    rt.remember(tr.motion, record)
            layout = _skin_layout(mesh, skin)
            binding = Binding(triangle_slot=np.zeros(mesh.model.num_triangles, np.int32),
                              num_joints=tracks[0].num_entries, note="glTF skin")
            ch = self.add_character(mesh.model, tracks, placement, binding=binding,
                                    layout=layout, skin="dqs" if skin == "dqs" else "smooth",
                                    name=name or asset.source, **play)
            if mesh.morph is not None:
                ch.morph = mesh.morph  # the layout keeps the model's vertices
                if not motions:  # the clip's weights tracks, at the pose's clip time
                    ch.morph_source = _morph_source(index)
            out.append(ch)
        return out

    @classmethod
    def from_files(
        cls,
        obj_paths: Sequence[str],
        bvh_paths: Sequence[str] = (),
        *,
        spacing: float | None = None,
        unit_scale: float | str = 1.0,
        skin: str = "rigid",
        fit: Callable[[Model, Motion], tuple[Model, int | None]] | None = None,
    ) -> Scene:
        """Every OBJ as a character playing all the BVHs (or as a static when there are none),
        side by side along X, ``spacing`` apart (default: 1.2 times the widest model);
        ``skin`` as in :meth:`add_character`. ``fit(model, motion)`` places each model on
        the first motion's skeleton and says its bind frame
        (:func:`engine.animation.bindpose.prepare`)."""
        models = [load_obj(p) for p in obj_paths]
        motions = [load_bvh(p) for p in bvh_paths]
        rests: list[int | None] = [None] * len(models)
        if fit is not None and motions:
            for i, m in enumerate(models):
                models[i], rests[i] = fit(m, motions[0])
        scene = cls()
        if spacing is None:
            widths = [float(np.ptp(m.positions[:, 0])) if m.num_vertices else 1.0 for m in models]
            spacing = 1.2 * max(widths, default=1.0)
            if unit_scale != "auto":
                spacing *= float(unit_scale)
            elif motions:
                spacing *= detect_unit_scale(motions[0])
        for i, m in enumerate(models):
            pl = Placement(position=(i * spacing, 0.0, 0.0))
            if motions:
                # An OBJ whose groups match no joint follows the nearest bones
                # instead of standing rigid (with a warning that says so).
                binding = (bind_or_autobind(m, motions[0], rest_frame=rests[i])
                           if skin == "rigid" else None)
                scene.add_character(m, motions, pl, unit_scale=unit_scale, binding=binding,
                                    skin=skin, rest_frame=rests[i])
            else:
                scene.add_static(m, pl)
        return scene


def _skin_layout(mesh: SkinnedMesh, skin: str) -> SkinLayout:
    """The weighted layout of a skin on its palette entries (``skin="rigid"``: each
    vertex on its heaviest influence alone)."""
    from engine.skinning.weighted import build_weighted_layout

    assert mesh.joints is not None and mesh.weights is not None
    j, w = mesh.joints, mesh.weights
    if skin == "rigid":
        top = np.argmax(w, axis=1)
        j = j[np.arange(len(j)), top][:, None]
        w = np.ones((len(j), 1), np.float32)
    return build_weighted_layout(mesh.model, j, w, int(mesh.skin_joints.shape[0]),
                                 max_influences=8 if j.shape[1] > 4 else 4)


@dataclass
class SkinnedBatch:
    """One batch's CPU skinning result (world space, instance after instance).

    Attributes:
        batch: the batch.
        positions: (N, V, 3) float32 skinned positions.
        normals: (N, V, 3) float32 unit normals.
    """

    batch: SkinBatch
    positions: np.ndarray
    normals: np.ndarray


class CpuSceneSkinner:
    """Skins a whole scene with numpy, batch by batch.

    Args:
        scene: the scene (rebuilt for its batches when characters are added).
        reanchor_every: the incremental form's re-anchoring (see
            :class:`IncrementalPalettes`; None: the seed's pure form).

    Attributes:
        skinners: one :class:`CpuSkinner` per batch.
    """

    def __init__(self, scene: Scene, *, reanchor_every: int | None = REANCHOR_EVERY) -> None:
        self.scene = scene
        self.reanchor_every = reanchor_every
        self._version = -1
        self._build()

    def _build(self) -> None:
        self.batches = self.scene.batches()
        self.skinners = [CpuSkinner(b.layout, max(b.num_instances, 1)) for b in self.batches]
        self._palettes = [
            np.empty((b.num_instances, b.layout.num_slots, 4, 4), np.float32)
            for b in self.batches
        ]
        self._version = self.scene.version
        self._stream = PaletteStream(self.batches, reanchor_every=self.reanchor_every)

    def outputs(self) -> list[SkinnedBatch]:
        """Per batch, the last result."""
        return [SkinnedBatch(b, s.positions, s.normals)
                for b, s in zip(self.batches, self.skinners, strict=True)]

    def reset_incremental(self) -> IncrementalPalettes:
        """Put every vertex at its rest pose, where incremental playback starts; returns
        the new incremental state."""
        self._stream.start(self._palettes)
        for sk, pal in zip(self.skinners, self._palettes, strict=True):
            sk.absolute(pal)
        assert self._stream.incremental is not None
        return self._stream.incremental

    def skin(self, form: Form = "absolute") -> list[SkinnedBatch]:
        """Skin the current pose in ``form``; returns :meth:`outputs`.

        The incremental form starts from the rest pose the first time (and after an
        absolute call), then applies one increment per call, re-anchoring as
        ``reanchor_every`` says (:class:`PaletteStream`).
        """
        if form not in ("absolute", "incremental"):
            raise ValueError(f"form: expected 'absolute' or 'incremental', got {form!r}")
        if self.scene.version != self._version:
            self._build()
        for applied in self._stream.frame(self._palettes, form):
            for b, sk, pal in zip(self.batches, self.skinners, self._palettes, strict=True):
                if applied == "incremental":
                    sk.incremental(pal)
                else:
                    sk.absolute(pal)
                    if b.morph is not None:  # morph targets: weighted, absolute only
                        from engine.skinning.morph import skin_morphed

                        skin_morphed(b.layout, b.morph, b.morph_weights(), pal,
                                     sk.positions, sk.normals)
        return self.outputs()


if TYPE_CHECKING:  # Scene is what the renderers read (engine.skinning.protocols)
    def _is_skinnable(scene: Scene) -> SkinnableScene:
        return scene


def skin_scene_cpu(scene: Scene) -> list[SkinnedBatch]:
    """One-shot CPU skinning of ``scene``'s current pose (absolute form)."""
    return CpuSceneSkinner(scene).skin()
