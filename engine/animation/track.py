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
from engine.asset import Clip, Skeleton, quat
from engine.asset.sample import clip_groups, sample, world_matrices
from engine.formats.motion import Motion, motion_clip, motion_skeleton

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

_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


class _Rest:
    """A rest pose's read-only matrices, shared by the tracks of one skeleton and rest
    transforms (so a crowd composes them with one broadcast product)."""

    def __init__(self, skeleton: Skeleton) -> None:
        rigid = bool(np.all(skeleton.scale == 1.0))
        if rigid and np.all(skeleton.rotation == _IDENTITY):
            # the BVH rest pose: OFFSETs only, composed as the pose module does
            local = pose.compose(np.broadcast_to(np.eye(3), (skeleton.num_joints, 3, 3)),
                                 skeleton.translation)
            self.world = _readonly(skeleton.hierarchy.world(local))
        else:
            self.world = _readonly(world_matrices(skeleton))
        self.inverse = _readonly(pose.rigid_inverse(self.world) if rigid
                                 else np.linalg.inv(self.world))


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
    """What a player reads of one :class:`~engine.asset.Clip` on its
    :class:`~engine.asset.Skeleton` (see the module note).

    Two kinds, told apart by :attr:`keyed`:

    * a *frame* clip (a BVH's: keys at ``start + k * frame_time`` on every track) is
      played frame by frame as gpuskin always has: its keys become one table of
      ``[quaternion, translation(, scale)]`` rows (or are read row by row when the
      table would exceed :data:`TABLE_BYTES`) that :func:`frame_pair` samples;
    * a *keyed* clip (glTF's) is sampled at absolute time by
      :func:`engine.asset.sample.sample`, as three.js plays it.

    The palette the track's pose drives is ``W[skin_joints] · inverse_bind``: for a
    BVH every joint and its rest (or ``rest_frame``) pose's inverse, for a glTF skin
    its palette entries and their inverse bind matrices.

    Args:
        motion: a BVH motion (converted once: :func:`~engine.formats.motion.motion_clip`);
            or None with ``skeleton`` and ``clip``.
        rest_frame: None for the rest pose (a BVH's OFFSETs only), or a frame index.
        skeleton, clip: the neutral skeleton and its clip (None: the rest pose only).
        skin_joints, inverse_bind: a skin's palette: (P,) skeleton joints and (P, 4, 4)
            inverse bind matrices (default: every joint, the rest pose's inverse).
        frame_time: the frame step of a keyed clip (``next_frame``, frame counts); a
            frame clip has its own.
    """

    def __init__(self, motion: Motion | None = None, rest_frame: int | None = None, *,
                 skeleton: Skeleton | None = None, clip: Clip | None = None,
                 skin_joints: np.ndarray | None = None, inverse_bind: np.ndarray | None = None,
                 frame_time: float = 1.0 / 30.0) -> None:
        if motion is not None:
            skeleton = motion_skeleton(motion)
            clip = motion_clip(motion) if motion.num_frames else None
        if skeleton is None:
            raise ValueError("Track: needs a motion, or a skeleton (and its clip)")
        self.bones = skeleton
        self.clip = clip
        self.rest_frame = rest_frame
        self.skeleton = skeleton.hierarchy
        self.parents = self.skeleton.parents
        self.num_joints = skeleton.num_joints
        self.roots = np.flatnonzero(self.skeleton.parents < 0)
        nf = _frame_count(clip)
        #: Whether the clip is sampled at absolute time (glTF) rather than by frames.
        self.keyed = clip is not None and nf is None
        if self.keyed:
            assert clip is not None
            if not frame_time > 0:
                raise ValueError(f"frame_time: must be > 0, got {frame_time}")
            self.frame_time = float(frame_time)
            #: The timeline played: [origin, end) of clip time (three.js: from 0).
            self.origin = min(0.0, clip.start)
            self.period = clip.end - self.origin
            self.num_frames = int(math.floor(self.period / self.frame_time + 1e-9)) + 1
        else:
            self.frame_time = float(clip.frame_time) if clip is not None and clip.frame_time \
                else (motion.frame_time if motion is not None else float(frame_time))
            self.origin = clip.start if clip is not None else 0.0
            self.num_frames = nf or 0
            self.period = max(self.num_frames - 1, 0) * self.frame_time
        #: The BVH motion played, or for another clip its timeline as a motion of no
        #: channels (its joints, rest translations, frame count and frame time), for
        #: the consumers that count frames or draw the joints.
        self.motion = motion if motion is not None else timeline_motion(
            skeleton, self.num_frames, self.frame_time,
            skeleton.source if clip is None else f"{skeleton.source}#{clip.name}")
        #: Whether rows carry scales: a scale track, a rest scale other than 1, or keyed.
        self.scaled = self.keyed or bool(np.any(skeleton.scale != 1.0)) or (
            clip is not None and any(tr.path == "scale" for tr in clip.tracks))
        #: Row width: 7, or 10 with scales.
        self.width = 10 if self.scaled else 7
        self._rest_row = np.concatenate(
            [skeleton.rotation, skeleton.translation] + ([skeleton.scale] if self.scaled else []),
            axis=-1)
        #: (F, J, width) ``[quaternion, translation(, scale)]`` rows of every frame of a
        #: frame clip, or None (keyed, or too long for a table: rows read from the keys).
        self.table: np.ndarray | None = None
        if not self.keyed and self.num_frames * self.num_joints * 8 * self.width <= TABLE_BYTES:
            self.table = _readonly(self._rows(np.arange(self.num_frames)))
        self._palette_key: tuple = ()
        if skin_joints is not None:
            if inverse_bind is None:
                raise ValueError("Track: skin_joints need their inverse_bind matrices")
            #: (P,) skeleton joint of each palette entry, or None (every joint).
            self.skin_joints: np.ndarray | None = _readonly(np.array(skin_joints, np.int64))
            self.rest_inverse = _readonly(np.array(inverse_bind, np.float64))
            self.rest_world = _readonly(np.linalg.inv(self.rest_inverse))
            self._palette_key = (self.skin_joints.tobytes(), self.rest_inverse.tobytes())
            self.joint_rest_world = _readonly(world_matrices(skeleton))
        elif rest_frame is None:
            self.skin_joints = None
            key = (self.skeleton.key, skeleton.translation.tobytes(),
                   skeleton.rotation.tobytes(), skeleton.scale.tobytes())
            rest = _RESTS.get(key)
            if rest is None:
                rest = _RESTS[key] = _Rest(skeleton)
            self._rest = rest
            self.rest_world, self.rest_inverse = rest.world, rest.inverse
            self.joint_rest_world = self.rest_world
        else:
            self.skin_joints = None
            q, t, sc = self.local(int(rest_frame))
            self.rest_world = _readonly(self.skeleton.world_from_local(q, t, sc))
            self.rest_inverse = _readonly(np.linalg.inv(self.rest_world) if self.scaled
                                          else pose.rigid_inverse(self.rest_world))
            #: (J, 4, 4) the skeleton's rest world matrices (a BVH: :attr:`rest_world`).
            self.joint_rest_world = self.rest_world
        #: Tracks with equal keys are posed in one vectorised pass.
        self.group_key: tuple = (self.skeleton.key,) + self._palette_key
        #: Palette entries (what a layout's joint slots index).
        self.num_entries = (self.num_joints if self.skin_joints is None
                            else int(self.skin_joints.shape[0]))
        self.rest_scales: np.ndarray | None = None
        if rest_frame is None:
            self.rest_quats = _readonly(skeleton.rotation.copy())
            self.rest_trans = _readonly(skeleton.translation.copy())
            if self.scaled:
                self.rest_scales = _readonly(skeleton.scale.copy())
        else:
            q, t, sc = self.local(int(rest_frame))
            self.rest_quats, self.rest_trans = _readonly(q.copy()), _readonly(t.copy())
            if sc is not None:
                self.rest_scales = _readonly(sc.copy())


    def _rows(self, frames: np.ndarray) -> np.ndarray:
        """(n, J, width) rows of frames ``frames`` of a frame clip, read from its keys."""
        out = np.broadcast_to(self._rest_row, (frames.shape[0],) + self._rest_row.shape).copy()
        if self.clip is None:
            return out
        cols = {"rotation": slice(0, 4), "translation": slice(4, 7), "scale": slice(7, 10)}
        for g in clip_groups(self.clip):
            out[:, g.joints, cols[g.path]] = g.values[frames]
        return out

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
        (w, x, y, z), translation(, scale)]`` per joint (a frame clip)."""
        r = self.table[frame] if self.table is not None else self._rows(np.array([frame]))[0]
        if not root_motion:
            r = r.copy()
            r[self.roots, 4:7:2] = self.rest_trans[self.roots, ::2]
        return r

    def split(self, r: np.ndarray) -> LocalPose:
        """A (..., J, :attr:`width`) row as a local pose (views)."""
        return r[..., :4], r[..., 4:7], (r[..., 7:] if self.scaled else None)

    def local(self, frame: int, root_motion: bool = True) -> LocalPose:
        """Frame ``frame``'s local pose: (J, 4) quaternions, (J, 3) translations and
        (J, 3) scales or None (a keyed clip: at ``frame * frame_time``)."""
        if self.keyed:
            return self.at_time(self.origin + frame * self.frame_time, root_motion)
        return self.split(self.row(frame, root_motion))

    def at_time(self, t: float, root_motion: bool = True) -> LocalPose:
        """The local pose at clip time ``t`` seconds (absolute, clamped to the keys)."""
        if self.clip is None:
            return self.rest_local
        p = sample(self.clip, self.bones, t)
        trans = p.translation
        if not root_motion:
            trans[self.roots, ::2] = self.rest_trans[self.roots, ::2]
        return p.rotation, trans, p.scale

    def sample(self, position: float, root_motion: bool = True,
               loop: bool = True) -> LocalPose:
        """Local pose at fractional frame ``position`` (:func:`frame_pair`): rotations
        slerped, translations and scales interpolated linearly."""
        if self.keyed:
            return self.at_time(self.origin + position * self.frame_time, root_motion)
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

    def palette(self, world: np.ndarray) -> np.ndarray:
        """(..., P, 4, 4) ``world[..., skin_joints] · inverse_bind`` of world matrices."""
        if self.skin_joints is not None:
            world = world[..., self.skin_joints, :, :]
        return np.matmul(world, self.rest_inverse)


def timeline_motion(skeleton: Skeleton, num_frames: int, frame_time: float,
                    source: str) -> Motion:
    """A motion of ``skeleton``'s joints with no channels and ``num_frames`` empty frames:
    a clip's timeline for what counts frames (it poses nothing: the rest pose)."""
    return Motion(joint_names=list(skeleton.names), parents=skeleton.parents,
                  offsets=skeleton.translation, channels=[()] * skeleton.num_joints,
                  channel_start=np.zeros(skeleton.num_joints, np.int64),
                  frame_time=frame_time, frames=np.zeros((num_frames, 0)), source=source)


