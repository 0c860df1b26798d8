"""A motion's per-frame tables, computed once at load and shared by every player.

For F frames and J joints, float64:

* ``quats`` (F, J, 4) local rotations, ``trans`` (F, J, 3) local translations
  (what sampling between frames interpolates);
* ``world`` (F, J, 4, 4) world matrices W (``Motion.world_matrices()``);
* ``rest_world`` / ``rest_inverse`` (J, 4, 4) the rest pose W_rest and W_rest^-1;
* ``skin`` (F, J, 4, 4) ``W · W_rest^-1``: the absolute skinning matrix of each
  bone before the placement G, so a frame's palette is one matmul.

Root motion can be switched off: the roots' horizontal (X, Z; BVH is Y-up)
translation is then held at the rest OFFSET, so the character walks on the
spot. Both variants are built lazily and cached.
"""

from __future__ import annotations

import weakref

import numpy as np

from engine.animation import pose, quat
from engine.formats.motion import Motion

#: Characters posed together per vectorised pass in :meth:`Track.poses_at`.
_CHUNK = 128

#: Up to this many poses at once, :meth:`Track.world_from_local` composes the tree by
#: pointer jumping (fewer numpy calls); above it, level by level (fewer products).
_JUMP_MAX = 8

_CACHE: dict[tuple[int, int | None], tuple[weakref.ref, Track]] = {}


