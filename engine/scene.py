"""The runtime scene: animated characters and static models placed in the world.

* :class:`Placement` gives an instance its world matrix G (translate · rotate · scale).
* :class:`Character` is a model driven by a player of one skeleton's motions.
* :class:`SkinBatch` groups the characters that share one model and one
  binding, hence one :class:`~engine.skinning.layout.SkinLayout`: the GPU
  path uploads the layout once and one palette per character,
  ``palettes() -> (N, S, 4, 4) float32``.
* :class:`Scene` owns them, steps playback and answers bounds.
* :class:`PoseCache` (one per scene, shared by its batches) poses every
  character whose playback state changed in one vectorised pass, whatever
  model or motion it has, so a crowd costs a few microseconds a character.
* :class:`CpuSceneSkinner` skins every batch with numpy.

Palette forms (see :mod:`engine.skinning.palette`): ``'absolute'``
(``G · W · W_rest^-1``, applied to rest vertices, the default), ``'incremental'``
(the seed's ``G · W_j · W_{j-1}^-1 · G^-1``, applied to the previous frame's
vertices; each character remembers the pose its last incremental palette
led to, so exactly one consumer should ask for incremental palettes), and
``'rest'`` (the absolute palette of the rest pose: where incremental
playback starts).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from engine.animation.binding import Binding, bind
from engine.animation.clock import Player
from engine.animation.track import PoseBank, absolute_poses, pose_players
from engine.animation.units import detect_unit_scale
from engine.formats.model import Material, Model
from engine.formats.motion import Motion
from engine.skinning.cpu import CpuSkinner
from engine.skinning.layout import SkinLayout
from engine.skinning.palette import absolute_palette, incremental_palette

log = logging.getLogger(__name__)

FORMS = ("absolute", "incremental", "rest")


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
        self.reset_incremental()

    @property
    def G(self) -> np.ndarray:
        """(4, 4) float64 world matrix: placement times the unit scale (read-only; cached
        until the placement or unit scale changes)."""
        pl = self.placement
        key = (tuple(pl.position), tuple(pl.rotation), float(pl.scale), self.unit_scale)
        if key != self._g_key:
            g = pl.matrix()
            if self.unit_scale != 1.0:
                g[:3, :3] *= self.unit_scale
            g_inv = np.linalg.inv(g)
            g.flags.writeable = False
            g_inv.flags.writeable = False
            self._g_key, self._g, self._g_inv = key, g, g_inv
        return self._g

    @property
    def G_inverse(self) -> np.ndarray:
        """(4, 4) float64 inverse of :attr:`G`."""
        _ = self.G  # refreshes the cache
        return self._g_inv

    @property
    def num_joints(self) -> int:
        return self.player.num_joints

    def world_matrices(self) -> np.ndarray:
        """(J, 4, 4) float64 world matrices of the current pose (file units, before G)."""
        return self.player.world_matrices()

    def skin_matrices(self) -> np.ndarray:
        """(J, 4, 4) float64 ``W · W_rest^-1`` of the current pose."""
        return self.player.skin_matrices()

    def palette(self, form: str = "absolute", out: np.ndarray | None = None) -> np.ndarray:
        """(S, 4, 4) float32 palette of the current pose (see the module note for ``form``)."""
        if form == "absolute":
            return absolute_palette(self.G, self.player.skin_matrices(), out)
        if form == "rest":
            return absolute_palette(self.G, self.player.track.rest_skin, out)
        if form == "incremental":
            world = self.player.world_matrices()
            g = self.G
            out = incremental_palette(g, world, self._prev_inverse, out, self._prev_G)
            # Rigid inverse: exact to rounding and cheaper than a general inverse.
            self._prev_inverse = _rigid_inverse(world)
            self._prev_G, self._prev_G_inv = g, self.G_inverse
            return out
        raise ValueError(f"form: expected one of {FORMS}, got {form!r}")

    def reset_incremental(self) -> None:
        """Incremental palettes restart from the rest pose at the current placement."""
        self._prev_inverse = self.player.track.rest_inverse.copy()
        self._prev_G, self._prev_G_inv = self.G, self.G_inverse

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """World bounds of the rest-posed model."""
        return _transformed_bounds(self.model.positions, self.G)


def _rigid_inverse(m: np.ndarray) -> np.ndarray:
    from engine.animation.pose import rigid_inverse

    return rigid_inverse(m)


class PoseCache:
    """Current poses of a set of characters, computed together and kept until their
    playback state changes.

    Asking for any character's pose (re)poses every stale character of the set in
    one vectorised pass (:func:`~engine.animation.track.pose_players`): the
    batches of a scene share one cache, so characters of different models and
    motions are still posed together.

    Args:
        characters: returns the characters to pose together.
    """

    def __init__(self, characters) -> None:
        self._characters = characters
        self._keys: dict[int, tuple] = {}
        self._poses: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        # The absolute palettes (G folded in): per character its playback state and G
        # when posed, and (palettes, placements, row) of the pass that posed it.
        self._abs_keys: dict[int, tuple] = {}
        self._abs: dict[int, tuple[np.ndarray, np.ndarray, int]] = {}
        self._banks: dict[tuple, PoseBank] = {}
        self._g_stacks: dict[tuple, tuple[list, np.ndarray]] = {}

    def get(self, characters: Sequence[Character]) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per character, ``(W, W · W_rest^-1)`` (J, 4, 4) float64 of its current pose."""
        keys = self._keys
        now = {id(c): c.player.state_key() for c in characters}
        if any(keys.get(i) != k for i, k in now.items()):
            stale = []
            for c in self._characters():
                k = now.get(id(c))
                if k is None:
                    k = c.player.state_key()
                if keys.get(id(c)) != k:
                    stale.append((c, k))
            poses = pose_players([c.player for c, _ in stale])
            for (c, k), pose in zip(stale, poses, strict=True):
                self._poses[id(c)] = pose
                keys[id(c)] = k
        return [self._poses[id(c)] for c in characters]

    def absolute(self, characters: Sequence[Character], out: np.ndarray) -> np.ndarray:
        """Write the absolute palettes ``[G · W · W_rest^-1 ..., G]`` of ``characters``
        into ``out`` (n, J + 1, 4, 4) float32 and return it.

        Stale characters (playback state or placement changed) are posed together:
        one :func:`~engine.animation.track.absolute_poses` pass per skeleton shape over
        the concatenated tables of every motion they play.
        """
        keys = self._abs_keys
        for c in characters:
            k = keys.get(id(c))
            if k is None or k[1] is not c.G or k[0] != c.player.state_key():
                self._pose_absolute()
                break
        nj = out.shape[1] - 1
        entries = [self._abs[id(c)] for c in characters]
        pal, g, row = entries[0]
        n = len(entries)
        if all(e[0] is pal and e[2] == row + i for i, e in enumerate(entries)):
            out[:, :nj] = pal[row : row + n]
            out[:, nj] = g[row : row + n]
        else:
            for i, (p, gg, r) in enumerate(entries):
                out[i, :nj] = p[r]
                out[i, nj] = gg[r]
        return out

    def _pose_absolute(self) -> None:
        keys = self._abs_keys
        groups: dict[tuple, list] = {}
        for c in self._characters():
            state, g = c.player.state_key(), c.G
            k = keys.get(id(c))
            if k is not None and k[1] is g and k[0] == state:
                continue
            keys[id(c)] = (state, g)
            p = c.player
            pos = p.sample_position()
            if pos is None:  # at rest or crossfading: on its own
                self._abs[id(c)] = ((g @ p.skin_matrices())[None], g[None], 0)
                continue
            groups.setdefault(p.track.skeleton_key, []).append((c, pos, g))
        for skel, items in groups.items():
            chars = [it[0] for it in items]
            players = [c.player for c in chars]
            gs = [it[2] for it in items]
            last = self._g_stacks.get(skel)
            if last is not None and len(last[0]) == len(gs) and all(
                    a is b for a, b in zip(last[0], gs, strict=True)):
                g = last[1]  # the same placements as last time: no new stack
            else:
                g = np.stack(gs)
                g.flags.writeable = False
                self._g_stacks[skel] = (gs, g)
            bank = self._banks.get(skel)
            if bank is None or any(id(p.track) not in bank.index for p in players):
                known = bank.tracks if bank is not None else []
                new = {id(p.track): p.track for p in players
                       if bank is None or id(p.track) not in bank.index}
                bank = self._banks[skel] = PoseBank(known + list(new.values()))
            pal = absolute_poses(bank, players, g, [it[1] for it in items])
            for row, c in enumerate(chars):
                self._abs[id(c)] = (pal, g, row)

    def clear(self) -> None:
        self._keys.clear()
        self._poses.clear()
        self._abs_keys.clear()
        self._abs.clear()
        self._banks.clear()
        self._g_stacks.clear()


