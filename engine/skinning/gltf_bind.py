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


def retarget_motion(asset: GltfAsset, motion: Motion) -> Motion:
    """A BVH motion driving ``asset``'s skin: a flat motion as :func:`gltf_motion` makes,
    one frame per BVH frame.

    Method: joints are matched by normalised name (letter case, ``mixamorig:``-style
    prefixes and ``_ - . space`` ignored). Each matched glTF node turns, in world space,
    by its BVH joint's rotation relative to the BVH rest pose,
    ``dR = R_bvh(t) R_bvh_rest^-1``, about its own rest position carried along by its
    parent: ``D_n(t) = [dR, p_n(t) - dR p_n_rest]`` with ``p_n(t) = D_parent(t) p_n_rest``,
    and ``W_n(t) = D_n(t) W_rest_n``. Unmatched nodes move with their parent. The root's
    displacement from the BVH rest is scaled by the ratio of the two skeletons' sizes
    (the largest extent of the matched joints at rest: the height, standing).
    The glTF keeps its own bone lengths and its rest pose's scale.

    Where it stops: both rest poses must face the same way in the same axes (a T pose
    against an A pose shows as that difference in every frame); different proportions
    slide the feet (the root displacement is only scaled); glTF joints with no BVH match
    do not move on their own; BVH joints with no match are dropped.

    Raises:
        ValueError: fewer than two joints match.
    """
    from engine.animation.binding import normalise_name
    from engine.animation.pose import rest_world_matrices, world_matrices

    by_name = {normalise_name(n): j for j, n in enumerate(motion.joint_names)}
    joint_nodes = sorted(set(int(n) for n in asset.palette_nodes))
    match = {n: by_name[normalise_name(asset.node_names[n])] for n in range(asset.num_nodes)
             if normalise_name(asset.node_names[n]) in by_name}
    if len([n for n in match if n in joint_nodes]) < 2:
        raise ValueError(f"{asset.source}: fewer than two skin joints match a joint of "
                         f"{motion.source} by name")
    rest_bvh = rest_world_matrices(motion)
    world_bvh = world_matrices(motion)  # (F, J, 4, 4)
    rest_g = asset.world_matrices()  # (N, 4, 4) rest world, with any scale
    p_rest = rest_g[:, :3, 3]
    # root displacement scale: the matched joints' extents (the height, for a standing
    # skeleton)
    mg = np.array([p_rest[n] for n in match])
    mb = np.array([rest_bvh[j, :3, 3] for j in match.values()])
    h_g, h_b = float(np.ptp(mg, axis=0).max()), float(np.ptp(mb, axis=0).max())
    scale = h_g / h_b if h_b > 1e-12 and h_g > 1e-12 else 1.0
    roots = [n for n in asset.node_order.tolist()
             if n in match and not _has_matched_ancestor(asset, n, match)]
    f = motion.num_frames
    rb = rest_bvh[:, :3, :3]
    d = np.tile(np.eye(4), (f, asset.num_nodes, 1, 1))
    for n in asset.node_order.tolist():
        parent = int(asset.node_parents[n])
        dp = d[:, parent] if parent >= 0 else np.tile(np.eye(4), (f, 1, 1))
        pos = dp[:, :3, :3] @ p_rest[n] + dp[:, :3, 3]  # carried by the parent
        if n in match:
            j = match[n]
            dr = world_bvh[:, j, :3, :3] @ rb[j].T
            if n in roots:
                pos = pos + scale * (world_bvh[:, j, :3, 3] - rest_bvh[j, :3, 3])
            d[:, n, :3, :3] = dr
            d[:, n, :3, 3] = pos - dr @ p_rest[n]
        else:
            d[:, n] = dp
            d[:, n, :3, 3] = dp[:, :3, 3]
    nodes = asset.palette_nodes
    mats = d[:, nodes] @ (rest_g[nodes] @ asset.inverse_bind)[None]
    rigid, scaled = rigid_part(mats)
    if scaled:
        warnings.warn(f"{asset.source}: joint matrices with scale; the retargeted motion "
                      "keeps their rotation and translation only", LoadWarning, stacklevel=2)
    p = nodes.shape[0]
    frames = np.empty((f, p, 6))
    frames[..., :3] = rigid[..., :3, 3]
    frames[..., 3:] = euler_zyx_degrees(rigid[..., :3, :3])
    return Motion(
        joint_names=[f"{asset.palette_names[k]}#{k}" for k in range(p)],
        parents=np.full(p, -1, np.int32), offsets=np.zeros((p, 3)), channels=[_CHANNELS] * p,
        channel_start=np.arange(p, dtype=np.int64) * 6, frame_time=motion.frame_time,
        frames=frames.reshape(f, p * 6), source=f"{motion.source} on {asset.source}")


def _has_matched_ancestor(asset: GltfAsset, n: int, match: dict[int, int]) -> bool:
    p = int(asset.node_parents[n])
    while p >= 0:
        if p in match:
            return True
        p = int(asset.node_parents[p])
    return False
