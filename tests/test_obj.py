"""OBJ loader: every statement and edge case, on text the tests write; the real
files in tests/data/obj against a tiny independent reader; the OBJ/MTL half of
the bad corpus."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

import engine
from engine.formats.obj import ear_clip

DATA = Path(__file__).parent / "data"
SQUARE = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"


def parse(text, **kw):
    """parse_obj with LoadWarnings turned into errors (a test that expects one catches it)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", engine.LoadWarning)
        return engine.parse_obj(text, **kw)


def parse_warn(text, **kw):
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        model = engine.parse_obj(text, **kw)
    return model, [str(w.message) for w in got if issubclass(w.category, engine.LoadWarning)]


def error(text, **kw) -> engine.ParseError:
    with pytest.raises(engine.ParseError) as info:
        engine.parse_obj(text, source="t.obj", **kw)
    return info.value


def corner_positions(model) -> np.ndarray:
    return model.positions[model.triangles.astype(np.int64)]


def tri_area(p: np.ndarray) -> np.ndarray:
    """Signed z-area of (T, 3, 3) triangles in the xy plane."""
    a, b, c = p[:, 0, :2], p[:, 1, :2], p[:, 2, :2]
    ab, ac = b - a, c - a
    return 0.5 * (ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0])


def polygon_area(xy) -> float:
    x, y = np.asarray(xy, float).T
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def inside(pt, poly) -> bool:
    x, y = pt
    c = False
    n = len(poly)
    for i in range(n):
        (x1, y1), (x2, y2) = poly[i], poly[(i + 1) % n]
        if (y1 > y) != (y2 > y) and x < (x2 - x1) * (y - y1) / (y2 - y1) + x1:
            c = not c
    return c


# ------------------------------------------------------------------ vertices


def test_v_with_w_and_colours_keeps_xyz():
    m = parse("v 1 2 3 0.5\nv 4 5 6 1 0 0\nv 7 8 9\nf 1 2 3\n")
    np.testing.assert_array_equal(m.positions, [[1, 2, 3], [4, 5, 6], [7, 8, 9]])
    assert m.positions.dtype == np.float32 and m.positions.shape == (3, 3)


@pytest.mark.parametrize("line,msg", [
    ("v 1 2", "v needs 3 numbers (x y z), got 2"),
    ("v", "v needs 3 numbers (x y z), got 0"),
    ("v 1 2 3 4 5 6 7 8", "v takes at most 7 numbers (x y z [w] or x y z r g b), got 8"),
    ("v 1 2 abc", "v: 'abc' is not a number"),
    ("v 1 2 nan", "v: 'nan' is not a number"),
    ("v 1 2 1e39", "v: '1e39' is too large (beyond float32)"),
    ("v 1,5 2 3", "v: '1,5' is not a number"),
    ("vt", "vt needs 1 to 3 numbers (u [v [w]]), got 0"),
    ("vt 1 2 3 4", "vt takes at most 3 numbers (u v w), got 4"),
    ("vt 0.5 x", "vt: 'x' is not a number"),
    ("vn 0 1", "vn needs 3 numbers (x y z), got 2"),
    ("vn 0 1 0 0", "vn needs 3 numbers (x y z), got 4"),
    ("v 1.2.3456 5 6", "v: '1.2.3456' is not a number"),
    ("v 1.000000 2.000000 1.00-000", "v: '1.00-000' is not a number"),
    ("v 1.000000 2.000000 3.000000.5", "v: '3.000000.5' is not a number"),
])
def test_bad_vertex_statements(line, msg):
    err = error(f"# header\n{line}\n")
    assert (err.line, err.message, err.source) == (2, msg, "t.obj")
    assert str(err) == f"t.obj:2: {msg}"


def test_vt_forms_u_uv_uvw():
    m = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0.25\nvt 0.5 0.75\nvt 1 0.5 9\nf 1/1 2/2 3/3\n")
    np.testing.assert_allclose(m.uvs, [[0.25, 0], [0.5, 0.75], [1, 0.5]])


def test_number_formats_exponents_signs_and_no_leading_zero():
    m = parse("v -.5 +1.5e1 2E-1\nv 1. 0 0\nv 0 1 0\nf 1 2 3\n")
    np.testing.assert_allclose(m.positions[0], [-0.5, 15.0, 0.2], rtol=1e-7)


# --------------------------------------------------------------------- faces


