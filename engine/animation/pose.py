"""Posing a BVH skeleton: local bone matrices and world matrices down the tree.

Conventions (the seed's, "The mathematics"):

* matrices act on column vectors, ``p' = M @ [p, 1]``; float64 throughout;
* a bone's local matrix is ``B = M_Tr · M_Rot``: the translation is the joint's
  OFFSET, except that position channels, where a joint has them, replace the
  matching OFFSET component (any joint, not only the root; an axis the joint
  has no position channel for keeps its OFFSET component);
* ``M_Rot`` is the product of the joint's rotation channels in the order the
  file lists them, ``R = R_first · R_second · R_third`` (degrees);
* a joint may also have scale channels (``Xscale Yscale Zscale``, not BVH: a
  motion converted from another format may have them); its local
  matrix is then ``M_Tr · M_Rot · M_Scale`` (glTF's T R S), an axis without a
  scale channel scaling by 1;
* world matrices ``W = P · B``, P the parent's world matrix.

The **rest pose** is the skeleton with every rotation zero and every bone
translated by its OFFSET alone (position channels ignored): for the usual root
with a zero OFFSET the character stands at the origin. This is the pose a
segmented OBJ is modelled in. A user may name a frame instead
(``rest_world_matrices(motion, frame=k)``).

One route to world matrices: local rotations as unit quaternions (what playback
interpolates), turned into matrices and composed down the tree by a
:class:`Skeleton` plan, one batched product per tree level. :func:`world_matrices`
evaluates only the frames asked for, in chunks. The seed's stack traversal
(:func:`world_matrices_stack`, on the Euler matrices of :func:`local_rotations`)
is kept line for line as the reference the tests compare against.
"""

from __future__ import annotations

import weakref

import numpy as np

from engine.asset import quat
from engine.asset.hierarchy import Hierarchy
from engine.asset.hierarchy import hierarchy_levels as hierarchy_levels  # re-exported
from engine.formats.errors import GpuskinError
from engine.formats.motion import Motion

_AXIS = {"X": 0, "Y": 1, "Z": 2}

#: A frame selection: None (every frame), an int, a slice or an index array.
Frames = int | slice | np.ndarray | list[int] | None

#: The largest array :func:`world_matrices` returns; a bigger one is refused with
#: its size (ask for fewer frames). 2 GiB: 16 million joint-frames.
MAX_RESULT_BYTES = 2 << 30
#: Work per chunk of :func:`world_matrices`, in bytes of result.
CHUNK_BYTES = 4 << 20


def frame_indices(motion: Motion, frames: Frames = None) -> np.ndarray:
    """(n,) int64 indices of the frames ``frames`` selects (see :data:`Frames`)."""
    nf = motion.num_frames
    if frames is None:
        return np.arange(nf, dtype=np.int64)
    if isinstance(frames, slice):
        return np.arange(nf, dtype=np.int64)[frames]
    idx = np.atleast_1d(np.asarray(frames, dtype=np.int64))
    if idx.ndim != 1:
        raise ValueError(f"frames: expected an int, a slice or (n,) indices, got {idx.shape}")
    if idx.size and (idx.min() < -nf or idx.max() >= nf):
        raise IndexError(f"frames: index out of range for {nf} frames")
    return np.where(idx < 0, idx + nf, idx)


