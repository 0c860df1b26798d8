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

Scale: where a joint matrix has scale (a scaled armature whose inverse bind matrices
do not cancel it, or a scale animation), every palette entry k becomes two joints,
a root ``k`` with nine channels (position, rotation and ``Xscale Yscale Zscale``)
and a child ``P + k`` with three rotation channels that the vertices follow. Their
world matrix is ``[U Σ V^T | t]``: the joint matrix's 3x3 part ``A = U Σ V^T`` as a
singular value decomposition with ``U``, ``V`` rotations and ``Σ`` the scales (one
negative for a mirror), so any affine joint matrix, shear included, is posed exactly
at the sample times. The decomposition is made continuous from sample to sample
(``V``'s axes matched to the previous sample's, kept where the scale is uniform), so
between samples the scales are interpolated linearly and the rotations slerped.
:func:`palette_joints` says which motion joint each palette entry follows.
Normals: linear blend turns them by the blended 3x3 (renormalised), exact for a
rotation times a uniform scale; under a non-uniform scale the inverse transpose
would be exact, and the blended 3x3 is an approximation of it (``bake`` skins the
same way).

"""

from __future__ import annotations

import numpy as np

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


_SCALE_CHANNELS = _CHANNELS + ("Xscale", "Yscale", "Zscale")
_AXES_CHANNELS = _CHANNELS[3:]

# The six orderings of three axes, for matching a sample's scale axes to the previous one's.
_PERMS = np.array([[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]])


def has_scale(mats: np.ndarray) -> bool:
    """Whether any (..., 4, 4) matrix has scale or shear above 1e-4."""
    return rigid_part(mats)[1]


def scale_decomposition(mats: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(F, P, 4, 4) affine matrices (F samples of P entries) -> ``U`` (F, P, 3, 3),
    ``Σ`` (F, P, 3), ``Vt`` (F, P, 3, 3) with ``A = U diag(Σ) Vt`` for the 3x3 part ``A``,
    ``U`` and ``Vt`` rotations (det +1; a mirror is one negative ``Σ``).

    Continuous along the samples: each sample's singular triples are ordered and signed
    to best match the previous sample's ``Vt`` (the identity before the first); a
    uniform scale (``Σ`` equal to 1e-7) keeps the previous ``Vt``.
    """
    a = np.asarray(mats, np.float64)[..., :3, :3]
    f, p = a.shape[:2]
    u_out, s_out, vt_out = np.empty((f, p, 3, 3)), np.empty((f, p, 3)), np.empty((f, p, 3, 3))
    prev = np.broadcast_to(np.eye(3), (p, 3, 3)).copy()
    rows = np.arange(p)[:, None]
    for k in range(f):
        u, s, vt = np.linalg.svd(a[k])  # (P, 3, 3), (P, 3), (P, 3, 3)
        # order and sign the triples to follow the previous sample's axes
        dots = np.abs(np.einsum("pij,pkj->pik", prev, vt))  # |prev_i . vt_k|
        score = dots[:, np.arange(3), _PERMS].sum(-1)  # (P, 6)
        perm = _PERMS[np.argmax(score, axis=1)]  # (P, 3)
        vt = vt[rows, perm]
        u = np.take_along_axis(u, perm[:, None, :], axis=2)
        s = np.take_along_axis(s, perm, axis=1)
        sign = np.where(np.einsum("pij,pij->pi", prev, vt) < 0, -1.0, 1.0)
        vt *= sign[..., None]
        u *= sign[:, None, :]
        # rotations only: a reflection in Vt moves to its least matched axis (with U's
        # column, A unchanged); one left in U becomes a negative scale on that axis
        worst = np.argmin(np.abs(np.einsum("pij,pij->pi", prev, vt)), axis=1)
        flip = np.linalg.det(vt) < 0
        vt[flip, worst[flip]] *= -1.0
        u[flip, :, worst[flip]] *= -1.0
        mirror = np.linalg.det(u) < 0
        u[mirror, :, worst[mirror]] *= -1.0
        s[mirror, worst[mirror]] *= -1.0
        # a uniform scale has no axes of its own: keep the previous ones
        mag = np.abs(s)
        uniform = mag.max(1) - mag.min(1) <= 1e-7 * np.maximum(mag.max(1), 1e-300)
        if uniform.any():
            sc = np.cbrt(np.linalg.det(a[k][uniform]))  # signed
            vt[uniform] = prev[uniform]
            u[uniform] = a[k][uniform] @ np.swapaxes(prev[uniform], 1, 2) / sc[:, None, None]
            s[uniform] = sc[:, None]
        u_out[k], s_out[k], vt_out[k] = u, s, vt
        prev = vt
    return u_out, s_out, vt_out


def sample_times(clip: Clip | None, fps: float) -> np.ndarray:
    """The clip times :func:`gltf_motions` samples ``clip`` at (one a frame)."""
    return _sample_times(clip, fps)


