"""Large faces are cut into a valid triangulation of the polygon, whatever its shape.

Valid: ``n - 2`` triangles of the polygon's own corners, every corner used, each
triangle in the polygon's winding (or flat), every polygon edge used once in its
direction and every other edge by two triangles in opposite directions (so the
triangles cover the polygon exactly once and nothing outside it), and their
area the polygon's within 1e-9 relative.
"""

from __future__ import annotations

import numpy as np
import pytest

from engine.formats.geometry import EAR_CLIP_MAX, ear_clip, polygon_cut, triangulate_polygon


def _spiky(n: int, rng: np.random.Generator) -> np.ndarray:
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    r = 1.0 + 0.4 * (np.arange(n) % 2) + 0.05 * rng.random(n)
    return np.c_[r * np.cos(t), r * np.sin(t)]


def _wavy(n: int, rng: np.random.Generator) -> np.ndarray:
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    r = 1.0 + 0.1 * np.sin(int(rng.integers(5, 60)) * t)
    return np.c_[r * np.cos(t), r * np.sin(t)]


def _random_radii(n: int, rng: np.random.Generator) -> np.ndarray:
    """Star-shaped only from a thin kernel round a point off the origin and the
    centroid: the angles at random, the radii at random."""
    t = np.sort(rng.random(n)) * 2 * np.pi
    r = 1.0 + rng.random(n)
    return np.c_[r * np.cos(t), r * np.sin(t)] + [3.0, -2.0]


def _comb(n: int, rng: np.random.Generator) -> np.ndarray:
    """Teeth of random heights on a base: star-shaped from no point."""
    teeth = (n - 2) // 4
    i = np.arange(teeth) * 2.0
    h = 1.0 + 9.0 * rng.random(teeth)
    tops = np.stack([np.c_[i, np.ones(teeth)], np.c_[i, h + 1], np.c_[i + 1, h + 1],
                     np.c_[i + 1, np.ones(teeth)]], axis=1)
    ring = np.r_[tops.reshape(-1, 2), [[2.0 * teeth - 1, 0.0], [0.0, 0.0]]]
    return ring[::-1]  # counter-clockwise


def _tapered_comb(n: int, rng: np.random.Generator) -> np.ndarray:
    """Tapered teeth of random heights: monotone along x, with ~n/2 corners
    turning back along y."""
    teeth = (n - 2) // 4
    xs = np.arange(teeth) * 4.0
    h = 1.0 + 9.0 * rng.random(teeth)
    zero = np.zeros(teeth)
    ring = np.stack([np.c_[xs, zero], np.c_[xs + 1, h], np.c_[xs + 2, h], np.c_[xs + 3, zero]],
                    axis=1).reshape(-1, 2)
    return np.r_[ring, [[xs[-1] + 3, -1.0], [0.0, -1.0]]][::-1]  # counter-clockwise