@pytest.mark.parametrize("face,uv,normal", [
    ("f 1 2 3", False, False),
    ("f 1/1 2/2 3/3", True, False),
    ("f 1//1 2//1 3//1", False, True),
    ("f 1/1/1 2/2/1 3/3/1", True, True),
    ("f 1/1/1 2//1 3", True, True),  # corners may differ
])
def test_face_formats(face, uv, normal):
    text = ("v 0 0 0\nv 2 0 0\nv 0 2 0\nvt 0.1 0.2\nvt 0.3 0.4\nvt 0.5 0.6\nvn 0 0 -1\n"
            + face + "\n")
    m = parse(text)
    p = corner_positions(m)[0]
    np.testing.assert_array_equal(p, [[0, 0, 0], [2, 0, 0], [0, 2, 0]])
    uvs = m.uvs[m.triangles[0].astype(int)]
    if uv:
        assert uvs[0].tolist() == pytest.approx([0.1, 0.2])
    else:
        assert not uvs.any()
    n = m.normals[m.triangles[0].astype(int)]
    expected = [0, 0, -1] if normal else [0, 0, 1]  # given, or computed from the winding
    np.testing.assert_allclose(n[0], expected)


def test_mixed_given_and_missing_normals_in_one_face():
    m = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 1 0 0\nf 1//1 2 3\n")
    n = m.normals[m.triangles[0].astype(int)]
    np.testing.assert_allclose(n, [[1, 0, 0], [0, 0, 1], [0, 0, 1]])


def test_given_normals_are_normalised_and_zero_ones_computed():
    m = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 5\nvn 0 0 0\nf 1//1 2//2 3//1\n")
    n = m.normals[m.triangles[0].astype(int)]
    np.testing.assert_allclose(n, [[0, 0, 1]] * 3)


def test_negative_indices_use_the_running_totals():
    text = ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\n"
            "v 5 0 0\nv 6 0 0\nv 5 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf -3/-3 -2/-2 -1/-1\n")
    m = parse(text)
    p = corner_positions(m)
    np.testing.assert_array_equal(p[0], [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    np.testing.assert_array_equal(p[1], [[5, 0, 0], [6, 0, 0], [5, 1, 0]])
    np.testing.assert_array_equal(m.uvs[m.triangles[1].astype(int)], [[0, 0], [1, 0], [0, 1]])


def test_positive_index_may_point_forward():
    m = parse("f 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 1 0\n")
    assert m.num_triangles == 1


def test_convex_quad_is_a_fan_from_corner_0():
    m = parse(SQUARE + "f 1 2 3 4\n")
    assert m.triangles.tolist() == [[0, 1, 2], [0, 2, 3]]


@pytest.mark.parametrize("quad,expected", [
    # reflex corner at 1 (index 2 of the file): the diagonal must be 1-3
    ("v 0 0 0\nv 0.4 0.4 0\nv 2 0 0\nv 0 2 0\nf 1 2 3 4\n", "13"),
    # reflex corner at 3
    ("v 0 0 0\nv 2 0 0\nv 0 2 0\nv 0.4 0.4 0\nf 1 2 3 4\n", "13"),
    # reflex corner at 0: 0-2 is right
    ("v 0.4 0.4 0\nv 2 0 0\nv 3 3 0\nv 0 2 0\nf 1 2 3 4\n", "02"),
    # collinear corner at 1: 0-2 would give a zero-area triangle
    ("v 0 0 0\nv 1 0 0\nv 2 0 0\nv 1 1 0\nf 1 2 3 4\n", "13"),
])
def test_concave_quads_split_inside(quad, expected):
    m = parse(quad)
    p = corner_positions(m).astype(np.float64)
    area = tri_area(p)
    assert (area > 0).all()
    poly = [list(map(float, ln.split()[1:3])) for ln in quad.splitlines() if ln.startswith("v ")]
    assert area.sum() == pytest.approx(polygon_area(poly))
    diag = {0: "0", 1: "1", 2: "2", 3: "3"}
    shared = set(m.triangles[0].tolist()) & set(m.triangles[1].tolist())
    assert "".join(sorted(diag[i] for i in shared)) == expected


STAR = [(math.cos(2 * math.pi * i / 10) * (1.0 if i % 2 == 0 else 0.4),
         math.sin(2 * math.pi * i / 10) * (1.0 if i % 2 == 0 else 0.4)) for i in range(10)]
COMB = [(0, 0), (5, 0), (5, 3), (4, 3), (4, 1), (3, 1), (3, 3), (2, 3), (2, 1), (1, 1), (1, 3),
        (0, 3)]
L_SHAPE = [(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)]


@pytest.mark.parametrize("poly", [STAR, COMB, L_SHAPE], ids=["star", "comb", "L"])
@pytest.mark.parametrize("tilt", [False, True])
def test_concave_ngons_are_triangulated_inside(poly, tilt):
    n = len(poly)
    rot = np.eye(3)
    if tilt:  # a plane that is not an axis plane: the best-fit plane must be found
        a, b = 0.7, 0.4
        ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
        rot = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]]) @ \
            np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    pts = np.array([[x, y, 0.0] for x, y in poly]) @ rot.T
    text = "".join(f"v {float(x)!r} {float(y)!r} {float(z)!r}\n" for x, y, z in pts)
    text += "f " + " ".join(str(i + 1) for i in range(n)) + "\n"
    m = parse(text)
    assert m.num_triangles == n - 2
    p = corner_positions(m).astype(np.float64) @ rot  # back to the xy plane
    area = tri_area(p)
    assert (area > 1e-6).all(), "every triangle keeps the polygon's winding"
    assert area.sum() == pytest.approx(polygon_area(poly), rel=1e-5)
    for tri in p:
        assert inside(tri[:, :2].mean(axis=0), poly)


