"""Automatic skinning weights for a static mesh and a skeleton: bone heat.

Baran and Popovic 2007 ("Automatic rigging and animation of 3D characters"):
treat each bone as a heat source and let heat diffuse over the surface, so a
vertex's weight for bone i is the equilibrium temperature ``w_i`` of

    (L + M H) w_i = M H p_i

with L the cotangent Laplacian of the surface, M the lumped vertex areas,
``H = diag(c / d^2)`` (d: distance from the vertex to its nearest bone) and
``p_i`` 1 where bone i is the nearest (shared where several tie). The matrix is
the same for every bone, so it is factored once and solved for all bones at
once. Two departures from the paper, both for robustness on real files:

* no visibility test for the nearest bone (the paper ray-casts); a vertex takes
  heat from its nearest bone by distance. Deep concavities next to an unrelated
  bone (an arm resting against the side) can pick that bone up;
* negative cotangents (obtuse triangles) are clamped to 0, which keeps the
  system an M-matrix: weights stay in [0, 1] and no bone's heat goes negative.

Weights are a function of position only: vertices that coincide at rest
(split by uv, normal or group) are welded before the solve and get identical
weights, so seams stay closed. Each vertex keeps its 4 largest weights, drops
those under ``min_weight`` and is renormalised.

Bones: the segment from a joint to each of its children (and End Sites) belongs
to that joint, since the joint's rotation moves it; a joint with no segment is
a point.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from engine.formats.model import Model
from engine.formats.motion import Motion
from engine.skinning.weighted import WeightedLayout

log = logging.getLogger(__name__)


def bone_segments(motion: Motion, rest_world: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The skeleton's bones as segments.

    Args:
        motion: the skeleton.
        rest_world: (J, 4, 4) rest-pose world matrices (default: the BVH rest pose,
            OFFSETs only).

    Returns:
        a, b: (B, 3) float64 segment ends; owner: (B,) int64 joint of each segment.
    """
    if rest_world is None:
        from engine.animation.pose import rest_world_matrices

        rest_world = rest_world_matrices(motion)
    pos = np.asarray(rest_world)[:, :3, 3]
    a, b, owner = [], [], []
    has = np.zeros(motion.num_joints, bool)
    for j, p in enumerate(np.asarray(motion.parents).tolist()):
        if p >= 0:
            a.append(pos[p])
            b.append(pos[j])
            owner.append(p)
            has[p] = True
    for j, off in zip(np.asarray(motion.end_site_parents).tolist(),
                      np.asarray(motion.end_site_offsets), strict=True):
        a.append(pos[j])
        b.append(np.asarray(rest_world)[j, :3, :3] @ off + pos[j])
        owner.append(j)
        has[j] = True
    for lone in np.flatnonzero(~has).tolist():
        a.append(pos[lone])
        b.append(pos[lone])
        owner.append(lone)
    return np.array(a, np.float64), np.array(b, np.float64), np.array(owner, np.int64)


