"""Polygon geometry the loaders share: triangulating faces of any size."""

from __future__ import annotations

import bisect
import math
from typing import NamedTuple

import numpy as np

__all__ = ["EAR_CLIP_MAX", "ear_clip", "newell_normal", "polygon_cut", "triangulate",
           "triangulate_polygon"]


def _cross(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row-wise cross product of (q, 3) arrays as three (q,) columns (np.cross
    costs several times more on short rows)."""
    ax, ay, az = a[:, 0], a[:, 1], a[:, 2]
    bx, by, bz = b[:, 0], b[:, 1], b[:, 2]
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


def _dot(a: tuple[np.ndarray, ...], b: tuple[np.ndarray, ...]) -> np.ndarray:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


class Triangulation(NamedTuple):
    """The triangles of all faces, and the faces cut as fans because they are
    not simple (self-intersecting or touching) or have no area."""

    triangles: np.ndarray  # (T, 3) corner indices
    fanned: np.ndarray  # indices of those faces


def triangulate(pos: np.ndarray, cv: np.ndarray, counts: np.ndarray) -> Triangulation:
    """(T, 3) corner indices, faces in order, each face's triangles together;
    and the faces of more than :data:`EAR_CLIP_MAX` corners that were fanned
    because they are not simple (see :func:`polygon_cut`)."""
    nf = counts.size
    first = np.cumsum(counts) - counts
    ntri = counts - 2
    tfirst = np.cumsum(ntri) - ntri
    total = int(ntri.sum())
    if (counts == 3).all():
        return Triangulation(np.arange(3 * nf, dtype=np.int64).reshape(nf, 3),
                             np.zeros(0, np.int64))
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
    fanned: list[int] = []
    for f in np.flatnonzero(counts > 4).tolist():
        c0, n = int(first[f]), int(counts[f])
        local, how = polygon_cut(pos[cv[c0 : c0 + n]])
        if how == "fan":
            fanned.append(f)
        tri[tfirst[f] : tfirst[f] + n - 2] = c0 + local
    return Triangulation(tri, np.array(fanned, np.int64))


#: Polygons up to this many corners are ear-clipped here; larger ones are cut
#: by the convex test, the star rounds or the plane sweep, in O(n log n) time
#: and O(n) memory.
EAR_CLIP_MAX = 64


def triangulate_polygon(points: np.ndarray) -> np.ndarray:
    """(n - 2, 3) int64 corner indices of one polygon (n, 3), in input winding
    (the triangles of :func:`polygon_cut`)."""
    return polygon_cut(points)[0]


def polygon_cut(points: np.ndarray) -> tuple[np.ndarray, str]:
    """The triangles of one polygon (n, 3) as (n - 2, 3) int64 corner indices in
    input winding, and how they were cut.

    Up to :data:`EAR_CLIP_MAX` corners: :func:`ear_clip` (``"ear_clip"``).
    Larger, in the best-fit plane: the fan from corner 0 when the polygon is
    convex (``"convex"``: what ear clipping gives too); vectorised rounds of
    ears when it is star-shaped (``"star"``: from its centroid, from the origin
    of its coordinates, or from a point of its kernel found by a linear
    program, :func:`_kernel_point`, tried when many corners turn back along
    both axes); else a plane sweep (``"sweep"``, :func:`_sweep`) that proves
    the polygon simple while it cuts it into monotone pieces. A polygon that
    is not simple (two edges cross, overlap or touch) or has no area gets the
    fan (``"fan"``): every corner kept, in its winding. Memory O(n); time
    O(n log n) comparisons (the kernel search adds a few linear programs of at
    most a few thousand edges).
    """
    p = np.asarray(points, np.float64)
    n = len(p)
    if n <= EAR_CLIP_MAX:
        return np.asarray(ear_clip(p), np.int64).reshape(-1, 3), "ear_clip"
    fan = _fan(np.arange(n))
    xy = _project(p)
    if xy is None:
        return fan, "fan"
    if _convex(xy):
        return fan, "convex"
    # From its centroid, else from the origin of its coordinates (a face
    # modelled round it, whose kernel may be too thin to hold the centroid).
    for k in (xy.mean(axis=0), np.zeros(2)):
        star = _star_ears(xy, k)
        if star is not None:
            return star, "star"
    # When many corners turn back along both axes (the sweep would meet each
    # as a start, split, end or merge), a kernel point is looked for first.
    ranks = _sweep_rank(xy[:, 0], xy[:, 1]), _sweep_rank(xy[:, 1], -xy[:, 0])
    if min(ranks[0][1], ranks[1][1]) * 8 > n:
        k = _kernel_point(xy)
        star = None if k is None else _star_ears(xy, k)
        if star is not None:
            return star, "star"
    got = _sweep(xy, ranks)
    return (fan, "fan") if got is None else (got, "sweep")


def _star_ears(xy: np.ndarray, k: np.ndarray) -> np.ndarray | None:
    """Triangles of a polygon (counter-clockwise) that is star-shaped from the
    point k, or None when it is not (or the rounds stall).

    Seen from a point k of its kernel, a star-shaped polygon's corners turn
    strictly counter-clockwise, once round; and then every convex corner whose
    triangle does not hold k is an ear (any other corner inside it would lie
    between its neighbours as seen from k). So ears are cut in vectorised
    rounds, no two adjacent at once, and the polygon left stays star-shaped:
    a few O(n) rounds (a face of 50,000 spikes is one round and a fan). When
    a round finds few ears, the sweep cuts what is left.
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
        if pick.size * 16 < m:  # few ears a round: the sweep cuts the rest
            rest = _sweep(p)
            if rest is None:
                return None
            cut.append(idx[rest])
            return np.concatenate(cut)
        cut.append(np.stack([idx[pick - 1], idx[pick], idx[(pick + 1) % m]], axis=1))
        idx = np.delete(idx, pick)
    cut.append(idx.reshape(1, 3))
    return np.concatenate(cut)


def _kernel_point(xy: np.ndarray) -> np.ndarray | None:
    """A point well inside the kernel of a polygon (counter-clockwise), or None
    when it has no kernel with room in it (not star-shaped).

    The Chebyshev centre of the edges' half-planes (the point farthest inside
    all of them) is a linear program in (x, y, r); it is solved on a sample of
    the edges, and the edges whose lines the point is too close to (less than
    half the sample's r) are added until none is (a few rounds of at most 512
    edges each, not one program of n constraints).
    """
    from scipy.optimize import linprog

    centre = xy.mean(axis=0)
    p = xy - centre
    d = np.roll(p, -1, axis=0) - p
    length = np.hypot(d[:, 0], d[:, 1])
    ok = length > 0
    p, d, length = p[ok], d[ok], length[ok]
    lo, hi = p.min(axis=0), p.max(axis=0)
    scale = float((hi - lo).max())
    if not scale > 0 or not np.isfinite(scale):
        return None
    # Inside edge i by r: cross(d_i, k - p_i) >= r |d_i|, i.e. a_i . k + r <= b_i.
    a = np.stack([d[:, 1], -d[:, 0]], axis=1) / length[:, None]
    b = (d[:, 1] * p[:, 0] - d[:, 0] * p[:, 1]) / length
    m = len(b)
    rows = np.unique(np.linspace(0, m - 1, min(m, 512)).astype(np.int64))
    bounds = [(float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1])), (None, scale)]
    for _ in range(16):
        got = linprog(np.array([0.0, 0.0, -1.0]), A_ub=np.c_[a[rows], np.ones(rows.size)],
                      b_ub=b[rows], bounds=bounds, method="highs")
        if got.status != 0 or got.x is None:
            return None
        k = np.asarray(got.x[:2], np.float64)
        r = float(got.x[2])
        if not r > 1e-12 * scale:
            return None
        slack = b - a @ k
        close = np.flatnonzero(slack < 0.5 * r)
        if close.size == 0:
            return k + centre
        if close.size > 512:
            close = close[np.argpartition(slack[close], 512)[:512]]
        rows = np.union1d(rows, close)
    return None