def test_ear_clip_convex_is_fan_and_degenerate_terminates():
    hexagon = np.array([[math.cos(a), math.sin(a), 0] for a in np.linspace(0, 2 * math.pi, 7)[:-1]])
    assert ear_clip(hexagon) == [(0, 1, 2), (0, 2, 3), (0, 3, 4), (0, 4, 5)]
    line = np.array([[i, 0, 0] for i in range(6)], float)
    assert len(ear_clip(line)) == 4
    same = np.zeros((7, 3))
    assert len(ear_clip(same)) == 5
    bowtie = np.array([[0, 0, 0], [1, 1, 0], [1, 0, 0], [0, 1, 0], [0.5, 2, 0]], float)
    tris = ear_clip(bowtie)
    assert len(tris) == 3 and all(len(set(t)) == 3 for t in tris)


def test_collinear_and_repeated_ngon_from_text():
    m = parse("v 0 0 0\nv 1 0 0\nv 2 0 0\nv 3 0 0\nv 4 0 0\nf 1 2 3 4 5\nf 1 1 1 1 1 1\n")
    assert m.num_triangles == 3 + 4


@pytest.mark.parametrize("text,line,msg", [
    (SQUARE + "f 1 2 5\n", 5, "f: v index 5 is out of range: the file has 4 v"),
    (SQUARE + "f 1 2 0\n", 5, "f: index 0 in '0' (OBJ indices start at 1)"),
    (SQUARE + "f 1/0 2/1 3/1\nvt 0 0\n", 5, "f: index 0 in '1/0' (OBJ indices start at 1)"),
    ("v 0 0 0\nf -1 -2 -3\n" + SQUARE, 2,
     "f: v index -2 is out of range: there are 1 v before this line"),
    (SQUARE + "vt 0 0\nf 1/1 2/2 3/1\n", 6, "f: vt index 2 is out of range: the file has 1 vt"),
    (SQUARE + "vn 0 0 1\nf 1//1 2//1 3//2\n", 6,
     "f: vn index 2 is out of range: the file has 1 vn"),
    (SQUARE + "f 1 2 99999999999999999999\n", 5,
     "f: v index 99999999999999999999 is out of range: the file has 4 v"),
    (SQUARE + "f 1 2 +99999999999999999999\n", 5,
     "f: v index +99999999999999999999 is out of range: the file has 4 v"),
    (SQUARE + "f 1 2 -9223372036854775809\n", 5,
     "f: v index -9223372036854775809 is out of range: there are 4 v before this line"),
    (SQUARE + "f 1 2 " + "9" * 4300 + "\n", 5,
     "f: v index " + "9" * 40 + "... is out of range: the file has 4 v"),
    (SQUARE + "vt 0 0\nf 1/1 2/1 3/-99999999999999999999\n", 6,
     "f: vt index -99999999999999999999 is out of range: there are 1 vt before this line"),
    (SQUARE + "f 1 2 3.5\n", 5,
     "f: '3.5' is not a vertex reference (v, v/vt, v//vn or v/vt/vn)"),
    (SQUARE + "f 1 2 x\n", 5, "f: 'x' is not a vertex reference (v, v/vt, v//vn or v/vt/vn)"),
    (SQUARE + "f 1/1/1/1 2 3\n", 5,
     "f: '1/1/1/1' is not a vertex reference (v, v/vt, v//vn or v/vt/vn)"),
    (SQUARE + "f 1 2 -\n", 5, "f: '-' is not a vertex reference (v, v/vt, v//vn or v/vt/vn)"),
    (SQUARE + "f /1 2 3\n", 5, "f: '/1' is not a vertex reference (v, v/vt, v//vn or v/vt/vn)"),
    (SQUARE + "f 1 2 \\\n 9\n", 5, "f: v index 9 is out of range: the file has 4 v"),
])
def test_face_errors_name_the_statement_line(text, line, msg):
    err = error(text)
    assert (err.line, err.message) == (line, msg)


