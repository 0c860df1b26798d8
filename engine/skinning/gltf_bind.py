"""A glTF skin as the engine's character: a weighted layout and a motion that poses it.

The engine poses a character from a BVH-like :class:`~engine.formats.motion.Motion`
and skins with ``S_j = G W_j W_rest_j^-1``. A glTF skin wants
``S_k = G W[node_k] IBM_k`` per palette entry k (a joint of a skin, or a mesh node).
:func:`gltf_motion` makes a *flat* motion: one root joint per palette entry, OFFSETs
zero (so ``W_rest = I``), whose six channels per frame are the rigid transform
``W[node_k](t) IBM_k`` sampled from the clip at ``fps``. Its world matrices are then
exactly the glTF joint matrices at the sample times, and the engine interpolates
between samples as it does between BVH frames (slerp), so LINEAR clips play as
written and STEP and CUBICSPLINE ones as sampled at ``fps``.

Limits: a joint matrix with scale (a scaled armature whose inverse bind matrices do
not cancel it, or a scale animation) loses its scale here, with one warning; the
baked path (``gpuskin bake``) keeps it.

"""

from __future__ import annotations

import warnings

import numpy as np

from engine.formats.errors import LoadWarning
from engine.formats.gltf import Clip, GltfAsset
from engine.formats.motion import Motion
from engine.skinning.weighted import WeightedLayout, build_weighted_layout

_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")


def euler_zyx_degrees(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations -> (..., 3) degrees (z, y, x) with ``R = Rz(z) Ry(y) Rx(x)``."""
    r = np.asarray(r, np.float64)
    sy = np.clip(-r[..., 2, 0], -1.0, 1.0)
    y = np.arcsin(sy)
    lock = np.abs(sy) > 1.0 - 1e-12
    z = np.where(lock, np.arctan2(-r[..., 0, 1], r[..., 1, 1]), np.arctan2(r[..., 1, 0],
                                                                             r[..., 0, 0]))
    x = np.where(lock, 0.0, np.arctan2(r[..., 2, 1], r[..., 2, 2]))
    return np.degrees(np.stack([z, y, x], -1))


def rigid_part(m: np.ndarray) -> tuple[np.ndarray, bool]:
    """(..., 4, 4) -> (the nearest rotation with the same translation, whether any had
    scale or shear above 1e-4)."""
    r = np.asarray(m, np.float64)[..., :3, :3]
    u, s, vt = np.linalg.svd(r)
    rot = u @ vt
    flip = np.linalg.det(rot) < 0
    if flip.any():
        u[flip, :, -1] *= -1
        rot = u @ vt
    out = np.array(m, np.float64, copy=True)
    out[..., :3, :3] = rot
    return out, bool(np.any(np.abs(s - 1.0) > 1e-4))


def gltf_motion(asset: GltfAsset, clip: Clip | None = None, fps: float = 30.0) -> Motion:
    """A flat :class:`Motion` whose world matrices are ``asset``'s joint matrices sampled
    from ``clip`` (default: its first, or the rest pose) every ``1 / fps`` seconds."""
    if not fps > 0:
        raise ValueError(f"fps: must be > 0, got {fps}")
    if clip is None and asset.clips:
        clip = asset.clips[0]
    if clip is None:
        times = np.zeros(1)
    else:
        n = max(int(np.floor(clip.duration * fps + 1e-9)) + 1, 1)
        times = clip.start + np.arange(n) / fps
        if times[-1] < clip.end - 1e-9:
            times = np.append(times, clip.end)  # end on the last key
    p = asset.palette_nodes.shape[0]
    mats = np.stack([asset.skin_matrices(clip, float(t)) for t in times]) if p else np.zeros(
        (len(times), 0, 4, 4))
    rigid, scaled = rigid_part(mats)
    if scaled:
        warnings.warn(f"{asset.source}: joint matrices with scale; the scene plays their "
                      "rotation and translation only (gpuskin bake keeps the scale)",
                      LoadWarning, stacklevel=2)
    frames = np.empty((len(times), p, 6))
    frames[..., :3] = rigid[..., :3, 3]
    frames[..., 3:] = euler_zyx_degrees(rigid[..., :3, :3])
    names = [f"{asset.palette_names[k]}" if asset.palette_names.count(asset.palette_names[k])
             == 1 else f"{asset.palette_names[k]}#{k}" for k in range(p)]
    return Motion(
        joint_names=names,
        parents=np.full(p, -1, np.int32),
        offsets=np.zeros((p, 3)),
        channels=[_CHANNELS] * p,
        channel_start=np.arange(p, dtype=np.int64) * 6,
        frame_time=1.0 / fps,
        frames=frames.reshape(len(times), p * 6),
        source=asset.source if clip is None else f"{asset.source}#{clip.name}",
    )


def gltf_layout(asset: GltfAsset, skin: str = "smooth") -> WeightedLayout:
    """The :class:`WeightedLayout` of ``asset``'s meshes on its palette entries
    (``skin="rigid"``: each vertex on its heaviest influence alone)."""
    j, w = asset.joints, asset.weights
    if skin == "rigid":
        top = np.argmax(w, axis=1)
        j = j[np.arange(len(j)), top][:, None]
        w = np.ones((len(j), 1), np.float32)
    return build_weighted_layout(asset.model, j, w, asset.palette_nodes.shape[0],
                                 max_influences=8 if j.shape[1] > 4 else 4)
