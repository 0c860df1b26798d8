"""Hand-built skeletons and segmented meshes for the animation and skinning tests."""

from __future__ import annotations

import numpy as np

from engine.formats.model import Material, Model, Part
from engine.formats.motion import Motion

ROT = ("Xrotation", "Yrotation", "Zrotation")
POS = ("Xposition", "Yposition", "Zposition")


def make_motion(names, parents, offsets, channels, frames, frame_time=0.1, source="<test>"):
    starts, c = [], 0
    for ch in channels:
        starts.append(c)
        c += len(ch)
    frames = np.asarray(frames, dtype=np.float64).reshape(-1, c)
    return Motion(
        joint_names=list(names),
        parents=np.asarray(parents, np.int32),
        offsets=np.asarray(offsets, np.float64).reshape(-1, 3),
        channels=[tuple(ch) for ch in channels],
        channel_start=np.asarray(starts, np.int64),
        frame_time=frame_time,
        frames=frames,
        source=source,
    )


def arm_motion(frames, frame_time=0.1):
    """Two bones along +X: 'Upper' at the origin (Z rotation), 'Lower' 1 unit out (Z rotation)."""
    return make_motion(
        ["Upper", "Lower"],
        [-1, 0],
        [[0, 0, 0], [1, 0, 0]],
        [("Zrotation",), ("Zrotation",)],
        frames,
        frame_time,
    )


def random_motion(rng, num_joints=9, num_frames=5, frame_time=0.05, source="<random>"):
    """A random tree (parents first) with random channel orders; some non-root joints
    carry position channels, one a partial set, one none at all."""
    parents = [-1] + [int(rng.integers(0, j)) for j in range(1, num_joints)]
    channels = []
    for j in range(num_joints):
        rot = tuple(rng.permutation(ROT))
        if j == 0:
            channels.append(POS + rot)
        elif j == 1:
            channels.append(())
        elif j == 2:
            channels.append(("Yposition",) + rot[:2])
        elif j % 4 == 3:
            channels.append(rot + tuple(rng.permutation(POS)))
        else:
            channels.append(rot)
    nch = sum(len(c) for c in channels)
    frames = rng.uniform(-180, 180, size=(num_frames, nch))
    offsets = rng.uniform(-2, 2, size=(num_joints, 3))
    return make_motion(
        [f"joint{j}" for j in range(num_joints)],
        parents,
        offsets,
        channels,
        frames,
        frame_time,
        source,
    )


def segmented_model(pieces, source="<test model>"):
    """A model from ``pieces``: list of (group names tuple, (k, 3, 3) triangle corners).

    Every triangle gets its own three vertices and its face normal.
    """
    pos, nrm, tri, tgs, group_sets, groups = [], [], [], [], [], {}
    t = 0
    for names, corners in pieces:
        names = tuple(names)
        if names not in group_sets:
            group_sets.append(names)
        gs = group_sets.index(names)
        for c in np.asarray(corners, np.float64).reshape(-1, 3, 3):
            n = np.cross(c[1] - c[0], c[2] - c[0])
            n = n / np.linalg.norm(n)
            base = len(pos)
            pos.extend(c)
            nrm.extend([n, n, n])
            tri.append([base, base + 1, base + 2])
            tgs.append(gs)
            for g in names:
                groups.setdefault(g, []).append(t)
            t += 1
    return Model(
        positions=np.asarray(pos, np.float32),
        normals=np.asarray(nrm, np.float32),
        uvs=np.zeros((len(pos), 2), np.float32),
        triangles=np.asarray(tri, np.uint32),
        groups={g: np.asarray(v, np.int64) for g, v in groups.items()},
        group_sets=group_sets,
        triangle_group_set=np.asarray(tgs, np.int32),
        materials={"default": Material("default")},
        parts=[Part("default", 0, t)],
        source=source,
    )


def arm_model():
    """One triangle per bone of :func:`arm_motion`, in the XY plane (normal +Z)."""
    upper = [[[0.2, 0.0, 0.0], [0.8, 0.0, 0.0], [0.5, 0.3, 0.0]]]
    lower = [[[1.2, 0.0, 0.0], [1.8, 0.0, 0.0], [1.5, 0.3, 0.0]]]
    return segmented_model([(("Upper",), upper), (("Lower",), lower)])


def random_mesh_for(motion, rng, tris_per_joint=3, extra_groups=("props",)):
    """Random triangles, ``tris_per_joint`` per joint group named like the joint, plus
    groups bound to no joint."""
    pieces = []
    for name in motion.joint_names:
        pieces.append(((name,), rng.uniform(-3, 3, size=(tris_per_joint, 3, 3))))
    for g in extra_groups:
        pieces.append(((g,), rng.uniform(-3, 3, size=(2, 3, 3))))
    return segmented_model(pieces)
