"""Polygon geometry the loaders share: triangulating faces of any size."""

from __future__ import annotations

import numpy as np

__all__ = ["EAR_CLIP_MAX", "ear_clip", "newell_normal", "triangulate", "triangulate_polygon"]


def _cross(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row-wise cross product of (q, 3) arrays as three (q,) columns (np.cross
    costs several times more on short rows)."""
    ax, ay, az = a[:, 0], a[:, 1], a[:, 2]
    bx, by, bz = b[:, 0], b[:, 1], b[:, 2]
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


def _dot(a: tuple[np.ndarray, ...], b: tuple[np.ndarray, ...]) -> np.ndarray:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def triangulate(pos: np.ndarray, cv: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """(T, 3) corner indices, faces in order, each face's triangles together."""
    nf = counts.size
    first = np.cumsum(counts) - counts
    ntri = counts - 2
    tfirst = np.cumsum(ntri) - ntri
    total = int(ntri.sum())
    if (counts == 3).all():
        return np.arange(3 * nf, dtype=np.int64).reshape(nf, 3)
    # Every face as the fan from its first corner (what triangles and convex
    # quads give), then the quads that need the other diagonal and the larger
    # polygons are overwritten.
    tri = np.empty((total, 3), np.int64)
    base = np.repeat(first, ntri)
    tri[:, 0] = base
    base += np.arange(1, total + 1) - np.repeat(tfirst, ntri)
    tri[:, 1] = base
    base += 1
    tri[:, 2] = base
    f4 = np.flatnonzero(counts == 4)
    if f4.size:
        c0 = first[f4]
        p = pos[cv[c0[:, None] + np.arange(4)]]  # (q, 4, 3)
        normal = _cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 1])
        t1 = _dot(_cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 1]), normal)
        t3 = _dot(_cross(p[:, 3] - p[:, 2], p[:, 0] - p[:, 3]), normal)
        flip = np.flatnonzero((t1 <= 0) | (t3 <= 0))
        if flip.size:
            c0, t0 = c0[flip, None], tfirst[f4[flip]]
            tri[t0] = c0 + np.array([0, 1, 3])
            tri[t0 + 1] = c0 + np.array([1, 2, 3])
    for f in np.flatnonzero(counts > 4).tolist():
        c0, n = int(first[f]), int(counts[f])
        local = triangulate_polygon(pos[cv[c0 : c0 + n]])
        tri[tfirst[f] : tfirst[f] + n - 2] = c0 + local
    return tri


#: Polygons up to this many corners are ear-clipped here; larger ones are cut
#: by the convex test, the star rounds or earcut, whose cost grows as n log n
#: typically, not n².
EAR_CLIP_MAX = 64


def triangulate_polygon(points: np.ndarray) -> np.ndarray:
    """(n - 2, 3) int64 corner indices of one polygon (n, 3), in input winding.

    Up to :data:`EAR_CLIP_MAX` corners: :func:`ear_clip`. Larger, in the
    best-fit plane: the fan from corner 0 when the polygon is convex (what ear
    clipping gives too); vectorised rounds of ears when it is star-shaped from
    its centroid or from the origin of its coordinates (:func:`_star_ears`:
    gears, flowers, spikes, random stars round the origin); else mapbox's
    earcut on the projection. When earcut cannot cut it into ``n - 2``
    triangles (self-intersecting or degenerate input), the fan. Memory is
    linear in n; time O(n) per round, earcut's O(n log n) typically (but
    seconds on a 100k-corner comb or a random star off the origin).
    """
    p = np.asarray(points, np.float64)
    n = len(p)
    if n <= EAR_CLIP_MAX:
        return np.asarray(ear_clip(p), np.int64).reshape(-1, 3)
    fan = np.empty((n - 2, 3), np.int64)
    fan[:, 0] = 0
    fan[:, 1] = np.arange(1, n - 1)
    fan[:, 2] = fan[:, 1] + 1
    xy = _project(p)
    if xy is None:
        return fan
    if _convex(xy):
        return fan
    # From its centroid, else from the origin of its coordinates (a face
    # modelled round it, whose kernel may be too thin to hold the centroid).
    for k in (xy.mean(axis=0), np.zeros(2)):
        star = _star_ears(xy, k)
        if star is not None:
            return star
    got = _earcut(xy, np.arange(n))
    return fan if got is None else got


