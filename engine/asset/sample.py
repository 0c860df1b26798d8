"""Sampling a :class:`~engine.asset.Clip` on its :class:`~engine.asset.Skeleton`.

One sampler for every format (three.js's ``Interpolant`` family), as the glTF 2.0
specification defines it (Appendix C):

* time is absolute and clamped to each track's keys (before the first key the
  first value, after the last the last);
* ``STEP``: the value of the key at or before ``t``;
* ``LINEAR``: ``(1 - u) v_k + u v_k+1``; rotations are slerped along the shorter arc;
* ``CUBICSPLINE``: the Hermite spline of the values and their in/out tangents,
  the tangents scaled by the key interval;
* rotations are normalised *after* interpolating, the keys slerped as the file
  writes them (as three.js does; a float file's keys are unit to ~1e-4 at worst);
* a property no track animates keeps the skeleton's rest value.

Vectorised: ``t`` may be a scalar (results (J, C)) or an array of n times
(results (n, J, C)). Tracks that share key times, path and interpolation (every
track of a BVH clip) are stacked once per clip and sampled in one pass.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field

import numpy as np

from engine.asset import Clip, JointTrack, Skeleton, quat
from engine.asset.hierarchy import trs_matrices

__all__ = ["LocalPose", "sample", "sample_track", "skin_matrices", "world_matrices"]


@dataclass(frozen=True, eq=False)
class LocalPose:
    """A skeleton's local transforms at one time, or at n times.

    Attributes:
        translation: (J, 3) or (n, J, 3) float64.
        rotation: (J, 4) or (n, J, 4) float64 unit quaternions ``(w, x, y, z)``.
        scale: (J, 3) or (n, J, 3) float64.
        weights: mesh index -> (T,) or (n, T) float64 morph target weights, for the
            meshes a ``"weights"`` track animates.
    """

    translation: np.ndarray
    rotation: np.ndarray
    scale: np.ndarray
    weights: dict[int, np.ndarray] = field(default_factory=dict)

    def matrices(self) -> np.ndarray:
        """(..., J, 4, 4) local matrices ``T · R · S``."""
        return trs_matrices(self.translation, self.rotation, self.scale)


def _segments(times: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Key index k (..., ) with ``times[k] <= t' <= times[k+1]``, the weight u in [0, 1]
    and the key interval, for ``t'`` = ``t`` clamped to the keys (K >= 2)."""
    tc = np.clip(t, times[0], times[-1])
    k = np.clip(np.searchsorted(times, tc, side="right") - 1, 0, times.shape[0] - 2)
    t0 = times[k]
    dt = times[k + 1] - t0
    u = (tc - t0) / dt
    return k, u, dt


