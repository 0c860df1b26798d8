"""Polygon geometry the loaders share: triangulating faces of any size."""

from __future__ import annotations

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
    ears when it is star-shaped from its centroid or from the origin of its
    coordinates (``"star"``); else a plane sweep (``"sweep"``, :func:`_sweep`) that proves
    the polygon simple while it cuts it into monotone pieces. A polygon that
    is not simple (two edges cross, overlap or touch) or has no area gets the
    fan (``"fan"``): every corner kept, in its winding. Memory O(n); time
    about O(n log n) comparisons.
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
    got = _sweep(xy)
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


# Corner kinds of the sweep (along x, ties by y): both neighbours after the
# corner (start: convex, split: reflex), both before (end, merge), or one
# each, with the inside above (on a lower chain) or below (on an upper chain).
_START, _SPLIT, _END, _MERGE, _LOWER, _UPPER = range(6)


def _sweep(xy: np.ndarray) -> np.ndarray | None:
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
    corner). About O(n log n) time (bisection and short walks), O(n)
    memory.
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
    (rank_x, turns_x), (rank_y, turns_y) = (_sweep_rank(xy[:, 0], xy[:, 1]),
                                            _sweep_rank(xy[:, 1], -xy[:, 0]))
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
    pieces = _pieces(q, rank, got)
    tri = None if pieces is None else _cut_monotone(q, *pieces)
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
                     last_a: np.ndarray, order_a: np.ndarray) -> list[int] | None:
    """The diagonals that cut a polygon into pieces monotone along the sweep (the
    corners of each, one after the other), or None when two edges that do not
    follow each other cross or touch.

    The status (the edges the sweep line crosses, from below) is a doubly
    linked list, ``up`` and ``dn``, between two sentinel edges (n below
    everything, n + 1 above), so that a corner whose edge is replaced by the
    next one, and an end or merge corner whose two edges leave, cost O(1).
    Only a start or split corner looks for its place: by bisection over
    ``samp``, a sorted sample of the status, then a short walk up the list;
    a walk longer than 8 edges adds the edge it stopped at and the one
    half-way to the sample. An edge that leaves the status stays in the
    sample as a forward (``fwd``) to the edge that took its place, or to the
    one just below it, so the sample stays in order; a probe follows the
    forwards and keeps the end, and once as many edges have left as the
    sample holds, it is rebuilt without them.
    """
    n = len(q)
    bot, top = n, n + 1
    inf = math.inf
    X: list[float] = q[:, 0].tolist()
    Y: list[float] = q[:, 1].tolist()
    kind: list[int] = kind_a.tolist()
    # Edge e from its first end along the sweep (lx, ly), by (dx, dy); the
    # sentinels are the lines y = -inf and y = +inf.
    lx: list[float] = q[first_a, 0].tolist() + [0.0, 0.0]
    ly: list[float] = q[first_a, 1].tolist() + [-inf, inf]
    dx: list[float] = (q[last_a, 0] - q[first_a, 0]).tolist() + [1.0, 1.0]
    dy: list[float] = (q[last_a, 1] - q[first_a, 1]).tolist() + [0.0, 0.0]
    up = [-1] * (n + 2)
    dn = [-1] * (n + 2)
    up[bot], dn[top] = top, bot
    samp = [bot]
    fwd = [-1] * (n + 2)
    left = 0  # edges that left the status since the sample was rebuilt
    helper = [-1] * n
    diagonals: list[int] = []  # (v, h) after one another
    merge = _MERGE

    # Pairs of edges that became neighbours in the status, checked (vectorised,
    # :func:`_meet`) every few thousand corners, before a long walk, and at the
    # end: the first crossing or touching along the sweep is between two
    # neighbours met before it, and until then the sweep is sound.
    pair_e: list[int] = []
    pair_f: list[int] = []

    def apart() -> bool:
        """Whether no pending pair of edges meets (and then forget them)."""
        met = bool(pair_e) and _meet(q, first_a, last_a, np.array(pair_e), np.array(pair_f))
        pair_e.clear()
        pair_f.clear()
        return not met

    def below(v: int) -> int:
        """The status edge just below corner v; -1 when one passes through it
        (the status holds no edge of v)."""
        qx, qy = X[v], Y[v]
        lo, hi = 1, len(samp)
        while lo < hi:
            mid = (lo + hi) >> 1
            e = samp[mid]
            if fwd[e] >= 0:
                while fwd[e] >= 0:
                    e = fwd[e]
                samp[mid] = e
            o = dx[e] * (qy - ly[e]) - dy[e] * (qx - lx[e])
            if o > 0:
                lo = mid + 1
            elif o < 0:
                hi = mid
            else:
                return -1
        e = start = samp[lo - 1]
        while fwd[e] >= 0:
            e = start = fwd[e]
        steps = 0
        while True:
            f = up[e]
            o = dx[f] * (qy - ly[f]) - dy[f] * (qx - lx[f])
            if o > 0:
                e = f
                steps += 1
                if steps == 64 and not apart():
                    return -1
            elif o < 0:
                break
            else:
                return -1
        if steps > 8:  # sample the edge it stopped at and the one half-way
            half = start
            for _ in range(steps // 2):
                half = up[half]
            samp[lo:lo] = [half, e]
        return e

    def rebuild() -> None:
        """The sample with its forwards followed and repeats dropped."""
        out: list[int] = []
        e0 = -1
        for e in samp:
            while fwd[e] >= 0:
                e = fwd[e]
            if e != e0:
                out.append(e)
                e0 = e
        samp[:] = out

    for v, k in zip(order_a.tolist(), kind_a[order_a].tolist(), strict=True):
        ep = v - 1 if v else n - 1  # the edge into v
        en = v  # the edge out of v
        if k == _LOWER or k == _UPPER:  # one edge in, the next out, in one place
            old, new = (ep, en) if k == _LOWER else (en, ep)
            b = dn[old]
            if b < 0:  # (not in the status)
                return None
            t = up[old]
            if k == _LOWER:
                h = helper[ep]
                helper[en] = v
            else:
                if b == bot:
                    return None
                h = helper[b]
                helper[b] = v
            if h < 0:
                return None
            if kind[h] == merge:
                diagonals += (v, h)
            up[b] = dn[t] = new
            dn[new], up[new] = b, t
            up[old] = dn[old] = -1
            fwd[old] = new
            left += 1
            pair_e += (new, new)
            pair_f += (b, t)
        elif k == _START or k == _SPLIT:
            b = below(v)
            if b < 0:
                return None
            t = up[b]
            if k == _START:
                low, high = en, ep
            else:
                if b == bot:
                    return None
                h = helper[b]
                if h < 0:
                    return None
                diagonals += (v, h)
                helper[b] = v
                low, high = ep, en
            up[b], dn[low], up[low], dn[high], up[high], dn[t] = low, b, high, low, t, high
            helper[en] = v
            pair_e += (low, high)
            pair_f += (b, t)
        else:  # end or merge: its two edges leave the status, side by side
            low, high = (ep, en) if k == _END else (en, ep)
            b = dn[low]
            if b < 0 or up[low] != high:
                return None
            h = helper[ep]
            if h < 0:
                return None
            if kind[h] == merge:
                diagonals += (v, h)
            t = up[high]
            up[b], dn[t] = t, b
            up[low] = dn[low] = up[high] = dn[high] = -1
            fwd[low] = fwd[high] = b
            left += 2
            if left > len(samp):
                rebuild()
                left = 0
            if k == _MERGE:
                if b == bot:
                    return None
                h = helper[b]
                if h < 0:
                    return None
                if kind[h] == merge:
                    diagonals += (v, h)
                helper[b] = v
            pair_e.append(b)
            pair_f.append(t)
        if len(pair_e) > 8192 and not apart():
            return None
    if up[bot] != top or not apart():
        return None
    return diagonals


def _meet(q: np.ndarray, first: np.ndarray, last: np.ndarray, e: np.ndarray,
          f: np.ndarray) -> bool:
    """Whether any pair of edges e[i], f[i] of a polygon (each from its corner
    first to last along the sweep) that do not follow each other share a
    point; the sweep's sentinels (n and up) meet nothing."""
    n = len(q)
    d = (e - f) % n
    keep = (e < n) & (f < n) & (d != 1) & (d != n - 1)
    e, f = e[keep], f[keep]
    ax, ay = q[first[e], 0], q[first[e], 1]
    bx, by = q[first[f], 0], q[first[f], 1]
    ex, ey = q[last[e], 0], q[last[e], 1]
    fx, fy = q[last[f], 0], q[last[f], 1]
    y_apart = (np.maximum(ay, ey) < np.minimum(by, fy)) | (np.maximum(by, fy) < np.minimum(ay, ey))
    adx, ady, bdx, bdy = ex - ax, ey - ay, fx - bx, fy - by
    o1 = adx * (by - ay) - ady * (bx - ax)
    o2 = adx * (fy - ay) - ady * (fx - ax)
    o3 = bdx * (ay - by) - bdy * (ax - bx)
    o4 = bdx * (ey - by) - bdy * (ex - bx)
    apart = (y_apart | ((o1 > 0) & (o2 > 0)) | ((o1 < 0) & (o2 < 0))
             | ((o3 > 0) & (o4 > 0)) | ((o3 < 0) & (o4 < 0)))
    # On one line: do their extents meet (the later first end, in (x, y)
    # order, not after the earlier last end)?
    line = ~apart & (o1 == 0) & (o2 == 0)
    a_later = (ax > bx) | ((ax == bx) & (ay > by))
    px, py = np.where(a_later, ax, bx), np.where(a_later, ay, by)
    e_sooner = (ex < fx) | ((ex == fx) & (ey < fy))
    qx, qy = np.where(e_sooner, ex, fx), np.where(e_sooner, ey, fy)
    overlap = (px < qx) | ((px == qx) & (py <= qy))
    return bool((~apart & ~line).any() or (line & overlap).any())


def _pieces(q: np.ndarray, rank: np.ndarray, diagonals: list[int]
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The pieces the diagonals cut a polygon (counter-clockwise) into, as
    (corners, sides, starts): each piece's corners in sweep order, one after
    the other from ``starts[i]``, with the chain each corner is on (0: the
    lower, whose next corner round the piece comes later in the sweep; 1: the
    upper). None if the diagonals do not cut it into faces (they cross, from
    rounding).

    Vectorised on half-edges (the polygon's edges i -> i + 1 and each
    diagonal both ways): the face on the left of u -> w goes on along the
    spoke of w just clockwise of w -> u, so one sort of the spokes round the
    diagonals' corners by angle gives each half-edge its next, and pointer
    doubling labels the cycles (the pieces).
    """
    n = len(q)
    ring = np.arange(n)
    d = np.array(diagonals, np.int64).reshape(-1, 2)
    d = d[~np.isin((d[:, 0] - d[:, 1]) % n, (0, 1, n - 1))]  # (polygon edges)
    d = np.sort(d, axis=1)
    key = np.sort(d[:, 0] * n + d[:, 1])
    once = np.ones(key.size, bool)
    once[1:] = key[1:] != key[:-1]
    key = key[once]
    da, db = key // n, key % n
    m = da.size
    # Half-edges: i -> i + 1 (i < n), then da -> db, then db -> da.
    orig = np.r_[ring, da, db]
    dest = np.r_[np.roll(ring, -1), db, da]
    nxt = np.roll(ring, -1)
    nxt = np.r_[nxt, np.zeros(2 * m, np.int64)]
    if m:
        is_marked = np.zeros(n, bool)
        is_marked[da] = is_marked[db] = True
        marked = np.flatnonzero(is_marked)
        # Spokes round each marked corner w: out along its edge (w -> w + 1),
        # back along the edge into it (w -> w - 1, no half-edge of a piece),
        # and out along each diagonal; arrive: the half-edge that comes in
        # along the spoke's line (-1 for the first).
        h_diag = np.arange(n, n + 2 * m)
        s_orig = np.r_[marked, marked, orig[n:]]
        s_dest = np.r_[(marked + 1) % n, (marked - 1) % n, dest[n:]]
        s_half = np.r_[marked, np.full(marked.size, -1), h_diag]
        s_arrive = np.r_[np.full(marked.size, -1), (marked - 1) % n,
                         np.r_[h_diag[m:], h_diag[:m]]]
        ang = np.arctan2(q[s_dest, 1] - q[s_orig, 1], q[s_dest, 0] - q[s_orig, 0])
        o = np.lexsort((ang, s_orig))
        so = s_orig[o]
        i = np.arange(so.size)
        start = np.searchsorted(so, so, "left")
        end = np.searchsorted(so, so, "right") - 1
        prev = np.where(i == start, end, i - 1)
        arrive = s_arrive[o]
        has = arrive >= 0
        nxt[arrive[has]] = s_half[o][prev[has]]
        if (s_half[o][prev[has]] < 0).any():
            return None
    size = n + 2 * m
    if not (np.bincount(nxt, minlength=size) == 1).all():
        return None
    # Cycle labels by pointer doubling: after round k each half-edge holds the
    # least of the 2^k from it on, and once that is the same all along every
    # cycle (any window that holds the cycle's least), each is labelled.
    label = np.arange(size)
    jump = nxt
    while not (label == label[nxt]).all():
        label = np.minimum(label, label[jump])
        jump = jump[jump]
    by = np.argsort(label * n + rank[orig])
    lab = label[by]
    starts = np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]])
    if (np.diff(np.r_[starts, size]) < 3).any():
        return None
    corners = orig[by]
    sides = (rank[dest[by]] < rank[corners]).astype(np.int64)
    return corners, sides, starts


def _cut_monotone(q: np.ndarray, corners: np.ndarray, sides_a: np.ndarray,
                  starts: np.ndarray) -> np.ndarray:
    """Triangles of pieces monotone along the sweep (counter-clockwise), by the
    stack walk along their two chains merged in sweep order (the corners and
    chains of :func:`_pieces`; the walk holds places in ``corners``)."""
    X: list[float] = q[corners, 0].tolist()
    Y: list[float] = q[corners, 1].tolist()
    side: list[int] = sides_a.tolist()
    bounds: list[int] = [*starts.tolist(), len(corners)]
    out: list[int] = []
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        stack = [a, a + 1]
        for j in range(a + 2, b - 1):
            sw = side[j]
            if sw != side[stack[-1]]:
                if sw:
                    for i in range(len(stack) - 1):
                        out += (stack[i], stack[i + 1], j)
                else:
                    for i in range(len(stack) - 1):
                        out += (stack[i + 1], stack[i], j)
                stack = [j - 1, j]
            else:
                top = stack.pop()
                xw, yw = X[j], Y[j]
                while stack:
                    s = stack[-1]
                    xt, yt = X[top], Y[top]
                    turn = (xt - X[s]) * (yw - yt) - (yt - Y[s]) * (xw - xt)
                    if sw:
                        if turn >= 0:
                            break
                        out += (j, top, s)
                    else:
                        if turn <= 0:
                            break
                        out += (s, top, j)
                    top = stack.pop()
                stack.append(top)
                stack.append(j)
        j = b - 1
        if side[stack[-1]]:
            for i in range(len(stack) - 1):
                out += (stack[i + 1], stack[i], j)
        else:
            for i in range(len(stack) - 1):
                out += (stack[i], stack[i + 1], j)
    return corners[np.array(out, np.int64).reshape(-1, 3)]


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