def test_empty_trailing_fields_are_absent():
    m = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0.5 0.5\nf 1/ 2/1/ 3//\n")
    assert m.num_triangles == 1
    uvs = m.uvs[m.triangles[0].astype(int)]
    np.testing.assert_allclose(uvs, [[0, 0], [0.5, 0.5], [0, 0]])


def test_first_error_in_the_file_wins():
    # a face error on line 5 and a bad number on line 7: line 5 is reported
    err = error(SQUARE + "f 1 2 9\nv 1 1 1\nv 1 x 1\n")
    assert err.line == 5
    err = error("v 1 x 1\n" + SQUARE + "f 1 2 9\n")
    assert (err.line, err.message) == (1, "v: 'x' is not a number")
    err = error(SQUARE + "vn 0 0 1\nvt 0 q\nf 1 2 3\ng \xff\n".encode("latin-1").decode("latin-1"))
    assert err.line == 6


def test_errors_never_return_partial_models():
    with pytest.raises(engine.ParseError):
        engine.parse_obj(SQUARE * 100 + "f 1 2 3\n" * 100 + "f 1 2 999\n")


# ---------------------------------------------------------- groups, objects


def test_faces_before_any_g_are_default_and_g_with_several_names():
    text = SQUARE + "f 1 2 3\ng arm hand\nf 1 3 4\ng hand\nf 1 2 4\ng arm hand\nf 2 3 4\n"
    m = parse(text)
    assert m.group_sets == [("default",), ("arm", "hand"), ("hand",)]
    assert m.triangle_group_set.tolist() == [0, 1, 2, 1]
    assert m.triangle_group_set.dtype == np.int32
    assert {k: v.tolist() for k, v in m.groups.items()} == {
        "default": [0], "arm": [1, 3], "hand": [1, 2, 3]}
    assert all(v.dtype == np.int64 for v in m.groups.values())


def test_g_without_name_is_default():
    m = parse(SQUARE + "g a\nf 1 2 3\ng\nf 1 3 4\n")
    assert list(m.groups) == ["a", "default"]


def test_o_names_group_only_when_there_is_no_g():
    m = parse(SQUARE + "o box\nf 1 2 3\no lid\nf 1 3 4\n")
    assert m.group_sets == [("box",), ("lid",)]
    m = parse(SQUARE + "o box\nf 1 2 3\ng part\no lid\nf 1 3 4\n")
    assert m.group_sets == [("default",), ("part",)]


def test_vertices_are_unique_per_group_set_and_normals_stay_rigid():
    # two faces share the edge 1-3 at a right angle, in different groups
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\ng a\nf 1 2 3\ng b\nf 1 3 4\n"
    m = parse(text)
    assert m.num_vertices == 6
    a = m.normals[m.triangles[m.groups["a"][0]].astype(int)]
    b = m.normals[m.triangles[m.groups["b"][0]].astype(int)]
    np.testing.assert_allclose(a, [[0, 0, 1]] * 3, atol=1e-7)
    np.testing.assert_allclose(b, [[1, 0, 0]] * 3, atol=1e-7)
    # the same faces in one group share vertices and get averaged normals
    m = parse(text.replace("g b\n", ""))
    assert m.num_vertices == 4
    shared = m.normals[m.triangles[0, 0]]
    np.testing.assert_allclose(shared, np.array([1, 0, 1]) / math.sqrt(2), atol=1e-6)


