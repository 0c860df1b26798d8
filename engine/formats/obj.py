"""Wavefront OBJ reader: text -> :class:`~engine.formats.model.Model`.

``load_obj(path)`` reads the file and its material libraries; ``parse_obj(text)``
parses text and reads nothing unless it is given a ``base_dir`` to find
``mtllib`` files in.

Statements
----------
- ``v x y z [w]`` (also ``v x y z r g b``: up to 7 numbers, only x y z are
  kept; ``w`` is a weight for rational curves and means nothing to polygons),
  ``vt u [v [w]]`` (``v`` defaults to 0), ``vn x y z``.
- ``f`` with corners ``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn`` (formats may
  differ between corners; empty trailing fields such as ``1/`` are absent
  ones). Positive indices count from 1 over the whole file (a face may name a
  vertex written after it); negative ones count back from the running total at
  the face's line. Triangles stay; quads split along the diagonal 0-2 unless
  vertex 1 or 3 is reflex (or collinear) in the quad's plane, then along 1-3;
  larger polygons are ear-clipped in their best-fit (Newell) plane, so concave
  ones come out right, and degenerate ones still give ``n - 2`` triangles
  without looping. A convex polygon gives the fan from its first corner, as in
  most tools. Winding is kept.
- ``g a b ...``: the faces that follow belong to every named group (``g``
  alone: to ``default``). Faces before any ``g`` are in ``default``. The
  statement's name tuple is a *group set*: ``Model.group_sets`` lists those
  that hold faces (in order of their first face) and
  ``Model.triangle_group_set`` gives each triangle's, so skinning can bind a
  face to the first name of its set that is a joint while ``Model.groups``
  lists the face under each name.
- ``o name``: ignored for grouping when the file has any ``g``; in a file
  without ``g`` each object's name is its faces' group.
- ``usemtl name`` (the rest of the line, so names may hold spaces), ``mtllib a.mtl
  b.mtl``: the whole rest of the line is tried as one file name first (names
  with spaces), then each word. Libraries apply to the whole file wherever the
  statement is.
- ``s`` is ignored; ``l``, ``p`` and unknown statements are skipped with one
  :class:`LoadWarning` per keyword.
- ``#`` starts a comment at the start of a line or of a token (``f 1 2 3 #
  tri``); ``\\`` at the end of a line continues the statement (not inside a
  comment); CR, CRLF and LF line ends and a UTF-8 BOM are accepted.

Materials
---------
Names used by ``usemtl`` are looked up in the libraries when materials are
loaded (``load_obj``, or ``parse_obj`` with ``base_dir`` or ``materials=``). A
name no library defines, a missing library and a missing texture file are
:class:`LoadWarning` s, and faces with an undefined name (or none) use the
material named ``default`` (a stock :class:`Material` unless a library defines
one by that name). When materials are not loaded, each ``usemtl`` name gets a
stock Material of that name, so the parts still follow the file.

Vertices and normals
--------------------
A vertex is a unique (``v``, ``vt``, ``vn``, group set) combination, vertices
in the order of those keys (group set first, so each set's vertices are one
run). Vertices no face uses are dropped. A corner without a normal (or whose
``vn`` has zero length) gets the area-weighted average of the normals of the
triangles of its group set that use its position, so a rigid part is never
smoothed with its neighbour; this holds per corner, also in faces that give
normals for some corners and not others. Given normals are normalised. A
position no triangle gives an area gets (0, 0, 1).

Triangles are ordered by material (stable: file order within one), materials
in order of first use, so each :class:`Part` is one run; ``Model.groups``
indexes the triangles after that sort.

Errors
------
A bad number, an index that is 0 or out of range, a face with fewer than 3
corners, bad vertex references, a continuation at the end of the file, a
UTF-16 or binary file raise :class:`ParseError` naming the line where the
statement begins; the first such error in the file wins, and no partial model
is ever returned. An empty file (or one without faces) is a valid empty Model.
Names must be UTF-8; other bytes are only allowed in comments.

Speed
-----
Statements are classified by their first characters with numpy; the numbers
of all ``v``/``vt``/``vn`` lines and all face corners are converted in bulk by
``numpy.fromstring`` after cheap checks that the text has the plain form
(``_fast_floats``, ``_fast_faces``); text that fails a check goes through the
per-statement reference path (``_slow_floats``, ``_slow_faces``), which also
writes every error message. The layouts exporters write are checked with one
``bytes.translate`` and a few counts each (``_plain_floats``,
``_canonical_faces``), and fixed-decimal numbers (``%.6f``) are read as
integers and divided by 10**F, exact and several times faster than numpy's
float reader. ``i/i/i`` corners (or corners without vt / vn) whose positions
each belong to one group set give the unique vertices from a table of the
positions, without a sort (``_unique_vertices``). ``_FAST = False`` turns all
of these off, which the tests use to compare them with the reference path.
"""

from __future__ import annotations

import logging
import os
import re
import warnings
from collections.abc import Sequence

import numpy as np