class Track:
    """Precomputed tables of one motion (see the module note)."""

    def __init__(self, motion: Motion, rest_frame: int | None = None) -> None:
        self.motion = motion
        self.rest_frame = rest_frame
        self.parents = np.asarray(motion.parents, dtype=np.int64)
        self.levels = pose.hierarchy_levels(self.parents)
        self.level_parents = [self.parents[lv] for lv in self.levels]
        self.roots = np.flatnonzero(self.parents < 0)
        #: Motions with equal keys have the same tree, so can be posed in one pass.
        self.skeleton_key = tuple(self.parents.tolist())
        self._jumps = _pointer_jumps(self.parents)
        self.quats = pose.local_quaternions(motion)
        self._num_frames = int(self.quats.shape[0])  # read per player per frame
        self._trans = {True: pose.local_translations(motion)}
        self.rest_local = pose.rest_local_matrices(motion, rest_frame)
        self.rest_world = pose.hierarchy(self.parents, self.rest_local)
        self.rest_inverse = pose.rigid_inverse(self.rest_world)
        self.rest_quats = np.zeros((motion.num_joints, 4))
        if rest_frame is None:
            self.rest_quats[:, 0] = 1.0
        else:
            self.rest_quats[:] = self.quats[rest_frame]
        self.rest_trans = self.rest_local[:, :3, 3].copy()
        self.rest_skin = np.broadcast_to(np.eye(4), (motion.num_joints, 4, 4))
        # True for the BVH rest pose (no rotation): W_rest^-1 is then a translation.
        self._rest_is_translation = bool(np.all(self.rest_world[:, :3, :3] == np.eye(3)))
        self._world: dict[bool, np.ndarray] = {}
        self._skin: dict[bool, np.ndarray] = {}

    @classmethod
    def of(cls, motion: Motion, rest_frame: int | None = None) -> Track:
        """The shared track of ``motion`` (built on first use, dropped with the motion)."""
        key = (id(motion), rest_frame)
        hit = _CACHE.get(key)
        if hit is not None and hit[0]() is motion:
            return hit[1]
        track = cls(motion, rest_frame)
        _CACHE[key] = (weakref.ref(motion, lambda _r, k=key, c=_CACHE: c.pop(k, None)), track)
        return track

    @property
    def num_frames(self) -> int:
        return self._num_frames

    @property
    def num_joints(self) -> int:
        return int(self.parents.shape[0])

    @property
    def frame_time(self) -> float:
        return float(self.motion.frame_time)

    def trans(self, root_motion: bool = True) -> np.ndarray:
        """(F, J, 3) local translations, with or without the roots' horizontal motion."""
        if root_motion not in self._trans:
            t = self._trans[True].copy()
            for r in self.roots:
                t[:, r, 0] = self.rest_trans[r, 0]
                t[:, r, 2] = self.rest_trans[r, 2]
            self._trans[root_motion] = t
        return self._trans[root_motion]

    def world(self, root_motion: bool = True) -> np.ndarray:
        """(F, J, 4, 4) world matrices."""
        if root_motion not in self._world:
            if root_motion and self.rest_frame is None:
                w = self.motion.world_matrices()
            else:
                rot = quat.to_matrices(self.quats)
                w = pose.hierarchy(self.parents, pose.compose(rot, self.trans(root_motion)))
            self._world[root_motion] = w
        return self._world[root_motion]

    def skin(self, root_motion: bool = True) -> np.ndarray:
        """(F, J, 4, 4) ``W · W_rest^-1`` of every frame."""
        if root_motion not in self._skin:
            self._skin[root_motion] = self.skin_from_world(self.world(root_motion))
        return self._skin[root_motion]

    def sample_local(
        self, position: float, root_motion: bool, loop: bool
    ) -> tuple[np.ndarray, np.ndarray]:
        """Local pose at fractional frame ``position``: (J, 4) quaternions, (J, 3) translations.

        Rotations are slerped between the two frames around ``position``,
        translations interpolated linearly; ``loop`` makes the last frame blend into the first.
        """
        nf = self.num_frames
        trans = self.trans(root_motion)
        if nf == 0:
            return self.rest_quats, self.rest_trans
        f0 = int(np.floor(position))
        a = position - f0
        f0 = min(max(f0, 0), nf - 1)
        f1 = (f0 + 1) % nf if loop else min(f0 + 1, nf - 1)
        if a <= 0.0 or f1 == f0:
            return self.quats[f0], trans[f0]
        q = quat.slerp(self.quats[f0], self.quats[f1], a)
        t = trans[f0] + a * (trans[f1] - trans[f0])
        return q, t

    def _positions(self, positions: np.ndarray, loop: bool):
        nf = self.num_frames
        pos = np.asarray(positions, dtype=np.float64)
        f0 = np.clip(np.floor(pos).astype(np.int64), 0, nf - 1)
        a = pos - f0
        f1 = (f0 + 1) % nf if loop else np.minimum(f0 + 1, nf - 1)
        between = (a > 0.0) & (f1 != f0)
        return f0, f1, a, between

    def poses_at(
        self,
        positions: np.ndarray,
        root_motion: bool = True,
        loop: bool = True,
        skin: bool = True,
        G: np.ndarray | None = None,
    ) -> np.ndarray:
        """(n, J, 4, 4) float64 poses at fractional frames ``positions`` (n,) at once:
        ``G · W · W_rest^-1`` when ``skin`` else ``G · W`` (``G``: optional (n, 4, 4)
        placements, identity by default).

        Whole frames are table lookups; the others are slerped between frames
        and composed down the tree for all of them together (one matmul per
        level), with G folded into the roots so it costs no extra product.
        """
        f0, f1, a, between = self._positions(positions, loop)
        table = self.skin(root_motion) if skin else self.world(root_motion)
        out = np.empty((f0.shape[0], self.num_joints, 4, 4))
        whole = np.flatnonzero(~between)
        if whole.size:
            out[whole] = table[f0[whole]] if G is None else G[whole, None] @ table[f0[whole]]
        trans = self.trans(root_motion)
        between_idx = np.flatnonzero(between)
        # Chunks keep the temporaries of a big crowd in cache.
        for c in range(0, between_idx.size, _CHUNK):
            i = between_idx[c : c + _CHUNK]
            q = quat.slerp(self.quats[f0[i]], self.quats[f1[i]], a[i, None])
            t0 = trans[f0[i]]
            t = t0 + a[i, None, None] * (trans[f1[i]] - t0)
            w = self.world_from_local(q, t, None if G is None else G[i])
            out[i] = self.skin_from_world(w) if skin else w
        return out

    def skin_from_world(self, world: np.ndarray) -> np.ndarray:
        """(..., J, 4, 4) ``W · W_rest^-1`` from world matrices (..., J, 4, 4)."""
        if not self._rest_is_translation:
            return world @ self.rest_inverse
        # The BVH rest pose has no rotation, W_rest^-1 = T(-p): W · T(-p) = [R, t - R p].
        out = world.copy()
        out[..., :3, 3:] -= world[..., :3, :3] @ self.rest_world[:, :3, 3:]
        return out

    def world_from_local(
        self, quats: np.ndarray, trans: np.ndarray, G: np.ndarray | None = None
    ) -> np.ndarray:
        """(..., J, 4, 4) world matrices from local (..., J, 4) quaternions and (..., J, 3)
        translations: one matmul per tree level, not per joint. ``G`` (..., 4, 4), if
        given, is applied to the roots (so to every joint)."""
        nj = self.num_joints
        # Slot J is an identity: the ancestor of the roots in the pointer jumping below.
        acc = np.zeros(quats.shape[:-2] + (nj + 1, 4, 4))
        acc[..., :nj, :3, :3] = quat.to_matrices(quats)
        acc[..., :nj, :3, 3] = trans
        acc[..., 3, 3] = 1.0
        acc[..., nj, :3, :3] = np.eye(3)
        if G is not None:
            acc[..., self.roots, :, :] = G[..., None, :, :] @ acc[..., self.roots, :, :]
        count = int(np.prod(quats.shape[:-2], dtype=np.int64))
        if count <= _JUMP_MAX:
            # Pointer jumping: A_j <- A_anc(j) · A_j, anc <- anc(anc); after
            # ceil(log2(depth + 1)) rounds every A_j is the whole product root..j:
            # fewer (if larger) products than one per tree level, which is what
            # counts for a handful of characters.
            for anc in self._jumps:
                acc[..., :nj, :, :] = acc[..., anc, :, :] @ acc[..., :nj, :, :]
            return acc[..., :nj, :, :]
        local = acc[..., :nj, :, :]
        world = np.empty_like(local)
        for lv, par in zip(self.levels, self.level_parents, strict=True):
            if par[0] < 0:  # depth 0: roots
                world[..., lv, :, :] = local[..., lv, :, :]
            else:
                world[..., lv, :, :] = world[..., par, :, :] @ local[..., lv, :, :]
        return world