#: How a character is skinned (``Scene.add_character(skin=...)``).
SKINS = ("rigid", "smooth", "dqs")


class SkinBatch:
    """Characters sharing one model and binding, hence one layout.

    Attributes:
        model: the shared mesh.
        binding: the shared binding.
        layout: the shared :class:`SkinLayout`.
        characters: N characters, in the order of the palette rows.
    """

    def __init__(
        self, model: Model, binding: Binding, layout: SkinLayout, poses: PoseCache | None = None
    ) -> None:
        self.model = model
        self.binding = binding
        self.layout = layout
        self.characters: list[Character] = []
        self._poses = poses if poses is not None else PoseCache(lambda: self.characters)

    @property
    def materials(self) -> dict[str, Material]:
        """Material name -> Material, for ``layout.parts``."""
        return self.model.materials

    @property
    def num_instances(self) -> int:
        return len(self.characters)

    @property
    def weighted(self) -> bool:
        """Whether the layout blends weights (smooth, dqs, glTF skins)."""
        return hasattr(self.layout, "weights")

    @property
    def method(self) -> str | None:
        """``"lbs"`` or ``"dqs"`` for a weighted batch, None for a rigid one."""
        return getattr(self.layout, "method", None) if self.weighted else None

    def palettes(self, form: str = "absolute", out: np.ndarray | None = None) -> np.ndarray:
        """(N, S, 4, 4) float32 palettes of every character's current pose.

        ``out``: optional preallocated (N, S, 4, 4) float32.
        """
        shape = (len(self.characters), self.layout.num_slots, 4, 4)
        if out is None:
            out = np.empty(shape, np.float32)
        elif out.shape != shape or out.dtype != np.float32:
            raise ValueError(f"out: expected {shape} float32, got {out.shape} {out.dtype}")
        if form not in FORMS:
            raise ValueError(f"form: expected one of {FORMS}, got {form!r}")
        if form == "rest":
            for i, ch in enumerate(self.characters):
                ch.palette(form, out[i])
            return out
        if not self.characters:
            return out
        if form == "absolute" or self.weighted:
            # weighted layouts have no incremental form: always the pose itself
            return self._poses.absolute(self.characters, out)
        nj = self.layout.num_joints
        poses = self._poses.get(self.characters)
        g = np.stack([c.G for c in self.characters])
        world = np.stack([w for w, _ in poses])
        prev_inv = np.stack([c._prev_inverse for c in self.characters])
        g_prev_inv = np.stack([c._prev_G_inv for c in self.characters])
        out[:, :nj] = g[:, None] @ (world @ prev_inv) @ g_prev_inv[:, None]
        out[:, nj] = g @ g_prev_inv
        inv = _rigid_inverse(world)
        for k, c in enumerate(self.characters):
            c._prev_inverse = inv[k]
            c._prev_G, c._prev_G_inv = c.G, c.G_inverse
        return out

    def reset_incremental(self) -> None:
        for ch in self.characters:
            ch.reset_incremental()