from engine.formats.errors import LoadWarning, ParseError
from engine.formats.model import DEFAULT_MATERIAL_NAME, Material, Model, Part
from engine.formats.mtl import (
    _cut_comment,
    check_text,
    check_textures,
    clean_path,
    decode,
    parse_number,
    read_mtl,
)

log = logging.getLogger(__name__)

__all__ = ["load_obj", "parse_obj"]

#: Tests switch this off to check that the bulk paths agree with the reference path.
_FAST = True

_EMPTY, _COMMENT, _V, _VT, _VN, _F, _S, _OTHER = range(8)
_BLANKS = (32, 9, 11, 12)  # space, tab, VT, FF: blanks inside a line
_INT = re.compile(rb"[-+]?\d+")
_CONT = re.compile(rb"\\[ \t\x0b\x0c]*\n")
_FLOAT_CHARS = b"0123456789.-+eE \t\n"
_FACE_CHARS = b"0123456789-/ \t\n"
_SLASH_TO_SPACE = bytes.maketrans(b"/", b" ")
_F_SLASH_TO_SPACE = bytes.maketrans(b"f/", b"  ")
_DIGITS_TO_ZERO = bytes.maketrans(b"123456789", b"000000000")
_KINDS = {_V: "v", _VT: "vt", _VN: "vn"}
#: (fewest, most) numbers per statement.
_ARITY = {_V: (3, 7), _VT: (1, 3), _VN: (3, 3)}
#: Columns the model uses (x y z, u v, x y z).
_NEED = {_V: 3, _VT: 2, _VN: 3}
_DEFAULT_SET = (DEFAULT_MATERIAL_NAME,)
_F32_MAX = float(np.finfo(np.float32).max)


def _first_two_table() -> np.ndarray:
    """Statement code by a line's first two bytes (``c0 | c1 << 8``): a one-letter
    keyword needs a blank or the line end after it; 'vt' / 'vn' are candidates
    that ``_Text._classify`` checks the third byte of."""
    table = np.full(65536, _OTHER, np.int8)
    for end in (*_BLANKS, 10):
        table[ord("v") | end << 8] = _V
        table[ord("f") | end << 8] = _F
        table[ord("s") | end << 8] = _S
    table[ord("v") | ord("t") << 8] = _VT
    table[ord("v") | ord("n") << 8] = _VN
    table[ord("#") | np.arange(256) << 8] = _COMMENT
    return table


_FIRST_TWO = _first_two_table()


def _find_byte(arr: np.ndarray, value: int, chunk: int = 1 << 18) -> np.ndarray:
    """Positions of ``value`` in a uint8 array; in chunks, so the temporary mask
    stays in cache instead of costing a fresh allocation of the whole file."""
    if arr.size <= chunk:
        return np.flatnonzero(arr == value)
    return np.concatenate([np.flatnonzero(arr[i : i + chunk] == value) + i
                           for i in range(0, arr.size, chunk)])


def _is_blank(c: np.ndarray) -> np.ndarray:
    """Space, tab, VT or FF (uint8 array)."""
    return (c == 32) | ((c >= 9) & (c <= 12) & (c != 10))


class _Error(Exception):
    """A statement's problem found on the reference path: (statement index, message)."""

    def __init__(self, stmt: int, message: str) -> None:
        super().__init__(message)
        self.stmt = stmt
        self.message = message


# --------------------------------------------------------------------------- text


