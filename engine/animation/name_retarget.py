"""A BVH motion onto another skeleton (a glTF skin's): :func:`retarget_onto` picks the
general retargeting (:mod:`engine.animation.retarget`) for two humanoids and the match by
joint name below for other pairs.

The match by name is the simple method gpuskin has always used for
``view character.gltf walk.bvh``, now producing a :class:`~engine.asset.Clip` of the
target skeleton (local rotation and translation tracks, one key per BVH frame) that
plays like any other clip.

Method: joints are matched by normalised name (letter case, ``mixamorig:``-style
prefixes and ``_ - . space`` ignored). Each matched target joint turns, in world
space, by its BVH joint's rotation relative to the BVH rest pose,
``dR = R_bvh(t) R_bvh_rest^-1``, about its own rest position carried along by its
parent: ``D_n(t) = [dR, p_n(t) - dR p_n_rest]`` with ``p_n(t) = D_parent(t) p_n_rest``,
and ``W_n(t) = D_n(t) W_rest_n``. Unmatched joints move with their parent. The
root's displacement from the BVH rest is scaled by the ratio of the two skeletons'
sizes (the largest extent of the matched joints at rest: the height, standing).
The target keeps its own bone lengths and its rest pose's scale.

Where it stops: both rest poses must face the same way in the same axes (a T pose
against an A pose shows as that difference in every frame); different proportions
slide the feet (the root displacement is only scaled); target joints with no BVH
match do not move on their own; BVH joints with no match are dropped; a parent
with a non-uniform rest scale turns its children's local frames by a shear that
TRS cannot hold (the nearest rotation is kept).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from engine.animation.binding import normalise_name
from engine.animation.pose import rest_world_matrices, world_matrices
from engine.asset import Clip, JointTrack, Skeleton, quat
from engine.asset.sample import world_matrices as skeleton_world
from engine.formats.motion import Motion

__all__ = ["retarget_by_name", "retarget_onto"]


def retarget_by_name(target: Skeleton, skin_joints: np.ndarray, motion: Motion,
                     skeleton: int = 0) -> Clip:
    """The clip that plays ``motion`` on ``target`` (see the module note).

    Args:
        target: the skeleton to drive (rest pose = its rest TRS).
        skin_joints: its joints that a skin follows (at least two must match).
        motion: the BVH motion.
        skeleton: the index of ``target`` in its asset (the clip's ``skeleton``).

    Raises:
        ValueError: fewer than two skin joints match a BVH joint by name.
    """
    by_name = {normalise_name(n): j for j, n in enumerate(motion.joint_names)}
    names = [n.rsplit("#", 1)[0] if "#" in n else n for n in target.names]
    match = {n: by_name[normalise_name(names[n])] for n in range(target.num_joints)
             if normalise_name(names[n]) in by_name}
    joint_set = set(int(j) for j in np.asarray(skin_joints).tolist())
    if len([n for n in match if n in joint_set]) < 2:
        raise ValueError(f"{target.source}: fewer than two skin joints match a joint of "
                         f"{motion.source} by name")
    rest_bvh = rest_world_matrices(motion)
    world_bvh = world_matrices(motion)  # (F, J, 4, 4)
    rest_g = skeleton_world(target)  # (N, 4, 4) rest world, with any scale
    p_rest = rest_g[:, :3, 3]
    mg = np.array([p_rest[n] for n in match])
    mb = np.array([rest_bvh[j, :3, 3] for j in match.values()])
    h_g, h_b = float(np.ptp(mg, axis=0).max()), float(np.ptp(mb, axis=0).max())
    scale = h_g / h_b if h_b > 1e-12 and h_g > 1e-12 else 1.0
    parents = target.parents.tolist()

    def matched_ancestor(n: int) -> bool:
        p = parents[n]
        while p >= 0:
            if p in match:
                return True
            p = parents[p]
        return False

    f = motion.num_frames
    nn = target.num_joints
    rb = rest_bvh[:, :3, :3]
    d = np.tile(np.eye(4), (f, nn, 1, 1))
    for n in range(nn):  # parents first
        parent = parents[n]
        dp = d[:, parent] if parent >= 0 else np.tile(np.eye(4), (f, 1, 1))
        pos = dp[:, :3, :3] @ p_rest[n] + dp[:, :3, 3]  # carried by the parent
        if n in match:
            j = match[n]
            dr = world_bvh[:, j, :3, :3] @ rb[j].T
            if not matched_ancestor(n):
                pos = pos + scale * (world_bvh[:, j, :3, 3] - rest_bvh[j, :3, 3])
            d[:, n, :3, :3] = dr
            d[:, n, :3, 3] = pos - dr @ p_rest[n]
        else:
            d[:, n] = dp
            d[:, n, :3, 3] = dp[:, :3, 3]
    world = d @ rest_g[None]  # (F, N, 4, 4)
    par = np.asarray(target.parents, np.int64)
    local = world.copy()
    has = par >= 0
    local[:, has] = np.linalg.solve(world[:, par[has]], world[:, has])
    # T · R · S with the rest scale kept: the rotation is the local 3x3 over the scale
    a = local[..., :3, :3] / np.where(target.scale != 0.0, target.scale, 1.0)[None, :, None, :]
    u, _, vt = np.linalg.svd(a)
    r = u @ vt
    times = np.arange(f, dtype=np.float64) * motion.frame_time
    tracks = []
    rot = quat.from_matrices(r)
    for n in sorted(match):  # an unmatched joint keeps its rest local transform
        tracks.append(JointTrack(n, "rotation", "LINEAR", times, rot[:, n]))
        tracks.append(JointTrack(n, "translation", "LINEAR", times, local[:, n, :3, 3]))
    return Clip(name=f"{motion.source} on {target.source}", skeleton=skeleton,
                tracks=tuple(tracks), start=0.0, end=motion.duration,
                frame_time=motion.frame_time)



def retarget_onto(target: Skeleton, skin_joints: np.ndarray, motion: Motion, *,
                  skeleton: int = 0, meters_per_unit: float | None = None,
                  map_path: str | None = None) -> tuple[Clip, Any | None]:
    """The clip that plays ``motion`` on ``target``, and the retargeting's record.

    Two humanoids (both skeletons have the roles of :data:`engine.animation.rigs.REQUIRED`,
    by rig presets or by their shape) are retargeted by
    :func:`engine.animation.retarget.retarget` (rest-pose correction, root motion by leg
    lengths); its :class:`~engine.animation.retarget.Retargeted` comes back for
    ``check``'s figures (:func:`engine.animation.retarget.remember`). Other pairs are
    matched by name (:func:`retarget_by_name`; the record is None).
    """
    from engine.animation import retarget as rt

    src = rt.posed_from_motion(motion)
    src_roles, tgt_roles = rt.roles_for(src.skeleton, target, map_path)  # ``map_path``: a
    if map_path is None and (src_roles.missing() or tgt_roles.missing()):  # mapping file
        return retarget_by_name(target, skin_joints, motion, skeleton), None
    res = rt.retarget(src, target, src_roles=src_roles, tgt_roles=tgt_roles,
                      target_metres=meters_per_unit)
    times = np.arange(res.rotations.shape[0], dtype=np.float64) * motion.frame_time
    tracks = []
    for j in range(target.num_joints):
        tracks.append(JointTrack(j, "rotation", "LINEAR", times, res.rotations[:, j]))
        tracks.append(JointTrack(j, "translation", "LINEAR", times, res.translations[:, j]))
    return Clip(name=f"{motion.source} on {target.source}", skeleton=skeleton,
                tracks=tuple(tracks), start=0.0, end=float(times[-1]) if times.size else 0.0,
                frame_time=motion.frame_time), res
