"""The bulk readers: every ``v``/``vt``/``vn`` number and every face corner of
a file at once, with numpy. Each returns None to decline (any text that is not
of the plain form it checks for); the reference path then reads the statements
one by one and owns every error message."""

from __future__ import annotations

import numpy as np

from engine.formats.obj.common import (
    _F32_MAX,
    _F_SLASH_TO_SPACE,
    _FACE_CHARS,
    _FLOAT_CHARS,
    _SLASH_TO_SPACE,
    _Corners,
)


def _fast_floats(data: bytes, offsets: np.ndarray, kw: bytes, lo: int, hi: int,
                 need: int) -> np.ndarray | None:
    """All numbers of ``v``/``vt``/``vn`` statements at once, or None to decline.

    Returns values (n, max(count, need)) float64, zero-padded where a statement
    has fewer. Declines on any character outside plain decimal numbers, a count
    outside [lo, hi], or a token that is not exactly one number within float32.
    """
    n = offsets.size
    if data.translate(None, _FLOAT_CHARS + kw):
        return None
    block = bytearray(data)  # keywords get blanked in here when needed
    a = np.frombuffer(block, np.uint8)
    vals = None
    counts = _canonical_counts(data, kw, n)
    if counts is not None:
        if counts.min() < lo or counts.max() > hi:
            return None
        total = int(counts.sum())
        vals = _fixed_point(data, kw, total)
        if vals is None:
            vals = _fromstring_floats(block, a, offsets, len(kw))
        if vals is None or vals.size != total:
            vals = None  # spaces miscounted (two in a row, a trailing one): count tokens
    if vals is None or counts is None:
        for k in range(len(kw)):
            a[offsets + k] = 32
        if bytes(block).translate(None, _FLOAT_CHARS):
            return None
        ws = a <= 32
        ts = (np.flatnonzero(ws[1:] != ws[:-1]) + 1)[0::2]
        counts = np.diff(np.searchsorted(ts, np.append(offsets, a.size)))
        if counts.min() < lo or counts.max() > hi:
            return None
        vals = _fromstring_floats(block, a, offsets, 0)
        if vals is None or vals.size != ts.size:
            return None
    if not bool((np.abs(vals) <= _F32_MAX).all()):
        return None  # also NaN / inf
    c = int(counts[0])
    if bool((counts == c).all()):
        out = vals.reshape(n, c)
        return out if c >= need else np.pad(out, ((0, 0), (0, need - c)))
    width = max(int(counts.max()), need)
    out = np.zeros((n, width))
    first = np.cumsum(counts) - counts
    for k in range(width):
        rows = np.flatnonzero(counts > k)
        out[rows, k] = vals[first[rows] + k]
    return out


def _plain_floats(data: bytes, kw: bytes, n: int, lo: int, hi: int) -> np.ndarray | None:
    """(n, c) values when every statement is the keyword and c fixed-decimal numbers
    after single spaces (``v %.6f %.6f %.6f``), or None. One translate gives both
    the character check and the layout; the rest is :func:`_fixed_point`."""
    skel = data.translate(None, b"0123456789.-")
    c = skel.find(b"\n") - len(kw)
    if not lo <= c <= hi or skel != (kw + b" " * c + b"\n") * n:
        return None
    vals = _fixed_point(data, kw, n * c, plain=True)
    # (Within float32 by construction: below 2**53 / 10, with at least one decimal.)
    return None if vals is None else vals.reshape(n, c)


def _canonical_counts(data: bytes, kw: bytes, n: int) -> np.ndarray | None:
    """Numbers per statement when each one follows one space (an upper bound when
    spaces repeat, so the caller checks the total); None if the shape is other."""
    if b"\t" in data:
        return None
    skel = data.translate(None, b"0123456789.-+eE")
    c = skel.find(b"\n") - len(kw)
    if c >= 0 and skel == (kw + b" " * c + b"\n") * n:
        return np.full(n, c, np.int64)
    if any(skel.count(ch) != n for ch in set(kw)):
        return None
    nl = np.flatnonzero(np.frombuffer(skel, np.uint8) == 10)
    return np.diff(nl, prepend=-1) - 1 - len(kw)