def _pointer_jumps(parents: np.ndarray) -> list[np.ndarray]:
    """Ancestor index arrays for :meth:`Track.world_from_local`'s pointer jumping:
    round k uses each joint's 2^k-th ancestor, ``J`` (an identity) past the root."""
    nj = len(parents)
    anc = np.where(np.asarray(parents) < 0, nj, parents).astype(np.int64)
    jumps = []
    while np.any(anc < nj):
        jumps.append(anc)
        ext = np.append(anc, nj)
        anc = ext[anc]
    return jumps


def pose_players(players) -> list[tuple[np.ndarray, np.ndarray]]:
    """Current ``(W, W · W_rest^-1)`` of many players, (J, 4, 4) float64 each.

    Players on a whole frame read their track's tables (no work); players
    between frames are slerped and composed down the tree *together*, one
    vectorised pass for every group sharing a skeleton shape, whatever motion
    each plays; the rare others (at rest, crossfading) are posed one by one.
    """
    out: list[tuple[np.ndarray, np.ndarray] | None] = [None] * len(players)
    groups: dict[tuple, list] = {}
    for n, p in enumerate(players):
        pos = p.sample_position()
        if pos is None:
            out[n] = (p.world_matrices(), p.skin_matrices())
            continue
        tr = p.track
        nf = tr.num_frames
        f0 = min(max(int(pos), 0), nf - 1)
        a = pos - f0
        f1 = (f0 + 1) % nf if p.mode == "loop" else min(f0 + 1, nf - 1)
        if a <= 0.0 or f1 == f0:
            out[n] = (tr.world(p.root_motion)[f0], tr.skin(p.root_motion)[f0])
            continue
        groups.setdefault(tr.skeleton_key, []).append((n, tr, f0, f1, a, p.root_motion))
    for items in groups.values():
        tr0, rm0 = items[0][1], items[0][5]
        a = np.array([it[4] for it in items])
        if all(it[1] is tr0 and it[5] == rm0 for it in items):  # a crowd on one motion
            i0 = np.array([it[2] for it in items])
            i1 = np.array([it[3] for it in items])
            q0, q1 = tr0.quats[i0], tr0.quats[i1]
            t0, t1 = tr0.trans(rm0)[i0], tr0.trans(rm0)[i1]
        else:
            q0 = np.stack([tr.quats[f0] for _, tr, f0, _, _, _ in items])
            q1 = np.stack([tr.quats[f1] for _, tr, _, f1, _, _ in items])
            t0 = np.stack([tr.trans(rm)[f0] for _, tr, f0, _, _, rm in items])
            t1 = np.stack([tr.trans(rm)[f1] for _, tr, _, f1, _, rm in items])
        q = quat.slerp(q0, q1, a[:, None])
        world = tr0.world_from_local(q, t0 + a[:, None, None] * (t1 - t0))
        if all(it[1] is tr0 for it in items):
            skin = tr0.skin_from_world(world)
        elif all(it[1]._rest_is_translation for it in items):
            rest_p = np.stack([it[1].rest_world[:, :3, 3:] for it in items])
            skin = world.copy()
            skin[..., :3, 3:] -= world[..., :3, :3] @ rest_p
        else:
            skin = world @ np.stack([it[1].rest_inverse for it in items])
        for k, it in enumerate(items):
            out[it[0]] = (world[k], skin[k])
    return out  # type: ignore[return-value]


