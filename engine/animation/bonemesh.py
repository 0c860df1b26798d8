"""A mesh for any BVH on its own: one tapered capsule per bone, a ball per joint.

``gpuskin view walk.bvh`` (and ``render``, and a scene file's instance with no
model) plays the motion on this mesh through the same skinning path as any
segmented model: each joint
gets one OBJ group named exactly after it, holding a sphere at the joint and
a capsule from the joint to each child joint and End Site (thick at the
joint, thin at the child, like a bone), so the mesh binds by name with no
unbound group. Every piece is closed and wound outward. Sizes follow the
skeleton: the radius defaults to 2.5 % of the rest pose's largest extent.
"""

from __future__ import annotations

import numpy as np

from engine.animation.pose import rest_world_matrices
from engine.formats import meshkit as mk
from engine.formats.model import Material, Model
from engine.formats.motion import Motion

__all__ = ["MAX_JOINTS", "RADIUS_FRACTION", "bone_mesh"]

#: The most joints a bone mesh is built for (about 200 vertices each): past it a
#: skeleton is refused with one line rather than minutes of building capsules.
MAX_JOINTS = 4096

#: Radius as a fraction of the rest pose's largest bounding-box side.
RADIUS_FRACTION = 0.025

_MATERIALS = {
    "bone": Material("bone", ka=(0.18, 0.17, 0.15), kd=(0.82, 0.78, 0.70), ks=(0.25, 0.25, 0.25),
                     ns=40.0),
    "joint": Material("joint", ka=(0.05, 0.10, 0.18), kd=(0.20, 0.45, 0.80),
                      ks=(0.40, 0.40, 0.40), ns=60.0),
}


def _rest_points(motion: Motion) -> tuple[np.ndarray, list[list[np.ndarray]]]:
    """Rest positions of the joints (J, 3) and, per joint, its children's and End Sites'."""
    world = rest_world_matrices(motion)
    joints = world[:, :3, 3]
    tips: list[list[np.ndarray]] = [[] for _ in range(motion.num_joints)]
    for j, p in enumerate(np.asarray(motion.parents).tolist()):
        if p >= 0:
            tips[p].append(joints[j])
    ends = np.asarray(motion.end_site_offsets, dtype=np.float64).reshape(-1, 3)
    for p, off in zip(np.asarray(motion.end_site_parents).tolist(), ends, strict=True):
        tips[p].append(world[p, :3, :3] @ off + world[p, :3, 3])
    return joints, tips


def bone_mesh(motion: Motion, radius: float | None = None, *, segments: int = 12) -> Model:
    """A segmented mesh of ``motion``'s skeleton in its rest pose (file units).

    Args:
        motion: any skeleton (frames are not used).
        radius: bone radius at the joint; default :data:`RADIUS_FRACTION` of
            the rest pose's largest extent (or 1 % of the longest bone when the
            rest pose is flat in every direction but one).
        segments: divisions around each capsule and sphere.

    Returns:
        A :class:`Model` with one group per joint, named exactly after it;
        materials ``bone`` (capsules) and ``joint`` (spheres).

    Raises:
        GpuskinError: more than :data:`MAX_JOINTS` joints.
    """
    if motion.num_joints == 0:
        raise ValueError("motion: has no joints")
    if motion.num_joints > MAX_JOINTS:
        from engine.formats.errors import GpuskinError

        raise GpuskinError(f"{motion.source}: {motion.num_joints} joints; a bone mesh is "
                           f"built for up to {MAX_JOINTS} (give a model to play it on)")
    joints, tips = _rest_points(motion)
    every = np.concatenate([joints] + [np.array(t) for t in tips if t])
    if radius is None:
        size = float(np.ptp(every, axis=0).max()) if len(every) > 1 else 0.0
        radius = RADIUS_FRACTION * size if size > 0 else 1.0
    if not radius > 0:
        raise ValueError(f"radius: must be > 0, got {radius}")
    b = mk.MeshBuilder(f"bones of {motion.source}")
    rings = max(3, segments // 4)
    for j, name in enumerate(motion.joint_names):
        a = joints[j]
        b.add(name, "joint", mk.sphere(a, 1.35 * radius, segments=segments, rings=2 * rings))
        for tip in tips[j]:
            length = float(np.linalg.norm(tip - a))
            if length < 1e-6 * radius:
                continue  # a zero-length bone: the joint ball shows it
            r0 = min(radius, 0.3 * length)
            b.add(name, "bone", mk.capsule(a, tip, r0, 0.45 * r0, segments=segments,
                                           cap_rings=rings, body_rings=2))
    return b.build(dict(_MATERIALS), source=f"{motion.source} (bone mesh)")