def _sample_times(clip: Clip | None, fps: float) -> np.ndarray:
    if not fps > 0:
        raise ValueError(f"fps: must be > 0, got {fps}")
    if clip is None:
        return np.zeros(1)
    n = max(int(np.floor(clip.duration * fps + 1e-9)) + 1, 1)
    times = clip.start + np.arange(n) / fps
    if times[-1] < clip.end - 1e-9:
        times = np.append(times, clip.end)  # end on the last key
    return times


def _clip_matrices(asset: GltfAsset, clip: Clip | None, fps: float) -> np.ndarray:
    times = _sample_times(clip, fps)
    p = asset.palette_nodes.shape[0]
    if not p:
        return np.zeros((len(times), 0, 4, 4))
    return np.stack([asset.skin_matrices(clip, float(t)) for t in times])


def _entry_names(asset: GltfAsset) -> list[str]:
    names = asset.palette_names
    return [n if names.count(n) == 1 else f"{n}#{k}" for k, n in enumerate(names)]


def joint_motion(mats: np.ndarray, names: list[str], frame_time: float, source: str,
                 scaled: bool | None = None) -> Motion:
    """A :class:`Motion` whose joint :func:`palette_joints` world matrices are the (F, P,
    4, 4) ``mats``: P flat joints of six channels, or (``scaled``; default: where any
    matrix has scale) the two joints per entry of the module note."""
    f, p = mats.shape[:2]
    if scaled is None:
        scaled = has_scale(mats)
    if not scaled:
        rigid, _ = rigid_part(mats)
        frames = np.empty((f, p, 6))
        frames[..., :3] = rigid[..., :3, 3]
        frames[..., 3:] = euler_zyx_degrees(rigid[..., :3, :3])
        return Motion(joint_names=names, parents=np.full(p, -1, np.int32),
                      offsets=np.zeros((p, 3)), channels=[_CHANNELS] * p,
                      channel_start=np.arange(p, dtype=np.int64) * 6, frame_time=frame_time,
                      frames=frames.reshape(f, p * 6), source=source)
    u, sig, vt = scale_decomposition(mats)
    root = np.empty((f, p, 9))
    root[..., :3] = mats[..., :3, 3]
    root[..., 3:6] = euler_zyx_degrees(u)
    root[..., 6:] = sig
    child = euler_zyx_degrees(vt)  # (F, P, 3)
    return Motion(
        joint_names=[f"{n} scale" for n in names] + list(names),
        parents=np.r_[np.full(p, -1), np.arange(p)].astype(np.int32),
        offsets=np.zeros((2 * p, 3)),
        channels=[_SCALE_CHANNELS] * p + [_AXES_CHANNELS] * p,
        channel_start=np.r_[np.arange(p) * 9, 9 * p + np.arange(p) * 3].astype(np.int64),
        frame_time=frame_time,
        frames=np.concatenate([root.reshape(f, 9 * p), child.reshape(f, 3 * p)], axis=1),
        source=source)


def palette_joints(motion: Motion, num_entries: int) -> np.ndarray:
    """(P,) int64 the joint of a :func:`gltf_motion` / :func:`retarget_motion` motion
    whose world matrix is palette entry k's joint matrix: k, or ``P + k`` for a motion
    with scale (two joints per entry)."""
    offset = num_entries if motion.num_joints == 2 * num_entries and num_entries else 0
    return np.arange(num_entries, dtype=np.int64) + offset


def gltf_motions(asset: GltfAsset, fps: float = 30.0) -> list[Motion]:
    """:func:`gltf_motion` of every clip (the rest pose if there is none), all of one
    skeleton (two joints per entry for all where any clip has scale), so that one
    player plays them all."""
    clips: list[Clip | None] = list(asset.clips) or [None]
    mats = [_clip_matrices(asset, c, fps) for c in clips]
    scaled = any(has_scale(m) for m in mats)
    return [joint_motion(m, _entry_names(asset), 1.0 / fps,
                         asset.source if c is None else f"{asset.source}#{c.name}", scaled)
            for c, m in zip(clips, mats, strict=True)]


def gltf_motion(asset: GltfAsset, clip: Clip | None = None, fps: float = 30.0) -> Motion:
    """A :class:`Motion` whose :func:`palette_joints` world matrices are ``asset``'s joint
    matrices sampled from ``clip`` (default: its first, or the rest pose) every
    ``1 / fps`` seconds; flat, or two joints per entry where they have scale."""
    if clip is None and asset.clips:
        clip = asset.clips[0]
    mats = _clip_matrices(asset, clip, fps)
    return joint_motion(mats, _entry_names(asset), 1.0 / fps,
                        asset.source if clip is None else f"{asset.source}#{clip.name}")