# Corner kinds of the sweep (along x, ties by y): both neighbours after the
# corner (start: convex, split: reflex), both before (end, merge), or one
# each, with the inside above (on a lower chain) or below (on an upper chain).
_START, _SPLIT, _END, _MERGE, _LOWER, _UPPER = range(6)


def _sweep(xy: np.ndarray, ranks: tuple[tuple[np.ndarray, int], tuple[np.ndarray, int]]
           | None = None) -> np.ndarray | None:
    """Triangles (local indices, counter-clockwise) of a simple polygon
    (counter-clockwise, (n, 2)), or None when it is not simple.

    One plane sweep (de Berg et al., ch. 3: helpers, split and merge corners)
    cuts the polygon into monotone pieces by diagonals while it checks, as
    Shamos and Hoey's sweep does, every pair of edges that become neighbours
    in the sweep status: any crossing or touching of edges that do not follow
    each other stops it. Each piece is then cut by the linear stack walk
    along its two chains. Corners repeated one after another are cut off as
    flat triangles first; the sweep runs along x, or along y when fewer
    corners turn back that way (the status holds at most one edge per such
    corner). O(n log n) time, O(n) memory. ``ranks``: the two
    :func:`_sweep_rank` of xy when already known.
    """
    n = len(xy)
    keep = (xy != np.roll(xy, 1, axis=0)).any(axis=1)
    if not keep.all():
        kept = np.flatnonzero(keep)
        if kept.size < 3:
            return None
        inner = _sweep(xy[kept])
        if inner is None:
            return None
        # Each dropped corner j (on its predecessor): (j - 1, j, next kept corner).
        drop = np.flatnonzero(~keep)
        after = kept[np.searchsorted(kept, drop) % kept.size]
        return np.concatenate([kept[inner], np.stack([(drop - 1) % n, drop, after], axis=1)])
    if ranks is None:
        ranks = _sweep_rank(xy[:, 0], xy[:, 1]), _sweep_rank(xy[:, 1], -xy[:, 0])
    (rank_x, turns_x), (rank_y, turns_y) = ranks
    if turns_y < turns_x:  # a quarter turn, exact: (x, y) -> (y, -x)
        q, rank = np.stack([xy[:, 1], -xy[:, 0]], axis=1), rank_y
    else:
        q, rank = xy, rank_x
    ring = np.arange(n)
    prv, nxt = np.roll(ring, 1), np.roll(ring, -1)
    cr = _cross2(q - q[prv], q[nxt] - q)
    back = (cr == 0) & (((q[prv] - q) * (q[nxt] - q)).sum(axis=1) > 0)
    if back.any():  # an edge doubling back over the one before it
        return None
    after_p, after_n = rank[prv] > rank, rank[nxt] > rank
    kind = np.where(after_p & after_n, np.where(cr > 0, _START, _SPLIT),
                    np.where(~after_p & ~after_n, np.where(cr > 0, _END, _MERGE),
                             np.where(after_n, _LOWER, _UPPER)))
    # Edge e runs from corner e to e + 1; L its end first in the sweep, R the other.
    first_e = np.where(rank < rank[nxt], ring, nxt)
    last_e = np.where(rank < rank[nxt], nxt, ring)
    order = np.argsort(rank)
    got = _sweep_diagonals(q, kind, first_e, last_e, order)
    if got is None:
        return None
    pieces = _pieces(q, got)
    tri = None if pieces is None else _cut_monotone(q, rank, pieces)
    if tri is None:
        return None
    # A last check, vectorised: every triangle in the polygon's winding (or
    # flat) and their area the polygon's, so that they cover it once.
    a, b, c = xy[tri[:, 0]], xy[tri[:, 1]], xy[tri[:, 2]]
    area2 = _cross2(b - a, c - a)
    poly2 = float(_cross2(xy, np.roll(xy, -1, axis=0)).sum())
    total = float(np.abs(area2).sum())
    if (tri.shape[0] != n - 2 or not poly2 > 0
            or float(-area2[area2 < 0].sum()) > 1e-12 * total
            or abs(total - poly2) > 1e-9 * poly2):
        return None
    return tri