class _Text:
    """The file as one byte buffer, its statements and their line numbers.

    Line ends are normalised, continuations joined and inline comments blanked
    by same-length substitutions, so byte offsets stay those of the file and a
    statement's line number is one binary search away.
    """

    def __init__(self, data: bytes, source: str) -> None:
        self.source = source
        if b"\r" in data:
            data = data.replace(b"\r\n", b" \n").replace(b"\r", b"\n")
        if not data.endswith(b"\n"):
            data += b"\n"
        self.buf: bytes | bytearray = data  # a bytearray once something is blanked
        self.arr = np.frombuffer(self.buf, np.uint8)
        self.newlines = _find_byte(self.arr, 10)
        changed = False
        if b"\\" in data:
            changed = self._join_continuations(data)
        if b"#" in data:
            self._blank_inline_comments(data)
        nl = _find_byte(self.arr, 10) if changed else self.newlines
        self.ends = nl
        starts = np.empty(nl.size, np.int64)
        starts[0] = 0
        starts[1:] = nl[:-1] + 1
        self.starts = self._skip_blanks(starts)
        self.codes = self._classify()

    def _writable(self) -> bytearray:
        if not isinstance(self.buf, bytearray):
            self.buf = bytearray(self.buf)
            self.arr = np.frombuffer(self.buf, np.uint8)
        return self.buf

    def line(self, offset: int) -> int:
        """1-based line number of a byte offset."""
        return int(np.searchsorted(self.newlines, offset)) + 1

    def stmt_line(self, stmt: int) -> int:
        return self.line(int(self.starts[stmt]))

    def stmt_bytes(self, stmt: int) -> bytes:
        return bytes(self.buf[self.starts[stmt] : self.ends[stmt]])

    def _join_continuations(self, data: bytes) -> bool:
        changed = False
        for m in _CONT.finditer(data):
            ls = data.rfind(b"\n", 0, m.start()) + 1
            segment = data[ls : m.start()]
            if _cut_comment(segment) != segment:
                continue  # the backslash is inside a comment
            if m.end() == len(data):
                raise ParseError(self.source, self.line(m.start()),
                                 "line continuation '\\' at the end of the file")
            self._writable()[m.start() : m.end()] = b" " * (m.end() - m.start())
            changed = True
        return changed

    def _blank_inline_comments(self, data: bytes) -> None:
        arr = self.arr
        # A few comments are found with bytes.find (on the bytes, not the
        # bytearray: many times faster); many with one numpy pass.
        hashes, h = [], data.find(b"#")
        while h >= 0 and len(hashes) < 4096:
            hashes.append(h)
            h = data.find(b"#", h + 1)
        hashes = np.array(hashes, np.int64) if h < 0 else np.flatnonzero(arr == 35)
        hashes = hashes[hashes > 0]
        inline = hashes[_is_blank(arr[hashes - 1])]
        done = -1
        for h in inline.tolist():
            if h < done:
                continue
            end = data.find(b"\n", h)
            self._writable()[h:end] = b" " * (end - h)
            done = end

    def _skip_blanks(self, starts: np.ndarray) -> np.ndarray:
        arr, ends = self.arr, self.ends
        s = starts.copy()
        active = np.flatnonzero(_is_blank(arr[s]) & (s < ends))
        for _ in range(16):
            if active.size == 0:
                return s
            s[active] += 1
            active = active[_is_blank(arr[s[active]]) & (s[active] < ends[active])]
        for i in active.tolist():  # deep indentation: finish in Python
            while s[i] < ends[i] and arr[s[i]] in _BLANKS:
                s[i] += 1
        return s

    def _classify(self) -> np.ndarray:
        arr, s, ends = self.arr, self.starts, self.ends
        last = arr.size - 1
        key = arr[s].astype(np.uint16)
        key |= arr[np.minimum(s + 1, last)].astype(np.uint16) << 8
        codes = _FIRST_TWO[key]
        two = np.flatnonzero((codes == _VT) | (codes == _VN))
        if two.size:  # 'vt' / 'vn' must be followed by a blank or the line end
            s2 = s[two]
            c2 = arr[np.minimum(s2 + 2, last)]
            codes[two[~(_is_blank(c2) | (c2 == 10)) | (s2 + 1 >= ends[two])]] = _OTHER
        codes[s >= ends] = _EMPTY
        return codes

    def _runs(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, bytes]:
        brk = np.flatnonzero(np.diff(idx) != 1) + 1
        first = np.concatenate(([0], brk))
        last = np.concatenate((brk - 1, [idx.size - 1]))
        lo, hi = self.starts[idx[first]], self.ends[idx[last]] + 1
        mv = memoryview(self.buf)
        block = b"".join([mv[a:b] for a, b in zip(lo.tolist(), hi.tolist(), strict=True)])
        return first, lo, hi, block

    def gather_block(self, idx: np.ndarray) -> bytes:
        """The statements ``idx`` (sorted) copied into one buffer, back to back."""
        return self._runs(idx)[3]

    def gather(self, idx: np.ndarray) -> tuple[bytes, np.ndarray]:
        """The statements ``idx`` (sorted) copied into one buffer, back to back.

        Returns the buffer and each statement's offset in it (the statement
        runs to the next offset; its last byte is its newline).
        """
        first, lo, hi, block = self._runs(idx)
        s = self.starts[idx]
        run_at = np.concatenate(([0], np.cumsum(hi - lo)[:-1]))
        run_of = np.repeat(np.arange(first.size), np.diff(np.concatenate((first, [idx.size]))))
        offsets = run_at[run_of] + (s - lo[run_of])
        return block, offsets


# ---------------------------------------------------------------------- numbers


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
    if vals is None:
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
    if not (np.abs(vals) <= _F32_MAX).all():
        return None  # also NaN / inf
    c = int(counts[0])
    if (counts == c).all():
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


def _slow_floats(text: _Text, idx: np.ndarray, kind: int) -> tuple[np.ndarray, np.ndarray]:
    """The reference path for ``v``/``vt``/``vn``: (values (n, hi), counts) or _Error."""
    lo, hi = _ARITY[kind]
    kw = _KINDS[kind]
    out = np.zeros((idx.size, max(hi, _NEED[kind])))
    counts = np.zeros(idx.size, np.int64)
    for row, stmt in enumerate(idx.tolist()):
        toks = text.stmt_bytes(stmt).split()[1:]
        n = len(toks)
        if n < lo or n > hi:
            raise _Error(stmt, _arity_message(kind, n))
        for k, tok in enumerate(toks):
            value = parse_number(tok)
            if value is None:
                raise _Error(stmt, f"{kw}: {tok.decode('utf-8', 'replace')!r} is not a number")
            if abs(value) > _F32_MAX:
                raise _Error(stmt, f"{kw}: {tok.decode()!r} is too large (beyond float32)")
            out[row, k] = value
        counts[row] = n
    return out, counts