def weld(positions: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge positions closer than ``tolerance`` (on a grid): (unique (U, 3), inverse (V,))."""
    p = np.asarray(positions, np.float64)
    if p.shape[0] == 0:
        return p.reshape(0, 3), np.zeros(0, np.int64)
    key = np.rint(p / max(tolerance, 1e-300)).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return p[first], inverse.reshape(-1)


def point_segment_distances(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(V, B) distances from (V, 3) points to (B, 3)-(B, 3) segments."""
    ab = b - a
    den = np.einsum("bi,bi->b", ab, ab)
    out = np.empty((p.shape[0], a.shape[0]))
    for k in range(a.shape[0]):  # B is tens: a loop over bones, vectorised over vertices
        ap = p - a[k]
        t = np.clip(ap @ ab[k] / den[k], 0.0, 1.0) if den[k] > 0 else np.zeros(p.shape[0])
        d = ap - t[:, None] * ab[k]
        out[:, k] = np.sqrt(np.einsum("vi,vi->v", d, d))
    return out


def cotangent_laplacian(p: np.ndarray, tri: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
    """(U, U) positive semi-definite cotangent Laplacian (negative cotangents clamped to 0)
    and (U,) lumped vertex areas."""
    n = p.shape[0]
    i, j, k = tri[:, 0], tri[:, 1], tri[:, 2]
    e0, e1, e2 = p[k] - p[j], p[i] - p[k], p[j] - p[i]  # opposite corners i, j, k
    cross = np.cross(e2, -e1)
    area2 = np.linalg.norm(cross, axis=1)
    safe = np.maximum(area2, 1e-300)

    def cot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.maximum(np.einsum("ti,ti->t", u, v) / safe, 0.0)

    c_i = cot(-e2, e1)  # angle at i, between edges to j and to k
    c_j = cot(-e0, e2)
    c_k = cot(-e1, e0)
    rows = np.concatenate([j, k, i, k, i, j])
    cols = np.concatenate([k, j, k, i, j, i])
    vals = 0.5 * np.concatenate([c_i, c_i, c_j, c_j, c_k, c_k])
    w = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
    lap = sp.diags(np.asarray(w.sum(axis=1)).reshape(-1)) - w
    area = np.zeros(n)
    for c in (i, j, k):
        np.add.at(area, c, area2 / 6.0)
    return lap.tocsr(), area


def bone_heat(positions: np.ndarray, triangles: np.ndarray, seg_a: np.ndarray,
              seg_b: np.ndarray, owner: np.ndarray, num_joints: int, *,
              max_influences: int = 4, min_weight: float = 0.01,
              heat: float = 1.0, allowed: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """Bone-heat weights.

    Args:
        positions: (V, 3) rest positions; triangles: (T, 3) indices.
        seg_a, seg_b, owner: the bones (see :func:`bone_segments`).
        num_joints: J.
        max_influences: weights kept per vertex (the largest).
        min_weight: weights below this are dropped before renormalising.
        heat: the paper's c (1: a vertex's own nearest bone dominates it).
        allowed: optional (V, J) bool, the bones each vertex may take heat from
            (its nearest is sought among them); rows with none allowed use all.

    Returns:
        joints: (V, max_influences) int64 joint indices; weights: (V, max_influences)
        float64 summing to 1 (unused influences weight 0).
    """
    t0 = time.perf_counter()
    p = np.asarray(positions, np.float64)
    nv = p.shape[0]
    extent = float(np.ptp(p, axis=0).max()) if nv else 1.0
    up, inv = weld(p, max(extent, 1e-12) * 1e-7)
    tri = inv[np.asarray(triangles, np.int64).reshape(-1, 3)]
    tri = tri[(tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])]
    nu = up.shape[0]
    d_seg = point_segment_distances(up, seg_a, seg_b)  # (U, B)
    d = np.full((nu, num_joints), np.inf)
    for j in range(num_joints):
        sel = owner == j
        if sel.any():
            d[:, j] = d_seg[:, sel].min(axis=1)
    if allowed is not None:
        allow = np.zeros((nu, num_joints), bool)
        np.logical_or.at(allow, inv, np.asarray(allowed, bool))
        allow[~allow.any(axis=1)] = True
        d = np.where(allow, d, np.inf)
    dmin = d.min(axis=1)
    floor = max(extent, 1e-12) * 1e-4
    nearest = d <= np.maximum(dmin, floor)[:, None] * 1.0001 + 1e-12
    pmat = nearest / nearest.sum(axis=1, keepdims=True)
    lap, area = cotangent_laplacian(up, tri)
    area = np.maximum(area, max(float(area.mean()) if nu else 1.0, 1e-300) * 1e-3)
    h = heat / np.maximum(dmin, floor) ** 2
    a = (lap + sp.diags(area * h)).tocsc()
    rhs = (area * h)[:, None] * pmat
    solve = spla.splu(a)
    w = np.clip(solve.solve(rhs), 0.0, None)  # (U, J)
    k = min(max_influences, num_joints)
    top = np.argsort(-w, axis=1, kind="stable")[:, :k]
    tw = np.take_along_axis(w, top, 1)
    tw[tw < min_weight * tw[:, :1]] = 0.0
    total = tw.sum(axis=1, keepdims=True)
    bad = total[:, 0] <= 0
    tw[bad] = 0.0
    tw[bad, 0] = 1.0
    top[bad, 0] = np.argmin(d[bad], axis=1)
    tw /= tw.sum(axis=1, keepdims=True)
    joints = np.zeros((nu, max_influences), np.int64)
    weights = np.zeros((nu, max_influences))
    joints[:, :k] = top
    weights[:, :k] = tw
    log.info("bone heat: %d vertices (%d welded), %d bones, %.0f ms", nv, nu, seg_a.shape[0],
             (time.perf_counter() - t0) * 1e3)
    return joints[inv], weights[inv]


def group_sources(model: Model, motion: Motion) -> np.ndarray | None:
    """(V, J) bool: for a vertex of an OBJ group named after a joint (the seed's segmented
    models), that joint, its parent and its children; every bone for other vertices.
    None when no group names a joint (an unsegmented mesh)."""
    from engine.animation.binding import normalise_name

    index = {normalise_name(n): j for j, n in enumerate(motion.joint_names)}
    parents = np.asarray(motion.parents)
    nj = motion.num_joints
    near = np.eye(nj, dtype=bool)
    for j, p in enumerate(parents.tolist()):
        if p >= 0:
            near[j, p] = near[p, j] = True
    allowed = np.zeros((model.num_vertices, nj), bool)
    seen = np.zeros(model.num_vertices, bool)
    bound = False
    tri = np.asarray(model.triangles, np.int64)
    for t_set, names in enumerate(model.group_sets):
        joint = next((index[normalise_name(n)] for n in names if normalise_name(n) in index),
                     None)
        if joint is None:
            continue
        bound = True
        verts = np.unique(tri[np.asarray(model.triangle_group_set) == t_set])
        allowed[verts] |= near[joint]
        seen[verts] = True
    if not bound:
        return None
    allowed[~seen] = True
    return allowed


def auto_weights(model: Model, motion: Motion, rest_world: np.ndarray | None = None, *,
                 use_groups: bool = True, **options: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Bone-heat weights of ``model`` for ``motion``'s skeleton at its rest pose.

    The model must be placed on the skeleton's rest pose in the same units (as
    the seed's segmented models are). On a segmented model (groups named after
    joints, ``use_groups``) a vertex takes heat only from its group's joint and
    that joint's neighbours, so the group's bone dominates inside the group and
    blends with the next bone across its seams. Returns (V, 4) joints and weights.
    """
    a, b, owner = bone_segments(motion, rest_world)
    allowed = group_sources(model, motion) if use_groups else None
    return bone_heat(model.positions, model.triangles, a, b, owner, motion.num_joints,
                     allowed=allowed, **options)  # type: ignore[arg-type]


def seam_gap(rest_positions: np.ndarray, posed: np.ndarray, extent: float | None = None
             ) -> float:
    """Largest distance, relative to the posed extent, between posed vertices that coincide
    at rest. ``posed`` is (V, 3) or (N, V, 3)."""
    p = np.asarray(posed, np.float64)
    if not p.size:  # an empty model has no seams
        return 0.0
    p = p.reshape((-1,) + p.shape[-2:])
    rest = np.asarray(rest_positions, np.float64)
    ext = float(np.ptp(rest, axis=0).max()) if rest.size else 1.0
    _, inv = weld(rest, max(ext, 1e-12) * 1e-7)
    order = np.argsort(inv, kind="stable")
    srt = inv[order]
    same = np.flatnonzero(srt[1:] == srt[:-1])
    if same.size == 0:
        return 0.0
    # compare each welded vertex's members with its first member
    first = order[np.searchsorted(srt, srt[same + 1])]
    other = order[same + 1]
    gap = np.linalg.norm(p[:, first] - p[:, other], axis=-1).max()
    if extent is None:
        extent = float(np.ptp(p.reshape(-1, 3), axis=0).max()) or 1.0
    return float(gap / extent)


def smooth_layout(model: Model, motion: Motion, rest_frame: int | None = None,
                  **options: Any) -> WeightedLayout:
    """``model``'s :class:`~engine.skinning.weighted.WeightedLayout` with bone-heat weights
    for ``motion``'s skeleton, at the rest pose the character plays from (``rest_frame``:
    None for the BVH rest pose, or a frame index)."""
    from engine.animation.pose import rest_world_matrices
    from engine.skinning.weighted import build_weighted_layout

    joints, weights = auto_weights(model, motion, rest_world_matrices(motion, rest_frame),
                                   **options)
    return build_weighted_layout(model, joints, weights, motion.num_joints)


def player_rest_frame(player: object) -> int | None:
    """The frame a character's player uses as its rest pose (None: the BVH rest pose)."""
    tracks = getattr(player, "tracks", None) or [getattr(player, "track", None)]
    return getattr(tracks[0], "rest_frame", None)