def _star_ears(xy: np.ndarray, k: np.ndarray) -> np.ndarray | None:
    """Triangles of a polygon (counter-clockwise) that is star-shaped from the
    point k, or None when it is not (or the rounds stall).

    Seen from a point k of its kernel, a star-shaped polygon's corners turn
    strictly counter-clockwise, once round; and then every convex corner whose
    triangle does not hold k is an ear (any other corner inside it would lie
    between its neighbours as seen from k). So ears are cut in vectorised
    rounds, no two adjacent at once, and the polygon left stays star-shaped:
    a few O(n) rounds where earcut would search (a face of 50,000 spikes is one
    round and a fan).
    """
    d = xy - k
    angle = np.arctan2(d[:, 1], d[:, 0])
    step = np.mod(np.roll(angle, -1) - angle + np.pi, 2 * np.pi) - np.pi
    if not (step > 0).all() or abs(float(step.sum()) - 2 * np.pi) > 1e-6:
        return None
    idx = np.arange(len(xy))
    cut: list[np.ndarray] = []
    while idx.size > 3:
        p = xy[idx]
        if _convex(p):
            cut.append(_fan(idx))
            return np.concatenate(cut)
        prev, nxt = np.roll(p, 1, axis=0), np.roll(p, -1, axis=0)
        convex = _cross2(p - prev, nxt - p) > 0
        holds_k = ((_cross2(p - prev, k - prev) >= 0) & (_cross2(nxt - p, k - p) >= 0)
                   & (_cross2(prev - nxt, k - nxt) >= 0))
        ear = convex & ~holds_k
        if ear.all() or not ear.any():
            return None
        # No two adjacent: rotate so that corner 0 is not an ear, then take every
        # other corner of each run of ears.
        m = idx.size
        r = int(np.argmin(ear))
        order = np.roll(np.arange(m), -r)
        e = ear[order]
        pos = np.arange(m)
        run_start = np.maximum.accumulate(np.where(e & ~np.roll(e, 1), pos, 0))
        pick = np.sort(order[e & ((pos - run_start) % 2 == 0)])
        if pick.size * 16 < m:  # few ears a round: earcut cuts the rest
            rest = _earcut(xy, idx)
            if rest is None:
                return None
            cut.append(rest)
            return np.concatenate(cut)
        cut.append(np.stack([idx[pick - 1], idx[pick], idx[(pick + 1) % m]], axis=1))
        idx = np.delete(idx, pick)
    cut.append(idx.reshape(1, 3))
    return np.concatenate(cut)


def _earcut(xy: np.ndarray, idx: np.ndarray) -> np.ndarray | None:
    """mapbox's earcut on the polygon of corners ``idx`` (counter-clockwise):
    its triangles in that winding, or None when it cannot cut it into
    ``len(idx) - 2`` (self-intersecting or degenerate input)."""
    import mapbox_earcut

    sub = np.ascontiguousarray(xy[idx])
    m = idx.size
    got = mapbox_earcut.triangulate_float64(sub, np.array([m], np.uint32))
    if got.size != 3 * (m - 2):
        return None
    tri = got.astype(np.int64).reshape(-1, 3)
    a, b, c = sub[tri[:, 0]], sub[tri[:, 1]], sub[tri[:, 2]]
    flip = _cross2(b - a, c - a) < 0  # keep the input's winding
    tri[flip, 1], tri[flip, 2] = tri[flip, 2], tri[flip, 1].copy()
    return idx[tri]


def _cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]


def _fan(idx: np.ndarray) -> np.ndarray:
    tri = np.empty((idx.size - 2, 3), np.int64)
    tri[:, 0] = idx[0]
    tri[:, 1] = idx[1:-1]
    tri[:, 2] = idx[2:]
    return tri


