"""Inputs made to hurt: hostile sizes and file kinds end in a result or in one
``path:line: reason`` line, never a traceback, a hang or a blow-up of memory."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import engine
from engine.cli import main
from engine.formats.geometry import EAR_CLIP_MAX, ear_clip, triangulate_polygon
from engine.scenefile import parse_spec, read_spec

DATA = Path(__file__).parent / "data"
WALK = DATA / "bvh" / "cmu_01_01.bvh"


def scene(tmp_path: Path, body: str, name: str = "s.toml") -> Path:
    (tmp_path / "walk.bvh").write_bytes(WALK.read_bytes())
    path = tmp_path / name
    path.write_text('[motions]\nwalk = "walk.bvh"\n[[instance]]\nmotions = ["walk"]\n' + body)
    return path


def refused(path: Path) -> engine.ParseError:
    with pytest.raises(engine.ParseError) as info:
        read_spec(path).load()
    return info.value


# ------------------------------------------------------------------ scene files


@pytest.mark.parametrize("key, value, what", [
    ("position", "[1e308, 0, 0]", "position[0]"),
    ("rotation", "[0, -1e300, 0]", "rotation[1]"),
    ("scale", "1e308", "scale"),
    ("unit_scale", "1e308", 'unit_scale (a number or "auto")'),
    ("speed", "-1e20", "speed"),
])
def test_scene_values_beyond_the_limit_are_out_of_range(tmp_path, key, value, what):
    err = refused(scene(tmp_path, f"{key} = {value}\n"))
    shown = f"{float(value.strip('[]').split(',')[0 if key != 'rotation' else 1]):g}"
    assert (err.line, err.message) == (
        5, f"{what}: value out of range, got {shown} (at most 1e+09 in magnitude)")


def test_scene_integer_of_5000_digits_is_out_of_range(tmp_path):
    err = refused(scene(tmp_path, "speed = " + "9" * 5000 + "\n"))
    assert (err.line, err.message) == (
        5, "TOML: value out of range (a number of more than 4300 digits)")


def test_deeply_nested_scene_arrays_are_refused_at_their_line():
    text = '# header\nx = 1\nbad = ' + "[" * 100_000 + "]" * 100_000 + "\n"
    with pytest.raises(engine.ParseError) as info:
        parse_spec(text, source="deep.toml")
    assert (info.value.line, info.value.message) == (3, "arrays or tables nested more than 32 deep")
    # Brackets inside strings and comments do not count.
    ok = '# [[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[\nname = "' + "[" * 40 + '"\n'
    with pytest.raises(engine.ParseError, match="top level: 'name' is not a key here"):
        parse_spec(ok, source="s.toml")


def test_scene_path_that_is_a_fifo_or_a_device_is_refused_before_reading(tmp_path):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    zero = tmp_path / "zero.toml"
    zero.symlink_to("/dev/zero")
    for path, kind in ((fifo, "a FIFO"), (zero, "a device")):
        with pytest.raises(engine.ParseError) as info:
            read_spec(path)
        assert str(info.value) == f"{path}:1: not a regular file ({kind}); refusing to read it"


def test_scene_naming_a_fifo_a_device_or_a_symlink_loop_says_which(tmp_path):
    os.mkfifo(tmp_path / "fifo.bvh")
    (tmp_path / "zero.bvh").symlink_to("/dev/zero")
    (tmp_path / "a.bvh").symlink_to(tmp_path / "b.bvh")
    (tmp_path / "b.bvh").symlink_to(tmp_path / "a.bvh")
    for name, what in (("fifo.bvh", "not a file (a FIFO)"), ("zero.bvh", "not a file (a device)"),
                       ("a.bvh", "symlink loop (the path never reaches a file)")):
        path = tmp_path / "s.toml"
        path.write_text(f'[motions]\nwalk = "{name}"\n[[instance]]\nmotions = ["walk"]\n')
        err = refused(path)
        assert (err.line, err.message) == (2, f"motions.walk: {name}: {what}")


def test_a_symlink_loop_given_to_a_command_says_so(tmp_path, capsys):
    (tmp_path / "a.toml").symlink_to(tmp_path / "b.toml")
    (tmp_path / "b.toml").symlink_to(tmp_path / "a.toml")
    assert main(["check", str(tmp_path / "a.toml")]) == 2
    assert capsys.readouterr().err == (
        f"{tmp_path / 'a.toml'}:1: symlink loop: the path never reaches a file\n")


def test_tilde_in_scene_paths_is_the_home_folder(tmp_path, monkeypatch):
    home = tmp_path / "home"
    home.mkdir()
    (home / "walk.bvh").write_bytes(WALK.read_bytes())
    monkeypatch.setenv("HOME", str(home))
    path = tmp_path / "s.toml"
    path.write_text('[motions]\nwalk = "~/walk.bvh"\n[[instance]]\nmotions = ["walk"]\n')
    spec = read_spec(path)
    assert spec.path_of("~/walk.bvh") == str(home / "walk.bvh")
    _, motions = spec.load()
    assert motions["walk"].num_joints == 31


@pytest.mark.parametrize("ext", [".obj", ".mtl", ".bvh"])
def test_loaders_refuse_fifos_devices_and_loops_before_reading(tmp_path, ext, capsys):
    fifo = tmp_path / f"fifo{ext}"
    os.mkfifo(fifo)
    zero = tmp_path / f"zero{ext}"
    zero.symlink_to("/dev/zero")
    loop = tmp_path / f"loop{ext}"
    loop.symlink_to(loop)
    for path, message in ((fifo, "not a regular file (a FIFO); refusing to read it"),
                          (zero, "not a regular file (a device); refusing to read it"),
                          (loop, "symlink loop: the path never reaches a file")):
        assert main(["info", str(path)]) == 2
        assert capsys.readouterr().err == f"{path}:1: {message}\n"


# ------------------------------------------------------------------------- BVH


def _chain(n: int) -> str:
    parts = ["HIERARCHY\n"]
    parts += [f"{'ROOT' if i == 0 else 'JOINT'} j{i}\n{{\nOFFSET 0 1 0\nCHANNELS 0\n"
              for i in range(n)]
    return "".join(parts) + "}\n" * n + "MOTION\nFrames: 2\nFrame Time: 0.1\n\n\n"


def test_info_on_a_very_deep_skeleton_prints_a_bounded_summary(tmp_path, capsys):
    path = tmp_path / "deep.bvh"
    path.write_text(_chain(20_000))
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "  depth:       20000 levels" in out
    assert len(out) < 220 and max(map(len, out)) < 120
    assert out[-1] == "  ... and 19800 more joints (--json lists them all)"
    assert out[-2].strip().split() == ["[199]", "j199", "none"]


def test_offset_with_a_million_numbers_fails_at_the_fourth(tmp_path):
    text = _chain(2).replace("OFFSET 0 1 0", "OFFSET " + "1 " * 1_000_000, 1)
    with pytest.raises(engine.ParseError) as info:
        engine.parse_bvh(text, source="long.bvh")
    assert (info.value.line, info.value.message) == (
        4, "OFFSET has more than 4 numbers, expected 3")


def test_a_huge_data_row_is_read_in_bounded_memory(tmp_path):
    # 2 MB in one row of a 3-channel motion: the careful reader walks it token by
    # token instead of splitting it into a list of 400k strings.
    path = tmp_path / "row.bvh"
    head = ("HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n}\n"
            "MOTION\nFrames: 2\nFrame Time: 0.1\n0 0 0\n")
    path.write_text(head + "1.5 " * 500_000 + "x\n")
    code = ("import engine, sys\n"
            "try:\n    engine.load_bvh(sys.argv[1])\n"
            "except engine.ParseError as e:\n    print(e)\n")
    got = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True,
                         text=True, timeout=60)
    assert got.stdout == f"{path}:11: bad number 'x' in frame 2\n", got.stderr


# ------------------------------------------------------------------------- OBJ


def _star(n: int, convex: bool) -> np.ndarray:
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    r = np.ones(n) if convex else 1.0 + 0.4 * (np.arange(n) % 2)
    return np.stack([r * np.cos(t), r * np.sin(t), np.zeros(n)], axis=1)


def _area(points: np.ndarray, tri: np.ndarray) -> float:
    a, b, c = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    return float(np.cross(b - a, c - a)[:, 2].sum() / 2)


def _polygon_area(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    return float((x * np.roll(y, -1) - np.roll(x, -1) * y).sum() / 2)


def _comb(teeth: int) -> np.ndarray:
    """A comb: not star-shaped from any point, so neither the fan nor the star
    rounds apply (the sweep cuts it)."""
    i = np.arange(teeth) * 2.0
    tops = np.stack([np.c_[i, np.ones(teeth)], np.c_[i, np.full(teeth, 10.0)],
                     np.c_[i + 1, np.full(teeth, 10.0)], np.c_[i + 1, np.ones(teeth)]], axis=1)
    ring = np.r_[tops.reshape(-1, 2), [[2.0 * teeth - 1, 0.0], [0.0, 0.0]]]
    return np.c_[ring, np.zeros(len(ring))][::-1]  # counter-clockwise


SHAPES = {
    "convex": lambda: _star(20_000, convex=True),
    "spiky": lambda: _star(20_000, convex=False),
    "random star": lambda: _random_star(20_000),
    "comb": lambda: _comb(2_000),
}


def _random_star(n: int) -> np.ndarray:
    t = np.sort(np.random.default_rng(3).random(n)) * 2 * np.pi
    r = 1.0 + np.random.default_rng(4).random(n)
    return np.stack([r * np.cos(t), r * np.sin(t), np.zeros(n)], axis=1)


@pytest.mark.parametrize("shape", list(SHAPES))
def test_large_faces_triangulate_to_n_minus_2_triangles_covering_the_polygon(shape):
    p = SHAPES[shape]()
    convex = shape == "convex"
    assert _polygon_area(p) > 0
    tri = triangulate_polygon(p)
    assert tri.shape == (p.shape[0] - 2, 3)
    # Same winding as the polygon, every triangle counter-clockwise, area exact.
    a, b, c = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
    assert (np.cross(b - a, c - a)[:, 2] > -1e-15).all()
    assert _area(p, tri) == pytest.approx(_polygon_area(p), rel=1e-9)
    if convex:
        assert tri[:, 0].tolist() == [0] * tri.shape[0]  # the fan, as ear clipping gives


def test_a_gently_concave_large_face_is_not_fanned():
    a = np.linspace(0.0, np.pi, 3000)
    p = np.r_[np.c_[np.cos(a), np.sin(a)], np.c_[0.9 * np.cos(a[::-1]), 0.5 * np.sin(a[::-1])]]
    p = np.c_[p, np.zeros(len(p))]
    tri = triangulate_polygon(p)
    a, b, c = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
    assert (np.cross(b - a, c - a)[:, 2] > -1e-15).all()
    assert _area(p, tri) == pytest.approx(_polygon_area(p), rel=1e-9)


def test_large_faces_match_ear_clipping_where_both_apply():
    p = _star(EAR_CLIP_MAX + 1, convex=True)
    assert triangulate_polygon(p).tolist() == [list(t) for t in ear_clip(p)]
    q = _star(EAR_CLIP_MAX, convex=False)
    assert triangulate_polygon(q).tolist() == [list(t) for t in ear_clip(q)]


def test_a_100k_corner_face_loads(tmp_path):
    n = 100_000
    p = _star(n, convex=False)
    text = "".join(f"v {x:.6f} {y:.6f} 0\n" for x, y, _ in p) + "f " + " ".join(
        str(i + 1) for i in range(n)) + "\n"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = engine.parse_obj(text, source="big.obj")
    assert m.num_triangles == n - 2
    assert _area(m.positions.astype(np.float64), m.triangles.astype(np.int64)) == pytest.approx(
        _polygon_area(p), rel=1e-5)


def test_self_intersecting_large_faces_still_give_n_minus_2_triangles():
    rng = np.random.default_rng(7)
    p = np.c_[rng.random((500, 2)), np.zeros(500)]
    assert triangulate_polygon(p).shape == (498, 3)
    line = np.c_[np.arange(300.0), np.zeros(300), np.zeros(300)]  # no area at all
    assert triangulate_polygon(line).shape == (298, 3)


def test_statements_of_millions_of_values_are_refused_with_their_count():
    with pytest.raises(engine.ParseError) as info:
        engine.parse_obj(b"v 0 0 0\nv " + b"1 " * 2_000_000 + b"\nf 1 1 1\n", source="v.obj",
                         fast=False)
    assert (info.value.line, info.value.message) == (
        2, "v takes at most 7 numbers (x y z [w] or x y z r g b), got 2000000")
    with pytest.raises(engine.ParseError) as info:
        engine.parse_mtl(b"newmtl a\nKd " + b"0.5 " * 2_000_000 + b"\n", source="m.mtl")
    assert (info.value.line, info.value.message) == (
        2, "'Kd' has 2000000 values; no statement takes more than 64")


def test_names_with_line_breaking_characters_stay_on_one_line(tmp_path, capsys):
    # Found by the fuzz: a form feed or NEL inside a name split a warning in two.
    path = tmp_path / "m.mtl"
    path.write_bytes(b"newmtl a\nK\x1cq 1\nKd 1 1 1\n")
    assert main(["info", str(path)]) == 0
    assert capsys.readouterr().err == (
        f"warning: {path}:2: 'K\\x1cq' is not supported; ignored\n")
    bvh = tmp_path / "b.bvh"
    bvh.write_bytes(b"HIERARCHY\nROOT a\xc2\x85b\n{\nOFFSET 0 0 0\nCHANNELS 0\n}\n"
                    b"ROOT a\xc2\x85b\n")
    assert main(["info", str(bvh)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "\\x85" in err