def _arity_message(kind: int, n: int) -> str:
    if kind == _V:
        if n < 3:
            return f"v needs 3 numbers (x y z), got {n}"
        return f"v takes at most 7 numbers (x y z [w] or x y z r g b), got {n}"
    if kind == _VT:
        if n == 0:
            return "vt needs 1 to 3 numbers (u [v [w]]), got 0"
        return f"vt takes at most 3 numbers (u v w), got {n}"
    return f"vn needs 3 numbers (x y z), got {n}"


def _read_floats(text: _Text, kind: int) -> tuple[np.ndarray, np.ndarray, _Error | None]:
    """Statement indices of ``kind`` and their values (n, hi) float64; the first error."""
    idx = np.flatnonzero(text.codes == kind)
    lo, hi = _ARITY[kind]
    if idx.size == 0:
        return idx, np.zeros((0, hi)), None
    if _FAST:
        kw, need = _KINDS[kind].encode(), _NEED[kind]
        got = _plain_floats(text.gather_block(idx), kw, idx.size, lo, hi)
        if got is not None:
            c = got.shape[1]
            return idx, got if c >= need else np.pad(got, ((0, 0), (0, need - c))), None
        block, offsets = text.gather(idx)
        got = _fast_floats(block, offsets, kw, lo, hi, need)
        if got is not None:
            return idx, got, None
    try:
        return idx, _slow_floats(text, idx, kind)[0], None
    except _Error as err:
        return idx, np.zeros((0, hi)), err


# ------------------------------------------------------------------------ faces


class _Corners:
    """Face corners as parsed: raw OBJ indices, 0 where a field is absent."""

    def __init__(self, counts: np.ndarray, v: np.ndarray, t: np.ndarray, n: np.ndarray,
                 zero_face: int = -1) -> None:
        self.counts = counts  # (F,) corners per face
        self.v, self.t, self.n = v, t, n  # (C,) int64 each
        self.zero_face = zero_face  # the first face with a 0 index written, or -1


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
    if counts.min() < 3:
        return None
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
    if counts.min() < 3:
        return None
    total = int(counts.sum())
    try:
        vals = np.fromstring(data.translate(_F_SLASH_TO_SPACE), dtype=np.int64, sep=" ")
    except ValueError:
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


def _slow_face(stmt: int, data: bytes) -> tuple[list[int], list[int], list[int]]:
    """One face statement on the reference path: raw (v, vt, vn) lists, 0 = absent."""
    toks = data.split()[1:]
    if len(toks) < 3:
        raise _Error(stmt, f"f needs at least 3 vertices, got {len(toks)}")
    vs: list[int] = []
    ts: list[int] = []
    ns: list[int] = []
    for tok in toks:
        fields = tok.split(b"/")
        if len(fields) > 3 or _INT.fullmatch(fields[0]) is None:
            raise _Error(stmt, f"f: {tok.decode('utf-8', 'replace')!r} is not a vertex "
                               "reference (v, v/vt, v//vn or v/vt/vn)")
        got = [int(fields[0]), 0, 0]
        for k in (1, 2):
            if k < len(fields) and fields[k]:
                if _INT.fullmatch(fields[k]) is None:
                    raise _Error(stmt, f"f: {tok.decode('utf-8', 'replace')!r} is not a "
                                       "vertex reference (v, v/vt, v//vn or v/vt/vn)")
                got[k] = int(fields[k])
                if got[k] == 0:
                    raise _Error(stmt, f"f: index 0 in {tok.decode()!r} "
                                       "(OBJ indices start at 1)")
        if got[0] == 0:
            raise _Error(stmt, f"f: index 0 in {tok.decode()!r} (OBJ indices start at 1)")
        vs.append(got[0])
        ts.append(got[1])
        ns.append(got[2])
    return vs, ts, ns


def _slow_faces(text: _Text, idx: np.ndarray) -> tuple[_Corners, _Error | None]:
    """The reference path for all faces; stops at the first bad one (returned)."""
    counts: list[int] = []
    vs: list[int] = []
    ts: list[int] = []
    ns: list[int] = []
    err = None
    for stmt in idx.tolist():
        try:
            v, t, n = _slow_face(stmt, text.stmt_bytes(stmt))
        except _Error as e:
            err = e
            break
        counts.append(len(v))
        vs += v
        ts += t
        ns += n
    corners = _Corners(np.array(counts, np.int64), np.array(vs, np.int64),
                       np.array(ts, np.int64), np.array(ns, np.int64))
    return corners, err