def test_computed_normals_are_area_weighted():
    # position 1 is shared by a big face (normal +z) and a small one (normal +x)
    text = "v 0 0 0\nv 4 0 0\nv 0 4 0\nv 0 0 1\nv 0 1 0\nf 1 2 3\nf 1 5 4\n"
    m = parse(text)
    n = m.normals[m.triangles[0, 0]].astype(np.float64)
    expected = np.array([0.5, 0, 8.0])  # cross products: (0,0,16)/2 and (1,0,0)/2 scaled
    expected = np.array([1.0, 0, 16.0])
    np.testing.assert_allclose(n, expected / np.linalg.norm(expected), rtol=1e-6)
    assert np.allclose(np.linalg.norm(m.normals, axis=1), 1, atol=1e-6)


def test_same_position_different_uvs_are_different_vertices():
    m = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 1\nf 1/1 2/1 3/1\nf 1/2 3/2 2/2\n")
    assert m.num_vertices == 6


# ----------------------------------------------------------------- materials


def mat(name, **kw):
    return engine.Material(name=name, **kw)


def test_parts_are_contiguous_and_stably_sorted_by_first_use():
    text = (SQUARE + "g a\nusemtl red\nf 1 2 3\nusemtl blue\nf 1 3 4\ng b\nusemtl red\nf 2 3 4\n"
            "usemtl blue\nf 1 2 4\n")
    m = parse(text, materials={"red": mat("red"), "blue": mat("blue")})
    assert m.parts == [engine.Part("red", 0, 2), engine.Part("blue", 2, 2)]
    # triangle order after the sort: red faces (1st, 3rd), then blue (2nd, 4th)
    assert {k: v.tolist() for k, v in m.groups.items()} == {"a": [0, 2], "b": [1, 3]}
    assert m.triangle_group_set.tolist() == [0, 1, 0, 1]
    p = corner_positions(m)
    np.testing.assert_array_equal(p[1], [[1, 0, 0], [1, 1, 0], [0, 1, 0]])  # f 2 3 4


def test_undefined_material_uses_default_with_one_warning():
    text = SQUARE + "usemtl nope\nf 1 2 3\nusemtl nope\nf 1 3 4\nusemtl red\nf 2 3 4\n"
    m, warns = parse_warn(text, materials={"red": mat("red", kd=(1, 0, 0))}, source="m.obj")
    assert warns == ["m.obj:5: material 'nope' is not defined in any material library; "
                     "using the default"]
    assert [p.material for p in m.parts] == ["default", "red"]
    assert m.materials["default"] == engine.Material("default")
    assert m.materials["red"].kd == (1, 0, 0)


def test_no_usemtl_means_default_and_unloaded_names_keep_stock_materials():
    m = parse(SQUARE + "f 1 2 3\n")
    assert m.parts == [engine.Part("default", 0, 1)] and list(m.materials) == ["default"]
    m = parse(SQUARE + "mtllib x.mtl\nusemtl skin\nf 1 2 3\n")  # no base_dir: nothing read
    assert m.parts == [engine.Part("skin", 0, 1)] and m.materials["skin"] == engine.Material("skin")


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_mtllib_several_files_spaces_missing_library_and_texture(tmp_path):
    write(tmp_path / "a.mtl", "newmtl red\nKd 1 0 0\nmap_Kd .\\tex.png\n")
    write(tmp_path / "b.mtl", "newmtl blue\nKd 0 0 1\n")
    write(tmp_path / "my lib.mtl", "newmtl green\nKd 0 1 0\nmap_Kd sub\\g.png\n")
    write(tmp_path / "sub" / "g.png", "not really a png")
    write(tmp_path / "m.obj", SQUARE + "mtllib a.mtl b.mtl gone.mtl\nmtllib my lib.mtl\n"
          "usemtl red\nf 1 2 3\nusemtl green\nf 1 3 4\nusemtl blue\nf 2 3 4\n")
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        m = engine.load_obj(tmp_path / "m.obj")
    msgs = sorted(str(w.message) for w in got)
    assert len(msgs) == 2
    assert msgs[0] == (f"{tmp_path / 'a.mtl'}: material 'red': texture 'tex.png' not found "
                       f"(in {tmp_path})")
    assert msgs[1].startswith(f"{tmp_path / 'm.obj'}:5: material library 'gone.mtl' not found")
    assert [p.material for p in m.parts] == ["red", "green", "blue"]
    assert m.materials["green"].texture_path() == str(tmp_path / "sub" / "g.png")
    assert m.materials["red"].map_kd == "tex.png"  # kept although missing


