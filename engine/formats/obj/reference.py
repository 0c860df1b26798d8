"""The reference reader: statement by statement, in Python. It reads whatever the
bulk readers decline and writes every error message."""

from __future__ import annotations

import warnings

import numpy as np

from engine.formats.errors import LoadWarning
from engine.formats.obj.buffer import _Text
from engine.formats.obj.common import (
    _ARITY,
    _DEFAULT_SET,
    _F32_MAX,
    _KINDS,
    _NEED,
    _OTHER,
    _V,
    _VN,
    _VT,
    _Corners,
    _Error,
)
from engine.formats.text import INT as _INT
from engine.formats.text import NameDecoder, parse_number, split_at_most


def _slow_floats(text: _Text, idx: np.ndarray, kind: int) -> tuple[np.ndarray, np.ndarray]:
    """The reference path for ``v``/``vt``/``vn``: (values (n, hi), counts) or _Error."""
    lo, hi = _ARITY[kind]
    kw = _KINDS[kind]
    out = np.zeros((idx.size, max(hi, _NEED[kind])))
    counts = np.zeros(idx.size, np.int64)
    for row, stmt in enumerate(idx.tolist()):
        toks, n = split_at_most(text.stmt_bytes(stmt), hi + 2)
        toks, n = toks[1:], n - 1  # (the keyword)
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



#: Index fields longer than this many digits are out of range in any file
#: (and would overflow int64 arrays).
_MAX_INDEX_DIGITS = 18


def _slow_face(stmt: int, data: bytes,
               text: _Text | None = None) -> tuple[list[int], list[int], list[int]]:
    """One face statement on the reference path: raw (v, vt, vn) lists, 0 = absent.

    Faces of fewer than 3 corners are returned as they are (the builder skips
    them); ``text`` gives the counts an out-of-range message quotes."""
    toks = data.split()[1:]
    vs: list[int] = []
    ts: list[int] = []
    ns: list[int] = []
    for tok in toks:
        fields = tok.split(b"/")
        if len(fields) > 3 or _INT.fullmatch(fields[0]) is None:
            raise _Error(stmt, f"f: {_show(tok)} is not a vertex "
                               "reference (v, v/vt, v//vn or v/vt/vn)")
        got = [0, 0, 0]
        for k in (0, 1, 2):
            if k < len(fields) and (fields[k] or k == 0):
                if k and _INT.fullmatch(fields[k]) is None:
                    raise _Error(stmt, f"f: {_show(tok)} is not a "
                                       "vertex reference (v, v/vt, v//vn or v/vt/vn)")
                if len(fields[k].lstrip(b"+-")) > _MAX_INDEX_DIGITS:
                    raise _Error(stmt, _huge_index(fields[k], k, stmt, text))
                got[k] = int(fields[k])
                if got[k] == 0:
                    raise _Error(stmt, f"f: index 0 in {_show(tok)} "
                                       "(OBJ indices start at 1)")
        vs.append(got[0])
        ts.append(got[1])
        ns.append(got[2])
    return vs, ts, ns


def _show(tok: bytes) -> str:
    """A token quoted for a message, cut when long."""
    shown = tok.decode("utf-8", "replace")
    return repr(shown if len(shown) <= 40 else shown[:40] + "...")


def _huge_index(field: bytes, k: int, stmt: int, text: _Text | None) -> str:
    kind = ("v", "vt", "vn")[k]
    shown = field.decode("ascii")
    shown = shown if len(shown) <= 40 else shown[:40] + "..."
    if text is None:
        return f"f: {kind} index {shown} is out of range"
    code = (_V, _VT, _VN)[k]
    if field.startswith(b"-"):
        before = int(np.count_nonzero(text.codes[:stmt] == code))
        return f"f: {kind} index {shown} is out of range: there are {before} {kind} before " \
               "this line"
    total = int(np.count_nonzero(text.codes == code))
    return f"f: {kind} index {shown} is out of range: the file has {total} {kind}"


def _slow_faces(text: _Text, idx: np.ndarray) -> tuple[_Corners, _Error | None]:
    """The reference path for all faces; stops at the first bad one (returned)."""
    counts: list[int] = []
    vs: list[int] = []
    ts: list[int] = []
    ns: list[int] = []
    err = None
    for stmt in idx.tolist():
        try:
            v, t, n = _slow_face(stmt, text.stmt_bytes(stmt), text)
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


class _State:
    """What the non-geometry statements say, in file order."""

    def __init__(self, source: str) -> None:
        self.set_events: list[tuple[int, tuple[str, ...]]] = []
        self.object_events: list[tuple[int, tuple[str, ...]]] = []
        self.mtl_events: list[tuple[int, str]] = []
        self.mtllibs: list[tuple[int, str]] = []
        self.skipped: dict[str, list[int]] = {}  # keyword -> [first stmt, count]
        self.names = NameDecoder(source)


def _read_statements(text: _Text) -> _State:
    """Walk the statements that are not geometry. Names that are not UTF-8 are
    read as Windows-1252 (``_State.names`` counts them for one warning)."""
    st = _State(text.source)
    names = st.names

    def name(raw: bytes, stmt: int, what: str) -> str:
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError:
            return names(raw, text.stmt_line(stmt), what)

    for stmt in np.flatnonzero(text.codes == _OTHER).tolist():
        raw = text.stmt_bytes(stmt)
        parts = raw.split(None, 1)
        kw = parts[0]
        body = parts[1].strip() if len(parts) > 1 else b""
        if kw == b"g":
            group = tuple(name(body, stmt, "a group name").split())
            st.set_events.append((stmt, group or _DEFAULT_SET))
        elif kw == b"o":
            obj = name(body, stmt, "an object name")
            st.object_events.append((stmt, (obj,) if obj else _DEFAULT_SET))
        elif kw == b"usemtl":
            st.mtl_events.append((stmt, name(body, stmt, "a material name")))
        elif kw == b"mtllib":
            st.mtllibs.append((stmt, name(body, stmt, "a library name")))
        else:
            key = kw.decode("utf-8", "replace")
            seen = st.skipped.setdefault(key, [stmt, 0])
            seen[1] += 1
    return st


def _warn_skipped(text: _Text, st: _State) -> None:
    for key, (stmt, count) in st.skipped.items():
        what = {"l": "line", "p": "point"}.get(key)
        kind = f"'{key}' ({what})" if what else f"'{key}'"
        times = "1 statement" if count == 1 else f"{count} statements"
        warnings.warn(f"{text.source}:{text.stmt_line(stmt)}: {kind} statements are not "
                      f"supported; {times} skipped", LoadWarning, stacklevel=4)

