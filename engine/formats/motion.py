"""CPU-side motion data: what the BVH parser returns. Flat numpy arrays, no GL."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: The six channel names, normalised to this spelling whatever case the file used.
CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")


@dataclass
class Motion:
    """A BVH skeleton and its frames.

    Joints are in parents-first order (a joint's parent always has a smaller
    index), End Sites excluded.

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
    _world_cache: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def num_frames(self) -> int:
        return int(self.frames.shape[0])

    @property
    def num_channels(self) -> int:
        return int(self.frames.shape[1]) if self.frames.ndim == 2 else 0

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

    def world_matrices(self) -> np.ndarray:
        """(F, J, 4, 4) float64 world matrices W = P · B of every joint, every frame.

        Computed once (vectorised over frames) and cached; file units.
        """
        if self._world_cache is None:
            from engine.animation.pose import world_matrices

            self._world_cache = world_matrices(self)
        return self._world_cache