def _ring(r: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.c_[r * np.cos(t), r * np.sin(t)]


def _random_star(m: int, rng: np.random.Generator, gap: float, centre: float = 0.0
                 ) -> np.ndarray:
    """m corners of random radii in [1, 2) at random angles, counter-clockwise
    from centre + gap to centre + 2 pi - gap."""
    t = centre + gap + np.sort(rng.random(m)) * (2 * np.pi - 2 * gap)
    return _ring(1.0 + rng.random(m), t)


def _slit_star(n: int, rng: np.random.Generator) -> np.ndarray:
    """A random star off the origin with a narrow slit cut in from outside to
    past its centre: star-shaped from no point, and not monotone."""
    gap = 5e-4
    mouth = _ring(np.ones(2), np.array([-gap, gap]))  # the slit's two sides meet there
    return np.r_[mouth[1:], _random_star(n - 3, rng, gap), mouth[:1], [[-0.5, 0.0]]] + [3.0, -2.0]


def _bridged_stars(n: int, rng: np.random.Generator) -> np.ndarray:
    """Two random stars joined by a thin straight bridge between them."""
    gap = 1e-4
    ends = _ring(np.full(2, 2.0), np.array([gap, -gap]))
    a = np.r_[ends[:1], _random_star(n // 2 - 2, rng, gap), ends[1:]]
    b = np.r_[-ends[:1], _random_star(n // 2 - 2, rng, gap, np.pi), -ends[1:]] + [4.5, 0.0]
    return np.r_[a, b] + [3.0, -2.0]


SHAPES = {"spiky": _spiky, "wavy": _wavy, "random radii": _random_radii, "comb": _comb,
          "slit star": _slit_star, "bridged stars": _bridged_stars}


def _in_a_tilted_plane(xy: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The 2-D polygon placed in a random plane of 3-D space."""
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return np.c_[xy, np.zeros(len(xy))] @ q.T + rng.normal(size=3) * 10


def _signed_area(xy: np.ndarray) -> float:
    x, y = xy[:, 0], xy[:, 1]
    return float((x * np.roll(y, -1) - np.roll(x, -1) * y).sum() / 2)


def assert_valid_triangulation(xy: np.ndarray, tri: np.ndarray) -> None:
    n = len(xy)
    assert tri.shape == (n - 2, 3)
    assert tri.min() >= 0 and tri.max() < n
    assert (np.bincount(tri.ravel(), minlength=n) > 0).all()  # every corner used
    sign = 1.0 if _signed_area(xy) > 0 else -1.0
    a, b, c = xy[tri[:, 0]], xy[tri[:, 1]], xy[tri[:, 2]]
    cross = (b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]
    # Each triangle in the polygon's winding (flat ones allowed: a comb's
    # collinear corners may give them, and they cover nothing).
    assert (sign * cross >= 0).all()
    # Directed edges: the boundary once each in its direction, the rest paired.
    src = tri.ravel()
    dst = tri[:, [1, 2, 0]].ravel()
    key = src * n + dst
    assert np.unique(key).size == key.size
    ring = np.arange(n)
    boundary = ring * n + np.roll(ring, -1)
    on_boundary = np.isin(key, boundary)
    assert on_boundary.sum() == n
    inner = key[~on_boundary]
    assert np.isin(dst[~on_boundary] * n + src[~on_boundary], inner).all()
    assert float(np.abs(cross).sum() / 2) == pytest.approx(abs(_signed_area(xy)), rel=1e-9)


@pytest.mark.parametrize("winding", ["ccw", "cw"])
@pytest.mark.parametrize("n", [EAR_CLIP_MAX + 2, 302, 3_002, 20_002])
@pytest.mark.parametrize("shape", list(SHAPES))
def test_large_faces_of_any_shape_give_a_valid_triangulation(shape, n, winding):
    rng = np.random.default_rng(n)
    xy = SHAPES[shape](n, rng)
    if winding == "cw":
        xy = xy[::-1].copy()
    assert len(xy) == n
    tri = triangulate_polygon(_in_a_tilted_plane(xy, rng))
    assert_valid_triangulation(xy, tri)


def test_a_100k_corner_face_gives_a_valid_triangulation():
    rng = np.random.default_rng(1)
    xy = _random_radii(100_002, rng)
    tri = triangulate_polygon(_in_a_tilted_plane(xy, rng))
    assert_valid_triangulation(xy, tri)


@pytest.mark.parametrize("shape", ["slit star", "bridged stars"])
def test_a_100k_corner_face_star_shaped_from_no_point_is_swept(shape):
    """Dense random stars, one with a slit past its centre, two joined by a
    bridge: neither star-shaped nor monotone, so the plane sweep cuts them."""
    rng = np.random.default_rng(7)
    xy = SHAPES[shape](100_000, rng)
    assert len(xy) == 100_000
    tri, how = polygon_cut(_in_a_tilted_plane(xy, rng))
    assert how == "sweep"
    assert_valid_triangulation(xy, tri)


def test_a_random_star_round_the_origin_is_cut_too():
    """Star-shaped from the origin (the kernel too thin to hold the centroid)."""
    rng = np.random.default_rng(5)
    xy = _random_radii(20_000, rng) - [3.0, -2.0]
    tri = triangulate_polygon(np.c_[xy, np.zeros(len(xy))])
    assert_valid_triangulation(xy, tri)


def test_the_validity_check_catches_a_triangle_outside_the_polygon():
    xy = _comb(102, np.random.default_rng(0))
    fan = np.c_[np.zeros(len(xy) - 2, np.int64), np.arange(1, len(xy) - 1),
                np.arange(2, len(xy))]
    with pytest.raises(AssertionError):
        assert_valid_triangulation(xy, fan)


# --- which path cuts which face, and the sweep on its own ---------------------------


def _spiral(n: int, rng: np.random.Generator) -> np.ndarray:
    """Two interleaved arms of 20 turns, out along one and back along the other:
    simple, but neither star-shaped nor monotone in any direction."""
    s = np.linspace(0.0, 40 * np.pi, n // 2)
    arm = 1.0 + s + 0.2 * rng.random(n // 2)
    out = np.c_[arm * np.cos(s), arm * np.sin(s)]
    back = np.c_[(arm + 3.0) * np.cos(s), (arm + 3.0) * np.sin(s)][::-1]
    return np.r_[out, back][::-1]  # counter-clockwise


SHAPES["spiral"] = _spiral


def _bowtie(n: int) -> np.ndarray:
    """Two triangles meeting in a crossing, their edges cut into many corners."""
    corners = np.array([[0.0, 0.0], [2.0, 2.0], [2.0, 0.0], [0.0, 2.0]])
    k = n // 4
    f = np.linspace(0.0, 1.0, k, endpoint=False)[:, None]
    return np.concatenate([a + f * (b - a) for a, b in zip(corners, np.roll(corners, -1, axis=0),
                                                          strict=True)])


def _two_rings(n: int) -> np.ndarray:
    t = np.linspace(0.0, 2 * np.pi, n // 2, endpoint=False)
    ring = np.c_[np.cos(t), np.sin(t)]
    return np.r_[ring, ring + [0.7, 0.0]]


def _method(xy: np.ndarray) -> tuple[np.ndarray, str]:
    return polygon_cut(np.c_[xy, np.zeros(len(xy))])


@pytest.mark.parametrize(("shape", "method"), [
    ("convex", "convex"), ("spiky", "star"), ("random_off", "sweep"), ("origin star", "star"),
    ("comb", "sweep"), ("spiral", "sweep"), ("vertical comb", "sweep"), ("slit star", "sweep"),
    ("bridged stars", "sweep")])
def test_each_path_gives_a_valid_triangulation(shape, method):
    """(The vertical comb is swept along y: few of its corners turn back that way.)"""
    rng = np.random.default_rng(11)
    n = 5_002
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    xy = {"convex": lambda: np.c_[np.cos(t), np.sin(t)],
          "spiky": lambda: _spiky(n, rng),
          "random_off": lambda: _random_radii(n, rng),  # star-shaped, from neither point
          "origin star": lambda: _random_radii(n, rng) - [3.0, -2.0],
          "comb": lambda: _comb(n, rng),
          "spiral": lambda: _spiral(n, rng),
          "slit star": lambda: _slit_star(n, rng),
          "bridged stars": lambda: _bridged_stars(n, rng),
          "vertical comb": lambda: _tapered_comb(n, rng)[:, ::-1][::-1]}[shape]()
    tri, how = _method(xy)
    assert how == method
    assert_valid_triangulation(xy, tri)


def _collinear_runs(n: int) -> np.ndarray:
    """An L-shaped room whose straight walls are cut into many corners, so the
    sweep meets long runs of collinear corners and vertical edges."""
    outline = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 1.0], [1.0, 1.0], [1.0, 3.0], [0.0, 3.0]])
    k = n // len(outline)
    f = np.linspace(0.0, 1.0, k, endpoint=False)[:, None]
    return np.concatenate([a + f * (b - a) for a, b in zip(outline, np.roll(outline, -1, axis=0),
                                                          strict=True)])


@pytest.mark.parametrize("winding", ["ccw", "cw"])
@pytest.mark.parametrize("shape", ["collinear runs", "repeated corners", "staircase"])
def test_degenerate_corners_are_cut_by_the_sweep(shape, winding):
    rng = np.random.default_rng(3)
    if shape == "collinear runs":
        xy = _collinear_runs(600)
    elif shape == "repeated corners":
        xy = _comb(402, rng)
        xy = np.repeat(xy, rng.integers(1, 4, len(xy)), axis=0)  # runs of 1 to 3 copies
        xy = np.r_[xy, xy[:1]]  # and the last corner on the first
    else:  # vertical and horizontal edges only, every step a corner
        steps = 100
        x = np.repeat(np.arange(steps + 1.0), 2)[1:]
        y = np.repeat(np.arange(steps + 1.0), 2)[:-1]
        xy = np.r_[np.c_[x, y], [[0.0, float(steps)]]][::-1]
    if winding == "cw":
        xy = xy[::-1].copy()
    tri, how = _method(xy)
    assert how == "sweep"
    assert_valid_triangulation(xy, tri)


def _orient(a, b, c) -> float:
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _meet(a, b, c, d) -> bool:
    """Whether closed segments ab and cd share a point (exactly)."""
    o1, o2, o3, o4 = _orient(a, b, c), _orient(a, b, d), _orient(c, d, a), _orient(c, d, b)
    if min(o1, o2) > 0 or max(o1, o2) < 0 or min(o3, o4) > 0 or max(o3, o4) < 0:
        return False
    if o1 == o2 == 0:
        return max(min(a, b), min(c, d)) <= min(max(a, b), max(c, d))
    return True


def _is_simple(xy: np.ndarray) -> bool:
    """Brute force: no two edges meet but consecutive ones at their corner, and
    no edge doubles back over the one before it."""
    p = [tuple(v) for v in xy.tolist()]
    n = len(p)
    for i in range(n):
        a, b, c = p[i - 1], p[i], p[(i + 1) % n]
        if a == b or (_orient(a, b, c) == 0
                      and (a[0] - b[0]) * (c[0] - b[0]) + (a[1] - b[1]) * (c[1] - b[1]) > 0):
            return False
        for j in range(i + 2, n - (i == 0)):
            if _meet(b, c, p[j], p[(j + 1) % n]):
                return False
    return True


def _untangled(xy: np.ndarray) -> np.ndarray:
    """2-opt: reverse the stretch between two crossing edges until none cross."""
    n = len(xy)
    changed = True
    while changed:
        changed = False
        for i in range(n - 2):
            for j in range(i + 2, n - (i == 0)):
                a, b, c, d = xy[i], xy[i + 1], xy[j], xy[(j + 1) % n]
                if (_orient(a, b, c) * _orient(a, b, d) < 0
                        and _orient(c, d, a) * _orient(c, d, b) < 0):
                    xy[i + 1 : j + 1] = xy[i + 1 : j + 1][::-1].copy()
                    changed = True
    return xy


@pytest.mark.parametrize("seed", range(40))
def test_the_sweep_cuts_random_simple_polygons_as_ear_clipping_does(seed):
    """Small random polygons (2-opt untangled points, on a grid half the time so
    that corners line up; star and monotone ones): the sweep cuts every simple
    one into a valid triangulation of the area ear clipping gives, and turns
    down only polygons that are not simple."""
    from engine.formats.geometry import _sweep

    rng = np.random.default_rng(seed)
    for trial in range(12):
        n = int(rng.integers(4, 30))
        kind = trial % 4
        if kind == 0:
            xy = _untangled(rng.random((n, 2)))
        elif kind == 1:
            xy = _untangled(rng.integers(0, 8, (n, 2)).astype(np.float64))
        elif kind == 2:
            t = np.sort(rng.random(n)) * 2 * np.pi
            xy = np.round(np.c_[np.cos(t), np.sin(t)] * rng.integers(1, 6, n)[:, None] * 2)
        else:
            xs = np.sort(rng.integers(0, 10, n)).astype(np.float64)
            xy = np.r_[np.c_[xs, rng.integers(0, 3, n)], np.c_[xs[::-1], rng.integers(4, 7, n)]]
        if _signed_area(xy) < 0:
            xy = xy[::-1].copy()
        if abs(_signed_area(xy)) == 0:
            continue
        tri = _sweep(xy)
        simple = _is_simple(xy)
        if simple:
            assert tri is not None, xy.tolist()
        if tri is not None:
            assert_valid_triangulation(xy, tri)
            if simple:
                ear = np.array(ear_clip(np.c_[xy, np.zeros(len(xy))]))
                a, b, c = xy[ear[:, 0]], xy[ear[:, 1]], xy[ear[:, 2]]
                assert float(np.abs(_cross(b - a, c - a)).sum() / 2) == pytest.approx(
                    _signed_area(xy), rel=1e-9)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]


@pytest.mark.parametrize("shape", ["bowtie", "two rings", "random points", "flat"])
def test_faces_that_are_not_simple_are_fanned(shape):
    rng = np.random.default_rng(4)
    n = 400
    xy = {"bowtie": lambda: _bowtie(n), "two rings": lambda: _two_rings(n),
          "random points": lambda: rng.random((n, 2)),
          "flat": lambda: np.c_[np.arange(n, dtype=np.float64), np.zeros(n)]}[shape]()
    tri, how = _method(xy)
    assert how == "fan"
    assert tri.tolist() == [[0, i, i + 1] for i in range(1, n - 1)]


def test_fanned_faces_get_one_warning_with_their_count():
    import engine

    n = 200
    faces = [_bowtie(n), _comb(n + 2, np.random.default_rng(0)), _two_rings(n),
             np.random.default_rng(1).random((n, 2))]
    lines, face_lines, base = [], [], 1
    for xy in faces:
        lines += [f"v {x:.9f} {y:.9f} 0" for x, y in xy]
        face_lines.append("f " + " ".join(str(base + i) for i in range(len(xy))))
        base += len(xy)
    text = "\n".join(lines + face_lines) + "\n"
    with pytest.warns(engine.LoadWarning) as got:
        m = engine.parse_obj(text, source="faces.obj")
    messages = [str(w.message) for w in got]
    assert messages == [f"faces.obj:{len(lines) + 1}: 3 faces are self-intersecting or have no "
                        "area; triangulated as fans"]
    assert m.num_triangles == sum(len(xy) - 2 for xy in faces)


def test_a_100k_corner_self_intersecting_face_finishes(tmp_path):
    """Random points and two overlapping rings: the sweep stops at a crossing,
    and the face is fanned (in a child process, so a hang would fail)."""
    import subprocess
    import sys

    code = (
        "import numpy as np\n"
        "from engine.formats.geometry import polygon_cut\n"
        "rng = np.random.default_rng(0)\n"
        "t = np.linspace(0, 2 * np.pi, 50_000, endpoint=False)\n"
        "ring = np.c_[np.cos(t), np.sin(t), np.zeros(t.size)]\n"
        "for p in (np.c_[rng.random((100_000, 2)), np.zeros(100_000)],\n"
        "          np.r_[ring, ring + [0.7, 0.0, 0.0]]):\n"
        "    tri, how = polygon_cut(p)\n"
        "    print(how, tri.shape[0])\n")
    got = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert got.returncode == 0, got.stderr
    assert got.stdout.split() == ["fan", "99998", "fan", "99998"]
