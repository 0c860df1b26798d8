"""Playback, driven by the caller: nothing here reads the wall clock.

:class:`Clock` is a fixed-step (or caller-stepped) time source in the manner of
moderngl-window's timers; :class:`Player` plays a character's animations:

* ``advance(dt)`` moves playback by ``dt * speed`` seconds of the file's time
  (``Frame Time:`` honoured); ``speed`` may be fractional or negative;
* ``next_frame()`` steps to the next whole frame, ``rewind()`` goes to the
  first, ``rest_pose()`` holds the rest pose until ``play()`` (or ``rewind``,
  ``next_frame``, ``switch``);
* ``switch(i)`` changes animation the seed's way, through the rest pose: the
  pose is the rest pose until the next ``advance``, which starts the new
  animation at its first frame; ``switch(i, crossfade=s)`` instead blends
  from the old animation (still playing) into the new one over ``s`` seconds
  of caller time;
* modes ``'loop'`` (the last frame blends into the first over one frame time:
  period F · frame_time), ``'once'`` (stops at the end, or at the start when
  playing backwards), ``'pingpong'`` (there and back, period 2 (F - 1) · frame_time);
* between frames rotations are slerped and translations interpolated
  linearly (``interpolate=False`` snaps to the frame below).

Every pose is read from the motion's :class:`~engine.animation.track.Track`
through its one sampler (two frames and a weight).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from engine.animation.track import LocalPose, Track, frame_pair
from engine.asset import quat
from engine.asset.sample import sample
from engine.formats.motion import Motion

MODES = ("loop", "once", "pingpong")

# Times within this many frames of a whole frame count as that frame, so fixed
# steps of frame_time land on table entries despite rounding.
_SNAP = 1e-9


class Clock:
    """A caller-driven clock: ``next_frame(dt=None) -> (time, dt)``.

    Args:
        step: seconds per ``next_frame()`` call when it is given no ``dt``.
    """

    def __init__(self, step: float = 1.0 / 60.0) -> None:
        if not step > 0:
            raise ValueError(f"step: must be > 0, got {step}")
        self.step = float(step)
        self.time = 0.0
        self.frames = 0

    def next_frame(self, dt: float | None = None) -> tuple[float, float]:
        dt = self.step if dt is None else float(dt)
        self.time += dt
        self.frames += 1
        return self.time, dt

    def reset(self) -> None:
        self.time = 0.0
        self.frames = 0


def same_skeleton(a: Motion, b: Motion) -> bool:
    """True when two motions have the same joints (names and parents)."""
    return list(a.joint_names) == list(b.joint_names) and np.array_equal(a.parents, b.parents)


def _same_tracks(a: Track, b: Track) -> bool:
    return (a.bones.names == b.bones.names and np.array_equal(a.parents, b.parents)
            and a.num_entries == b.num_entries)


class Player:
    """Plays a list of clips that share one skeleton.

    Args:
        motions: at least one; all with the same joints (names and parents): BVH
            motions, or :class:`~engine.animation.track.Track` s of clips
            (:meth:`Track.of` / ``Track(skeleton=..., clip=...)``). A frame clip (a
            BVH's) plays frame by frame as the module note says; a keyed clip (a
            glTF's) plays at absolute time and loops with period = its timeline
            ``[min(0, start), end)``, as three.js's ``LoopRepeat``: no frame is held at
            the wrap, and ``next_frame`` steps its ``frame_time``.
        speed: playback speed factor (negative plays backwards).
        mode: ``'loop'``, ``'once'`` or ``'pingpong'``.
        phase: start offset as a fraction of the first motion's period (so
            a crowd does not move in step).
        interpolate: slerp between frames (else snap to the frame below).
        rest_frame: None for the BVH rest pose (OFFSETs only), or a frame index.
        root_motion: False holds the roots' horizontal translation at the rest
            OFFSET (walk on the spot); can be toggled any time.
    """

    def __init__(
        self,
        motions: Sequence[Motion | Track],
        *,
        speed: float = 1.0,
        mode: str = "loop",
        phase: float = 0.0,
        interpolate: bool = True,
        rest_frame: int | None = None,
        root_motion: bool = True,
    ) -> None:
        given = list(motions)
        if not given:
            raise ValueError("motions: need at least one motion")
        if mode not in MODES:
            raise ValueError(f"mode: expected one of {MODES}, got {mode!r}")
        self.tracks = [m if isinstance(m, Track) else Track.of(m, rest_frame) for m in given]
        for tr in self.tracks[1:]:
            if not _same_tracks(self.tracks[0], tr):
                raise ValueError(
                    f"motions: {tr.bones.source} has a different skeleton from "
                    f"{self.tracks[0].bones.source}")
        #: Each track's motion (a BVH's, or a clip's timeline: :attr:`Track.motion`).
        self.motions: list[Motion] = [tr.motion for tr in self.tracks]
        self.speed = float(speed)
        self.mode = mode
        self.interpolate = bool(interpolate)
        self.root_motion = bool(root_motion)
        self.index = 0
        self.time = 0.0
        self.at_rest = False
        #: Bumped at every discontinuity of playback (a loop wrap, a switch, a rewind,
        #: the rest pose): where an incremental consumer re-anchors.
        self.epoch = 0
        self._leave_rest_on_advance = False
        self._fade: tuple[int | None, float, float, float] | None = None
        if phase:
            self.time = self._wrap(self.tracks[0], float(phase) * self._period(self.tracks[0]))

    # -- state ---------------------------------------------------------------------------

    @property
    def track(self) -> Track:
        return self.tracks[self.index]

    @property
    def motion(self) -> Motion:
        """The current track's motion (:attr:`Track.motion`)."""
        return self.motions[self.index]

    @property
    def num_joints(self) -> int:
        """Entries of the palette the pose drives (a BVH's joints, a skin's entries)."""
        return self.track.num_entries

    @property
    def rest_world(self) -> np.ndarray:
        """(P, 4, 4) float64 world matrices of the palette's rest (bind) pose: where
        :meth:`skin_matrices` is the identity."""
        return self.track.rest_world

    @property
    def fading(self) -> bool:
        return self._fade is not None

    @property
    def frame(self) -> float:
        """The current (fractional) frame position in the current motion."""
        return self._position(self.track, self.time)

    @property
    def finished(self) -> bool:
        """In ``'once'`` mode: playback has reached its end in the direction of ``speed``."""
        if self.mode != "once":
            return False
        end = self._period(self.track)
        return self.time >= end if self.speed >= 0 else self.time <= 0.0

    def _period(self, track: Track) -> float:
        if track.keyed:
            return 2 * track.period if self.mode == "pingpong" else track.period
        nf, ft = track.num_frames, track.frame_time
        if self.mode == "loop":
            return nf * ft
        if self.mode == "pingpong":
            return 2 * max(nf - 1, 0) * ft
        return max(nf - 1, 0) * ft

    def _wrap(self, track: Track, t: float) -> float:
        period = self._period(track)
        if period <= 0:
            return 0.0
        if self.mode == "once":
            return min(max(t, 0.0), period)
        return t % period

    def _position(self, track: Track, t: float) -> float:
        ft = track.frame_time
        if ft <= 0 or track.num_frames == 0:
            return 0.0
        if track.keyed:  # no snapping to frames: a keyed clip is sampled at its time
            if self.mode == "pingpong":
                t = t if t <= track.period else 2 * track.period - t
            return t / ft
        if self.mode == "pingpong":
            half = self._period(track) / 2
            t = t if t <= half else 2 * half - t
        u = t / ft
        r = round(u)
        return float(r) if abs(u - r) < _SNAP else u

    # -- controls ------------------------------------------------------------------------

    def advance(self, dt: float) -> None:
        """Move playback by ``dt`` seconds of caller time (times ``speed``)."""
        if self._leave_rest_on_advance:
            self._leave_rest_on_advance = False
            self.at_rest = False
            return
        if self.at_rest:
            return
        step = float(dt) * self.speed
        period = self._period(self.track)
        if self.mode != "once" and period > 0 and not 0.0 <= self.time + step < period:
            self.epoch += 1
        self.time = self._wrap(self.track, self.time + step)
        if self._fade is not None:
            src, src_time, elapsed, length = self._fade
            elapsed += abs(float(dt))
            if src is not None:
                src_time = self._wrap(self.tracks[src], src_time + step)
            self._fade = None if elapsed >= length else (src, src_time, elapsed, length)

    def next_frame(self) -> None:
        """Step forward to the next whole frame (wrapping or stopping as the mode says)."""
        self.at_rest = self._leave_rest_on_advance = False
        ft = self.track.frame_time
        if ft <= 0:
            return
        before = self.time
        if self.track.keyed:  # one frame time on, as a caller-stepped mixer would
            n = self.time / ft
            r = round(n)  # on the frame grid: the next grid time (no drift over many steps)
            self.time = self._wrap(self.track, (r + 1) * ft if abs(n - r) < _SNAP
                                   else self.time + ft)
        else:
            self._step_frame(ft)
        if self.time < before:
            self.epoch += 1

    def _step_frame(self, ft: float) -> None:
        if self.mode == "pingpong":
            self.time = self._wrap(self.track, (math.floor(self.time / ft + _SNAP) + 1) * ft)
        else:
            self.time = self._wrap(self.track, (math.floor(self.frame + _SNAP) + 1) * ft)

    def rewind(self) -> None:
        """Go to the first frame of the current animation (and leave the rest pose)."""
        self.time = 0.0
        self.at_rest = self._leave_rest_on_advance = False
        self._fade = None
        self.epoch += 1

    def rest_pose(self) -> None:
        """Hold the rest pose until :meth:`play` (or rewind, next_frame, switch)."""
        self.at_rest = True
        self._leave_rest_on_advance = False
        self._fade = None
        self.epoch += 1

    def play(self) -> None:
        """Leave the rest pose, carrying on from where playback was."""
        self.at_rest = self._leave_rest_on_advance = False

    def switch(self, index: int, crossfade: float = 0.0) -> None:
        """Change to animation ``index``, starting at its first frame.

        ``crossfade == 0``: the seed's way, through the rest pose (rest until the
        next :meth:`advance`). ``crossfade > 0``: blend from the current pose
        into the new animation over that many seconds of caller time.
        """
        if not 0 <= index < len(self.motions):
            raise ValueError(f"index: expected 0..{len(self.motions) - 1}, got {index}")
        if crossfade < 0:
            raise ValueError(f"crossfade: must be >= 0, got {crossfade}")
        if crossfade > 0:
            src = None if self.at_rest else self.index
            self._fade = (src, self.time, 0.0, float(crossfade))
            self.at_rest = self._leave_rest_on_advance = False
        else:
            self._fade = None
            self.at_rest = True
            self._leave_rest_on_advance = True
        self.index = index
        self.time = 0.0
        self.epoch += 1

    def next_animation(self, crossfade: float = 0.0) -> None:
        """Switch to the next animation in the list (wrapping)."""
        self.switch((self.index + 1) % len(self.motions), crossfade)

    # -- the pose ------------------------------------------------------------------------

    def _position_in(self, track: Track, t: float) -> float:
        pos = self._position(track, t)
        return float(math.floor(pos)) if not self.interpolate else pos

    def state_key(self) -> tuple:
        """Hashable playback state: equal keys mean the same pose (for pose caches)."""
        return (self.index, self.time, self.at_rest, self._fade, self.root_motion,
                self.interpolate, self.mode)

    def sample_frames(self) -> tuple[int, int, float] | None:
        """``(f0, f1, weight)`` of the current track when the pose is a plain sample
        of it (:func:`~engine.animation.track.frame_pair`); None at rest or while
        crossfading. Lets many players be posed together
        (:func:`~engine.animation.track.compose_poses`)."""
        tr = self.track
        if self.at_rest or self._fade is not None or tr.num_frames == 0 or tr.keyed:
            return None
        return frame_pair(self._position_in(tr, self.time), tr.num_frames, self.mode == "loop")

    def blend_weight(self) -> float:
        """Weight of the new animation in a crossfade (1 when not fading)."""
        if self._fade is None:
            return 1.0
        return min(self._fade[2] / self._fade[3], 1.0)

    def _local(self, src: int | None, t: float) -> LocalPose:
        if src is None:
            return self.track.rest_local
        tr = self.tracks[src]
        if tr.keyed:
            return tr.at_time(self._clip_time(tr, t), self.root_motion)
        return tr.sample(self._position_in(tr, t), self.root_motion, self.mode == "loop")

    def _clip_time(self, tr: Track, t: float) -> float:
        """The clip time a keyed track plays at playback time ``t``."""
        if self.mode == "pingpong":
            t = t if t <= tr.period else 2 * tr.period - t
        if not self.interpolate:
            t = math.floor(t / tr.frame_time + _SNAP) * tr.frame_time
        return tr.origin + t

    def morph_weights(self, mesh: int = 0) -> np.ndarray | None:
        """(T,) float64 the morph target weights of the asset's mesh ``mesh`` in the
        current pose, where the current clip animates them (else None: the mesh's
        defaults hold). A frame clip is read at its frame's time."""
        tr = self.track
        if self.at_rest or tr.clip is None:
            return None
        t = (self._clip_time(tr, self.time) if tr.keyed
             else tr.origin + self._position_in(tr, self.time) * tr.frame_time)
        return sample(tr.clip, tr.bones, t).weights.get(mesh)

    def local_pose(self) -> LocalPose:
        """Current local pose: (J, 4) float64 quaternions ``(w, x, y, z)``, (J, 3)
        translations and (J, 3) scales (None for motions without scale channels)."""
        if self.at_rest:
            return self.track.rest_local
        q, t, s = self._local(self.index, self.time)
        if self._fade is not None:
            src, src_time, _, _ = self._fade
            q0, t0, s0 = self._local(src, src_time)
            w = self.blend_weight()
            q = quat.slerp(q0, q, w)
            t = t0 + w * (t - t0)
            if s is not None or s0 is not None:
                one = np.ones_like(t)
                s_a = one if s0 is None else s0
                s = s_a + w * ((one if s is None else s) - s_a)
        return q, t, s

    def world_matrices(self) -> np.ndarray:
        """(J, 4, 4) float64 world matrices W of the skeleton's joints in the current
        pose (file units)."""
        if self.at_rest:
            return self.track.joint_rest_world
        return self.track.skeleton.world_from_local(*self.local_pose())

    def skin_matrices(self) -> np.ndarray:
        """(P, 4, 4) float64 ``W · W_rest^-1`` (a skin: ``W[skin_joints] · inverse_bind``):
        the absolute skinning matrices before G."""
        if self.at_rest:
            return np.broadcast_to(np.eye(4), (self.num_joints, 4, 4))
        return self.track.palette(self.world_matrices())
