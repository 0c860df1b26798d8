"""Deciding what need not be drawn: back faces of closed parts, clusters outside the view.

No GL here (the raster pass in :mod:`engine.gpu.render` uses these), so every
decision is testable on plain arrays.

* :func:`closed_outward` decides, once at load, whether a piece of surface may
  have its back faces culled: every edge shared by exactly two triangles that
  run it in opposite directions (closed and consistently wound, vertices
  welded by position) and a positive signed volume (wound counter-clockwise
  seen from outside). From outside such a piece, a back face is always hidden
  behind a front face of the same piece, so culling it changes no pixel.
  Open pieces (a ground plane, a single-sided leaf) stay two-sided.
* :func:`frustum_planes` / :func:`spheres_visible`: a bounding sphere per
  cluster (a run of triangles driven by one palette slot), tested against the
  six planes of the view-projection. Conservative: a sphere that touches the
  frustum is kept.
"""

from __future__ import annotations

import numpy as np


def weld(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(T, 3) int64 triangle corners renumbered so that equal positions share an id.

    Args:
        positions: (V, 3) float.
        triangles: (T, 3) int indices into ``positions``.
    """
    tri = np.asarray(triangles, np.int64).reshape(-1, 3)
    if not tri.size:
        return tri
    used, local = np.unique(tri.reshape(-1), return_inverse=True)
    pos = np.ascontiguousarray(np.asarray(positions)[used], np.float32)
    _, ids = np.unique(pos, axis=0, return_inverse=True)
    return np.asarray(ids).reshape(-1)[local].reshape(-1, 3)


def closed_outward(positions: np.ndarray, triangles: np.ndarray) -> bool:
    """Whether the triangles form closed, consistently wound surfaces facing outward.

    Every directed edge (welded by position) must occur exactly once and its
    reverse exactly once, no triangle may be degenerate (it has no side to
    face), and the signed volume must be positive (counter-clockwise from outside).

    Args:
        positions: (V, 3) float vertex positions.
        triangles: (T, 3) int indices into ``positions``.
    """
    tri = weld(positions, triangles)
    if not len(tri):
        return False
    if np.any((tri[:, 0] == tri[:, 1]) | (tri[:, 1] == tri[:, 2]) | (tri[:, 0] == tri[:, 2])):
        return False
    a = tri.reshape(-1)
    b = np.roll(tri, -1, axis=1).reshape(-1)
    n = int(a.max()) + 1
    directed = a * n + b
    uniq, counts = np.unique(directed, return_counts=True)
    if np.any(counts != 1):
        return False
    reverse = b * n + a
    if not np.all(np.isin(reverse, uniq, assume_unique=False)):
        return False
    p = np.asarray(positions, np.float64)[np.asarray(triangles, np.int64).reshape(-1, 3)]
    volume = float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum()) / 6.0
    return volume > 0.0


def bounding_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """(centre (3,), radius) float64 of a sphere around ``points`` (N, 3): the centre of
    their box, the radius to the farthest point (not the smallest sphere, but close)."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    if not len(p):
        return np.zeros(3), 0.0
    centre = (p.min(axis=0) + p.max(axis=0)) / 2.0
    return centre, float(np.sqrt(((p - centre) ** 2).sum(axis=1).max()))


def frustum_planes(view_projection: np.ndarray) -> np.ndarray:
    """(6, 4) float64 planes ``(a, b, c, d)`` of the view-projection's frustum, normals
    inward and unit length: a point x is inside when ``a x + b y + c z + d >= 0`` for all.

    Args:
        view_projection: (4, 4) world -> clip (OpenGL, column vectors, row-major numpy).
    """
    m = np.asarray(view_projection, np.float64)
    planes = np.stack([m[3] + m[0], m[3] - m[0], m[3] + m[1], m[3] - m[1],
                       m[3] + m[2], m[3] - m[2]])
    norms = np.linalg.norm(planes[:, :3], axis=1, keepdims=True)
    return planes / np.maximum(norms, 1e-300)


def spheres_visible(planes: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(N,) bool: which spheres touch the frustum (conservative at the corners).

    Args:
        planes: (6, 4) from :func:`frustum_planes`.
        centres: (N, 3) float world positions.
        radii: (N,) float world radii.
    """
    c = np.asarray(centres, np.float64).reshape(-1, 3)
    dist = c @ planes[:, :3].T + planes[:, 3]
    return np.all(dist >= -np.asarray(radii, np.float64).reshape(-1, 1), axis=1)


def runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(starts, stops) int64 of the runs of True in a (N,) bool mask."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(m[1:] != m[:-1])
    return edges[0::2], edges[1::2]
