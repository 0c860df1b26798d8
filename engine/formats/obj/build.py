"""The model builder: statements read (bulk or reference) -> :class:`Model`."""

from __future__ import annotations

import logging
import os
import re
import warnings
from collections.abc import Sequence

import numpy as np

from engine.formats.errors import LoadWarning, ParseError
from engine.formats.geometry import triangulate
from engine.formats.model import DEFAULT_MATERIAL_NAME, Material, Model, Part
from engine.formats.mtl import UNNAMED, check_textures, clean_path, find_file, read_mtl
from engine.formats.obj.buffer import _Text
from engine.formats.obj.bulk import (
    _canonical_faces,
    _fast_faces,
    _fast_floats,
    _plain_floats,
)
from engine.formats.obj.common import (
    _ARITY,
    _DEFAULT_SET,
    _F,
    _KINDS,
    _NEED,
    _V,
    _VN,
    _VT,
    _Corners,
    _Error,
)
from engine.formats.obj.reference import (
    _read_statements,
    _slow_face,
    _slow_faces,
    _slow_floats,
    _State,
    _warn_skipped,
)
from engine.formats.text import OutsideFolder, confine, referenced_file, short

log = logging.getLogger("engine.formats.obj")


def _read_floats(text: _Text, kind: int,
                 fast: bool = True) -> tuple[np.ndarray, np.ndarray, _Error | None]:
    """Statement indices of ``kind`` and their values (n, hi) float64; the first error."""
    idx = np.flatnonzero(text.codes == kind)
    lo, hi = _ARITY[kind]
    if idx.size == 0:
        return idx, np.zeros((0, hi)), None
    if fast:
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



class _Faces:
    """The faces read: statement indices and corners of those kept (3 corners or
    more), the first syntax error, and the faces skipped for being shorter."""

    def __init__(self, idx: np.ndarray, corners: _Corners, error: _Error | None,
                 short: np.ndarray) -> None:
        self.idx = idx
        self.corners = corners
        self.error = error
        self.short = short  # statement indices of the faces skipped


def _read_faces(text: _Text, fast: bool = True) -> _Faces:
    """Every face statement's corners; faces after the first syntax error are not
    returned, nor faces of fewer than 3 corners (listed in ``short``)."""
    idx = np.flatnonzero(text.codes == _F)
    if idx.size == 0:
        z = np.zeros(0, np.int64)
        return _Faces(idx, _Corners(z, z, z, z), None, idx)
    got: _Corners | None = None
    err: _Error | None = None
    if fast:
        got = _bulk_faces(text, idx)
        if got is not None and got.zero_face >= 0:
            # A 0 index: the reference path names it; the faces after it do not matter.
            stmt = int(idx[got.zero_face])
            try:
                _slow_face(stmt, text.stmt_bytes(stmt), text)
            except _Error as e:
                err = e
            else:  # (cannot happen: both read the same 0)
                got = None
    if got is None:
        got, err = _slow_faces(text, idx)
        idx = idx[: got.counts.size]
    return _drop_short(idx, got, err)


#: Faces read by the bulk readers at a time: each chunk's text and numbers are
#: temporaries, so the peak is the corner table, not several copies of the text.
_FACE_CHUNK = 1 << 14


def _bulk_faces(text: _Text, idx: np.ndarray) -> _Corners | None:
    """Every face through the bulk readers, a chunk at a time, or None when one
    declines (or holds an index beyond int32). Corner columns are int32."""
    counts: list[np.ndarray] = []
    cols: list[list[np.ndarray]] = []
    for a in range(0, idx.size, _FACE_CHUNK):
        sub = idx[a : a + _FACE_CHUNK]
        got = _canonical_faces(text.gather_block(sub), sub.size)
        if got is None:
            block, offsets = text.gather(sub)
            got = _fast_faces(block, offsets, canonical=False)
        if got is None:
            return None
        if got.zero_face >= 0:
            z = np.zeros(0, np.int64)
            return _Corners(z, z, z, z, a + got.zero_face)
        wide = (got.v, got.t, got.n)
        if any(w.size and (int(w.max()) >= 2**31 or int(w.min()) <= -(2**31)) for w in wide):
            return None  # (beyond int32: out of range anyway; the reference path says so)
        counts.append(got.counts)
        cols.append([w.astype(np.int32) for w in wide])
    if len(cols) == 1:
        return _Corners(counts[0], cols[0][0], cols[0][1], cols[0][2])
    v, t, n = (np.concatenate([c[k] for c in cols]) for k in range(3))
    return _Corners(np.concatenate(counts), v, t, n)


def _drop_short(idx: np.ndarray, corners: _Corners, err: _Error | None) -> _Faces:
    counts = corners.counts
    short = counts < 3
    if not short.any():
        return _Faces(idx, corners, err, idx[:0])
    keep = np.repeat(~short, counts)
    kept = _Corners(counts[~short], corners.v[keep], corners.t[keep], corners.n[keep])
    return _Faces(idx[~short], kept, err, idx[short])