def _fromstring_floats(block: bytearray, a: np.ndarray, offsets: np.ndarray,
                       kwlen: int) -> np.ndarray | None:
    for k in range(kwlen):
        a[offsets + k] = 32
    try:
        return np.fromstring(bytes(block), dtype=np.float64, sep=" ")
    except ValueError:
        return None


def _fixed_point(data: bytes, kw: bytes, total: int, plain: bool = False) -> np.ndarray | None:
    """Numbers written with one fixed count of decimals (``%.6f``), exactly as
    ``float()`` reads them, or None: each token's digits are read as one integer
    and divided by 10**F (both exact in float64, so the quotient is correctly
    rounded). ``plain``: the caller has checked that the text holds no exponent
    and no '+'."""
    if not plain and (b"e" in data or b"E" in data or b"+" in data):
        return None
    a = np.frombuffer(data, np.uint8)
    dots = np.flatnonzero(a == 46)
    if dots.size != total or not total:
        return None
    tail = data[dots[0] + 1 : dots[0] + 20]
    f = len(tail) - len(tail.lstrip(b"0123456789"))
    # Each '.' must be followed by f characters and a blank, before the next '.',
    # so each token has one; the integer count below then proves those are
    # digits (a '-' would split a token in two).
    if not 0 < f <= 15 or dots[-1] + f + 1 >= a.size or not (a[dots + f + 1] <= 32).all():
        return None
    if not (dots[1:] > dots[:-1] + f + 1).all():
        return None
    try:
        ints = np.fromstring(data.translate(None, b"." + kw), dtype=np.int64, sep=" ")
    except ValueError:
        return None
    # (min and max, not abs: abs(-2**63) is still negative, and a clamped value is
    # out of the exact range either way.)
    if ints.size != total or ints.max() >= 2**53 or ints.min() <= -(2**53):
        return None
    vals = ints / 10.0**f
    zero = np.flatnonzero(ints == 0)
    if zero.size and b"-" in data:  # "-0.000000" is -0.0
        # Token k holds dot k; walk back over its integer digits (all zeros) to
        # the byte before them.
        at = dots[zero] - 1
        while True:
            more = np.flatnonzero(a[at] == 48)
            if not more.size:
                break
            at[more] -= 1
        vals[zero[a[at] == 45]] = -0.0
    return vals



def _fast_faces(data: bytes, offsets: np.ndarray, canonical: bool = True) -> _Corners | None:
    """All face corners at once, or None to decline (then the reference path runs).

    Accepts only digits, ``-``, ``/`` and blanks, every corner ``v``, ``v/vt``,
    ``v//vn`` or ``v/vt/vn`` with no empty field, and exactly one integer per
    field. A 0 found here is left for the caller to report.
    """
    got = _canonical_faces(data, offsets.size) if canonical else None
    if got is not None:
        return got
    block = bytearray(data)
    a = np.frombuffer(block, np.uint8)
    a[offsets] = 32
    if block.translate(None, _FACE_CHARS):
        return None
    ws = a <= 32
    edges = np.flatnonzero(ws[1:] != ws[:-1]) + 1
    ts, te = edges[0::2], edges[1::2]
    counts = np.diff(np.searchsorted(ts, np.append(offsets, a.size)))
    sp = np.flatnonzero(a == 47)
    nc = ts.size
    if sp.size == 0:
        nsl = np.zeros(nc, np.int64)
        first = last = sp
    elif sp.size == 2 * nc and (ts < sp[0::2]).all() and (sp[1::2] < te).all():
        nsl = np.full(nc, 2, np.int64)
        first, last = sp[0::2], sp[1::2]
    elif sp.size == nc and (ts < sp).all() and (sp < te).all():
        nsl = np.ones(nc, np.int64)
        first = last = sp
    else:
        lo = np.searchsorted(sp, ts)
        nsl = np.searchsorted(sp, te) - lo
        if nsl.max() > 2:
            return None
        top = sp.size - 1
        first = sp[np.minimum(lo, top)]
        last = sp[np.clip(lo + nsl - 1, 0, top)]
    dbl = np.zeros(nc, bool)
    if sp.size:
        has = nsl > 0
        f, l = (first, last) if has.all() else (first[has], last[has])
        left, right = a[f - 1], a[l + 1]
        if not (((left >= 48) | (left == 45)).all() and ((right >= 48) | (right == 45)).all()):
            return None  # an empty field ("1/ 2", "/1"): the reference path decides
        dbl = (nsl == 2) & (last == first + 1)
    nv = nsl + 1 - dbl
    try:
        vals = np.fromstring(bytes(block.translate(_SLASH_TO_SPACE)), dtype=np.int64, sep=" ")
    except ValueError:
        return None
    if not _plain_range(vals):
        return None
    if vals.size != int(nv.sum()):
        return None
    zero_face = _zero_face(vals, nv, counts)
    if (nv == 3).all():
        m = vals.reshape(nc, 3)
        return _Corners(counts, m[:, 0].copy(), m[:, 1].copy(), m[:, 2].copy(), zero_face)
    if (nv == 1).all():
        z = np.zeros(nc, np.int64)
        return _Corners(counts, vals, z, z.copy(), zero_face)
    off = np.cumsum(nv) - nv
    has_t = (nsl >= 1) & ~dbl
    has_n = nsl == 2
    top = vals.size - 1
    v = vals[off]
    t = np.where(has_t, vals[np.minimum(off + 1, top)], 0)
    n = np.where(has_n, vals[np.minimum(off + 1 + has_t, top)], 0)
    return _Corners(counts, v, t, n, zero_face)


