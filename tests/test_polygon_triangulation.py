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

from engine.formats.geometry import EAR_CLIP_MAX, triangulate_polygon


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


SHAPES = {"spiky": _spiky, "wavy": _wavy, "random radii": _random_radii, "comb": _comb}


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
