"""Rigid auto-binding: each triangle follows the nearest bone of the rest pose.

For an OBJ whose groups do not match the skeleton (one group, or names from
another rig), :func:`autobind` gives each triangle to the joint whose bone
segment (joint -> each child joint and End Site) lies nearest the triangle's
centroid in the rest pose; a joint with no child and no End Site is a point.
The result is a :class:`~engine.animation.binding.Binding` like the one
name-binding makes, with ``note = 'nearest bone (rest pose, triangle
centroids)'`` so its report says how it was made. Vectorised over triangles
and segments, in chunks so memory stays bounded (80k triangles x 60 bones
take a few tens of milliseconds).
"""

from __future__ import annotations

import warnings

import numpy as np

from engine.animation.binding import Binding, bind
from engine.animation.pose import rest_world_matrices
from engine.formats.errors import LoadWarning
from engine.formats.model import Model
from engine.formats.motion import Motion

__all__ = ["NOTE", "autobind", "bind_or_autobind", "bone_segments", "nearest_segment"]

NOTE = "nearest bone (rest pose, triangle centroids)"

_CHUNK = 16384


def bone_segments(motion: Motion, rest_frame: int | None = None):
    """The rest pose's bones as segments.

    Returns:
        ``(a, b, joint)``: (S, 3) float64 start and end points (file units) and
        (S,) int64 the joint that moves each segment (its start).
    """
    world = rest_world_matrices(motion, rest_frame)
    pos = world[:, :3, 3]
    parents = np.asarray(motion.parents, dtype=np.int64)
    a, b, joint = [], [], []
    children = np.flatnonzero(parents >= 0)
    a.append(pos[parents[children]])
    b.append(pos[children])
    joint.append(parents[children])
    ends = np.asarray(motion.end_site_offsets, dtype=np.float64).reshape(-1, 3)
    if len(ends):
        ep = np.asarray(motion.end_site_parents, dtype=np.int64)
        a.append(pos[ep])
        b.append((world[ep, :3, :3] @ ends[:, :, None])[:, :, 0] + pos[ep])
        joint.append(ep)
    has_bone = np.zeros(motion.num_joints, bool)
    for j in joint:
        has_bone[j] = True
    lone = np.flatnonzero(~has_bone)  # a leaf with no End Site: a point
    a.append(pos[lone])
    b.append(pos[lone])
    joint.append(lone)
    return np.concatenate(a), np.concatenate(b), np.concatenate(joint).astype(np.int64)


def nearest_segment(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) int64 index of the segment ``a[s] -> b[s]`` nearest each of ``points`` (N, 3)."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points: expected shape (N, 3), got {points.shape}")
    d = b - a  # (S, 3)
    dd = np.einsum("ij,ij->i", d, d)
    inv = np.where(dd > 0, 1.0 / np.where(dd > 0, dd, 1.0), 0.0)
    out = np.empty(len(points), np.int64)
    for start in range(0, len(points), _CHUNK):
        p = points[start:start + _CHUNK, None, :] - a[None]  # (n, S, 3)
        t = np.clip(np.einsum("nsk,sk->ns", p, d) * inv, 0.0, 1.0)
        r = p - t[..., None] * d[None]
        out[start:start + _CHUNK] = np.argmin(np.einsum("nsk,nsk->ns", r, r), axis=1)
    return out


def autobind(model: Model, motion: Motion, *, rest_frame: int | None = None) -> Binding:
    """Bind every triangle of ``model`` to the nearest bone of ``motion``'s rest pose.

    The model must be in the skeleton's rest pose and units (as a segmented
    OBJ would be). Ties go to the earlier joint (parents before children).

    Returns:
        A :class:`Binding` whose ``triangle_slot`` (T,) holds joint indices,
        ``group_to_joint`` the joint most of each group's triangles follow
        (``how`` = ``'nearest bone'``) and ``note`` :data:`NOTE`.
    """
    if motion.num_joints == 0:
        raise ValueError("motion: has no joints to bind to")
    a, b, joint = bone_segments(motion, rest_frame)
    tri = np.asarray(model.triangles, dtype=np.int64)
    centroids = np.asarray(model.positions, dtype=np.float64)[tri].mean(axis=1)
    slot = joint[nearest_segment(centroids, a, b)] if len(tri) else np.zeros(0, np.int64)
    names = list(motion.joint_names)
    binding = Binding.from_triangle_slot(slot.astype(np.int32), motion.num_joints, how=NOTE,
                                         joint_names=names)
    for group, idx in model.groups.items():
        if len(idx):
            top = int(np.bincount(slot[idx], minlength=motion.num_joints).argmax())
            binding.group_to_joint[group] = names[top]
            binding.how[group] = "nearest bone"
    return binding


def bind_or_autobind(model: Model, motion: Motion,
                     mapping: dict[str, str | None] | None = None, *,
                     rest_frame: int | None = None) -> Binding:
    """Bind by group name; when no group matches any joint (and no ``mapping``
    is given), bind each triangle to the nearest bone instead, with a
    :class:`~engine.LoadWarning` that says so.

    This is what a user opening an unsegmented OBJ with a BVH expects: the mesh
    moves with the skeleton rather than standing rigid.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LoadWarning)
        binding = bind(model, motion, mapping)
    bound = int(binding.triangles_per_slot()[:-1].sum())
    if bound == 0 and not mapping and model.num_triangles:
        warnings.warn(
            f"{model.source}: no group matches a joint of {motion.source}; each triangle "
            f"follows the nearest bone of the rest pose instead",
            LoadWarning, stacklevel=2,
        )
        return autobind(model, motion, rest_frame=rest_frame)
    for w in caught:  # the name binding's own warnings, passed on unchanged
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return binding