def _channel_tables(motion: Motion) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per joint: rotation (column, axis) triples padded to 3 and position columns.

    Returns ``rot_col (J, 3) int64`` (-1 = none), ``rot_axis (J, 3) int64``,
    ``pos_col (J, 3) int64`` (column of X/Y/Z position channels, -1 = none).
    """
    rot_col, rot_axis, pos_col, _ = _all_channel_tables(motion)
    return rot_col, rot_axis, pos_col


def scale_columns(motion: Motion) -> np.ndarray | None:
    """(J, 3) int64 column of each joint's X/Y/Z scale channel (-1 = none), or None
    when the motion has no scale channel at all (every BVH)."""
    return _all_channel_tables(motion)[3]


_Tables = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]
# A motion is frozen: its channel tables are built once (every pose function reads them,
# a long motion's per-frame rows included).
_TABLES: weakref.WeakKeyDictionary[Motion, _Tables] = weakref.WeakKeyDictionary()


def _all_channel_tables(motion: Motion) -> _Tables:
    tables = _TABLES.get(motion)
    if tables is None:
        tables = _TABLES[motion] = _build_channel_tables(motion)
    return tables


def _build_channel_tables(motion: Motion) -> _Tables:
    nj = motion.num_joints
    rot_col = np.full((nj, 3), -1, np.int64)
    rot_axis = np.zeros((nj, 3), np.int64)
    pos_col = np.full((nj, 3), -1, np.int64)
    scale_col = np.full((nj, 3), -1, np.int64)
    for j, chans in enumerate(motion.channels):
        start = int(motion.channel_start[j])
        k = 0
        for i, name in enumerate(chans):
            axis = _AXIS[name[0]]
            if name.endswith("rotation"):
                if k >= 3:
                    raise ValueError(f"motion: joint {motion.joint_names[j]!r} has > 3 rotations")
                rot_col[j, k] = start + i
                rot_axis[j, k] = axis
                k += 1
            elif name.endswith("scale"):
                scale_col[j, axis] = start + i
            else:
                pos_col[j, axis] = start + i
    for a in (rot_col, rot_axis, pos_col, scale_col):
        a.flags.writeable = False  # shared by every caller
    return rot_col, rot_axis, pos_col, (scale_col if (scale_col >= 0).any() else None)


def _gather(values: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """``values[:, cols]`` (F, *cols.shape), with the -1 ("no such channel") columns read as 0."""
    if values.shape[1] == 0:
        return np.zeros((values.shape[0],) + cols.shape)
    return np.where(cols >= 0, values[:, np.maximum(cols, 0)], 0.0)


def _values(motion: Motion, frames: Frames) -> np.ndarray:
    return motion.frames[frame_indices(motion, frames)]


def axis_rotations(axis: np.ndarray, degrees: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices about the coordinate axes.

    Args:
        axis: int array, 0 = X, 1 = Y, 2 = Z, broadcast against ``degrees``.
        degrees: float array of angles (right-handed, column vectors).
    """
    theta = np.radians(np.asarray(degrees, dtype=np.float64))
    axis, theta = np.broadcast_arrays(np.asarray(axis, dtype=np.int64), theta)
    c, s = np.cos(theta), np.sin(theta)
    out = np.zeros(theta.shape + (3, 3))
    for a in range(3):
        sel = axis == a
        i, k = (a + 1) % 3, (a + 2) % 3
        out[..., a, a] += sel
        out[..., i, i] += np.where(sel, c, 0.0)
        out[..., k, k] += np.where(sel, c, 0.0)
        out[..., i, k] -= np.where(sel, s, 0.0)
        out[..., k, i] += np.where(sel, s, 0.0)
    return out


def local_rotations(motion: Motion, frames: Frames = None) -> np.ndarray:
    """(F, J, 3, 3) float64 rotation part M_Rot of every joint's local matrix, as the
    product of its Euler matrices (the reference form; playback uses quaternions)."""
    rot_col, rot_axis, _ = _channel_tables(motion)
    angles = _gather(_values(motion, frames), rot_col)  # absent channels rotate by 0
    r = axis_rotations(rot_axis, angles)  # (F, J, 3, 3, 3)
    return r[..., 0, :, :] @ r[..., 1, :, :] @ r[..., 2, :, :]


def local_quaternions(motion: Motion, frames: Frames = None) -> np.ndarray:
    """(F, J, 4) float64 unit quaternions ``(w, x, y, z)`` of the local rotations,
    ``q = q_first ⊗ q_second ⊗ q_third`` (the rotations of :func:`local_rotations`)."""
    rot_col, rot_axis, _ = _channel_tables(motion)
    q = quat.axis_quaternions(rot_axis, _gather(_values(motion, frames), rot_col))
    return quat.multiply(quat.multiply(q[..., 0, :], q[..., 1, :]), q[..., 2, :])