def test_load_materials_false_reads_no_library(tmp_path):
    write(tmp_path / "m.obj", SQUARE + "mtllib a.mtl\nusemtl red\nf 1 2 3\n")
    m = engine.load_obj(tmp_path / "m.obj", load_materials=False)  # no warning either
    assert m.materials == {"red": engine.Material("red")}


def test_bad_mtl_is_an_error_of_the_mtl(tmp_path):
    write(tmp_path / "a.mtl", "newmtl red\nKd 1 zero 0\n")
    write(tmp_path / "m.obj", SQUARE + "mtllib a.mtl\nusemtl red\nf 1 2 3\n")
    with pytest.raises(engine.ParseError) as info:
        engine.load_obj(tmp_path / "m.obj")
    assert (info.value.source, info.value.line) == (str(tmp_path / "a.mtl"), 2)


# ---------------------------------------------------------- text and lines


def test_line_continuation_comments_and_blank_lines():
    text = ("# a comment\n\n   \nv 0 0 \\\n 0\nv 1 0 0 # trailing comment\n  v 0 1 0\n"
            "usemtl a#1\nf 1 2 \\\n\\\n 3\n# a comment does not continue \\\nf 3 2 1\n")
    m = parse(text)
    assert m.num_triangles == 2 and m.parts[0].material == "a#1"
    np.testing.assert_array_equal(corner_positions(m)[0], [[0, 0, 0], [1, 0, 0], [0, 1, 0]])


def test_continuation_at_end_of_file_is_an_error():
    for tail in ("f 1 2 \\", "f 1 2 \\\n", "f 1 2 \\  \r\n"):
        err = error(SQUARE + tail)
        assert (err.line, err.message) == (5, "line continuation '\\' at the end of the file")


@pytest.mark.parametrize("eol", ["\n", "\r\n", "\r"])
def test_line_ends(eol):
    text = (SQUARE + "f 1 2 3\nf 1 2 9\n").replace("\n", eol)
    err = error(text)
    assert err.line == 6
    m = parse((SQUARE + "g a\nf 1 2 3 4\n").replace("\n", eol))
    assert m.num_triangles == 2 and list(m.groups) == ["a"]


def test_bom_in_bytes_and_str():
    body = SQUARE + "f 1 2 3\n"
    assert parse(("\ufeff" + body).encode()).num_triangles == 1
    assert parse("\ufeff" + body).num_triangles == 1


def test_utf16_and_binary_are_refused_at_line_1():
    err = error((SQUARE + "f 1 2 3\n").encode("utf-16"))
    assert (err.line, err.message) == (1, "UTF-16 text is not supported; save the file as UTF-8")
    err = error(b"v 0 0 0\n\x00\x01\x02garbage")
    assert (err.line, err.message) == (1, "not a text file (NUL byte at offset 8)")


def test_names_that_are_not_utf8_are_read_as_cp1252_with_one_warning():
    assert parse(b"# caf\xe9\n" + SQUARE.encode() + b"f 1 2 3\n").num_triangles == 1
    with pytest.warns(engine.LoadWarning) as got:
        m = engine.parse_obj(SQUARE.encode() + b"g caf\xe9\nf 1 2 3\ng \x80uro\nf 1 3 4\n",
                             source="t.obj")
    assert [str(w.message) for w in got] == [
        "t.obj:5: 2 names are not UTF-8 text (first: a group name, byte 0xE9); "
        "read as Windows-1252"]
    assert list(m.groups) == ["café", "\u20acuro"]
    assert list(parse((SQUARE + "g café\nf 1 2 3\n").encode()).groups) == ["café"]


def test_short_faces_amid_good_ones_are_skipped_on_both_paths():
    text = SQUARE + "f 1 2\nf 1 2 3\nf\nf 3\nf 1 3 4\n"
    for fast in (True, False):
        with pytest.warns(engine.LoadWarning) as got:
            m = engine.parse_obj(text, source="t.obj", fast=fast)
        assert [str(w.message) for w in got] == [
            "t.obj:5: 3 faces have fewer than 3 vertices; skipped"]
        assert m.triangles.tolist() == [[0, 1, 2], [0, 2, 3]]


def test_huge_face_indices_are_refused_on_the_bulk_path_too():
    # Exporter layout (the bulk path reads it) with an index numpy would saturate.
    text = SQUARE + "f 1 2 3\n" * 3 + "f 1 2 -9223372036854775809\n"
    err = error(text)
    assert (err.line, err.message) == (
        8, "f: v index -9223372036854775809 is out of range: there are 4 v before this line")
    err = error(SQUARE + "f 1/1 2/1 99999999999999999999/1\n")
    assert err.message.startswith("f: v index 99999999999999999999 is out of range")