class Scene:
    """Animated characters and static models.

    Attributes:
        characters: every character, in the order added.
        statics: every static instance, in the order added.
        speed: global playback speed factor (times each character's own).
    """

    def __init__(self) -> None:
        self.characters: list[Character] = []
        self.statics: list[StaticInstance] = []
        self.speed = 1.0
        self._version = 0
        self._batches: list[SkinBatch] | None = None
        self._layouts: dict[tuple, SkinLayout] = {}
        self._bindings: dict[tuple, Binding] = {}
        self._pose_order: list[Character] = []
        self._pose_cache = PoseCache(self._posing_order)

    @property
    def version(self) -> int:
        """Bumped whenever characters or statics are added (batches change)."""
        return self._version

    def add_character(
        self,
        model: Model,
        motions: Motion | Sequence[Motion],
        placement: Placement | None = None,
        speed: float = 1.0,
        phase: float = 0.0,
        mapping: dict[str, str | None] | None = None,
        binding: Binding | None = None,
        *,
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
        if isinstance(motions, Motion):
            motions = [motions]
        motions = list(motions)
        if not motions:
            raise ValueError("motions: need at least one motion")
        if binding is None:
            key = (id(model), tuple(motions[0].joint_names), tuple(sorted((mapping or {}).items(),
                                                                          key=str)))
            binding = self._bindings.get(key)
            if binding is None and (skin != "rigid" or layout is not None):
                # weights, not groups, drive a smooth character: no group binding to report
                binding = Binding(triangle_slot=np.full(model.num_triangles,
                                                        motions[0].num_joints, np.int32),
                                  num_joints=motions[0].num_joints, note="weights")
            elif binding is None:
                binding = bind(model, motions[0], mapping)
                self._bindings[key] = binding
        if binding.num_joints != motions[0].num_joints:
            raise ValueError(
                f"binding: made for {binding.num_joints} joints, motion has "
                f"{motions[0].num_joints}"
            )
        lkey = (id(model),) + binding.key() + (skin, rest_frame)
        if layout is not None:
            from engine.skinning.weighted import WeightedLayout

            if isinstance(layout, WeightedLayout) and skin != "rigid":
                lkey = (id(layout), skin)
                layout = self._layouts.setdefault(
                    lkey, layout.with_method("dqs" if skin == "dqs" else "lbs"))
        else:
            layout = self._layouts.get(lkey)
        if layout is None:
            if skin == "rigid":
                layout = binding.layout(model)
            else:
                from engine.skinning.autoweights import smooth_layout

                smooth = self._layouts.get(lkey[:-2] + ("smooth", rest_frame))
                if smooth is None:
                    smooth = smooth_layout(model, motions[0], rest_frame)
                layout = smooth.with_method("dqs" if skin == "dqs" else "lbs")  # type: ignore[attr-defined]
            self._layouts[lkey] = layout
        if unit_scale == "auto":
            unit_scale = detect_unit_scale(motions[0])
        player = Player(
            motions,
            speed=speed,
            phase=phase,
            mode=mode,
            interpolate=interpolate,
            rest_frame=rest_frame,
            root_motion=root_motion,
        )
        ch = Character(
            model,
            motions,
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
            groups: dict[int, SkinBatch] = {}
            for ch in self.characters:
                b = groups.get(id(ch.layout))
                if b is None:
                    b = groups[id(ch.layout)] = SkinBatch(
                        ch.model, ch.binding, ch.layout, self._pose_cache
                    )
                b.characters.append(ch)
            self._batches = list(groups.values())
            self._pose_order = [c for b in self._batches for c in b.characters]
        return self._batches

    def _posing_order(self) -> list[Character]:
        # Batch by batch, so that each batch's characters are one run of the pose rows.
        self.batches()
        return self._pose_order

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
                 skin: str = "smooth", fps: float = 30.0, name: str = "") -> list[Character]:
        """Add a glTF file's skinned meshes as one character per animation set: its weighted
        layout (``skin``: ``"smooth"`` LBS, ``"dqs"``, or ``"rigid"`` = heaviest influence)
        played by its clips, each sampled at ``fps`` (see :mod:`engine.skinning.gltf_bind`).
        A file without animations stands in its rest pose."""
        from engine.animation.binding import Binding
        from engine.skinning.gltf_bind import gltf_layout, gltf_motion

        layout = gltf_layout(asset, "rigid" if skin == "rigid" else "smooth")
        clips = asset.clips or [None]
        motions = [gltf_motion(asset, c, fps) for c in clips]
        binding = Binding(triangle_slot=np.zeros(asset.model.num_triangles, np.int32),
                          num_joints=motions[0].num_joints, note="glTF skin")
        return [self.add_character(asset.model, motions, placement, binding=binding,
                                   layout=layout, skin="dqs" if skin == "dqs" else "smooth",
                                   name=name or asset.source)]

    @classmethod
    def from_files(
        cls,
        obj_paths: Sequence[str],
        bvh_paths: Sequence[str] = (),
        *,
        spacing: float | None = None,
        unit_scale: float | str = 1.0,
        skin: str = "rigid",
    ) -> Scene:
        """Every OBJ as a character playing all the BVHs (or as a static when there are none),
        side by side along X, ``spacing`` apart (default: 1.2 times the widest model);
        ``skin`` as in :meth:`add_character`."""
        from engine.animation.autobind import bind_or_autobind
        from engine.formats import load_bvh, load_obj

        models = [load_obj(p) for p in obj_paths]
        motions = [load_bvh(p) for p in bvh_paths]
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
                binding = bind_or_autobind(m, motions[0]) if skin == "rigid" else None
                scene.add_character(m, motions, pl, unit_scale=unit_scale, binding=binding,
                                    skin=skin)
            else:
                scene.add_static(m, pl)
        return scene


class CpuSceneSkinner:
    """Skins a whole scene with numpy, batch by batch.

    Attributes:
        scene: the scene.
        skinners: one :class:`CpuSkinner` per batch; ``skinners[b].positions`` /
            ``.normals`` are (N, V, 3) float32 world-space results.
    """

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self._version = -1
        self._incremental_ready = False
        self._build()

    def _build(self) -> None:
        self.batches = self.scene.batches()
        self.skinners = [CpuSkinner(b.layout, max(b.num_instances, 1)) for b in self.batches]
        self._palettes = [
            np.empty((b.num_instances, b.layout.num_slots, 4, 4), np.float32)
            for b in self.batches
        ]
        self._version = self.scene.version
        self._incremental_ready = False

    def outputs(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per batch, (positions, normals): (N, V, 3) float32 each."""
        return [(s.positions, s.normals) for s in self.skinners]

    def reset_incremental(self) -> None:
        """Put every vertex at its rest pose, where incremental playback starts."""
        for batch, sk, pal in zip(self.batches, self.skinners, self._palettes, strict=True):
            batch.reset_incremental()
            sk.absolute(batch.palettes("rest", out=pal))
        self._incremental_ready = True

    def skin(self, form: str = "absolute") -> list[tuple[np.ndarray, np.ndarray]]:
        """Skin the current pose; returns :meth:`outputs`."""
        if self.scene.version != self._version:
            self._build()
        if form == "incremental" and not self._incremental_ready:
            self.reset_incremental()
        for batch, sk, pal in zip(self.batches, self.skinners, self._palettes, strict=True):
            batch.palettes(form, out=pal)
            if form == "incremental":
                sk.incremental(pal)
            else:
                sk.absolute(pal)
        if form != "incremental":
            self._incremental_ready = False
        return self.outputs()


def skin_scene_cpu(scene: Scene, form: str = "absolute") -> list[tuple[np.ndarray, np.ndarray]]:
    """One-shot CPU skinning of ``scene`` (absolute or rest form): per batch (N, V, 3)
    float32 positions and normals."""
    if form == "incremental":
        raise ValueError("form: use CpuSceneSkinner for incremental playback (it keeps state)")
    return CpuSceneSkinner(scene).skin(form)