def _resolve(raw: np.ndarray, idx_kind: np.ndarray, kind: str, counts: np.ndarray,
             idx_f: np.ndarray) -> tuple[np.ndarray, _Error | None, int]:
    """Raw indices -> 0-based (-1 where absent); the first out-of-range one as _Error.

    ``idx_kind``: the statement indices of this kind (for the running totals
    that negative indices count back from). A file with no statement of this
    kind at all has its references dropped (as tinyobjloader and assimp do):
    the third value is then the face holding the first one, else -1."""
    total = idx_kind.size
    if total == 0 and kind != "v":
        given = np.flatnonzero(raw != 0)
        if given.size == 0:
            return np.full(raw.size, -1, np.int64), None, -1
        face = int(np.searchsorted(np.cumsum(counts), int(given[0]), side="right"))
        return np.full(raw.size, -1, np.int64), None, face
    lo = int(raw.min(initial=1))
    if lo > 0:  # the common case: positive indices only, every field present
        res = raw - 1
        if int(res.max(initial=-1)) < total:
            return res, None, -1
        bad = res >= total
    else:
        # In the corners' own dtype (int32 from the bulk readers) and in place:
        # one array per corner, not five.
        if lo < 0:
            res = np.repeat(np.searchsorted(idx_kind, idx_f).astype(raw.dtype), counts)
            res += raw
        else:
            res = np.zeros_like(raw)
        positive = raw > 0
        np.subtract(raw, 1, out=res, where=positive)
        absent = raw == 0
        res[absent] = -1
        bad = ~absent & ((res < 0) | (res >= total))
        del positive, absent
        if not bad.any():
            return res, None, -1
    c = int(np.argmax(bad))
    r = int(raw[c])
    face = int(np.searchsorted(np.cumsum(counts), c, side="right"))
    if r > 0:
        msg = f"f: {kind} index {r} is out of range: the file has {total} {kind}"
    else:
        n_before = int(np.searchsorted(idx_kind, idx_f[face]))
        msg = f"f: {kind} index {r} is out of range: there are {n_before} {kind} before this line"
    return res, _Error(int(idx_f[face]), msg), -1


#: A word of an ``mtllib`` line, where a backslash escapes a space.
_ESCAPED_WORD = re.compile(r"(?:\\[ \t]|\S)+")


def _load_libraries(text: _Text, st: _State, base_dir: str) -> dict[str, Material]:
    """The materials of every ``mtllib``, each library read once.

    The whole rest of the line is tried as one file name, then with its
    backslash-escaped spaces (``a\\ b.mtl``) read as spaces, then each word;
    a name not found as written is looked for beside the OBJ by its file name
    alone (exporters write absolute paths of the machine they ran on)."""
    found: dict[str, Material] = {}
    loaded: set[str] = set()
    moved: list[tuple[int, str, str]] = []
    for stmt, whole in st.mtllibs:
        line = text.stmt_line(stmt)
        if not whole:
            continue
        names = [whole]
        if not os.path.isfile(os.path.join(base_dir, clean_path(whole))):
            names = []
            for m in _ESCAPED_WORD.finditer(whole):
                word = m.group()
                unescaped = word.replace("\\ ", " ")
                if unescaped != word and os.path.isfile(os.path.join(base_dir, unescaped)):
                    moved.append((line, word, unescaped))
                    word = unescaped
                names.append(word)
        for name in names:
            path = os.path.normpath(os.path.join(base_dir, clean_path(name)))
            if not os.path.isfile(path):
                alt = find_file(clean_path(name), [None, base_dir])
                if alt is not None:
                    moved.append((line, name, os.path.basename(alt[0])))
                    path = alt[0]
            if path in loaded:
                continue
            loaded.add(path)
            try:
                confine(base_dir, path)
            except OutsideFolder as exc:
                warnings.warn(f"{text.source}:{line}: material library '{short(name)}' "
                              f"refused: {exc}", LoadWarning, stacklevel=4)
                continue
            if not os.path.isfile(path):
                warnings.warn(f"{text.source}:{line}: material library '{short(name)}' not "
                              f"found (in {os.path.dirname(path)})", LoadWarning,
                              stacklevel=4)
                continue
            with referenced_file(path, base_dir):  # quoted only from inside the folder
                mats = read_mtl(path)
                check_textures(mats, path, obj_dir=base_dir)
            found.update(mats)
    if moved:
        line, was, now = moved[0]
        n = "1 material library is" if len(moved) == 1 else \
            f"{len(moved)} material libraries are"
        more = "" if len(moved) == 1 else f" (and {len(moved) - 1} more)"
        warnings.warn(f"{text.source}:{line}: {n} not where the file says; using '{was}' as "
                      f"'{now}' beside the OBJ{more}", LoadWarning, stacklevel=4)
    return found