def test_empty_file_is_an_empty_model():
    for text in ("", "# nothing\n", "\n\n", "v 1 2 3\n"):
        m = parse(text)
        assert m.num_vertices == 0 and m.num_triangles == 0 and m.parts == []
        assert m.positions.shape == (0, 3) and m.uvs.shape == (0, 2) and m.triangles.shape == (0, 3)


def test_skipped_statements_warn_once_per_kind():
    text = SQUARE + "s 1\nl 1 2\nl 2 3\np 1\nvp 0.5\nmg 1\nmg 2\ns off\nf 1 2 3\n"
    m, warns = parse_warn(text, source="w.obj")
    assert m.num_triangles == 1
    assert warns == [
        "w.obj:6: 'l' (line) statements are not supported; 2 statements skipped",
        "w.obj:8: 'p' (point) statements are not supported; 1 statement skipped",
        "w.obj:9: 'vp' statements are not supported; 1 statement skipped",
        "w.obj:10: 'mg' statements are not supported; 2 statements skipped",
    ]


def test_tabs_indentation_and_odd_spacing_take_the_general_path_correctly():
    text = "v\t0 0 0\n  v 1  0 0 \nv 0 1 0\t\nvt 0 0\nf\t1/1  2/1\t3/1 \n"
    m = parse(text)
    np.testing.assert_array_equal(corner_positions(m)[0], [[0, 0, 0], [1, 0, 0], [0, 1, 0]])


# ------------------------------------------------ bulk path == reference path

EQUIV_TEXTS = [
    SQUARE + "vt 0 0\nvt 1 0\nvn 0 0 1\nf 1/1/1 2/2/1 3/1/1 4/2/1\nf 1/1 2/2 3/1\n",
    SQUARE + "f 1//1 2//1 3//1\nvn 0 0 1\nf -4 -3 -2\n",
    SQUARE + "vt 0.5\nvt 1 1 1\nf 1/2 2/1 3/2 4/1\ng a b\nf 4 3 2 1\n",
    "v 1 2 3 4\nv 1 2 3 1 0 0\nv 0 1 0 0.5 0.5 0.5 1\nf 1 2 3\n",
    SQUARE + "f 1 2 3 4 1 2 3\n",
    # fixed decimals (read as integers / 10**6): signs, zeros, no integer part
    "v 1.000000 -0.000000 .500000\nv -.250000 0.000000 -12.125000\nv 3.000000 2.000000 "
    "-0.000001\nvt 0.500000 -0.000000\nvn 0.000000 -0.000000 1.000000\nf 1/1/1 2/1/1 3/1/1\n",
    # decimals that differ from line to line, and exponents: the general conversion
    "v 1.5 -0.25 3.125\nv 1.000000 2.00 3\nv 1e-3 -2.5E+2 0.000000\nf 1 2 3\n",
]


@pytest.mark.parametrize("text", EQUIV_TEXTS)
def test_bulk_path_matches_reference_path(text):
    fast = parse(text)
    zeros = fast.positions[fast.positions == 0]
    assert np.signbit(zeros).any() == ("-0.000000 " in text)  # -0.0 survives the bulk path
    slow = parse(text, fast=False)
    assert_same_model(fast, slow)