def _read_faces(text: _Text) -> tuple[np.ndarray, _Corners, _Error | None]:
    """Face statement indices, their corners, and the first syntax error (faces after
    it are not returned)."""
    idx = np.flatnonzero(text.codes == _F)
    if idx.size == 0:
        z = np.zeros(0, np.int64)
        return idx, _Corners(z, z, z, z), None
    if _FAST:
        got = _canonical_faces(text.gather_block(idx), idx.size)
        if got is None:
            block, offsets = text.gather(idx)
            got = _fast_faces(block, offsets, canonical=False)
        if got is not None and got.zero_face < 0:
            return idx, got, None
        if got is not None:
            # A 0 index: the reference path names it; the faces after it do not matter.
            stmt = int(idx[got.zero_face])
            try:
                _slow_face(stmt, text.stmt_bytes(stmt))
            except _Error as err:
                return idx, got, err
    corners, err = _slow_faces(text, idx)
    return idx[: corners.counts.size], corners, err


def _resolve(raw: np.ndarray, idx_kind: np.ndarray, kind: str, counts: np.ndarray,
             idx_f: np.ndarray) -> tuple[np.ndarray, _Error | None]:
    """Raw indices -> 0-based (-1 where absent); the first out-of-range one as _Error.

    ``idx_kind``: the statement indices of this kind (for the running totals
    that negative indices count back from)."""
    total = idx_kind.size
    lo = int(raw.min(initial=1))
    if lo > 0:  # the common case: positive indices only, every field present
        res = raw - 1
        if int(res.max(initial=-1)) < total:
            return res, None
        bad = res >= total
        before = None
    else:
        face_of = np.repeat(np.arange(counts.size), counts)
        before = np.searchsorted(idx_kind, idx_f)[face_of] if lo < 0 else 0
        res = np.where(raw > 0, raw - 1, before + raw)
        res[raw == 0] = -1
        bad = (raw != 0) & ((res < 0) | (res >= total))
        if not bad.any():
            return res, None
    c = int(np.argmax(bad))
    r = int(raw[c])
    face = int(np.searchsorted(np.cumsum(counts), c, side="right"))
    if r > 0:
        msg = f"f: {kind} index {r} is out of range: the file has {total} {kind}"
    else:
        n_before = int(np.searchsorted(idx_kind, idx_f[face]))
        msg = f"f: {kind} index {r} is out of range: there are {n_before} {kind} before this line"
    return res, _Error(int(idx_f[face]), msg)


# -------------------------------------------------------------- triangulation