def local_translations(motion: Motion, frames: Frames = None) -> np.ndarray:
    """(F, J, 3) float64 translation of every joint's local matrix (OFFSET or position channels)."""
    _, _, pos_col = _channel_tables(motion)
    values = _values(motion, frames)
    return np.where(pos_col[None] >= 0, _gather(values, pos_col), motion.offsets[None])


def local_scales(motion: Motion, frames: Frames = None) -> np.ndarray | None:
    """(F, J, 3) float64 scale of every joint's local matrix (1 where a joint has no
    scale channel), or None for a motion without scale channels."""
    cols = scale_columns(motion)
    if cols is None:
        return None
    values = _values(motion, frames)
    return np.where(cols[None] >= 0, _gather(values, cols), 1.0)


def compose(rotations: np.ndarray, translations: np.ndarray,
            scales: np.ndarray | None = None) -> np.ndarray:
    """(..., 4, 4) ``M_Tr(t) · M_Rot(R) [· M_Scale(s)]`` from (..., 3, 3) rotations,
    (..., 3) translations and optional (..., 3) scales."""
    out = np.zeros(rotations.shape[:-2] + (4, 4))
    out[..., :3, :3] = rotations if scales is None else rotations * scales[..., None, :]
    out[..., :3, 3] = translations
    out[..., 3, 3] = 1.0
    return out


def local_matrices(motion: Motion, frames: Frames = None) -> np.ndarray:
    """(F, J, 4, 4) float64 local bone matrices ``B = M_Tr · M_Rot [· M_Scale]`` (Euler form)."""
    return compose(local_rotations(motion, frames), local_translations(motion, frames),
                   local_scales(motion, frames))


def hierarchy(parents: np.ndarray, local: np.ndarray) -> np.ndarray:
    """World matrices ``W_j = W_parent(j) · B_j``, joint by joint (a reference).

    Args:
        parents: (J,) int, -1 for a root, ``parents[j] < j``.
        local: (..., J, 4, 4) float64 local matrices.
    """
    out = np.empty_like(local)
    for j, p in enumerate(np.asarray(parents).tolist()):
        b = local[..., j, :, :]
        out[..., j, :, :] = b if p < 0 else out[..., p, :, :] @ b
    return out


#: The posing plan of one joint tree (:class:`engine.asset.hierarchy.Hierarchy`).
Skeleton = Hierarchy