def _frame_count(clip: Clip | None) -> int | None:
    """The frame count of a frame clip (every track keyed at ``start + k * frame_time``,
    k = 0..F-1, linearly), 0 for no clip, None for a keyed clip."""
    if clip is None:
        return 0
    ft = clip.frame_time
    if not ft or not clip.tracks:
        return None if clip.tracks else 0
    n = clip.tracks[0].times.shape[0]
    want = clip.start + np.arange(n) * ft
    for tr in clip.tracks:
        if (tr.interpolation != "LINEAR" or tr.path == "weights" or tr.times.shape[0] != n
                or not np.array_equal(tr.times, want)):
            return None
    return n


def compose_poses(players: Sequence[Player], G: np.ndarray) -> list[np.ndarray]:
    """Per player, (J, 4, 4) float64 ``G · W · W_rest^-1`` of its current pose.

    Every player's local pose is two frames and a weight (a player at rest or
    crossfading gives its blended pose as both); they are slerped, composed
    down the tree and multiplied by the rest pose's inverse together, one
    vectorised pass per skeleton shape, whatever motion each plays.
    ``G``: (n, 4, 4) placements. Equal to ``G @ player.skin_matrices()`` to rounding.
    For a skin (a glTF's) the matrices are its palette, ``G · W[skin_joints] · inverse_bind``.
    """
    groups: dict[tuple, list[int]] = {}
    for k, p in enumerate(players):
        groups.setdefault(p.track.group_key, []).append(k)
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
    if track.skin_joints is not None:  # a skin's palette entries (one group: one palette)
        return np.matmul(world[:, track.skin_joints], track.rest_inverse)
    shared = all(r is rest_inverse[0] for r in rest_inverse)
    return np.matmul(world, rest_inverse[0] if shared else np.stack(rest_inverse), out=world)