def _sweep_rank(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, int]:
    """Each corner's place in the sweep along x (ties by y, then by index), and
    how many corners have both neighbours on the same side of them."""
    order = np.lexsort((y, x))
    rank = np.empty(len(x), np.int64)
    rank[order] = np.arange(len(x))
    before = rank[np.roll(np.arange(len(x)), 1)] > rank
    after = rank[np.roll(np.arange(len(x)), -1)] > rank
    return rank, int((before == after).sum())


def _sweep_diagonals(q: np.ndarray, kind_a: np.ndarray, first_a: np.ndarray,
                     last_a: np.ndarray, order_a: np.ndarray) -> list[tuple[int, int]] | None:
    """The diagonals that cut a polygon into pieces monotone along the sweep, or
    None when two edges that do not follow each other cross or touch."""
    n = len(q)
    X: list[float] = q[:, 0].tolist()
    Y: list[float] = q[:, 1].tolist()
    kind: list[int] = kind_a.tolist()
    first: list[int] = first_a.tolist()
    last: list[int] = last_a.tolist()
    lx: list[float] = q[first_a, 0].tolist()
    ly: list[float] = q[first_a, 1].tolist()
    dx: list[float] = (q[last_a, 0] - q[first_a, 0]).tolist()
    dy: list[float] = (q[last_a, 1] - q[first_a, 1]).tolist()
    helper = [-1] * n
    status: list[int] = []  # the edges the sweep line crosses, from below
    diagonals: list[tuple[int, int]] = []
    merge = _MERGE

    def hits(e: int, f: int) -> bool:
        """Whether edges e and f (not following each other) share a point."""
        if e - f in (1, -1, n - 1, 1 - n):
            return False  # consecutive: their shared corner (no edge doubles back)
        ax, ay, adx, ady = lx[e], ly[e], dx[e], dy[e]
        bx, by, bdx, bdy = lx[f], ly[f], dx[f], dy[f]
        fl, fr = first[f], last[f]
        o1 = adx * (Y[fl] - ay) - ady * (X[fl] - ax)
        o2 = adx * (Y[fr] - ay) - ady * (X[fr] - ax)
        if (o1 > 0 and o2 > 0) or (o1 < 0 and o2 < 0):
            return False
        el, er = first[e], last[e]
        o3 = bdx * (Y[el] - by) - bdy * (X[el] - bx)
        o4 = bdx * (Y[er] - by) - bdy * (X[er] - bx)
        if (o3 > 0 and o4 > 0) or (o3 < 0 and o4 < 0):
            return False
        if o1 == 0 and o2 == 0:  # on one line: do their extents meet?
            return (max((X[el], Y[el]), (X[fl], Y[fl]))
                    <= min((X[er], Y[er]), (X[fr], Y[fr])))
        return True

    def below(v: int) -> int:
        """How many status edges pass below corner v; -1 when one passes
        through it (the status holds no edge of v)."""
        lo, hi = 0, len(status)
        qx, qy = X[v], Y[v]
        while lo < hi:
            mid = (lo + hi) >> 1
            e = status[mid]
            o = dx[e] * (qy - ly[e]) - dy[e] * (qx - lx[e])
            if o > 0:
                lo = mid + 1
            elif o < 0:
                hi = mid
            else:
                return -1
        return lo

    def find(e: int, v: int) -> int:
        """Where edge e (an edge of corner v) is in the status; -1 if not."""
        if len(status) > 256:
            lo, hi = 0, len(status)
            qx, qy = X[v], Y[v]
            while lo < hi:
                mid = (lo + hi) >> 1
                f = status[mid]
                if dx[f] * (qy - ly[f]) - dy[f] * (qx - lx[f]) > 0:
                    lo = mid + 1
                else:
                    hi = mid
            for j in (lo, lo + 1, lo - 1):
                if 0 <= j < len(status) and status[j] == e:
                    return j
        try:
            return status.index(e)
        except ValueError:
            return -1

    ylo: list[float] = np.minimum(q[first_a, 1], q[last_a, 1]).tolist()
    yhi: list[float] = np.maximum(q[first_a, 1], q[last_a, 1]).tolist()

    try:
        for v in order_a.tolist():
            k = kind[v]
            ep = v - 1 if v else n - 1  # the edge into v
            en = v  # the edge out of v
            if k == _LOWER or k == _UPPER:  # one edge in, the next out, in one place
                old, new = (ep, en) if k == _LOWER else (en, ep)
                p = status.index(old) if len(status) <= 256 else find(old, v)
                if p < 0:
                    return None
                if k == _LOWER:
                    h = helper[ep]
                    helper[en] = v
                else:
                    if p == 0:
                        return None
                    below_e = status[p - 1]
                    h = helper[below_e]
                    helper[below_e] = v
                if h < 0:
                    return None
                if kind[h] == merge:
                    diagonals.append((v, h))
                status[p] = new
                lo_n, hi_n = ylo[new], yhi[new]
                if p:
                    f = status[p - 1]
                    if yhi[f] >= lo_n and hi_n >= ylo[f] and hits(new, f):
                        return None
                if p + 1 < len(status):
                    f = status[p + 1]
                    if yhi[f] >= lo_n and hi_n >= ylo[f] and hits(new, f):
                        return None
            elif k == _START or k == _SPLIT:
                p = below(v)
                if p < 0:
                    return None
                if k == _START:
                    status[p:p] = [en, ep]
                else:
                    if p == 0:
                        return None
                    below_e = status[p - 1]
                    h = helper[below_e]
                    if h < 0:
                        return None
                    diagonals.append((v, h))
                    helper[below_e] = v
                    status[p:p] = [ep, en]
                helper[en] = v
                if (p and hits(status[p], status[p - 1])) or (
                        p + 2 < len(status) and hits(status[p + 1], status[p + 2])):
                    return None
            else:  # end or merge: its two edges leave the status, side by side
                low, high = (ep, en) if k == _END else (en, ep)
                p = status.index(low) if len(status) <= 256 else find(low, v)
                if p < 0 or p + 1 >= len(status) or status[p + 1] != high:
                    return None
                h = helper[ep]
                if h < 0:
                    return None
                if kind[h] == merge:
                    diagonals.append((v, h))
                del status[p : p + 2]
                if k == _MERGE:
                    if p == 0:
                        return None
                    below_e = status[p - 1]
                    h = helper[below_e]
                    if h < 0:
                        return None
                    if kind[h] == merge:
                        diagonals.append((v, h))
                    helper[below_e] = v
                if 0 < p < len(status) and hits(status[p - 1], status[p]):
                    return None
    except ValueError:  # an edge that should be in the status is not
        return None
    if status:
        return None
    return diagonals