def world_matrices(motion: Motion, frames: Frames = None) -> np.ndarray:
    """(F, J, 4, 4) float64 world matrices ``W = P · B`` of the frames asked for (file units).

    Only those frames are evaluated, a few megabytes at a time; a result larger
    than :data:`MAX_RESULT_BYTES` is refused with its size.

    Args:
        motion: the skeleton and its frames.
        frames: None (every frame), an int, a slice or an index array.

    Raises:
        GpuskinError: the result would be larger than :data:`MAX_RESULT_BYTES`.
    """
    idx = frame_indices(motion, frames)
    nj = motion.num_joints
    nbytes = idx.size * nj * 128
    if nbytes > MAX_RESULT_BYTES:
        raise GpuskinError(
            f"{motion.source}: the world matrices of {idx.size} frames x {nj} joints would "
            f"take {nbytes / 1e9:.1f} GB; ask for fewer frames at a time "
            f"(world_matrices(motion, frames=...))")
    out = np.empty((idx.size, nj, 4, 4))
    if idx.size == 0 or nj == 0:
        return out
    skeleton = Skeleton(motion.parents)
    step = max(1, CHUNK_BYTES // (nj * 128))
    for a in range(0, idx.size, step):
        sel = idx[a : a + step]
        out[a : a + sel.size] = skeleton.world_from_local(local_quaternions(motion, sel),
                                                          local_translations(motion, sel),
                                                          local_scales(motion, sel))
    return out


def rest_world_matrices(motion: Motion, frame: int | None = None) -> np.ndarray:
    """(J, 4, 4) float64 world matrices of the rest pose.

    Args:
        frame: None for the BVH rest pose (rotations zero, OFFSETs only), or
            the index of a frame to use as the rest pose instead.
    """
    if frame is not None:
        return world_matrices(motion, int(frame))[0]
    local = compose(np.broadcast_to(np.eye(3), (motion.num_joints, 3, 3)), motion.offsets)
    return Skeleton(motion.parents).world(local)


def rigid_inverse(m: np.ndarray) -> np.ndarray:
    """(..., 4, 4) inverse of rigid matrices ``[R t; 0 1]``: ``[R^T, -R^T t; 0 1]``."""
    out = np.zeros_like(m)
    rt = np.swapaxes(m[..., :3, :3], -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -(rt @ m[..., :3, 3, None])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def world_matrices_stack(motion: Motion, frame: int) -> tuple[np.ndarray, np.ndarray]:
    """The seed's stack traversal for one frame.

    Returns ``(W, I)``: (J, 4, 4) float64 world matrices and their inverses,
    ``W_j · I_j = identity``. Follows the seed's text step by step:

    * a bone's matrix is ``B = M_Tr · M_Rot``, its inverse
      ``B^-1 = M_Rot^T · M_Tr(-t)`` (a rotation's inverse is its transpose);
    * multiply the bone matrix by the parent's: ``B = P · B``;
    * its inverse ``I = B^-1 · P^-1 = (P · B)^-1``;
    * going down to the children, push ``P = B, P^-1 = I``;
    * going back up to the parent, pop ``P`` and ``P^-1``.
    """
    rot = local_rotations(motion, frame)[0]
    trans = local_translations(motion, frame)[0]
    nj = motion.num_joints
    parents = np.asarray(motion.parents).tolist()
    children: list[list[int]] = [[] for _ in range(nj)]
    for j, p in enumerate(parents):
        if p >= 0:
            children[p].append(j)
    roots = [j for j, p in enumerate(parents) if p < 0]

    world = np.zeros((nj, 4, 4))
    inverse = np.zeros((nj, 4, 4))
    eye = np.eye(4)

    def m_tr(t: np.ndarray) -> np.ndarray:
        m = np.eye(4)
        m[:3, 3] = t
        return m

    def m_rot(r: np.ndarray) -> np.ndarray:
        m = np.eye(4)
        m[:3, :3] = r
        return m

    for root in roots:
        # The stack holds (P, P^-1, the joints still to visit under P).
        stack: list[tuple[np.ndarray, np.ndarray, list[int]]] = [(eye, eye, [root])]
        while stack:
            p, p_inv, todo = stack[-1]
            if not todo:
                stack.pop()  # going back up to the parent: pop P and P^-1
                continue
            j = todo.pop(0)
            b = m_tr(trans[j]) @ m_rot(rot[j])  # B = M_Tr · M_Rot
            b_inv = m_rot(rot[j]).T @ m_tr(-trans[j])  # B^-1 = M_Rot^T · M_Tr(-t)
            b = p @ b  # B = P · B
            i = b_inv @ p_inv  # I = B^-1 · P^-1 = (P · B)^-1
            world[j], inverse[j] = b, i
            stack.append((b, i, list(children[j])))  # going down: P = B, P^-1 = I
    return world, inverse


def stack_increments(motion: Motion, previous: int, frame: int) -> np.ndarray:
    """(J, 4, 4) float64 the seed's per-bone increments ``M_L = P · B · B_{j-1}^-1 · P_{j-1}^-1``
    from frame ``previous`` to ``frame``, by the stack traversal: the bone's new
    matrix times the stored inverse of its previous one (``B = B · I``)."""
    _, stored_inverse = world_matrices_stack(motion, previous)
    world, _ = world_matrices_stack(motion, frame)
    return world @ stored_inverse