def gltf_layout(asset: GltfAsset, skin: str = "smooth",
                motion: Motion | None = None) -> WeightedLayout:
    """The :class:`WeightedLayout` of ``asset``'s meshes on its palette entries
    (``skin="rigid"``: each vertex on its heaviest influence alone), or, given the
    ``motion`` that plays it, on that motion's joints (:func:`palette_joints`)."""
    j, w = asset.joints, asset.weights
    if skin == "rigid":
        top = np.argmax(w, axis=1)
        j = j[np.arange(len(j)), top][:, None]
        w = np.ones((len(j), 1), np.float32)
    p = asset.palette_nodes.shape[0]
    count = p
    if motion is not None:
        j = palette_joints(motion, p)[j].astype(np.int32)
        count = motion.num_joints
    return build_weighted_layout(asset.model, j, w, count,
                                 max_influences=8 if j.shape[1] > 4 else 4)


def retarget_motion(asset: GltfAsset, motion: Motion) -> Motion:
    """A BVH motion driving ``asset``'s skin: a flat motion as :func:`gltf_motion` makes,
    one frame per BVH frame.

    Two humanoids (both skeletons have the roles of
    :data:`engine.animation.rigs.REQUIRED`, by rig presets or by their shape) are
    retargeted by :func:`engine.animation.retarget.retarget` (rest-pose correction,
    root motion by leg lengths; its figures kept for ``check``,
    :func:`engine.animation.retarget.figures_of`). Other pairs are matched by name
    as below.

    By name: joints are matched by normalised name (letter case, ``mixamorig:``-style
    prefixes and ``_ - . space`` ignored). Each matched glTF node turns, in world space,
    by its BVH joint's rotation relative to the BVH rest pose,
    ``dR = R_bvh(t) R_bvh_rest^-1``, about its own rest position carried along by its
    parent: ``D_n(t) = [dR, p_n(t) - dR p_n_rest]`` with ``p_n(t) = D_parent(t) p_n_rest``,
    and ``W_n(t) = D_n(t) W_rest_n``. Unmatched nodes move with their parent. The root's
    displacement from the BVH rest is scaled by the ratio of the two skeletons' sizes
    (the largest extent of the matched joints at rest: the height, standing).
    The glTF keeps its own bone lengths and its rest pose's scale.

    The glTF's rest-pose scale (a scaled armature whose inverse bind matrices do not
    cancel it) is kept (two joints per entry, as in the module note).

    Where it stops: both rest poses must face the same way in the same axes (a T pose
    against an A pose shows as that difference in every frame); different proportions
    slide the feet (the root displacement is only scaled); glTF joints with no BVH match
    do not move on their own; BVH joints with no match are dropped.

    Raises:
        ValueError: fewer than two joints match.
    """
    humanoid = _humanoid_motion(asset, motion)
    if humanoid is not None:
        return humanoid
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
    # the scale is the rest pose's, the same whatever the BVH: every motion retargeted
    # onto one asset has one skeleton
    return joint_motion(mats, [f"{asset.palette_names[k]}#{k}" for k in range(nodes.shape[0])],
                        motion.frame_time, f"{motion.source} on {asset.source}",
                        scaled=has_scale(rest_g[nodes] @ asset.inverse_bind))


def _has_matched_ancestor(asset: GltfAsset, n: int, match: dict[int, int]) -> bool:
    p = int(asset.node_parents[n])
    while p >= 0:
        if p in match:
            return True
        p = int(asset.node_parents[p])
    return False


def _humanoid_motion(asset: GltfAsset, motion: Motion) -> Motion | None:
    """:func:`retarget_motion` for two humanoids, or None when either is none."""
    from engine.animation import retarget as rt
    from engine.animation import rigs
    from engine.formats.gltf import gltf_to_asset

    src = rt.posed_from_motion(motion)
    neutral = gltf_to_asset(asset)
    sk = neutral.skeletons[0]
    for skeleton in (src.skeleton, sk):
        _, pos = rt.rest_world(skeleton)
        if rigs.find_roles(skeleton.names, skeleton.parents, pos).missing():
            return None
    res = rt.retarget(src, sk, target_metres=neutral.meters_per_unit)
    world = sk.hierarchy.world_from_local(res.rotations, res.translations,
                                          np.broadcast_to(sk.scale, res.translations.shape))
    joint_of = np.empty(asset.num_nodes, np.int64)
    joint_of[np.asarray(asset.node_order, np.int64)] = np.arange(asset.num_nodes)
    nodes = asset.palette_nodes
    mats = world[:, joint_of[nodes]] @ asset.inverse_bind[None]
    rest_g = asset.world_matrices()
    out = joint_motion(mats, [f"{asset.palette_names[k]}#{k}" for k in range(nodes.shape[0])],
                       motion.frame_time, f"{motion.source} on {asset.source}",
                       scaled=has_scale(rest_g[nodes] @ asset.inverse_bind))
    rt.remember(out, res)
    return out