def _pieces(q: np.ndarray, diagonals: list[tuple[int, int]]) -> list[list[int]] | None:
    """The pieces the diagonals cut a polygon (counter-clockwise) into, each as
    its corners counter-clockwise; None if the walks round them take more steps
    than a planar cut can (diagonals that cross, from rounding)."""
    n = len(q)
    if not diagonals:
        return [list(range(n))]
    X: list[float] = q[:, 0].tolist()
    Y: list[float] = q[:, 1].tolist()
    around: dict[int, list[int]] = {}
    for a, b in set(diagonals):
        if (a - b) % n in (0, 1, n - 1):
            continue  # (an edge of the polygon, not a diagonal)
        around.setdefault(a, [(a - 1) % n, (a + 1) % n]).append(b)
        around.setdefault(b, [(b - 1) % n, (b + 1) % n]).append(a)
    for v, ws in around.items():
        xv, yv = X[v], Y[v]
        ws.sort(key=lambda w: math.atan2(Y[w] - yv, X[w] - xv))
    # Next diagonal corner at or after each corner along the boundary.
    marks = sorted(around)
    pieces: list[list[int]] = []
    seen: set[tuple[int, int]] = set()
    budget = 4 * n + 8 * len(diagonals) + 16
    for a in marks:
        for b in around[a]:
            if (a, b) in seen or b == (a - 1) % n:
                continue
            # Walk the face on the left of a -> b.
            piece: list[int] = []
            u, w = a, b
            while (u, w) not in seen:
                budget -= 1
                if budget < 0:
                    return None
                if u in around:
                    seen.add((u, w))
                if w == (u + 1) % n and w not in around:
                    # Along the boundary to the next corner with a diagonal.
                    j = bisect.bisect_left(marks, w)
                    stop = marks[j] if j < len(marks) else marks[0]
                    end = w + (stop - w) % n - 1  # (stop - 1, unwrapped)
                    piece.append(u)
                    if end < n:
                        piece.extend(range(w, end))
                    else:
                        piece.extend(range(w, n))
                        piece.extend(range(0, end - n))
                    u, w = (stop - 1) % n, stop
                    continue
                piece.append(u)
                ws = around[w]
                u, w = w, ws[ws.index(u) - 1]
            pieces.append(piece)
    return pieces


