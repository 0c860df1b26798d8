"""CPU-side motion data: what the BVH parser returns. Flat numpy arrays, no GL.

A :class:`Motion` is immutable: the dataclass is frozen and its arrays are
read-only copies, so whatever is derived from a motion (the animation layer's
tables) can never go stale. Make a changed motion with :func:`dataclasses.replace`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from engine.asset import Asset, Clip, JointTrack, Skeleton, frozen_array, quat

#: The six channel names, normalised to this spelling whatever case the file used.
CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")

# (attribute, dtype, trailing shape) of each array field.
_ARRAYS = (
    ("parents", np.int32, ()),
    ("offsets", np.float64, (3,)),
    ("channel_start", np.int64, ()),
    ("frames", np.float64, None),
    ("end_site_parents", np.int32, ()),
    ("end_site_offsets", np.float64, (3,)),
)


@dataclass(frozen=True, eq=False)
class Motion:
    """A BVH skeleton and its frames.

    Joints are in parents-first order (a joint's parent always has a smaller
    index), End Sites excluded. Equality and hashing are by identity.

    Attributes:
        joint_names: (J,) names as written (spaces, ``.``, ``:``, ``-`` kept).
        parents: (J,) int32, parent joint index, -1 for a root.
        offsets: (J, 3) float64 OFFSETs in file units.
        channels: per joint, its channel names in file order, normalised to
            :data:`CHANNEL_NAMES` spelling (0, 3 or 6 of them, any order).
        channel_start: (J,) int64, the column in ``frames`` of each joint's first channel.
        frame_time: seconds per frame (``Frame Time:``).
        frames: (F, C) float64, one row per frame, C = total channel count;
            rotations in degrees. F may be 0 (a skeleton only).
        end_site_parents: (E,) int32, joint index each End Site hangs from.
        end_site_offsets: (E, 3) float64, each End Site's OFFSET.
        source: the file path or ``source=`` name.
    """

    joint_names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    channels: list[tuple[str, ...]]
    channel_start: np.ndarray
    frame_time: float
    frames: np.ndarray
    end_site_parents: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    end_site_offsets: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    source: str = "<motion>"

    def __post_init__(self) -> None:
        for name, dtype, tail in _ARRAYS:
            object.__setattr__(self, name, frozen_array(getattr(self, name), dtype, tail))
        if self.frames.ndim != 2:
            width = sum(len(c) for c in self.channels)
            object.__setattr__(self, "frames", frozen_array(self.frames, np.float64, (width,)))
        object.__setattr__(self, "joint_names", list(self.joint_names))
        object.__setattr__(self, "channels", [tuple(c) for c in self.channels])
        object.__setattr__(self, "frame_time", float(self.frame_time))

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def num_frames(self) -> int:
        return int(self.frames.shape[0])

    @property
    def num_channels(self) -> int:
        return int(self.frames.shape[1])

    @property
    def duration(self) -> float:
        """Seconds from the first frame to the last."""
        return max(self.num_frames - 1, 0) * self.frame_time

    def joint_index(self, name: str) -> int:
        """Index of the joint called ``name`` (exact match); ``KeyError`` if absent."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise KeyError(name) from None


# ------------------------------------------------------------------ the neutral model

_AXIS = {"X": 0, "Y": 1, "Z": 2}


def motion_skeleton(motion: Motion) -> Skeleton:
    """The skeleton of a motion: its joints, OFFSETs as rest translations, identity
    rotations and unit scales (the BVH rest pose)."""
    nj = motion.num_joints
    rotation = np.zeros((nj, 4))
    rotation[:, 0] = 1.0
    return Skeleton(names=tuple(motion.joint_names), parents=motion.parents,
                    translation=motion.offsets, rotation=rotation, scale=np.ones((nj, 3)),
                    source=motion.source)


def motion_clip(motion: Motion, name: str | None = None, skeleton: int = 0) -> Clip:
    """A motion's frames as a :class:`~engine.asset.Clip`, converted once (as three.js's
    BVHLoader does): per joint with rotation channels a LINEAR rotation track whose
    keys are the product of its Euler rotations in the file's channel order, per joint
    with position channels a translation track (an axis without a channel keeps its
    OFFSET component), per joint with scale channels a scale track. Keys at
    ``frame_index * frame_time`` from 0; the clip's :attr:`~engine.asset.Clip.frame_time`
    is the motion's."""
    nf = motion.num_frames
    times = np.arange(nf, dtype=np.float64) * motion.frame_time
    frames = motion.frames
    tracks: list[JointTrack] = []
    for j, chans in enumerate(motion.channels):
        if nf == 0 or not chans:
            continue
        start = int(motion.channel_start[j])
        rot = [(start + i, _AXIS[c[0]]) for i, c in enumerate(chans) if c.endswith("rotation")]
        pos = {_AXIS[c[0]]: start + i for i, c in enumerate(chans) if c.endswith("position")}
        scl = {_AXIS[c[0]]: start + i for i, c in enumerate(chans) if c.endswith("scale")}
        if rot:
            cols = [c for c, _ in rot]
            axes = np.array([a for _, a in rot])
            q = quat.euler_quaternions(np.broadcast_to(axes, (nf, len(rot))), frames[:, cols])
            tracks.append(JointTrack(j, "rotation", "LINEAR", times, q))
        if pos:
            t = np.tile(motion.offsets[j], (nf, 1))
            for axis, col in pos.items():
                t[:, axis] = frames[:, col]
            tracks.append(JointTrack(j, "translation", "LINEAR", times, t))
        if scl:
            s = np.ones((nf, 3))
            for axis, col in scl.items():
                s[:, axis] = frames[:, col]
            tracks.append(JointTrack(j, "scale", "LINEAR", times, s))
    return Clip(name=name if name is not None else _clip_name(motion.source), skeleton=skeleton,
                tracks=tuple(tracks), start=0.0, end=motion.duration,
                frame_time=motion.frame_time)


def _clip_name(source: str) -> str:
    base = source.replace("\\", "/").rsplit("/", 1)[-1]
    return base.rsplit(".", 1)[0] if "." in base else base


def motion_asset(motion: Motion) -> Asset:
    """A BVH motion as an :class:`~engine.asset.Asset`: one skeleton and one clip."""
    clips = [motion_clip(motion)] if motion.num_frames else []
    return Asset(source=motion.source, skeletons=[motion_skeleton(motion)], clips=clips)