def _interpolate(path: str, interpolation: str, times: np.ndarray, values: np.ndarray,
                 t: np.ndarray) -> np.ndarray:
    """(n, *values.shape[1:]) the track(s) ``values`` (K, ...) at times ``t`` (n,);
    for CUBICSPLINE ``values`` is (K, 3, ...). Rotations are not yet normalised."""
    cubic = interpolation == "CUBICSPLINE"
    if times.shape[0] == 1:
        v = values[0, 1] if cubic else values[0]
        return np.broadcast_to(v, t.shape + v.shape).copy()
    k, u, dt = _segments(times, t)
    tail = (1,) * (values.ndim - (2 if cubic else 1))
    u = u.reshape(u.shape + tail)
    if interpolation == "STEP":
        return values[k + (u >= 1.0).reshape(k.shape)]  # the last key at (and after) the end
    if cubic:
        dt = dt.reshape(dt.shape + tail)
        p0, m0 = values[k, 1], values[k, 2] * dt
        p1, m1 = values[k + 1, 1], values[k + 1, 0] * dt
        u2 = u * u
        u3 = u2 * u
        return ((2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * m0
                + (-2 * u3 + 3 * u2) * p1 + (u3 - u2) * m1)
    v0, v1 = values[k], values[k + 1]
    if path == "rotation":
        return quat.slerp(v0, v1, u[..., 0])
    return (1.0 - u) * v0 + u * v1


def sample_track(track: JointTrack, t: float | np.ndarray) -> np.ndarray:
    """One track's value at time(s) ``t``: (C,) for a scalar, (n, C) for (n,) times
    (rotations normalised)."""
    ts = np.asarray(t, np.float64)
    v = _interpolate(track.path, track.interpolation, track.times, track.values,
                     np.atleast_1d(ts))
    if track.path == "rotation":
        v = quat.normalize(v)
    return v[0] if ts.ndim == 0 else v


@dataclass(frozen=True, eq=False)
class _Group:
    """Tracks of one path and interpolation over the same key times, stacked."""

    path: str
    interpolation: str
    joints: np.ndarray  # (G,)
    times: np.ndarray  # (K,)
    values: np.ndarray  # (K, G, C) or (K, 3, G, C)


def _groups(clip: Clip) -> tuple[_Group, ...]:
    by_key: dict[tuple, list[JointTrack]] = {}
    for tr in clip.tracks:
        if tr.path == "weights":
            key: tuple = (tr.path, tr.interpolation, id(tr))  # one mesh's width: alone
        else:
            key = (tr.path, tr.interpolation, tr.times.shape[0], tr.times.tobytes())
        by_key.setdefault(key, []).append(tr)
    out = []
    for (path, interpolation, *_), trs in by_key.items():
        axis = 2 if interpolation == "CUBICSPLINE" else 1
        values = np.stack([tr.values for tr in trs], axis=axis)
        values.flags.writeable = False
        out.append(_Group(path, interpolation, np.array([tr.joint for tr in trs], np.int64),
                          trs[0].times, values))
    return tuple(out)


# A clip is immutable (frozen, read-only arrays): its stacked groups cannot go stale.
_GROUPS: weakref.WeakKeyDictionary[Clip, tuple[_Group, ...]] = weakref.WeakKeyDictionary()


def clip_groups(clip: Clip) -> tuple[_Group, ...]:
    """The clip's tracks stacked by (path, interpolation, key times), built once."""
    groups = _GROUPS.get(clip)
    if groups is None:
        groups = _GROUPS[clip] = _groups(clip)
    return groups


def sample(clip: Clip, skeleton: Skeleton, t: float | np.ndarray) -> LocalPose:
    """The local pose of ``skeleton`` played by ``clip`` at absolute time(s) ``t``.

    Args:
        clip: the clip (its tracks index ``skeleton``'s joints).
        skeleton: the skeleton it animates; untracked properties keep its rest values.
        t: seconds, a scalar or (n,) array (not shifted: a clip starting at 2 s
            plays its first key at ``t = 2``).
    """
    ts = np.asarray(t, np.float64)
    times = np.atleast_1d(ts)
    if times.ndim != 1:
        raise ValueError(f"t: expected a scalar or (n,) times, got shape {ts.shape}")
    n, nj = times.shape[0], skeleton.num_joints
    out = {"translation": np.broadcast_to(skeleton.translation, (n, nj, 3)).copy(),
           "rotation": np.broadcast_to(skeleton.rotation, (n, nj, 4)).copy(),
           "scale": np.broadcast_to(skeleton.scale, (n, nj, 3)).copy()}
    weights: dict[int, np.ndarray] = {}
    for g in clip_groups(clip):
        v = _interpolate(g.path, g.interpolation, g.times, g.values, times)  # (n, G, C)
        if g.path == "weights":
            weights[int(g.joints[0])] = v[:, 0]
            continue
        if g.path == "rotation":
            v = quat.normalize(v)
        out[g.path][:, g.joints] = v
    if ts.ndim == 0:
        return LocalPose(out["translation"][0], out["rotation"][0], out["scale"][0],
                         {m: w[0] for m, w in weights.items()})
    return LocalPose(out["translation"], out["rotation"], out["scale"], weights)


def world_matrices(skeleton: Skeleton, pose: LocalPose | None = None,
                   G: np.ndarray | None = None) -> np.ndarray:
    """(..., J, 4, 4) world matrices ``G · W`` of a local pose (default: the rest pose),
    parents first, one batched product per tree level."""
    plan = skeleton.hierarchy
    if pose is None:
        return plan.world_from_local(skeleton.rotation, skeleton.translation, skeleton.scale, G)
    return plan.world_from_local(pose.rotation, pose.translation, pose.scale, G)


def skin_matrices(skeleton: Skeleton, skin_joints: np.ndarray, inverse_bind: np.ndarray,
                  pose: LocalPose | None = None, G: np.ndarray | None = None) -> np.ndarray:
    """(..., P, 4, 4) the palette ``G · W[skin_joints] · inverse_bind`` of a skin."""
    world = world_matrices(skeleton, pose, G)
    return np.matmul(world[..., np.asarray(skin_joints), :, :], inverse_bind)
