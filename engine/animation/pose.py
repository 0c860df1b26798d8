"""Posing a BVH skeleton: local bone matrices and world matrices down the tree.

Conventions (the seed's, see ``shared/spec/SEED_EN.md``, "The mathematics"):

* matrices act on column vectors, ``p' = M @ [p, 1]``; float64 throughout;
* a bone's local matrix is ``B = M_Tr · M_Rot``: the translation is the joint's
  OFFSET, except that position channels, where a joint has them, replace the
  matching OFFSET component (any joint, not only the root; an axis the joint
  has no position channel for keeps its OFFSET component);
* ``M_Rot`` is the product of the joint's rotation channels in the order the
  file lists them, ``R = R_first · R_second · R_third`` (degrees);
* world matrices ``W = P · B``, P the parent's world matrix.

The **rest pose** is the skeleton with every rotation zero and every bone
translated by its OFFSET alone (position channels ignored): for the usual root
with a zero OFFSET the character stands at the origin. This is the pose a
segmented OBJ is modelled in. A user may name a frame instead
(``rest_world_matrices(motion, frame=k)``).

Two implementations of the world matrices: :func:`world_matrices` (the one
the engine uses: one pass over joints, every frame at once) and
:func:`world_matrices_stack` (the seed's stack traversal, kept line for line
as the seed describes it, for one frame; :func:`stack_increments` builds the
seed's per-frame ``M_L`` from it).
"""

from __future__ import annotations

import math

import numpy as np

from engine.formats.motion import Motion

_AXIS = {"X": 0, "Y": 1, "Z": 2}


def _frame_values(motion: Motion, frames) -> np.ndarray:
    """(F, C) float64 channel values for ``frames`` (None = all, int, slice or index array)."""
    data = np.asarray(motion.frames, dtype=np.float64)
    if data.ndim != 2:
        data = data.reshape(0, motion.num_channels)
    if frames is None:
        return data
    if isinstance(frames, int | np.integer):
        return data[int(frames)][None, :]
    return data[frames]


def _channel_tables(motion: Motion):
    """Per joint: rotation (column, axis) triples padded to 3 and position columns.

    Returns ``rot_col (J, 3) int64`` (-1 = none), ``rot_axis (J, 3) int64``,
    ``pos_col (J, 3) int64`` (column of X/Y/Z position channels, -1 = none).
    """
    nj = motion.num_joints
    rot_col = np.full((nj, 3), -1, np.int64)
    rot_axis = np.zeros((nj, 3), np.int64)
    pos_col = np.full((nj, 3), -1, np.int64)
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
            else:
                pos_col[j, axis] = start + i
    return rot_col, rot_axis, pos_col