def assert_same_model(a, b):
    for name in ("positions", "normals", "uvs", "triangles", "triangle_group_set"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.group_sets == b.group_sets and a.parts == b.parts
    assert list(a.groups) == list(b.groups)
    for name in a.groups:
        np.testing.assert_array_equal(a.groups[name], b.groups[name])


# ------------------------------------------------------------- real files


def reference_read(path: Path):
    """A deliberately simple OBJ reader (fans, no checks) for cross-checking counts."""
    vs, vts, vns = [], [], []
    faces = []  # (group, material, [(v, vt, vn), ...])
    group, mtl, has_g = "default", "default", False
    lines = path.read_text().splitlines()
    has_g = any(ln.split()[:1] == ["g"] for ln in lines)
    for ln in lines:
        tok = ln.split()
        if not tok or tok[0].startswith("#"):
            continue
        if tok[0] == "v":
            vs.append(tuple(map(float, tok[1:4])))
        elif tok[0] == "vt":
            vts.append(tuple(map(float, tok[1:3])))
        elif tok[0] == "vn":
            vns.append(tuple(map(float, tok[1:4])))
        elif tok[0] == "g" or (tok[0] == "o" and not has_g):
            group = " ".join(tok[1:])
        elif tok[0] == "usemtl":
            mtl = tok[1]
        elif tok[0] == "f":
            corners = []
            for c in tok[1:]:
                f = (c.split("/") + ["", ""])[:3]
                idx = []
                for s, n in zip(f, (len(vs), len(vts), len(vns)), strict=True):
                    i = int(s) if s else 0
                    idx.append(None if not s else (i - 1 if i > 0 else n + i))
                corners.append(tuple(idx))
            faces.append((group, mtl, corners))
    return vs, vts, vns, faces


@pytest.mark.parametrize("name,triangles,groups,materials", [
    ("spider/spider.obj", 1368, 19, 5),
    ("cornell_box/cornell_box.obj", 36, 8, 5),
])
def test_real_files_against_reference_reader(name, triangles, groups, materials):
    path = DATA / "obj" / name
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = engine.load_obj(path)
    vs, vts, vns, faces = reference_read(path)
    assert m.num_triangles == triangles == sum(len(c) - 2 for _, _, c in faces)
    assert len(m.groups) == groups == len({g for g, _, _ in faces})
    assert len(m.materials) == materials
    keys = {(g, c) for g, _, cs in faces for c in cs}
    assert m.num_vertices == len(keys)
    # triangle positions: the reference fans each face, then sorts stably by material
    order = list(dict.fromkeys(mt for _, mt, _ in faces))
    ref = []
    for mt in order:
        for g, mm, cs in faces:
            if mm == mt:
                ref += [(g, [cs[0], cs[i], cs[i + 1]]) for i in range(1, len(cs) - 1)]
    ref_pos = np.array([[vs[c[0]] for c in tri] for _, tri in ref], np.float32)
    np.testing.assert_array_equal(corner_positions(m), ref_pos)
    if vts:
        ref_uv = np.array([[vts[c[1]] for c in tri] for _, tri in ref], np.float32)
        np.testing.assert_array_equal(m.uvs[m.triangles.astype(int)], ref_uv)
    for gname, tris in m.groups.items():
        assert tris.tolist() == [i for i, (g, _) in enumerate(ref) if g == gname]
    starts = [p.first for p in m.parts]
    assert starts == sorted(starts) and sum(p.count for p in m.parts) == m.num_triangles
    assert np.allclose(np.linalg.norm(m.normals, axis=1), 1, atol=1e-5)


def test_spider_textures_resolve_to_existing_files():
    m = engine.load_obj(DATA / "obj" / "spider" / "spider.obj")
    maps = {k: v.map_kd for k, v in m.materials.items()}
    assert maps == {"Skin": "wal67ar_small.jpg", "Brusttex": "wal69ar_small.jpg",
                    "HLeibTex": "SpiderTex.jpg", "BeinTex": "drkwood2.jpg",
                    "Augentex": "engineflare1.jpg"}
    for material in m.materials.values():
        assert Path(material.texture_path()).is_file()


def test_cornell_box_objects_and_negative_indices():
    m = engine.load_obj(DATA / "obj" / "cornell_box" / "cornell_box.obj")
    assert list(m.groups)[:3] == ["floor", "light", "ceiling"]
    assert "front_wall" not in m.groups  # its only face is commented out
    assert m.materials["light"].ka == (20.0, 20.0, 20.0)
    light = corner_positions(m)[m.groups["light"]]
    assert np.all(light[..., 1] == 548.0)


# --------------------------------------------------------------- bad corpus

BAD = DATA / "bad"
BAD_FILES = sorted(p for p in BAD.glob("*") if p.suffix in (".obj", ".mtl"))


def test_bad_corpus_has_enough_obj_and_mtl_files():
    assert len(BAD_FILES) >= 22
    for p in BAD_FILES:
        assert Path(str(p) + ".expected").is_file(), p


@pytest.mark.parametrize("path", BAD_FILES, ids=[p.name for p in BAD_FILES])
def test_bad_corpus_file_raises_its_expected_error(path):
    line, _, message = Path(str(path) + ".expected").read_text().rstrip("\n").partition(": ")
    loader = engine.load_obj if path.suffix == ".obj" else engine.load_mtl
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", engine.LoadWarning)
        with pytest.raises(engine.ParseError) as info:
            loader(path)
    assert (info.value.source, info.value.line, info.value.message) == (str(path), int(line),
                                                                        message)