def _plain_range(vals: np.ndarray) -> bool:
    """Whether every index read is far from int64's ends: numpy saturates a longer
    number (and drops its sign), so those are left to the reference path."""
    return not vals.size or (int(vals.max()) < 2**62 and int(vals.min()) > -(2**62))


def _zero_face(vals: np.ndarray, per_corner: np.ndarray | int, counts: np.ndarray) -> int:
    """The face holding the first 0 among the parsed values, or -1."""
    zeros = np.flatnonzero(vals == 0)
    if not zeros.size:
        return -1
    if isinstance(per_corner, int):
        corner = int(zeros[0]) // per_corner
    else:
        corner = int(np.searchsorted(np.cumsum(per_corner), zeros[0], side="right"))
    return int(np.searchsorted(np.cumsum(counts), corner, side="right"))


def _canonical_faces(data: bytes, n: int) -> _Corners | None:
    """Faces as exporters write them, or None: ``f`` and one space before each
    corner, no tab, no trailing blank, no ``-``, every corner in one format
    (``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn``). The shape of the text without
    its digits gives the corner counts (no per-byte positions); an empty field
    shows as a missing value, since every non-empty field is one integer."""
    skel = data.translate(None, b"0123456789")  # shape checked below, every byte
    end = skel.find(b" ", 2)
    nl = skel.find(b"\n")
    k = (nl if end < 0 or end > nl else end) - 2
    if k < 0 or k > 2:
        return None
    unit = b" " + b"/" * k
    # Every line is 'f', units and a newline: n lines that each start with the
    # only n 'f's, and the units (disjoint) cover every other byte.
    sk = np.frombuffer(skel, np.uint8)
    lines = np.flatnonzero(sk == 10)
    if lines.size != n or skel.count(b"f") != n or len(skel) != 2 * n + skel.count(unit) * (k + 1):
        return None
    if sk[0] != 102 or not (sk[lines[:-1] + 1] == 102).all():
        return None
    counts = (np.diff(lines, prepend=-1) - 2) // (k + 1)
    total = int(counts.sum())
    del skel, sk, lines  # (memory: the numbers below are the peak)
    try:
        vals = np.fromstring(data.translate(_F_SLASH_TO_SPACE), dtype=np.int64, sep=" ")
    except ValueError:
        return None
    if not _plain_range(vals):
        return None
    per = k + 1
    if k == 2 and vals.size == 2 * total and data.count(b"//") == total:
        per = 2  # every corner is v//vn: one '//' in each, both fields there
    elif vals.size != total * per:
        return None
    zero_face = _zero_face(vals, per, counts)
    m = vals.reshape(total, per)
    none = np.zeros(total, np.int64)
    if per == 1:
        return _Corners(counts, m[:, 0], none, none, zero_face)
    # Column views, not copies: every later step makes new arrays from them.
    if per == 2:
        if k == 2:
            return _Corners(counts, m[:, 0], none, m[:, 1], zero_face)
        return _Corners(counts, m[:, 0], m[:, 1], none, zero_face)
    return _Corners(counts, m[:, 0], m[:, 1], m[:, 2], zero_face)