def _cut_monotone(q: np.ndarray, rank_a: np.ndarray,
                  pieces: list[list[int]]) -> np.ndarray | None:
    """Triangles of pieces monotone along the sweep (counter-clockwise), by the
    stack walk along their two chains merged in sweep order."""
    X: list[float] = q[:, 0].tolist()
    Y: list[float] = q[:, 1].tolist()
    rank: list[int] = rank_a.tolist()
    side = [0] * len(q)  # 0: lower chain, 1: upper chain
    out: list[int] = []
    for piece in pieces:
        k = len(piece)
        if k < 3:
            return None
        rk = [rank[v] for v in piece]
        i0 = rk.index(min(rk))
        i1 = rk.index(max(rk))
        rot = piece[i0:] + piece[:i0]
        j1 = (i1 - i0) % k
        for v in rot[: j1 + 1]:
            side[v] = 0
        for v in rot[j1 + 1 :]:
            side[v] = 1
        u = sorted(rot, key=rank.__getitem__)
        stack = [u[0], u[1]]
        for j in range(2, k - 1):
            w = u[j]
            sw = side[w]
            if sw != side[stack[-1]]:
                if sw:
                    for i in range(len(stack) - 1):
                        out += (stack[i], stack[i + 1], w)
                else:
                    for i in range(len(stack) - 1):
                        out += (stack[i + 1], stack[i], w)
                stack = [u[j - 1], w]
            else:
                top = stack.pop()
                xw, yw = X[w], Y[w]
                while stack:
                    s = stack[-1]
                    xt, yt = X[top], Y[top]
                    turn = (xt - X[s]) * (yw - yt) - (yt - Y[s]) * (xw - xt)
                    if sw:
                        if turn >= 0:
                            break
                        out += (w, top, s)
                    else:
                        if turn <= 0:
                            break
                        out += (s, top, w)
                    top = stack.pop()
                stack.append(top)
                stack.append(w)
        w = u[k - 1]
        if side[stack[-1]]:
            for i in range(len(stack) - 1):
                out += (stack[i + 1], stack[i], w)
        else:
            for i in range(len(stack) - 1):
                out += (stack[i], stack[i + 1], w)
    return np.array(out, np.int64).reshape(-1, 3)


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

