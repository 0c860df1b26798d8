"""The format-neutral asset model: what every loader returns.

Every format feeds the same four types, as three.js's loaders all emit
``Skeleton``/``AnimationClip``/``SkinnedMesh``:

* :class:`Skeleton`: joint names, parents (parents first) and the rest local
  transform of each joint as translation, unit quaternion and scale (float64).
* :class:`Clip`: per-joint :class:`JointTrack` s of key times and values, each
  with its interpolation (``STEP``, ``LINEAR``, ``CUBICSPLINE``), over an
  absolute time range ``[start, end]`` (a clip may start after 0).
* :class:`SkinnedMesh`: a :class:`~engine.formats.model.Model` plus how it
  follows a skeleton: per-vertex joints and weights (a skin), or the rigid
  group-to-joint binding of an OBJ driven by a BVH, or nothing (a static mesh);
  morph targets where the file has them.
* :class:`Asset`: a file's meshes, skeletons, clips and the warnings its loader
  gave.

Conventions (one for every format, converted at load):

* Quaternions are ``(w, x, y, z)``, the order of :mod:`engine.asset.quat`.
  glTF's and FBX's ``(x, y, z, w)`` are reordered by their readers.
* Axes are right-handed, Y up, as glTF and BVH have them; a Z-up file is
  turned at load. Lengths are in the file's units; ``Asset.meters_per_unit``
  says what a unit is where the file says so (FBX, glTF: metres), else None.
* A joint's local transform is ``T(translation) · R(rotation) · S(scale)``;
  a track on a joint replaces that property of its rest transform (glTF's
  rule; a BVH position channel replaces its OFFSET).

The types hold no GL handles and are immutable: arrays are read-only copies.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Literal

import numpy as np

from engine.asset.hierarchy import Hierarchy

if TYPE_CHECKING:  # engine.formats imports this package: no import back at run time
    from engine.asset.sample import LocalPose
    from engine.formats.model import Model

__all__ = [
    "INTERPOLATIONS",
    "PATHS",
    "Asset",
    "Clip",
    "Interpolation",
    "JointTrack",
    "MorphTargets",
    "Path",
    "SkinnedMesh",
    "Skeleton",
]

Interpolation = Literal["STEP", "LINEAR", "CUBICSPLINE"]
Path = Literal["translation", "rotation", "scale", "weights"]
INTERPOLATIONS: tuple[Interpolation, ...] = ("STEP", "LINEAR", "CUBICSPLINE")
PATHS: tuple[Path, ...] = ("translation", "rotation", "scale", "weights")


def frozen_array(value: object, dtype: type, shape_tail: tuple[int, ...] | None = None
                 ) -> np.ndarray:
    """A read-only copy of ``value`` as ``dtype``, reshaped to ``(-1, *shape_tail)``
    (an array that is already a read-only owner of its data is kept as it is)."""
    a: np.ndarray = np.asarray(value, dtype=dtype)
    if a.flags.writeable or a.base is not None:
        a = a.copy()  # a read-only copy of the caller's data: later edits to theirs can't leak
    if shape_tail is not None:
        a = a.reshape((-1, *shape_tail))
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A joint hierarchy and its rest pose.

    Attributes:
        names: (J,) joint names as the file writes them (unique).
        parents: (J,) int32 parent index, -1 for a root; parents first
            (``parents[j] < j``).
        translation: (J, 3) float64 rest local translation.
        rotation: (J, 4) float64 rest local rotation, unit quaternion (w, x, y, z).
        scale: (J, 3) float64 rest local scale.
        source: the file it came from.
    """

    names: tuple[str, ...]
    parents: np.ndarray
    translation: np.ndarray
    rotation: np.ndarray
    scale: np.ndarray
    source: str = "<skeleton>"

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "parents", frozen_array(self.parents, np.int32))
        for name, width in (("translation", 3), ("rotation", 4), ("scale", 3)):
            object.__setattr__(self, name, frozen_array(getattr(self, name), np.float64, (width,)))

    @property
    def num_joints(self) -> int:
        return len(self.names)

    @cached_property
    def hierarchy(self) -> Hierarchy:
        """The posing plan of the tree (built once: the skeleton is immutable)."""
        return Hierarchy(self.parents)

    def index(self, name: str) -> int:
        """The joint called ``name``; ``KeyError`` if there is none."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no joint {name!r} in {self.source}") from None


@dataclass(frozen=True, eq=False)
class JointTrack:
    """One animated property of one joint (three.js's ``KeyframeTrack``).

    Attributes:
        joint: the joint's index in its skeleton (for ``"weights"``: the mesh's
            index in :attr:`Asset.meshes`).
        path: ``"translation"``, ``"rotation"`` (w, x, y, z), ``"scale"`` or
            ``"weights"`` (morph target weights).
        interpolation: ``"STEP"``, ``"LINEAR"`` (slerp for rotations) or
            ``"CUBICSPLINE"`` (Hermite; tangents per second, as glTF).
        times: (K,) float64 key times in seconds, increasing, absolute (not
            shifted to start at 0).
        values: (K, C) float64, or (K, 3, C) for CUBICSPLINE (in-tangent,
            value, out-tangent of each key); C = 3, 4, 3 or the target count.
    """

    joint: int
    path: Path
    interpolation: Interpolation
    times: np.ndarray
    values: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "times", frozen_array(self.times, np.float64))
        object.__setattr__(self, "values", frozen_array(self.values, np.float64))


@dataclass(frozen=True, eq=False)
class Clip:
    """A named animation of one skeleton (three.js's ``AnimationClip``).

    Time is absolute: the clip covers ``[start, end]`` seconds, as the file's
    keys do (before ``start`` the first keys hold). A player that loops a keyed
    clip repeats its timeline ``[min(0, start), end)`` as three.js's
    ``LoopRepeat`` does (three.js's duration is the last key time), with no held
    frame at the wrap; a frame clip (:attr:`frame_time` set) may close its loop
    over one more frame instead, as BVH players do.

    Attributes:
        name: the clip's name (``"clip<i>"`` where the file gives none).
        skeleton: index of its skeleton in :attr:`Asset.skeletons`.
        tracks: the animated properties.
        start, end: seconds; ``end >= start``.
        frame_time: for a clip sampled at a fixed rate from ``start`` (a BVH's
            frames), the seconds between samples; None for keyed clips (glTF).
            A looping player may close such a clip's loop over one more frame
            (last frame blending into the first), as BVH players do.
    """

    name: str
    skeleton: int
    tracks: tuple[JointTrack, ...]
    start: float
    end: float
    frame_time: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "tracks", tuple(self.tracks))
        object.__setattr__(self, "start", float(self.start))
        object.__setattr__(self, "end", float(self.end))

    @property
    def duration(self) -> float:
        return self.end - self.start

    def sample(self, skeleton: Skeleton, t: float | np.ndarray) -> LocalPose:
        """The local pose of ``skeleton`` at absolute time(s) ``t``
        (:func:`engine.asset.sample.sample`)."""
        from engine.asset.sample import sample

        return sample(self, skeleton, t)


@dataclass(frozen=True, eq=False)
class MorphTargets:
    """A mesh's blend shapes (glTF morph targets, FBX blend shape channels).

    Attributes:
        names: (T,) target names.
        positions: (T, V, 3) float32 position deltas in mesh space.
        normals: (T, V, 3) float32 normal deltas, or None.
        default_weights: (T,) float64 weights when nothing animates them.
    """

    names: tuple[str, ...]
    positions: np.ndarray
    normals: np.ndarray | None
    default_weights: np.ndarray


@dataclass(frozen=True, eq=False)
class SkinnedMesh:
    """A model and how it follows a skeleton.

    Exactly one of three kinds:

    * a skin: ``joints``/``weights`` per vertex, indices into ``skin_joints``
      (the palette: the skeleton joint of each entry) with ``inverse_bind``;
    * a rigid binding: ``group_joints`` maps the model's OBJ groups to joint
      names (resolved against a skeleton when the scene binds it);
    * static: ``skeleton`` is None and neither is given.

    Attributes:
        model: positions in mesh (bind) space, triangles, parts, materials.
        skeleton: index in :attr:`Asset.skeletons`, or None.
        joints: (V, K) int32 palette entries per influence (K = 4 or 8), or None.
        weights: (V, K) float32, rows summing to 1, or None.
        skin_joints: (P,) int32 skeleton joint of each palette entry.
        inverse_bind: (P, 4, 4) float64 inverse bind matrix of each entry.
        group_joints: OBJ group name -> joint name, or None.
        morph: blend shapes, or None.
        name: the mesh's name.
    """

    model: Model
    skeleton: int | None = None
    joints: np.ndarray | None = None
    weights: np.ndarray | None = None
    skin_joints: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    inverse_bind: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))
    group_joints: dict[str, str] | None = None
    morph: MorphTargets | None = None
    name: str = "mesh"

    @property
    def kind(self) -> Literal["skin", "rigid", "static"]:
        if self.joints is not None:
            return "skin"
        return "rigid" if self.group_joints is not None else "static"


@dataclass(eq=False)
class Asset:
    """Everything one file holds, in the neutral model.

    Attributes:
        source: the file's path.
        meshes: its meshes (an OBJ: one static or rigidly bound mesh).
        skeletons: its skeletons (a BVH: one; an OBJ: none).
        clips: its animations, each naming its skeleton.
        meters_per_unit: the file's own unit in metres, or None when unknown.
        warnings: what the loader warned about, one line per kind (also sent
            through :mod:`warnings` as ``LoadWarning``); the missing textures
            are reported here, not in process-wide state.
    """

    source: str
    meshes: list[SkinnedMesh] = field(default_factory=list)
    skeletons: list[Skeleton] = field(default_factory=list)
    clips: list[Clip] = field(default_factory=list)
    meters_per_unit: float | None = None
    warnings: list[str] = field(default_factory=list)

    def clip(self, key: str | int) -> Clip:
        """The clip named ``key``, or at index ``key``; ``KeyError`` listing the names."""
        if isinstance(key, int) or (isinstance(key, str) and key.isdigit()):
            i = int(key)
            if 0 <= i < len(self.clips):
                return self.clips[i]
        else:
            for c in self.clips:
                if c.name == key:
                    return c
        names = ", ".join(repr(c.name) for c in self.clips) or "none"
        raise KeyError(f"no clip {key!r} in {self.source} (clips: {names})")