class PoseBank:
    """The tables of several tracks of one skeleton shape, concatenated, so that a crowd
    playing any mix of them is gathered with one index per table (see
    :func:`absolute_poses`).

    Args:
        tracks: tracks with equal :attr:`Track.skeleton_key`.
    """

    def __init__(self, tracks) -> None:
        self.tracks = list(tracks)
        t0 = self.tracks[0]
        if any(t.skeleton_key != t0.skeleton_key for t in self.tracks):
            raise ValueError("tracks: need one skeleton shape")
        self.index = {id(t): k for k, t in enumerate(self.tracks)}
        self.start = np.cumsum([0] + [t.num_frames for t in self.tracks]).tolist()
        nj = self.num_joints = t0.num_joints
        self.quats = np.concatenate([t.quats for t in self.tracks])
        #: [root_motion] (sum F, J, 3)
        self.trans = np.stack([np.concatenate([t.trans(rm) for t in self.tracks])
                               for rm in (False, True)])
        self.rest_is_translation = all(t._rest_is_translation for t in self.tracks)
        self.rest_p = np.stack([t.rest_world[:, :3, 3:] for t in self.tracks])  # (T, J, 3, 1)
        self.rest_inverse = np.stack([t.rest_inverse for t in self.tracks])
        self._skin: dict[bool, np.ndarray] = {}
        # Pointer jumping as in Track.world_from_local, above the roots slot J (the
        # placement G) and above it slot J + 1 (an identity, its own ancestor): every
        # product ends as G times the chain root..j, so G costs no product of its own.
        anc = np.where(t0.parents < 0, nj, t0.parents).astype(np.int64)
        self.jumps = []
        while np.any(anc <= nj):
            self.jumps.append(anc)
            anc = np.append(anc, [nj + 1, nj + 1])[anc]
        # Joints whose translation never changes (no position channels, usually all
        # but the root): written once into the work arrays, not interpolated per frame.
        varying = np.any(self.trans != self.trans[:1, :1], axis=(0, 1, 3))
        var = np.flatnonzero(varying)
        run = var.size and var[-1] - var[0] + 1 == var.size
        self.varying = slice(int(var[0]), int(var[-1]) + 1) if run else var
        # Per (root motion, row): the moving joints' translation and its step to the
        # next frame (wrapping per track, as looping does), flattened: one gather per
        # frame, and t0 + a (t1 - t0) rounds exactly as the two-row form.
        nxt = np.concatenate([s + (np.arange(t.num_frames) + 1) % max(t.num_frames, 1)
                              for s, t in zip(self.start[:-1], self.tracks, strict=True)])
        tv = self.trans[:, :, var]
        self.num_rows = int(self.start[-1])
        self.trans_step = np.stack([tv, tv[:, nxt] - tv], axis=2).reshape(
            (2 * self.num_rows, 2) + tv.shape[2:])  # (2 * sum F, 2, V, 3)
        nl = self.num_joints
        self._const_local = np.zeros((nl, 4, 4))
        self._const_local[:, :3, 3] = self.trans[0, 0] if self.trans.shape[1] else 0.0
        self._const_local[:, 3, 3] = 1.0
        if self.rest_is_translation:
            self._fold_rest(t0.parents, varying)
        # Work array slots: local matrices [0, J), two ping-pong blocks [J, 2J), [2J, 3J),
        # then G (slot 3J) and an identity (3J + 1) that every round reads in place.
        self._gather = []
        src = 0
        for r, anc in enumerate(self.jumps):
            ext = np.where(anc < nl, anc + src, np.where(anc == nl, 3 * nl, 3 * nl + 1))
            dst = -1 if r == len(self.jumps) - 1 else (nl if src != nl else 2 * nl)
            self._gather.append((ext.astype(np.int64), src, dst))
            src = dst
        self._work: dict[int, np.ndarray] = {}

    def _fold_rest(self, parents: np.ndarray, varying: np.ndarray) -> None:
        """Per track, the (J, 4, 32) linear maps from a joint's quaternion to its
        ``L(q)`` and to ``X_j``, whose product ``L[:3] · X_j`` is the 3x4 local matrix
        with the rest pose folded in, ``T(p_parent) · B_j · T(-p_j) = [R, u - R p]``
        (``u = t + p_parent``; the moving joints' own t is added per frame). Composed
        down the tree these give ``W · W_rest^-1`` directly: the telescoping
        ``T(p) T(-p)`` between parent and child cancels."""
        sl, sr = quat._LR_SIGN
        idx = quat._LR_INDEX
        conj = np.array([1.0, -1.0, -1.0, -1.0])
        p = self.rest_p[..., 0]  # (T, J, 3)
        p_par = np.where((parents < 0)[None, :, None], 0.0, p[:, np.maximum(parents, 0)])
        u = p_par + np.where(varying[:, None], 0.0, self._const_local[:, :3, 3])[None]
        nt, nj = p.shape[:2]
        k = np.zeros((nt, nj, 4, 32))
        for r in range(4):
            for c in range(4):
                src = idx[r, c]
                k[:, :, src, 4 * r + c] += sl[r, c]  # L(q)
                if c < 3:
                    k[:, :, src, 16 + 4 * r + c] += sr[r, c]  # R(q̄), rotation columns
                    # column 3: R(q̄)[:, :3] (-p) + L(q̄) [u, 0], so that L · it = u - R p
                    k[:, :, src, 16 + 4 * r + 3] += sr[r, c] * -p[..., c] + \
                        sl[r, c] * conj[src] * u[..., c]
        self.fold = k
        self.fold_shared = bool(np.all(k == k[:1]))

    def work(self, m: int) -> np.ndarray:
        """(m, 3 J + 2, 4, 4) work array for ``m`` poses (see ``__init__``), constant
        entries filled in."""
        if m not in self._work:
            nj = self.num_joints
            w = np.zeros((m, 3 * nj + 2, 4, 4))
            w[:, :nj] = self._const_local
            w[:, 3 * nj + 1] = np.eye(4)
            self._work[m] = w
        return self._work[m]

    def skin(self, root_motion: bool) -> np.ndarray:
        """(sum F, J, 4, 4) every track's ``W · W_rest^-1`` table, concatenated."""
        if root_motion not in self._skin:
            self._skin[root_motion] = np.concatenate([t.skin(root_motion) for t in self.tracks])
        return self._skin[root_motion]


