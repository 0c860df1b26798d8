"""Property-based fuzzing of the OBJ and MTL parsers: arbitrary bytes and mutated
valid files give a Model / materials or a ParseError, never another exception;
the bulk (numpy) paths and the per-statement reference path agree exactly."""

from __future__ import annotations

import warnings

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import engine

FUZZ = settings(max_examples=150, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])

VALID_OBJ = (
    "# fuzz seed\nmtllib a.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0 1\nv 0.5 0.5 1\n"
    "vt 0 0\nvt 1 0\nvt 1 1 0\nvn 0 0 1\nvn 0 1 0\ng body arm\nusemtl skin\ns 1\n"
    "f 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/1/1 5/2/2\nf -1//2 -2//2 -3//2\no thing\n"
    "g hand\nusemtl cloth\nf 1 2 3 4 5\nl 1 2\nf 2/1 3/2 4/3 \\\n 5/1\n"
)
VALID_MTL = ("newmtl skin\nKa 0.2 0.2 0.2\nKd 0.8 0.7 0.6\nKs 0 0 0\nNs 10\nd 1\nTr 0.5\n"
             "illum 2\nmap_Kd -s 1 1 1 -o 0 0 .\\skin tex.jpg\nnewmtl cloth\nKe 1\n")
ALPHABET = list("0123456789/ -+.eEvtnfgosl#\\\n\r\t") + ["\x00", "\xff", "é", "usemtl ", "//"]


@st.composite
def mutated(draw, base: str) -> bytes:
    text = list(base)
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(["insert", "delete", "replace", "dup"]))
        i = draw(st.integers(0, max(len(text) - 1, 0)))
        if op == "insert":
            text.insert(i, draw(st.sampled_from(ALPHABET)))
        elif op == "delete" and text:
            del text[i]
        elif op == "replace" and text:
            text[i] = draw(st.sampled_from(ALPHABET))
        elif op == "dup" and text:
            j = draw(st.integers(i, min(len(text), i + 40)))
            text[i:i] = text[i:j]
    return "".join(text).encode("utf-8")


def outcome(data: bytes, fast: bool = True):
    """The parse result as comparable data: arrays and lists, or the error's text."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", engine.LoadWarning)
        try:
            m = engine.parse_obj(data, source="fuzz.obj", fast=fast)
        except engine.ParseError as exc:
            return ("error", exc.line, exc.message)
    check_invariants(m)
    return ("model", m.positions.tobytes(), m.normals.tobytes(), m.uvs.tobytes(),
            m.triangles.tobytes(), m.triangle_group_set.tobytes(), m.group_sets, m.parts,
            [(k, v.tolist()) for k, v in m.groups.items()], sorted(m.materials))


def check_invariants(m: engine.Model) -> None:
    v, t = m.num_vertices, m.num_triangles
    assert m.positions.shape == (v, 3) and m.positions.dtype == np.float32
    assert m.normals.shape == (v, 3) and m.normals.dtype == np.float32
    assert m.uvs.shape == (v, 2) and m.uvs.dtype == np.float32
    assert m.triangles.shape == (t, 3) and m.triangles.dtype == np.uint32
    assert np.isfinite(m.positions).all() and np.isfinite(m.uvs).all()
    if v:
        assert np.allclose(np.linalg.norm(m.normals.astype(np.float64), axis=1), 1, atol=1e-5)
    if t:
        assert int(m.triangles.max()) < v
    assert sum(p.count for p in m.parts) == t
    first = 0
    for p in m.parts:
        assert p.first == first and p.material in m.materials
        first += p.count
    assert m.triangle_group_set.shape == (t,)
    for tris in m.groups.values():
        assert tris.size == 0 or (tris.min() >= 0 and tris.max() < t)


@FUZZ
@given(st.binary(max_size=600))
def test_obj_arbitrary_bytes(data):
    outcome(data)


@FUZZ
@given(mutated(VALID_OBJ))
def test_obj_mutated_valid_file_and_paths_agree(data):
    fast = outcome(data)
    slow = outcome(data, fast=False)
    assert fast == slow


@st.composite
def generated_obj(draw) -> str:
    """Valid OBJ text in many shapes: spacing, formats, negative indices, n-gons."""
    nv = draw(st.integers(3, 12))
    nt = draw(st.integers(0, 4))
    nn = draw(st.integers(0, 3))
    coord = st.floats(-1e3, 1e3, allow_nan=False, width=32)
    sep = draw(st.sampled_from([" ", " ", "  ", "\t", " \t"]))
    fmt = draw(st.sampled_from(["{!r}", "{:.6f}", "{:.6f}", "{:.3f}", "{:.3e}", "{:.0f}"]))
    out = []
    for _ in range(nv):
        xyz = [draw(coord) for _ in range(draw(st.sampled_from([3, 3, 4, 6])))]
        out.append("v" + sep + sep.join(fmt.format(float(c)) for c in xyz))
    for _ in range(nt):
        out.append("vt " + " ".join(f"{draw(st.floats(0, 1)):.4f}" for _ in range(2)))
    for _ in range(nn):
        out.append("vn " + " ".join(f"{draw(st.floats(-1, 1)):.5f}" for _ in range(3)))
    form = draw(st.sampled_from(["v", "v/vt", "v//vn", "v/vt/vn", "mixed"]))
    for _ in range(draw(st.integers(0, 8))):
        if draw(st.booleans()):
            out.append("g " + " ".join(draw(st.lists(st.sampled_from("abc"), min_size=1,
                                                     max_size=2))))
        if draw(st.booleans()):
            out.append("usemtl " + draw(st.sampled_from(["m1", "m2", "m 3"])))
        corners = []
        for _ in range(draw(st.integers(3, 7))):
            fm = draw(st.sampled_from(["v", "v/vt", "v//vn", "v/vt/vn"])) if form == "mixed" \
                else form
            if ("vt" in fm and nt == 0) or ("vn" in fm and nn == 0):
                fm = "v"
            neg = draw(st.booleans())

            def ref(n, neg=neg):
                i = draw(st.integers(1, n))
                return str(-i if neg else i)

            c = ref(nv)
            if fm == "v/vt":
                c += "/" + ref(nt)
            elif fm == "v//vn":
                c += "//" + ref(nn)
            elif fm == "v/vt/vn":
                c += "/" + ref(nt) + "/" + ref(nn)
            corners.append(c)
        out.append("f" + sep + sep.join(corners) + draw(st.sampled_from(["", " ", " # c"])))
    eol = draw(st.sampled_from(["\n", "\r\n"]))
    return eol.join(out) + eol


@FUZZ
@given(generated_obj())
def test_generated_obj_parses_the_same_on_both_paths(text):
    fast = outcome(text.encode())
    slow = outcome(text.encode(), fast=False)
    assert fast == slow
    assert fast[0] == "model"


def mtl_outcome(data: bytes):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", engine.LoadWarning)
        try:
            mats = engine.parse_mtl(data, source="fuzz.mtl")
        except engine.ParseError as exc:
            assert exc.line >= 1 and exc.source == "fuzz.mtl"
            return
    for name, m in mats.items():
        assert m.name == name
        assert len(m.kd) == 3 and all(isinstance(c, float) for c in m.kd)


@FUZZ
@given(st.binary(max_size=400))
def test_mtl_arbitrary_bytes(data):
    mtl_outcome(data)


@FUZZ
@given(mutated(VALID_MTL))
def test_mtl_mutated_valid_file(data):
    mtl_outcome(data)
