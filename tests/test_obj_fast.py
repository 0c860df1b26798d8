"""The OBJ reader's bulk shortcuts against its reference path and numpy's own
``unique``: the shortcuts must give the same Model, byte for byte."""

from __future__ import annotations

import re

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from test_fuzz_obj import outcome

import engine
from engine.formats.obj import buffer as objbuffer
from engine.formats.obj import build as objbuild
from engine.formats.obj import common as objcodes

FAST = settings(max_examples=120, deadline=None, derandomize=True)


def _reference_unique(cols: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    uniq, inverse = np.unique(np.stack(cols, axis=1), axis=0, return_inverse=True)
    return uniq, inverse.reshape(-1)


@st.composite
def corners(draw):
    """Corner columns shaped like exporters write them: v/vt/vn equal or absent,
    group sets that own their positions or share some."""
    nv = draw(st.integers(1, 12))
    nsets = draw(st.integers(1, 3))
    c = draw(st.integers(0, 30))
    cv = np.array(draw(st.lists(st.integers(0, nv - 1), min_size=c, max_size=c)), np.int64)
    if draw(st.booleans()):  # each position in one set
        owner = np.array(draw(st.lists(st.integers(0, nsets - 1), min_size=nv, max_size=nv)))
        cset = owner[cv].astype(np.int64)
    else:
        cset = np.array(draw(st.lists(st.integers(0, nsets - 1), min_size=c, max_size=c)),
                        np.int64)
    kinds = ["same", "none", "other"]
    ct, cn = (cv.copy() if k == "same" else np.full(c, -1, np.int64) if k == "none"
              else np.array(draw(st.lists(st.integers(-1, nv - 1), min_size=c, max_size=c)),
                            np.int64)
              for k in (draw(st.sampled_from(kinds)), draw(st.sampled_from(kinds))))
    return cset, cv, ct, cn, [nsets, nv, nv, nv]


@FAST
@given(corners())
def test_unique_vertices_match_numpy_unique(case):
    cset, cv, ct, cn, sizes = case
    uniq, inverse = objbuild._unique_vertices(cset, cv, ct, cn, sizes)
    ref_u, ref_i = _reference_unique([cset, cv, ct, cn])
    assert uniq.tolist() == ref_u.reshape(-1, 4).tolist()
    assert inverse.tolist() == ref_i.tolist()


def _grid_obj(n: int, corner: str, shared: bool) -> str:
    """Two grid patches written as exporters do; ``shared``: the second patch's
    faces reuse the first patch's positions (one position in two group sets)."""
    m = n + 1
    out = []
    for p in range(2):
        for i in range(m * m):
            out.append(f"v {i % m + p:.6f} {i // m:.6f} {-0.0 if i % 3 == 0 else 0.25:.6f}\n")
            out.append(f"vt {i % m / n:.6f} {i // m / n:.6f}\nvn 0.000000 0.000000 1.000000\n")
    for p in range(2):
        out.append(f"g patch{p}\nusemtl m{p}\n")
        base = 1 if shared else 1 + p * m * m
        for y in range(n):
            for x in range(n):
                q = [base + y * m + x, base + y * m + x + 1, base + (y + 1) * m + x + 1,
                     base + (y + 1) * m + x]
                out.append("f " + " ".join(corner.format(i=i) for i in q) + "\n")
    return "".join(out)


def test_exporter_files_agree_with_the_reference_path():
    for corner in ("{i}/{i}/{i}", "{i}//{i}", "{i}/{i}", "{i}"):
        for shared in (False, True):
            text = _grid_obj(5, corner, shared).encode()
            fast = outcome(text)
            ref = outcome(text, fast=False)
            assert fast[0] == "model"
            assert fast == ref, (corner, shared)


def test_negative_zero_survives_the_fixed_point_reader():
    m = engine.parse_obj("v -0.000000 0.500000 -0.250000\nv 1.000000 0 0\nv 0 1.000000 0\n"
                         "f 1 2 3\n")
    assert np.signbit(m.positions[0]).tolist() == [True, False, True]


def _reference_code(line: bytes) -> int:
    """A line's statement code, written the obvious way: '#' at the line start is
    a comment line, after a blank it cuts the line."""
    if line.startswith(b"#"):
        return objcodes._COMMENT
    line = re.split(rb"(?<=[ \t\x0b\x0c])#", line, maxsplit=1)[0]
    body = line.lstrip(b" \t\x0b\x0c")
    if not body:
        return objcodes._EMPTY
    word = body.split(None, 1)[0] if body.split() else b""
    ends_word = len(body) == len(word) or body[len(word)] in b" \t\x0b\x0c"
    codes = {b"v": objcodes._V, b"vt": objcodes._VT, b"vn": objcodes._VN, b"f": objcodes._F,
             b"s": objcodes._S}
    if ends_word and word in codes:
        return codes[word]
    return objcodes._OTHER


@FAST
@given(st.lists(st.text(alphabet="vtnfs#x1 \t\x0b", max_size=5), min_size=1, max_size=30))
def test_statement_codes_match_the_obvious_reading(lines):
    data = "".join(line + "\n" for line in lines).encode()
    text = objbuffer._Text(data, "codes.obj")
    want = [_reference_code(line) for line in data.split(b"\n")[:-1]]
    assert text.codes.tolist() == want


def test_faces_read_in_chunks_give_the_same_model(monkeypatch):
    text = _grid_obj(12, "{i}/{i}/{i}", shared=False)
    whole = outcome(text.encode())
    monkeypatch.setattr(objbuild, "_FACE_CHUNK", 7)
    assert outcome(text.encode()) == whole
    assert outcome(text.encode(), fast=False) == whole
    # A 0 index in a later chunk is still found and named.
    bad = text.replace("\nf ", "\nf 0/0/0 ", 40)
    assert outcome(bad.encode())[0] == "error"
    assert outcome(bad.encode()) == outcome(bad.encode(), fast=False)
