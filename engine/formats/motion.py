"""CPU-side motion data: what the BVH parser returns. Flat numpy arrays, no GL.

A :class:`Motion` is immutable: the dataclass is frozen and its arrays are
read-only copies, so whatever is derived from a motion (the animation layer's
tables) can never go stale. Make a changed motion with :func:`dataclasses.replace`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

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


def _frozen(value: object, dtype: type, tail: tuple[int, ...] | None) -> np.ndarray:
    a: np.ndarray = np.asarray(value, dtype=dtype)
    if a.flags.writeable or a.base is not None:
        a = a.copy()  # a read-only copy of the caller's data: later edits to theirs can't leak
    if tail is not None:
        a = a.reshape((-1, *tail))
    a.flags.writeable = False
    return a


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
            object.__setattr__(self, name, _frozen(getattr(self, name), dtype, tail))
        if self.frames.ndim != 2:
            width = sum(len(c) for c in self.channels)
            object.__setattr__(self, "frames", _frozen(self.frames, np.float64, (width,)))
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
