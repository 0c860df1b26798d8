"""What playback reads from a motion, and the one sampler and crowd composer.

* :class:`Track`: a motion's local pose as one flat table, ``[quaternion,
  translation]`` rows (F, J, 7) float64, ``[quaternion, translation, scale]``
  (F, J, 10) for a motion with scale channels (read-only, built once per motion and
  rest frame, or read frame by frame when it would exceed :data:`TABLE_BYTES`), its
  :class:`~engine.animation.pose.Skeleton` plan and its rest pose;
* :func:`frame_pair`: the one sampler, a fractional frame position as two frames
  and a weight, wrapping the last frame into the first when looping;
* :func:`compose_poses`: the one crowd composer, ``G · W · W_rest^-1`` of many
  players at once, whatever motion each plays.

A local pose is ``(quaternions (J, 4), translations (J, 3), scales (J, 3) or None)``;
scales are None for a motion without scale channels (every BVH) and are
interpolated linearly, like translations.

Root motion can be switched off: the roots' horizontal (X, Z; BVH is Y-up)
translation is then held at the rest pose's, so the character walks on the spot.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from engine.animation import pose
from engine.asset import quat
from engine.formats.motion import Motion

if TYPE_CHECKING:
    from engine.animation.clock import Player

#: A motion's tables are built at load up to this size (quaternions and
#: translations together); above it each sample reads its two frames from the file's rows.
TABLE_BYTES = 256 << 20

# Tracks by motion (a frozen, identity-hashed object) and rest frame; an entry goes
# with its motion.
_TRACKS: weakref.WeakKeyDictionary[Motion, dict[int | None, Track]] = weakref.WeakKeyDictionary()


#: A local pose: quaternions (J, 4), translations (J, 3), scales (J, 3) or None.
LocalPose = tuple[np.ndarray, np.ndarray, np.ndarray | None]


class _Rest:
    """A BVH rest pose's read-only matrices, shared by the motions of one skeleton and
    OFFSETs (so a crowd composes them with one broadcast product)."""

    def __init__(self, motion: Motion) -> None:
        self.world = _readonly(pose.rest_world_matrices(motion))
        self.inverse = _readonly(pose.rigid_inverse(self.world))


# By (tree, OFFSETs): read-only contents, so sharing them cannot go stale.
_RESTS: weakref.WeakValueDictionary[tuple, _Rest] = weakref.WeakValueDictionary()


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def frame_pair(position: float, num_frames: int, loop: bool) -> tuple[int, int, float]:
    """``(f0, f1, weight)``: the pose at fractional frame ``position`` is frame f0
    blended towards f1 by ``weight`` in [0, 1). ``loop`` blends the last frame
    into the first; otherwise positions are clamped to the frames there are."""
    f0 = min(max(math.floor(position), 0), num_frames - 1)
    f1 = (f0 + 1) % num_frames if loop else min(f0 + 1, num_frames - 1)
    weight = position - f0
    if weight <= 0.0 or f1 == f0:
        return f0, f0, 0.0
    return f0, f1, min(weight, 1.0)


class Track:
    """A motion's local pose tables (see the module note).

    Args:
        motion: the motion.
        rest_frame: None for the BVH rest pose (OFFSETs only), or a frame index.
    """

    def __init__(self, motion: Motion, rest_frame: int | None = None) -> None:
        self.motion = motion
        self.rest_frame = rest_frame
        self.skeleton = pose.Skeleton(motion.parents)
        self.num_frames = motion.num_frames
        self.num_joints = motion.num_joints
        self.frame_time = motion.frame_time
        roots = np.flatnonzero(self.skeleton.parents < 0)
        self.roots = roots
        #: Whether the motion has scale channels (rows then carry scales).
        self.scaled = pose.scale_columns(motion) is not None
        #: Row width: 7, or 10 with scales.
        self.width = 10 if self.scaled else 7
        #: (F, J, width) ``[quaternion, translation(, scale)]`` rows of every frame, or
        #: None when the motion is too long for a table (then each row is read from the
        #: file's).
        self.table: np.ndarray | None = None
        if self.num_frames * self.num_joints * 8 * self.width <= TABLE_BYTES:
            self.table = _readonly(self._rows(None))
        if rest_frame is None:
            key = (self.skeleton.key, motion.offsets.tobytes())
            rest = _RESTS.get(key)
            if rest is None:
                rest = _RESTS[key] = _Rest(motion)
            self._rest = rest
            self.rest_world, self.rest_inverse = rest.world, rest.inverse
        else:
            self.rest_world = _readonly(pose.rest_world_matrices(motion, rest_frame))
            self.rest_inverse = _readonly(np.linalg.inv(self.rest_world) if self.scaled
                                          else pose.rigid_inverse(self.rest_world))
        self.rest_scales: np.ndarray | None = None
        if rest_frame is None:
            q = np.zeros((self.num_joints, 4))
            q[:, 0] = 1.0
            self.rest_quats, self.rest_trans = _readonly(q), _readonly(motion.offsets.copy())
            if self.scaled:
                self.rest_scales = _readonly(np.ones((self.num_joints, 3)))
        else:
            q, t, sc = self.local(int(rest_frame))
            self.rest_quats, self.rest_trans = _readonly(q.copy()), _readonly(t.copy())
            if sc is not None:
                self.rest_scales = _readonly(sc.copy())

    def _rows(self, frames: int | None) -> np.ndarray:
        parts = [pose.local_quaternions(self.motion, frames),
                 pose.local_translations(self.motion, frames)]
        scales = pose.local_scales(self.motion, frames)
        if scales is not None:
            parts.append(scales)
        return np.concatenate(parts, axis=-1)

    @property
    def rest_local(self) -> LocalPose:
        """The rest pose as a local pose."""
        return self.rest_quats, self.rest_trans, self.rest_scales

    @classmethod
    def of(cls, motion: Motion, rest_frame: int | None = None) -> Track:
        """The shared track of ``motion`` (built on first use, dropped with the motion)."""
        tracks = _TRACKS.setdefault(motion, {})
        if rest_frame not in tracks:
            tracks[rest_frame] = cls(motion, rest_frame)
        return tracks[rest_frame]

    def row(self, frame: int, root_motion: bool = True) -> np.ndarray:
        """(J, :attr:`width`) float64 frame ``frame``'s local pose, ``[quaternion
        (w, x, y, z), translation(, scale)]`` per joint."""
        r = self.table[frame] if self.table is not None else self._rows(frame)[0]
        if not root_motion:
            r = r.copy()
            r[self.roots, 4:7:2] = self.rest_trans[self.roots, ::2]
        return r

    def split(self, r: np.ndarray) -> LocalPose:
        """A (..., J, :attr:`width`) row as a local pose (views)."""
        return r[..., :4], r[..., 4:7], (r[..., 7:] if self.scaled else None)

    def local(self, frame: int, root_motion: bool = True) -> LocalPose:
        """Frame ``frame``'s local pose: (J, 4) quaternions, (J, 3) translations and
        (J, 3) scales or None."""
        return self.split(self.row(frame, root_motion))

    def sample(self, position: float, root_motion: bool = True,
               loop: bool = True) -> LocalPose:
        """Local pose at fractional frame ``position`` (:func:`frame_pair`): rotations
        slerped, translations and scales interpolated linearly."""
        if self.num_frames == 0:
            return self.rest_local
        f0, f1, w = frame_pair(position, self.num_frames, loop)
        r0 = self.row(f0, root_motion)
        if w == 0.0:
            return self.split(r0)
        r1 = self.row(f1, root_motion)
        q = quat.slerp(r0[:, :4], r1[:, :4], w)
        rest = r0[:, 4:] + w * (r1[:, 4:] - r0[:, 4:])
        return q, rest[:, :3], (rest[:, 3:] if self.scaled else None)


def compose_poses(players: Sequence[Player], G: np.ndarray) -> list[np.ndarray]:
    """Per player, (J, 4, 4) float64 ``G · W · W_rest^-1`` of its current pose.

    Every player's local pose is two frames and a weight (a player at rest or
    crossfading gives its blended pose as both); they are slerped, composed
    down the tree and multiplied by the rest pose's inverse together, one
    vectorised pass per skeleton shape, whatever motion each plays.
    ``G``: (n, 4, 4) placements. Equal to ``G @ player.skin_matrices()`` to rounding.
    """
    groups: dict[tuple[int, ...], list[int]] = {}
    for k, p in enumerate(players):
        groups.setdefault(p.track.skeleton.key, []).append(k)
    out: list[np.ndarray] = [G[:0]] * len(players)
    for idx in groups.values():
        poses = _compose_group([players[k] for k in idx], G[idx])
        for row, k in enumerate(idx):
            out[k] = poses[row]
    return out


def _compose_group(players: Sequence[Player], G: np.ndarray) -> np.ndarray:
    n = len(players)
    track = players[0].track
    scaled = any(p.track.scaled for p in players)
    width = 10 if scaled else 7
    # frames f0, f1: [quaternion, translation(, scale)]
    qt = np.empty((2, n, track.num_joints, width))
    if scaled:
        qt[..., 7:] = 1.0  # players of motions without scale channels
    w = np.zeros((n, 1))
    rest_inverse = []
    for k, p in enumerate(players):
        tr = p.track
        s = p.sample_frames()
        if s is None:
            q, t, sc = p.local_pose()
            qt[:, k, :, :4], qt[:, k, :, 4:7] = q, t
            if sc is not None:
                qt[:, k, :, 7:] = sc
        else:
            f0, f1, w[k, 0] = s
            qt[0, k, :, :tr.width] = tr.row(f0, p.root_motion)
            qt[1, k, :, :tr.width] = tr.row(f1, p.root_motion)
        rest_inverse.append(tr.rest_inverse)
    q = quat.slerp_rows(qt[..., :4], w)
    t = qt[1, ..., 4:] - qt[0, ..., 4:]
    t *= w[..., None]
    t += qt[0, ..., 4:]
    world = track.skeleton.world_from_local(q, t[..., :3], t[..., 3:] if scaled else None, G)
    shared = all(r is rest_inverse[0] for r in rest_inverse)
    return np.matmul(world, rest_inverse[0] if shared else np.stack(rest_inverse), out=world)
