"""World matrices down a joint tree: one batched product per tree level.

``W_j = W_parent(j) · L_j`` with ``L = T(translation) · R(rotation) · S(scale)``,
matrices acting on column vectors, float64, vectorised over joints and over any
leading axes (times, players).
"""

from __future__ import annotations

import numpy as np

from engine.asset import quat


def hierarchy_levels(parents: np.ndarray) -> list[np.ndarray]:
    """Joints grouped by depth: ``levels[d]`` (k,) int64 are the joints at depth d."""
    depth: list[int] = []
    for p in np.asarray(parents).tolist():
        depth.append(0 if p < 0 else depth[p] + 1)
    if not depth:
        return []
    d = np.asarray(depth)
    return [np.flatnonzero(d == k) for k in range(int(d.max()) + 1)]


def _index(a: np.ndarray) -> slice | np.ndarray:
    """Indices as a slice where they allow one (a view, no gather): a run of
    consecutive indices, or one index repeated (broadcast)."""
    if a.size and np.all(a == a[0]):
        return slice(int(a[0]), int(a[0]) + 1)
    if a.size and np.all(np.diff(a) == 1):
        return slice(int(a[0]), int(a[-1]) + 1)
    return a


def trs_matrices(translation: np.ndarray, rotation: np.ndarray,
                 scale: np.ndarray | None = None) -> np.ndarray:
    """(..., 4, 4) local matrices ``T · R · S`` of (..., 3) translations, (..., 4) unit
    quaternions ``(w, x, y, z)`` and optional (..., 3) scales."""
    rotation = np.asarray(rotation, np.float64)
    local = np.empty(rotation.shape[:-1] + (4, 4))
    quat.rotations_into(rotation, local[..., :3, :3])
    if scale is not None:
        local[..., :3, :3] *= np.asarray(scale, np.float64)[..., None, :]
    local[..., :3, 3] = translation
    local[..., 3, :] = (0.0, 0.0, 0.0, 1.0)
    return local


class Hierarchy:
    """The posing plan of one joint tree, computed once.

    Joints are renumbered level by level (depth 0, then 1, ...) so that each tree
    level is one slice, and the hierarchy is one batched product per level, each
    level's parents a gather (or a slice) of the level above.

    Args:
        parents: (J,) int, parents first, -1 for a root.
    """

    def __init__(self, parents: np.ndarray) -> None:
        p = np.array(parents, dtype=np.int64)
        p.flags.writeable = False
        self.parents = p
        #: Trees with equal keys can be posed in one pass.
        self.key = tuple(p.tolist())
        levels = hierarchy_levels(p)
        order = np.concatenate(levels) if levels else np.zeros(0, np.int64)
        self.order: np.ndarray | None = order
        self.inverse = np.argsort(order)
        if np.array_equal(order, np.arange(order.size)):
            self.order = None  # already in level order: no renumbering
        bounds = np.cumsum([0] + [lv.size for lv in levels])
        self.num_roots = int(bounds[1]) if levels else 0
        self._steps = [(slice(int(a), int(b)), _index(self.inverse[p[lv]]))
                       for a, b, lv in zip(bounds[1:-1], bounds[2:], levels[1:], strict=True)]

    @property
    def num_joints(self) -> int:
        return len(self.key)

    def world(self, local: np.ndarray, G: np.ndarray | None = None) -> np.ndarray:
        """(..., J, 4, 4) world matrices ``G · W`` from local matrices (..., J, 4, 4).
        ``G`` (..., 4, 4), if given, is applied at the roots (so to every joint)."""
        if self.order is not None:
            local = local.take(self.order, axis=-3)
        out = np.empty_like(local)
        r = slice(0, self.num_roots)
        if G is None:
            out[..., r, :, :] = local[..., r, :, :]
        else:
            np.matmul(G[..., None, :, :], local[..., r, :, :], out=out[..., r, :, :])
        for lv, par in self._steps:
            np.matmul(out[..., par, :, :], local[..., lv, :, :], out=out[..., lv, :, :])
        return out if self.order is None else out.take(self.inverse, axis=-3)

    def world_from_local(self, quats: np.ndarray, trans: np.ndarray,
                         scales: np.ndarray | None = None,
                         G: np.ndarray | None = None) -> np.ndarray:
        """(..., J, 4, 4) world matrices of local quaternions (..., J, 4), translations
        (..., J, 3) and optional scales (..., J, 3) (``G`` as in :meth:`world`)."""
        return self.world(trs_matrices(trans, quats, scales), G)