def _convex(xy: np.ndarray) -> bool:
    """Whether a polygon (counter-clockwise) is convex: it never turns right
    (not even by the wiggle of coordinates rounded to few decimals, where the
    fan would put slivers outside it: the star rounds cut those) and winds
    once (a star polygon that only turns left winds more)."""
    d = np.roll(xy, -1, axis=0) - xy  # edge k runs from corner k to k + 1
    if (_cross2(d, np.roll(d, -1, axis=0)) < 0).any():
        return False
    angle = np.arctan2(d[:, 1], d[:, 0])
    step = np.mod(np.roll(angle, -1) - angle + np.pi, 2 * np.pi) - np.pi  # turn at k + 1
    return abs(float(step.sum()) - 2 * np.pi) < 1e-6


def _project(p: np.ndarray) -> np.ndarray | None:
    """The polygon in its best-fit plane, counter-clockwise there: (n, 2), or None
    when it has no area (or no finite normal)."""
    normal = newell_normal(p)
    length = float(np.linalg.norm(normal))
    if not length > 0.0 or not np.isfinite(length):
        return None
    w = normal / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(w[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(helper, w)
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    return np.stack([p @ u, p @ v], axis=1)


def newell_normal(points: np.ndarray) -> np.ndarray:
    """Newell's normal of a polygon (n, 3): twice its area vector (zero if degenerate)."""
    p = np.asarray(points, np.float64)
    q = np.roll(p, -1, axis=0)
    return np.array([
        np.sum((p[:, 1] - q[:, 1]) * (p[:, 2] + q[:, 2])),
        np.sum((p[:, 2] - q[:, 2]) * (p[:, 0] + q[:, 0])),
        np.sum((p[:, 0] - q[:, 0]) * (p[:, 1] + q[:, 1])),
    ])


def ear_clip(points: np.ndarray) -> list[tuple[int, int, int]]:
    """Triangulate one polygon (n >= 3, (n, 3) float) by ear clipping.

    The polygon is projected onto its best-fit plane (Newell normal), so the
    winding is counter-clockwise there. Tips are tried from corner 1 on, so a
    convex polygon gives the fan (0, i, i+1). A tip is an ear when it turns
    left and no other remaining corner lies in or on its triangle. When no ear
    is left (degenerate or self-intersecting input) the current tip is cut
    anyway, so there are always exactly ``n - 2`` triangles, in input winding.
    """
    n = len(points)
    if n == 3:
        return [(0, 1, 2)]
    normal = newell_normal(points)
    length = float(np.linalg.norm(normal))
    if not length > 0.0 or not np.isfinite(length):
        return [(0, i, i + 1) for i in range(1, n - 1)]
    w = normal / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(w[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(helper, w)
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    p = np.asarray(points, np.float64)
    xs = (p @ u).tolist()
    ys = (p @ v).tolist()
    scale = max(max(xs) - min(xs), max(ys) - min(ys)) or 1.0
    eps = 1e-12 * scale * scale

    def cross(o: int, a: int, b: int) -> float:
        return (xs[a] - xs[o]) * (ys[b] - ys[o]) - (ys[a] - ys[o]) * (xs[b] - xs[o])

    idx = list(range(n))
    tris: list[tuple[int, int, int]] = []
    k = 1
    fails = 0
    while len(idx) > 3:
        m = len(idx)
        k %= m
        a, b, c = idx[k - 1], idx[k], idx[(k + 1) % m]
        ear = cross(a, b, c) > eps
        if ear:
            for j in idx:
                if j in (a, b, c):
                    continue
                if (xs[j], ys[j]) in ((xs[a], ys[a]), (xs[b], ys[b]), (xs[c], ys[c])):
                    continue
                if cross(a, b, j) >= -eps and cross(b, c, j) >= -eps and cross(c, a, j) >= -eps:
                    ear = False
                    break
        if ear or fails >= m:
            tris.append((a, b, c))
            del idx[k]
            fails = 0
        else:
            k += 1
            fails += 1
    tris.append((idx[0], idx[1], idx[2]))
    return tris

