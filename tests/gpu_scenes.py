"""Scenes for the GPU tests: generated segmented meshes driven by real or hand-built motions."""

from __future__ import annotations

import numpy as np

from engine.formats.model import Material, Model, Part
from engine.formats.motion import Motion

# Triangles of a unit cube [-1, 1]^3, outward winding, 12 of them.
_CUBE_FACES = [
    ((0, 1), 2, 1), ((0, 1), 2, -1), ((1, 2), 0, 1), ((1, 2), 0, -1), ((2, 0), 1, 1),
    ((2, 0), 1, -1),
]


def _box_triangles(center, half, axes) -> np.ndarray:
    """(12, 3, 3) corners of a box with half sizes ``half`` along the columns of ``axes``."""
    tris = []
    for (a, b), n, sign in _CUBE_FACES:
        quad = []
        for u, v in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            p = np.zeros(3)
            p[a], p[b], p[n] = u, v, sign
            quad.append(p)
        quad = np.array(quad)
        if np.dot(np.cross(quad[1] - quad[0], quad[2] - quad[0]), np.eye(3)[n] * sign) < 0:
            quad = quad[::-1]
        tris += [quad[[0, 1, 2]], quad[[0, 2, 3]]]
    corners = np.array(tris) * half
    return corners @ axes.T + center


def rest_joint_positions(motion: Motion) -> np.ndarray:
    """(J, 3) float64 joint positions with every channel zero (offsets only)."""
    pos = np.zeros((motion.num_joints, 3))
    for j, parent in enumerate(motion.parents):
        pos[j] = motion.offsets[j] + (pos[parent] if parent >= 0 else 0.0)
    return pos


def joint_boxes_model(motion: Motion, thickness: float, materials=None, part_of=None) -> Model:
    """One box per joint (from the joint to the mean of its children, or a cube at a
    leaf), each in an OBJ group named after the joint; face normals, planar UVs.

    ``materials``: name -> Material; ``part_of(joint_name) -> material name``.
    """
    rest = rest_joint_positions(motion)
    children: dict[int, list[int]] = {}
    for j, parent in enumerate(motion.parents):
        if parent >= 0:
            children.setdefault(int(parent), []).append(j)
    boxes = []
    for j, name in enumerate(motion.joint_names):
        kids = children.get(j, [])
        tip = rest[kids].mean(axis=0) if kids else rest[j] + np.array([0, thickness, 0])
        axis = tip - rest[j]
        length = np.linalg.norm(axis)
        if length < 1e-9:
            axis, length = np.array([0.0, 1.0, 0.0]), thickness
        z = axis / length
        x = np.cross(z, [0.0, 0.0, 1.0] if abs(z[2]) < 0.9 else [1.0, 0.0, 0.0])
        x /= np.linalg.norm(x)
        axes = np.stack([x, np.cross(z, x), z], axis=1)
        half = np.array([thickness / 2, thickness / 2, length / 2])
        boxes.append((name, _box_triangles((rest[j] + tip) / 2, half, axes)))
    materials = materials or {"default": Material("default", kd=(0.8, 0.7, 0.6))}
    part_of = part_of or (lambda name: next(iter(materials)))
    boxes.sort(key=lambda b: list(materials).index(part_of(b[0])))
    pos, nrm, tri, tgs, groups, parts = [], [], [], [], {}, []
    for gs, (name, corners) in enumerate(boxes):
        mat = part_of(name)
        if not parts or parts[-1].material != mat:
            parts.append(Part(mat, len(tri), 0))
        parts[-1] = Part(mat, parts[-1].first, parts[-1].count + len(corners))
        for c in corners:
            n = np.cross(c[1] - c[0], c[2] - c[0])
            n /= np.linalg.norm(n)
            base = len(pos)
            pos.extend(c)
            nrm.extend([n] * 3)
            groups.setdefault(name, []).append(len(tri))
            tri.append([base, base + 1, base + 2])
            tgs.append(gs)
    pos = np.asarray(pos, np.float32)
    return Model(
        positions=pos,
        normals=np.asarray(nrm, np.float32),
        uvs=(pos[:, :2] / max(float(np.ptp(pos)), 1e-9)).astype(np.float32),
        triangles=np.asarray(tri, np.uint32),
        groups={g: np.asarray(v, np.int64) for g, v in groups.items()},
        group_sets=[(name,) for name, _ in boxes],
        triangle_group_set=np.asarray(tgs, np.int32),
        materials=materials,
        parts=parts,
        source="<joint boxes>",
    )


def placements(n: int, spacing: float):
    """``n`` different placements G (translation, rotation, uniform scale)."""
    from engine.scene import Placement

    return [
        Placement(position=(i * spacing, 0.1 * i * spacing, -0.3 * i * spacing),
                  rotation=(7.0 * i, 40.0 * i - 30.0, -5.0 * i), scale=1.0 + 0.25 * i)
        for i in range(n)
    ]