def _cross(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row-wise cross product of (q, 3) arrays as three (q,) columns (np.cross
    costs several times more on short rows)."""
    ax, ay, az = a[:, 0], a[:, 1], a[:, 2]
    bx, by, bz = b[:, 0], b[:, 1], b[:, 2]
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


def _dot(a: tuple[np.ndarray, ...], b: tuple[np.ndarray, ...]) -> np.ndarray:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _triangulate(pos: np.ndarray, cv: np.ndarray, counts: np.ndarray) -> np.ndarray:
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
        local = ear_clip(pos[cv[c0 : c0 + n]])
        tri[tfirst[f] : tfirst[f] + n - 2] = c0 + np.asarray(local, np.int64)
    return tri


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


# ----------------------------------------------------------------- statements


class _State:
    """What the non-geometry statements say, in file order."""

    def __init__(self) -> None:
        self.set_events: list[tuple[int, tuple[str, ...]]] = []
        self.object_events: list[tuple[int, tuple[str, ...]]] = []
        self.mtl_events: list[tuple[int, str]] = []
        self.mtllibs: list[tuple[int, str]] = []
        self.skipped: dict[str, list[int]] = {}  # keyword -> [first stmt, count]
        self.error: _Error | None = None


def _read_statements(text: _Text) -> _State:
    """Walk the statements that are not geometry; stops at the first bad one
    (``_State.error``)."""
    st = _State()
    source = text.source
    for stmt in np.flatnonzero(text.codes == _OTHER).tolist():
        raw = text.stmt_bytes(stmt)
        parts = raw.split(None, 1)
        kw = parts[0]
        body = parts[1].strip() if len(parts) > 1 else b""
        try:
            if kw == b"g":
                names = tuple(decode(body, source, 0, "the group name").split())
                st.set_events.append((stmt, names or _DEFAULT_SET))
            elif kw == b"o":
                name = decode(body, source, 0, "the object name")
                st.object_events.append((stmt, (name,) if name else _DEFAULT_SET))
            elif kw == b"usemtl":
                st.mtl_events.append((stmt, decode(body, source, 0, "the material name")))
            elif kw == b"mtllib":
                st.mtllibs.append((stmt, decode(body, source, 0, "the library name")))
            else:
                key = kw.decode("utf-8", "replace")
                seen = st.skipped.setdefault(key, [stmt, 0])
                seen[1] += 1
        except ParseError as exc:
            st.error = _Error(stmt, exc.message)
            break
    return st


def _warn_skipped(text: _Text, st: _State) -> None:
    for key, (stmt, count) in st.skipped.items():
        what = {"l": "line", "p": "point"}.get(key)
        kind = f"'{key}' ({what})" if what else f"'{key}'"
        times = "1 statement" if count == 1 else f"{count} statements"
        warnings.warn(f"{text.source}:{text.stmt_line(stmt)}: {kind} statements are not "
                      f"supported; {times} skipped", LoadWarning, stacklevel=4)


def _load_libraries(text: _Text, st: _State, base_dir: str) -> dict[str, Material]:
    found: dict[str, Material] = {}
    loaded: set[str] = set()
    for stmt, whole in st.mtllibs:
        line = text.stmt_line(stmt)
        if not whole:
            continue
        names = [whole]
        if not os.path.isfile(os.path.join(base_dir, clean_path(whole))):
            names = whole.split()
        for name in names:
            path = os.path.normpath(os.path.join(base_dir, clean_path(name)))
            if path in loaded:
                continue
            loaded.add(path)
            if not os.path.isfile(path):
                warnings.warn(f"{text.source}:{line}: material library '{name}' not found "
                              f"({path})", LoadWarning, stacklevel=4)
                continue
            mats = read_mtl(path)
            check_textures(mats, path)
            found.update(mats)
    return found


def _event_values(events: Sequence[tuple[int, object]], stmts: np.ndarray) -> np.ndarray:
    """For each statement index, the index into ``events`` of the last event before
    it, or -1."""
    if not events:
        return np.full(stmts.size, -1, np.int64)
    at = np.array([e[0] for e in events], np.int64)
    return np.searchsorted(at, stmts, side="right") - 1


# ---------------------------------------------------------------------- build


def _unique_vertices(cset: np.ndarray, cv: np.ndarray, ct: np.ndarray, cn: np.ndarray,
                     sizes: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Unique (group set, v, vt, vn) rows in sorted order: (unique (U, 4), inverse (C,)).

    Exporters often write ``i/i/i`` corners (or leave vt / vn out): then vt and
    vn follow from v and, when each position is in one group set only (a
    position shared by two sets is two vertices), the key is the position
    itself, found with a table of the positions instead of a sort.
    """
    if not _FAST:
        return _unique_rows([cset, cv, ct, cn], sizes)
    t_same = (ct == cv).all() if ct.size else True
    n_same = (cn == cv).all() if cn.size else True
    t_none = not t_same and ct.size and int(ct.max()) < 0
    n_none = not n_same and cn.size and int(cn.max()) < 0
    if not ((t_same or t_none) and (n_same or n_none)):
        return _unique_rows([cset, cv, ct, cn], sizes)
    nv = sizes[1]
    owner = np.full(nv, -1, np.int64)
    owner[cv] = cset
    if (owner[cv] == cset).all():
        present = np.zeros(nv, bool)
        present[cv] = True
        used = np.flatnonzero(present)
        uset = owner[used]
        if uset.size and not (uset[1:] >= uset[:-1]).all():
            perm = np.argsort(uset, kind="stable")
            used, uset = used[perm], uset[perm]
        rank = np.empty(nv, np.int64)
        rank[used] = np.arange(used.size)
        inverse = rank[cv]
    else:
        pairs, inverse = _unique_rows([cset, cv], sizes[:2])
        uset, used = pairs[:, 0], pairs[:, 1]
    out = np.empty((used.size, 4), np.int64)
    out[:, 0] = uset
    out[:, 1] = used
    out[:, 2] = -1 if t_none else used
    out[:, 3] = -1 if n_none else used
    return out, inverse


def _unique_rows(cols: list[np.ndarray], sizes: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Unique rows of integer columns (each in [-1, size)): (unique (U, k), inverse (C,))."""
    span = 1
    for s in sizes:
        span *= s + 1
    if span < 2**62:
        key = np.zeros(cols[0].size, np.int64)
        for c, s in zip(cols, sizes, strict=True):
            key = key * (s + 1) + (c + 1)
        # Keys mostly rise through a file (faces use vertices in order): timsort
        # is then several times faster than quicksort; random orders get quicksort.
        descents = np.count_nonzero(key[1:] < key[:-1])
        perm = np.argsort(key, kind="stable" if descents * 5 < key.size * 2 else "quicksort")
        sk = key[perm]
        new = np.empty(sk.size, bool)
        new[:1] = True
        np.not_equal(sk[1:], sk[:-1], out=new[1:])
        ukey = sk[new]
        inverse = np.empty(sk.size, np.int64)
        inverse[perm] = np.cumsum(new) - 1
        out = np.empty((ukey.size, len(cols)), np.int64)
        for j in range(len(cols) - 1, -1, -1):
            ukey, r = np.divmod(ukey, sizes[j] + 1)
            out[:, j] = r - 1
        return out, inverse.reshape(-1)
    stacked = np.stack(cols, axis=1)
    uniq, inverse = np.unique(stacked, axis=0, return_inverse=True)
    return uniq, inverse.reshape(-1)


def _first_use(ids: np.ndarray) -> np.ndarray:
    """The distinct values of ``ids`` in order of first appearance."""
    if ids.size == 0:
        return ids
    runs = ids[np.flatnonzero(np.diff(ids, prepend=ids[0] - 1))]
    return np.array(list(dict.fromkeys(runs.tolist())), np.int64)


def _normalise(vec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(unit vectors, mask of rows that had a usable length)."""
    length = np.sqrt(np.einsum("ij,ij->i", vec, vec))
    ok = (length > 1e-30) & np.isfinite(length)
    if ok.all():
        return vec / length[:, None], ok
    out = np.zeros_like(vec)
    out[ok] = vec[ok] / length[ok, None]
    return out, ok


def _build(text: _Text, base_dir: str | None, load_materials: bool,
           materials: dict[str, Material] | None) -> Model:
    source = text.source
    errors: list[_Error] = []
    idx_v, vals_v, err = _read_floats(text, _V)
    errors += [err] if err else []
    idx_t, vals_t, err = _read_floats(text, _VT)
    errors += [err] if err else []
    idx_n, vals_n, err = _read_floats(text, _VN)
    errors += [err] if err else []
    idx_f, corners, err = _read_faces(text)
    errors += [err] if err else []

    counts = corners.counts
    cv, e1 = _resolve(corners.v, idx_v, "v", counts, idx_f)
    ct, e2 = _resolve(corners.t, idx_t, "vt", counts, idx_f)
    cn, e3 = _resolve(corners.n, idx_n, "vn", counts, idx_f)
    errors += [e for e in (e1, e2, e3) if e]
    st = _read_statements(text)
    errors += [st.error] if st.error else []
    if errors:
        first = min(errors, key=lambda e: e.stmt)
        raise ParseError(source, text.stmt_line(first.stmt), first.message)
    _warn_skipped(text, st)

    # Group sets and materials per face, from the statements before it.
    set_events = st.set_events or st.object_events
    set_ids: dict[tuple[str, ...], int] = {_DEFAULT_SET: 0}
    ev_set = [set_ids.setdefault(names, len(set_ids)) for _, names in set_events]
    at = _event_values(set_events, idx_f)
    face_set = np.where(at >= 0, np.array(ev_set + [0], np.int64)[at], 0)

    known: dict[str, Material] = {}
    searched = False
    if load_materials and base_dir is not None:
        known.update(_load_libraries(text, st, base_dir))
        searched = True
    if materials is not None:
        known.update(materials)
        searched = True
    mat_names: list[str] = []
    mat_ids: dict[str, int] = {DEFAULT_MATERIAL_NAME: 0}
    warned: set[str] = set()
    for stmt, name in st.mtl_events:
        if name and searched and name not in known:
            if name not in warned:
                warned.add(name)
                warnings.warn(f"{source}:{text.stmt_line(stmt)}: material '{name}' is not "
                              "defined in any material library; using the default",
                              LoadWarning, stacklevel=3)
            name = DEFAULT_MATERIAL_NAME
        mat_names.append(name or DEFAULT_MATERIAL_NAME)
    ev_mat = [mat_ids.setdefault(name, len(mat_ids)) for name in mat_names]
    at = _event_values(st.mtl_events, idx_f)
    face_mat = np.where(at >= 0, np.array(ev_mat + [0], np.int64)[at], 0)
    id_to_name = list(mat_ids)

    # Triangles as corner indices, faces in file order.
    pos = vals_v[:, :3]
    tri_corner = _triangulate(pos, cv, counts)
    ntri = counts - 2
    tri_set = np.repeat(face_set, ntri)
    tri_mat = np.repeat(face_mat, ntri)

    # Compact group sets to those used, in order of first use.
    order = _first_use(face_set)
    remap = np.zeros(len(set_ids), np.int64)
    remap[order] = np.arange(order.size)
    set_names = list(set_ids)
    group_sets = [set_names[i] for i in order.tolist()]
    corner_set = np.repeat(remap[face_set], counts)
    tri_set = remap[tri_set]

    # Unique vertices.
    uniq, inverse = _unique_vertices(corner_set, cv, ct, cn,
                                     [max(len(group_sets), 1), idx_v.size, idx_t.size, idx_n.size])
    kv, kt, kn = uniq[:, 1], uniq[:, 2], uniq[:, 3]
    positions = pos[kv]
    has_t = kt >= 0
    if has_t.all():
        uvs = vals_t[kt, :2]
    else:
        uvs = np.zeros((uniq.shape[0], 2))
        uvs[has_t] = vals_t[kt[has_t], :2]
    normals = np.zeros((uniq.shape[0], 3))
    has_n = kn >= 0
    ok = np.zeros(uniq.shape[0], bool)
    if has_n.all():
        normals, ok = _normalise(vals_n[kn, :3])
    elif has_n.any():
        normals[has_n], ok[has_n] = _normalise(vals_n[kn[has_n], :3])
    triangles = inverse[tri_corner]
    if not ok.all():
        normals[~ok] = _smooth_normals(positions, triangles, uniq)[~ok]

    # Stable sort by material, materials in order of first use.
    morder = _first_use(face_mat)
    mrank = np.zeros(len(id_to_name), np.int64)
    mrank[morder] = np.arange(morder.size)
    key = mrank[tri_mat]
    if key.size and not (key[1:] >= key[:-1]).all():
        perm = np.argsort(key.astype(np.uint16) if morder.size < 65536 else key, kind="stable")
        triangles, tri_set = triangles[perm], tri_set[perm]
    part_counts = np.bincount(key, minlength=morder.size)  # (order does not matter)
    parts: list[Part] = []
    start = 0
    for rank, mid in enumerate(morder.tolist()):
        parts.append(Part(id_to_name[mid], start, int(part_counts[rank])))
        start += int(part_counts[rank])

    model_materials: dict[str, Material] = dict(known) if searched else {}
    for mid in morder.tolist():
        name = id_to_name[mid]
        if name not in model_materials:
            model_materials[name] = Material(name=name)

    groups = _groups(group_sets, tri_set)
    model = Model(
        positions=positions.astype(np.float32),
        normals=normals.astype(np.float32),
        uvs=uvs.astype(np.float32),
        triangles=triangles.astype(np.uint32).reshape(-1, 3),
        groups=groups,
        group_sets=group_sets,
        triangle_group_set=tri_set.astype(np.int32),
        materials=model_materials,
        parts=parts,
        source=source,
    )
    log.info("%s: %d vertices, %d triangles, %d groups, %d parts", source,
             model.num_vertices, model.num_triangles, len(groups), len(parts))
    return model


def _smooth_normals(positions: np.ndarray, triangles: np.ndarray,
                    uniq: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals, shared by vertices of one (group set, position)."""
    p0 = positions[triangles[:, 0]]
    cross = np.cross(positions[triangles[:, 1]] - p0, positions[triangles[:, 2]] - p0)
    smooth_key = uniq[:, 0] * (int(uniq[:, 1].max(initial=0)) + 1) + uniq[:, 1]
    _, sid = np.unique(smooth_key, return_inverse=True)
    sid = sid.reshape(-1)
    n_s = int(sid.max(initial=-1)) + 1
    corner_sid = sid[triangles].reshape(-1)
    acc = np.zeros((n_s, 3))
    for k in range(3):
        acc[:, k] = np.bincount(corner_sid, weights=np.repeat(cross[:, k], 3), minlength=n_s)
    unit, ok = _normalise(acc)
    unit[~ok] = (0.0, 0.0, 1.0)
    return unit[sid]


def _groups(group_sets: list[tuple[str, ...]], tri_set: np.ndarray) -> dict[str, np.ndarray]:
    if not group_sets:
        return {}
    order = np.argsort(tri_set.astype(np.uint16) if len(group_sets) < 65536 else tri_set,
                       kind="stable")
    bounds = np.cumsum(np.bincount(tri_set, minlength=len(group_sets)))
    per_set = np.split(order, bounds[:-1])
    members: dict[str, list[np.ndarray]] = {}
    for names, tris in zip(group_sets, per_set, strict=True):
        for name in dict.fromkeys(names):
            members.setdefault(name, []).append(tris)
    out: dict[str, np.ndarray] = {}
    for name, arrays in members.items():
        arr = arrays[0] if len(arrays) == 1 else np.sort(np.concatenate(arrays))
        out[name] = arr.astype(np.int64)
    return out


# ---------------------------------------------------------------------- public


def parse_obj(
    text: str | bytes,
    *,
    source: str = "<obj>",
    base_dir: str | os.PathLike | None = None,
    load_materials: bool = True,
    materials: dict[str, Material] | None = None,
) -> Model:
    """Parse OBJ text into a :class:`Model`.

    Args:
        text: the file's contents: ``str``, or ``bytes`` in UTF-8 (a BOM is allowed).
        source: the name errors and warnings give (the file's path).
        base_dir: the folder ``mtllib`` names are relative to. Without it no
            file is read and ``usemtl`` names get stock materials.
        load_materials: read the ``mtllib`` libraries (when ``base_dir`` is given).
        materials: materials to use for ``usemtl`` names, e.g. from
            :func:`~engine.formats.mtl.parse_mtl` (they win over the libraries').

    Returns:
        The Model: ``positions`` (V, 3) float32, ``normals`` (V, 3) float32 unit,
        ``uvs`` (V, 2) float32, ``triangles`` (T, 3) uint32, ``groups`` name ->
        (n,) int64 triangle indices, ``group_sets``, ``triangle_group_set`` (T,)
        int32, ``materials``, ``parts``.

    Raises:
        ParseError: malformed input, as ``source:line: what is wrong``.
    """
    source = str(source)
    if isinstance(text, str):
        data = text.removeprefix("\ufeff").encode("utf-8", "surrogatepass")
    else:
        data = bytes(text)
    data = check_text(data, source)
    base = None if base_dir is None else os.fspath(base_dir)
    return _build(_Text(data, source), base, load_materials, materials)


def load_obj(path: str | os.PathLike, *, load_materials: bool = True) -> Model:
    """Read an OBJ file and the MTL libraries it names (relative to its folder).

    A missing library or texture is a :class:`LoadWarning`; malformed contents
    raise :class:`ParseError` (``path:line: what is wrong``); a missing file
    raises ``FileNotFoundError``. See :func:`parse_obj` for the result.
    """
    source = os.fspath(path)
    with open(source, "rb") as f:
        data = f.read()
    data = check_text(data, source)
    base = os.path.dirname(os.path.abspath(source))
    return _build(_Text(data, source), base, load_materials, None)