def _gather(values: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """``values[:, cols]`` (F, *cols.shape), with the -1 ("no such channel") columns read as 0."""
    if values.shape[1] == 0:
        return np.zeros((values.shape[0],) + cols.shape)
    return np.where(cols >= 0, values[:, np.maximum(cols, 0)], 0.0)


def axis_rotations(axis: np.ndarray, degrees: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices about the coordinate axes.

    Args:
        axis: int array, 0 = X, 1 = Y, 2 = Z, broadcast against the trailing
            dimensions of ``degrees``.
        degrees: float array of angles (right-handed, column vectors).
    """
    theta = np.radians(np.asarray(degrees, dtype=np.float64))
    axis = np.asarray(axis, dtype=np.int64)
    if axis.ndim > theta.ndim:
        theta = np.broadcast_to(theta, axis.shape)
    lead = theta.ndim - axis.ndim
    # The axis varies over the trailing dims only (per joint and channel, not per
    # frame): select the entries of each axis once and fill all frames at once.
    ax = np.broadcast_to(axis, theta.shape[lead:]).reshape(-1)
    th = theta.reshape(theta.shape[:lead] + (ax.shape[0],))
    c, s = np.cos(th), np.sin(th)
    out = np.zeros(th.shape + (3, 3))
    for a in range(3):
        idx = np.flatnonzero(ax == a)
        if idx.size == 0:
            continue
        i, k = (a + 1) % 3, (a + 2) % 3
        ca, sa = c[..., idx], s[..., idx]
        out[..., idx, a, a] = 1.0
        out[..., idx, i, i] = ca
        out[..., idx, k, k] = ca
        out[..., idx, i, k] = -sa
        out[..., idx, k, i] = sa
    return out.reshape(theta.shape + (3, 3))


def _rotations(values: np.ndarray, rot_col: np.ndarray, rot_axis: np.ndarray) -> np.ndarray:
    """(F, J, 3, 3) ``R_first · R_second · R_third`` of each joint's rotation channels.

    Joints are grouped by rotation order (files use one or two orders), and
    within a group the product is built column by column: right-multiplying by
    a rotation about axis b only mixes the two other columns, so the whole
    product is a dozen elementwise operations over all frames, no 3x3 matmuls.
    """
    theta = np.radians(_gather(values, rot_col))  # (F, J, 3); absent channels rotate by 0
    c, s = np.cos(theta), np.sin(theta)
    nf, nj = theta.shape[:2]
    out = np.empty((nf, nj, 3, 3))
    for order, sel in _order_groups(rot_axis):
        cs, sn = c[:, sel], s[:, sel]
        r = np.zeros(cs.shape[:2] + (3, 3))
        a = order[0]
        i, k = (a + 1) % 3, (a + 2) % 3
        r[..., a, a] = 1.0
        r[..., i, i] = cs[..., 0]
        r[..., k, k] = cs[..., 0]
        r[..., i, k] = -sn[..., 0]
        r[..., k, i] = sn[..., 0]
        for slot in (1, 2):
            b = order[slot]
            i, k = (b + 1) % 3, (b + 2) % 3
            cb, sb = cs[..., slot, None], sn[..., slot, None]
            col_i, col_k = r[..., :, i].copy(), r[..., :, k].copy()
            # R · R_b: column i <- c col_i + s col_k, column k <- c col_k - s col_i
            r[..., :, i] = col_i * cb + col_k * sb
            r[..., :, k] = col_k * cb - col_i * sb
        out[:, sel] = r
    return out


def _order_groups(rot_axis: np.ndarray) -> list[tuple[tuple[int, ...], slice | np.ndarray]]:
    """Joints grouped by rotation order: [(axes, joint selection)]."""
    orders: dict[tuple[int, ...], list[int]] = {}
    for j, order in enumerate(map(tuple, np.asarray(rot_axis).tolist())):
        orders.setdefault(order, []).append(j)
    out = []
    for order, joints in orders.items():
        contiguous = len(joints) == joints[-1] - joints[0] + 1
        out.append((order, slice(joints[0], joints[-1] + 1) if contiguous else np.asarray(joints)))
    return out


def local_quaternions(motion: Motion, frames=None) -> np.ndarray:
    """(F, J, 4) float64 unit quaternions ``(w, x, y, z)`` of the local rotations
    (the same rotations as :func:`local_rotations`), for interpolation.

    ``q = q_first ⊗ q_second ⊗ q_third``; right-multiplying by a rotation about
    axis b, ``(cos, sin e_b)``, mixes the components with fixed indices, so this
    is elementwise work per rotation order.
    """
    rot_col, rot_axis, _ = _channel_tables(motion)
    half = np.radians(_gather(_frame_values(motion, frames), rot_col)) * 0.5
    c, s = np.cos(half), np.sin(half)
    out = np.empty(half.shape[:2] + (4,))
    for order, sel in _order_groups(rot_axis):
        cs, sn = c[:, sel], s[:, sel]
        q = np.zeros(cs.shape[:2] + (4,))
        q[..., 0] = cs[..., 0]
        q[..., 1 + order[0]] = sn[..., 0]
        for slot in (1, 2):
            b = order[slot]
            i, k = (b + 1) % 3, (b + 2) % 3
            cb, sb = cs[..., slot], sn[..., slot]
            w, vb, vi, vk = q[..., 0].copy(), q[..., 1 + b].copy(), q[..., 1 + i].copy(), \
                q[..., 1 + k].copy()
            q[..., 0] = w * cb - vb * sb
            q[..., 1 + b] = vb * cb + w * sb
            q[..., 1 + i] = vi * cb + vk * sb
            q[..., 1 + k] = vk * cb - vi * sb
        out[:, sel] = q
    return out


def _translations(values: np.ndarray, pos_col: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    return np.where(pos_col[None] >= 0, _gather(values, pos_col), offsets[None])


def local_rotations(motion: Motion, frames=None) -> np.ndarray:
    """(F, J, 3, 3) float64 rotation part M_Rot of every joint's local matrix."""
    rot_col, rot_axis, _ = _channel_tables(motion)
    return _rotations(_frame_values(motion, frames), rot_col, rot_axis)


def local_translations(motion: Motion, frames=None) -> np.ndarray:
    """(F, J, 3) float64 translation of every joint's local matrix (OFFSET or position channels)."""
    _, _, pos_col = _channel_tables(motion)
    offsets = np.asarray(motion.offsets, dtype=np.float64)
    return _translations(_frame_values(motion, frames), pos_col, offsets)


def compose(rotations: np.ndarray, translations: np.ndarray) -> np.ndarray:
    """(..., 4, 4) ``M_Tr(t) · M_Rot(R)`` from (..., 3, 3) rotations and (..., 3) translations."""
    out = np.zeros(rotations.shape[:-2] + (4, 4))
    out[..., :3, :3] = rotations
    out[..., :3, 3] = translations
    out[..., 3, 3] = 1.0
    return out


def local_matrices(motion: Motion, frames=None) -> np.ndarray:
    """(F, J, 4, 4) float64 local bone matrices ``B = M_Tr · M_Rot``.

    Args:
        motion: the skeleton and its frames.
        frames: None (every frame), an int, a slice or an index array.
    """
    return compose(local_rotations(motion, frames), local_translations(motion, frames))


def hierarchy(parents: np.ndarray, local: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """World matrices ``W_j = W_parent(j) · B_j`` for parents-first joints.

    One pass over joints; each step is one ``np.matmul`` over every leading
    index (frames, characters) at once.

    Args:
        parents: (J,) int, -1 for a root, ``parents[j] < j``.
        local: (..., J, 4, 4) float64 local matrices.
        out: optional (..., J, 4, 4) array to write into.
    """
    if out is None:
        out = np.empty_like(local)
    for j, p in enumerate(np.asarray(parents).tolist()):
        if p < 0:
            out[..., j, :, :] = local[..., j, :, :]
        else:
            np.matmul(out[..., p, :, :], local[..., j, :, :], out=out[..., j, :, :])
    return out


# -- world matrices, fast path ----------------------------------------------------------


def _axis_factor(axis: int, slot: int) -> dict:
    """Symbolic R_axis(theta_slot): {(row, col): {monomial: coefficient}}, monomials
    being sorted tuples of ('c' | 's', slot)."""
    i, k = (axis + 1) % 3, (axis + 2) % 3
    c, s = (("c", slot),), (("s", slot),)
    return {(axis, axis): {(): 1}, (i, i): {c: 1}, (k, k): {c: 1}, (i, k): {s: -1},
            (k, i): {s: 1}}


def _symbolic_product(a: dict, b: dict) -> dict:
    out: dict = {}
    for (i, m), pa in a.items():
        for (m2, k), pb in b.items():
            if m != m2:
                continue
            entry = out.setdefault((i, k), {})
            for ma, ca in pa.items():
                for mb, cb in pb.items():
                    mono = tuple(sorted(ma + mb, key=lambda v: (v[1], v[0])))
                    entry[mono] = entry.get(mono, 0) + ca * cb
    return {ik: {m: c for m, c in e.items() if c} for ik, e in out.items()}


def euler_polynomials(axes: tuple[int, ...]) -> dict:
    """``R_axes[0] · R_axes[1] · ...`` entry by entry as polynomials in the slots' cos
    and sin: ``{(row, col): {monomial: coefficient}}`` (absent entries are 0)."""
    r = {(i, i): {(): 1} for i in range(3)}
    for slot, axis in enumerate(axes):
        r = _symbolic_product(r, _axis_factor(axis, slot))
    return {ik: e for ik, e in r.items() if e}


class _WorldPlan:
    """Index tables of one motion for :func:`world_matrices`, joints in level order.

    Joints are renumbered level by level (depth 0, then 1, ...), so that the joints
    of a tree level are one slice and the hierarchy is one batched step per level;
    within a level they are sorted by rotation order, so that each order's joints
    are (usually) one slice too.
    """

    def __init__(self, motion: Motion) -> None:
        nj = motion.num_joints
        parents = np.asarray(motion.parents, dtype=np.int64)
        axes: list[tuple[int, ...]] = []
        cols: list[list[int]] = []
        pos = []  # (joint, axis, column)
        for j, chans in enumerate(motion.channels):
            start = int(motion.channel_start[j])
            ax, cl = [], []
            for i, name in enumerate(chans):
                if name.endswith("rotation"):
                    ax.append(_AXIS[name[0]])
                    cl.append(start + i)
                else:
                    pos.append((j, _AXIS[name[0]], start + i))
            axes.append(tuple(ax))
            cols.append(cl)
        order_id = {o: n for n, o in enumerate(dict.fromkeys(axes))}
        depth = [0] * nj
        for j, p in enumerate(parents.tolist()):
            depth[j] = 0 if p < 0 else depth[p] + 1
        # internal position -> joint, and back
        self.joint = np.array(sorted(range(nj), key=lambda j: (depth[j], order_id[axes[j]], j)),
                              dtype=np.int64)
        inner = np.empty(nj, np.int64)
        inner[self.joint] = np.arange(nj)
        self.num_joints = nj
        self.offsets = np.asarray(motion.offsets, dtype=np.float64).reshape(nj, 3)[self.joint]
        # Rotation channels, grouped by order, slot-major within a group: the angles
        # of one (order, slot) are one slice of the per-chunk cos/sin rows.
        self.rot_cols: list[int] = []
        self.groups = []  # (joint selection, polynomials, first row of the group)
        by_order: dict[tuple[int, ...], list[int]] = {}
        for pj, j in enumerate(self.joint.tolist()):
            by_order.setdefault(axes[j], []).append(pj)
        for order, members in by_order.items():
            if not order:
                continue  # no rotation channels: the identity, filled once
            first = len(self.rot_cols)
            for slot in range(len(order)):
                self.rot_cols.extend(cols[self.joint[pj]][slot] for pj in members)
            contiguous = members[-1] - members[0] + 1 == len(members)
            sel = slice(members[0], members[-1] + 1) if contiguous else np.asarray(members)
            self.groups.append((sel, len(members), euler_polynomials(order), first))
        self.rot_cols_arr = np.asarray(self.rot_cols, dtype=np.int64)
        self.unrotated = np.asarray(by_order.get((), []), dtype=np.int64)
        self.pos_joint = np.asarray([inner[j] for j, _, _ in pos], dtype=np.int64)
        self.pos_axis = np.asarray([a for _, a, _ in pos], dtype=np.int64)
        self.pos_cols = np.asarray([c for _, _, c in pos], dtype=np.int64)
        # Levels as slices of the internal order, with the parents' internal indices.
        self.levels = []
        d_sorted = [depth[j] for j in self.joint.tolist()]
        start = 0
        while start < nj:
            end = start
            while end < nj and d_sorted[end] == d_sorted[start]:
                end += 1
            par = inner[parents[self.joint[start:end]]] if d_sorted[start] else None
            if par is not None and np.all(par == par[0]):
                par = slice(int(par[0]), int(par[0]) + 1)  # one parent: a broadcast view
            self.levels.append((slice(start, end), par))
            start = end
        self.max_level = max((s.stop - s.start for s, _ in self.levels), default=0)

    def buffers(self, n: int) -> dict[str, np.ndarray]:
        """Work arrays for ``n`` frames, frames last (each entry a contiguous row of
        ``n``), with the entries that do not change between chunks filled in."""
        nj = self.num_joints
        local = np.zeros((nj, 3, 4, n))
        local[:, :, 3, :] = self.offsets[:, :, None]
        for sel, _, poly, _ in self.groups:
            if isinstance(sel, slice):  # scattered groups set their constants per chunk
                for (i, c), terms in poly.items():
                    if terms == {(): 1}:
                        local[sel, i, c] = 1.0
        if self.unrotated.size:
            local[self.unrotated, 0, 0] = local[self.unrotated, 1, 1] = 1.0
            local[self.unrotated, 2, 2] = 1.0
        nr = len(self.rot_cols)
        return {
            "local": local,
            "world": np.empty((nj, 3, 4, n)),
            "parent": np.empty((self.max_level, 3, 4, n)),
            "tmp": np.empty((self.max_level, 3, 4, n)),
            "t": np.empty((nr, n)), "t2": np.empty((nr, n)), "inv": np.empty((nr, n)),
            "c": np.empty((nr, n)), "s": np.empty((nr, n)),
        }

    def chunk(self, values: np.ndarray, buf: dict[str, np.ndarray], out: np.ndarray) -> None:
        """World matrices of the frames ``values`` (n, C) into ``out`` (n, J, 4, 4)."""
        local, world = buf["local"], buf["world"]
        vt = values.T
        if self.pos_cols.size:
            local[self.pos_joint, self.pos_axis, 3] = vt[self.pos_cols]
        if self.rot_cols:
            t, t2, inv, c, s = buf["t"], buf["t2"], buf["inv"], buf["c"], buf["s"]
            # cos and sin from one tangent of the half angle, t = tan(theta / 2):
            # cos = (1 - t^2) / (1 + t^2), sin = 2 t / (1 + t^2). numpy's tan is
            # vectorised where its sin and cos are not: ~5x cheaper than both.
            np.take(vt, self.rot_cols_arr, axis=0, out=t)
            np.multiply(t, math.pi / 360.0, out=t)
            np.tan(t, out=t)
            np.multiply(t, t, out=t2)
            np.add(t2, 1.0, out=inv)
            np.divide(1.0, inv, out=inv)
            np.subtract(1.0, t2, out=c)
            np.multiply(c, inv, out=c)
            np.add(t, t, out=s)
            np.multiply(s, inv, out=s)
            for sel, k, poly, first in self.groups:
                self._rotations(poly, k, first, c, s, local, sel)
        for lv, par in self.levels:
            dst = world[lv]
            if par is None:
                dst[...] = local[lv]
                continue
            k = lv.stop - lv.start
            if isinstance(par, slice):
                p = world[par]
            else:
                p = np.take(world, par, axis=0, out=buf["parent"][:k])
            src = local[lv]
            tmp = buf["tmp"][:k]
            # W = P · [R t; 0 1]: rows of P against the rows of the 3x4 local matrix,
            # plus P's translation column.
            np.multiply(p[:, :, 0, None], src[:, None, 0], out=dst)
            np.multiply(p[:, :, 1, None], src[:, None, 1], out=tmp)
            dst += tmp
            np.multiply(p[:, :, 2, None], src[:, None, 2], out=tmp)
            dst += tmp
            dst[:, :, 3] += p[:, :, 3]
        out[:, self.joint, :3, :] = world.transpose(3, 0, 1, 2)

    @staticmethod
    def _rotations(poly, k, first, c, s, local, sel) -> None:
        trig = {"c": c, "s": s}
        uses: dict[tuple, int] = {}
        for terms in poly.values():
            for m in terms:
                for d in range(2, len(m) + 1):
                    uses[m[:d]] = uses.get(m[:d], 0) + 1
        memo: dict[tuple, np.ndarray] = {}

        def mono(m: tuple, out: np.ndarray | None = None) -> np.ndarray:
            if m not in memo:
                if len(m) == 1:
                    kind, slot = m[0]
                    memo[m] = trig[kind][first + slot * k : first + (slot + 1) * k]
                else:
                    memo[m] = np.multiply(mono(m[:-1]), mono(m[-1:]), out=out)
            return memo[m]

        scattered = not isinstance(sel, slice)
        block = np.zeros((k, 3, 3, c.shape[1])) if scattered else local[sel, :, :3]
        for (i, col), terms in poly.items():
            dst = block[:, i, col]
            if terms == {(): 1}:
                if scattered:
                    dst[...] = 1.0  # else filled once in buffers()
                continue
            items = sorted(terms.items(), key=lambda mc: -mc[1])  # a positive term first
            for n, (m, coef) in enumerate(items):
                if n == 0 and coef == 1 and len(m) > 1 and uses[m] == 1 and m not in memo:
                    mono(m, out=dst)  # a product used once: straight into its entry
                    continue
                term = mono(m) if abs(coef) == 1 else coef * mono(m)
                if n == 0:
                    if coef > 0 or abs(coef) != 1:
                        np.copyto(dst, term)
                    else:
                        np.negative(term, out=dst)
                elif coef > 0 or abs(coef) != 1:
                    np.add(dst, term, out=dst)
                else:
                    np.subtract(dst, term, out=dst)
        if scattered:
            local[sel, :, :3] = block


#: Frames posed per pass in :func:`world_matrices`: the work arrays stay in cache
#: and are reused, instead of fresh tens-of-megabytes arrays page-faulted in.
FRAME_CHUNK = 512


def world_matrices(motion: Motion, frames=None) -> np.ndarray:
    """(F, J, 4, 4) float64 world matrices ``W = P · B``, every joint and frame (file units).

    Vectorised over frames (in chunks of :data:`FRAME_CHUNK`, frames the last,
    contiguous axis of every work array): each rotation order's Euler matrix in
    closed form from one tangent per angle, then one batched step per tree level
    on 3x4 affine matrices (the last row is constant). Equal to
    ``hierarchy(motion.parents, local_matrices(motion, frames))`` to rounding.
    """
    values = _frame_values(motion, frames)
    nf, nj = values.shape[0], motion.num_joints
    out = np.empty((nf, nj, 4, 4))
    if nf == 0 or nj == 0:
        return out
    plan = _WorldPlan(motion)
    buf: dict[str, np.ndarray] | None = None
    for a in range(0, nf, FRAME_CHUNK):
        v = values[a : a + FRAME_CHUNK]
        if buf is None or buf["local"].shape[-1] != v.shape[0]:
            buf = plan.buffers(v.shape[0])
        o = out[a : a + v.shape[0]]
        plan.chunk(v, buf, o)
        o[:, :, 3, :3] = 0.0
        o[:, :, 3, 3] = 1.0
    return out


def rest_local_matrices(motion: Motion, frame: int | None = None) -> np.ndarray:
    """(J, 4, 4) float64 local matrices of the rest pose (see the module note)."""
    if frame is not None:
        return local_matrices(motion, int(frame))[0]
    offsets = np.asarray(motion.offsets, dtype=np.float64)
    return compose(np.broadcast_to(np.eye(3), (motion.num_joints, 3, 3)), offsets)


def rest_world_matrices(motion: Motion, frame: int | None = None) -> np.ndarray:
    """(J, 4, 4) float64 world matrices of the rest pose.

    Args:
        frame: None for the BVH rest pose (rotations zero, OFFSETs only), or
            the index of a frame to use as the rest pose instead.
    """
    if frame is not None:
        return world_matrices(motion, int(frame))[0]
    return hierarchy(motion.parents, rest_local_matrices(motion, frame))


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


def hierarchy_levels(parents: np.ndarray) -> list[np.ndarray]:
    """Joints grouped by depth: ``levels[d]`` (k,) int64 are the joints at depth d.

    Lets one pose be composed with one matmul per tree level instead of per joint.
    """
    parents = np.asarray(parents).tolist()
    depth = [0] * len(parents)
    for j, p in enumerate(parents):
        depth[j] = 0 if p < 0 else depth[p] + 1
    if not depth:
        return []
    d = np.asarray(depth)
    return [np.flatnonzero(d == k) for k in range(int(d.max()) + 1)]