def absolute_poses(bank: PoseBank, players, G: np.ndarray, positions=None) -> np.ndarray:
    """(n, J, 4, 4) float64 ``G · W · W_rest^-1`` of ``players`` (n) at once.

    Every player must play a track of ``bank`` and sample it plainly
    (``sample_position()`` not None); ``positions``, if given, are those
    sample positions (n floats), already asked for. Players on a whole frame read the skin
    table; the others are slerped (:func:`quat.slerp_rows`) and composed by pointer
    jumping, all together, with ``G`` (n, 4, 4) folded in above the roots. Equal to
    ``G @ player.skin_matrices()`` to rounding.
    """
    n, nj = len(players), bank.num_joints
    start, index = bank.start, bank.index
    i0, i1, a, rm, tk, bk, whole = [], [], [], [], [], [], []
    if positions is None:
        positions = [p.sample_position() for p in players]
    for k, (p, pos) in enumerate(zip(players, positions, strict=True)):
        t = index[id(p.tracks[p.index])]
        nf = start[t + 1] - start[t]
        f0 = min(max(int(pos), 0), nf - 1)
        f1 = (f0 + 1) % nf if p.mode == "loop" else min(f0 + 1, nf - 1)
        base = start[t]
        if pos - f0 <= 0.0 or f1 == f0:
            whole.append((k, base + f0, p.root_motion))
            continue
        i0.append(base + f0)
        i1.append(base + f1)
        a.append(pos - f0)
        rm.append(p.root_motion)
        tk.append(t)
        bk.append(k)
    if not i0:
        out = np.empty((n, nj, 4, 4))
    else:
        m = len(i0)
        nr = bank.num_rows
        rows = np.array([i0, i1, [i + nr * r for i, r in zip(i0, rm, strict=True)]])
        wt = np.array(a)[:, None]
        q = quat.slerp_rows(bank.quats.take(rows[:2], axis=0), wt)
        work = bank.work(m)
        fold = bank.rest_is_translation
        if fold:  # the local matrices with W_rest^-1 folded in: two products in all
            k = bank.fold[0] if bank.fold_shared else bank.fold.take(np.array(tk), axis=0)
            lr = np.matmul(q[..., None, :], k).reshape((m, nj, 2, 4, 4))
            np.matmul(lr[..., 0, :3, :], lr[..., 1, :, :], out=work[:, :nj, :3, :])
        else:
            quat.rotations_into(q, work[:, :nj, :3, :3])
        if bank.trans_step.shape[2]:
            ts = bank.trans_step.take(rows[2], axis=0)
            ts[:, 1] *= wt[:, :, None]
            ts[:, 0] += ts[:, 1]
            if fold:
                work[:, :, :3, 3][:, bank.varying] += ts[:, 0]
            else:
                work[:, :, :3, 3][:, bank.varying] = ts[:, 0]
        between = np.array(bk) if whole else None
        work[:, 3 * nj] = G if between is None else G[between]
        pal = np.empty((m, nj, 4, 4))  # fresh: callers keep it while others are reposed
        for idx, src, dst in bank._gather:
            np.matmul(work.take(idx, axis=1), work[:, src : src + nj],
                      out=pal if dst < 0 else work[:, dst : dst + nj])
        if not fold:
            pal = pal @ bank.rest_inverse[np.array(tk)]
        if between is None:
            return pal
        out = np.empty((n, nj, 4, 4))
        out[between] = pal
    if whole:
        k = np.array([w[0] for w in whole])
        f = np.array([w[1] for w in whole])
        rms = {w[2] for w in whole}
        if len(rms) == 1:
            out[k] = G[k, None] @ bank.skin(rms.pop())[f]
        else:
            for r in rms:
                sel = np.array([w[2] == r for w in whole])
                out[k[sel]] = G[k[sel], None] @ bank.skin(r)[f[sel]]
    return out