def _event_values(events: Sequence[tuple[int, object]], stmts: np.ndarray) -> np.ndarray:
    """For each statement index, the index into ``events`` of the last event before
    it, or -1."""
    if not events:
        return np.full(stmts.size, -1, np.int64)
    at = np.array([e[0] for e in events], np.int64)
    return np.searchsorted(at, stmts, side="right") - 1



def _unique_vertices(cset: np.ndarray, cv: np.ndarray, ct: np.ndarray, cn: np.ndarray,
                     sizes: list[int], fast: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Unique (group set, v, vt, vn) rows in sorted order: (unique (U, 4), inverse (C,)).

    Exporters often write ``i/i/i`` corners (or leave vt / vn out): then vt and
    vn follow from v and, when each position is in one group set only (a
    position shared by two sets is two vertices), the key is the position
    itself, found with a table of the positions instead of a sort.
    """
    if not fast:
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
           materials: dict[str, Material] | None, fast: bool = True) -> Model:
    source = text.source
    errors: list[_Error] = []
    idx_v, vals_v, err = _read_floats(text, _V, fast)
    errors += [err] if err else []
    idx_t, vals_t, err = _read_floats(text, _VT, fast)
    errors += [err] if err else []
    idx_n, vals_n, err = _read_floats(text, _VN, fast)
    errors += [err] if err else []
    faces = _read_faces(text, fast)
    idx_f, corners = faces.idx, faces.corners
    errors += [faces.error] if faces.error else []

    counts = corners.counts
    cv, e1, _ = _resolve(corners.v, idx_v, "v", counts, idx_f)
    corners.v = np.empty(0, np.int64)  # (memory: the raw columns go as soon as read)
    ct, e2, no_vt = _resolve(corners.t, idx_t, "vt", counts, idx_f)
    corners.t = corners.v
    cn, e3, no_vn = _resolve(corners.n, idx_n, "vn", counts, idx_f)
    short = faces.short
    del corners, faces
    errors += [e for e in (e1, e2, e3) if e]
    if errors:
        first = min(errors, key=lambda e: e.stmt)
        raise ParseError(source, text.stmt_line(first.stmt), first.message)
    st = _read_statements(text)
    text.release()  # the file's bytes; line numbers stay
    _warn_skipped(text, st)
    st.names.warn(stacklevel=3)
    if short.size:
        n = short.size
        what = "1 face has" if n == 1 else f"{n} faces have"
        warnings.warn(f"{source}:{text.stmt_line(int(short[0]))}: {what} fewer than 3 "
                      "vertices; skipped", LoadWarning, stacklevel=3)
    for face, kind, done in ((no_vn, "vn", "normals are computed"),
                             (no_vt, "vt", "texture coordinates are 0")):
        if face >= 0:
            warnings.warn(f"{source}:{text.stmt_line(int(idx_f[face]))}: faces refer to "
                          f"{kind} but the file has none; the references are dropped and "
                          f"{done}", LoadWarning, stacklevel=3)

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
    unnamed: list[int] = []
    for stmt, name in st.mtl_events:
        if not name:
            unnamed.append(stmt)
            name = UNNAMED if searched and UNNAMED in known else DEFAULT_MATERIAL_NAME
        elif searched and name not in known:
            if name not in warned:
                warned.add(name)
                warnings.warn(f"{source}:{text.stmt_line(stmt)}: material '{name}' is not "
                              "defined in any material library; using the default",
                              LoadWarning, stacklevel=3)
            name = DEFAULT_MATERIAL_NAME
        mat_names.append(name)
    if unnamed:
        used = UNNAMED if searched and UNNAMED in known else DEFAULT_MATERIAL_NAME
        what = "1 usemtl has" if len(unnamed) == 1 else f"{len(unnamed)} usemtl statements have"
        warnings.warn(f"{source}:{text.stmt_line(unnamed[0])}: {what} no name; using "
                      f"'{used}'", LoadWarning, stacklevel=3)
    ev_mat = [mat_ids.setdefault(name, len(mat_ids)) for name in mat_names]
    at = _event_values(st.mtl_events, idx_f)
    face_mat = np.where(at >= 0, np.array(ev_mat + [0], np.int64)[at], 0)
    id_to_name = list(mat_ids)

    # Triangles as corner indices, faces in file order.
    pos = vals_v[:, :3]
    tri_corner, fanned = triangulate(pos, cv, counts)
    if fanned.size:
        nfan = fanned.size
        what = ("1 face is self-intersecting or has no area; triangulated as a fan" if nfan == 1
                else f"{nfan} faces are self-intersecting or have no area; triangulated as fans")
        warnings.warn(f"{source}:{text.stmt_line(int(idx_f[fanned[0]]))}: {what}", LoadWarning,
                      stacklevel=3)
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
                                     [max(len(group_sets), 1), idx_v.size, idx_t.size,
                                      idx_n.size], fast)
    del cv, ct, cn, corner_set  # (memory: the per-corner columns are done)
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
    del inverse, tri_corner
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

