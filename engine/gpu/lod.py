"""Levels of detail: coarser index sets over the same skinned vertices, and the choice
of a level by projected size, with hysteresis.

A coarser level is built at load with fast-simplification (quadric edge
collapse) on each cluster on its own (a cluster: the triangles of one material
part driven by one palette slot). Each vertex of the result is one of the
cluster's own vertices (the original vertex nearest the collapsed position), so
a level is only an index buffer: the compute pass, its vertices and their
palette slots are the same at every level.

Static models get levels too, for their dense closed pieces (a column, the
fountain: at least ``STATIC_LOD_MIN`` triangles of one group and material),
each group choosing its own level; open pieces (a ground plane) and small ones
(a box) are drawn as they are at every level.

The level of an instance follows its projected size (the height in pixels of
its bounding sphere): :func:`choose_level` moves to a coarser level only once
the size is ``hysteresis`` below a threshold, and back only once it is that
much above it, so a character at the border does not flicker between levels.
No GL here.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

#: Fraction of the triangles each level keeps (level 0 is full detail).
LEVEL_KEEP = (1.0, 0.3, 0.08)
#: Projected height in pixels below which level ``k + 1`` takes over from level ``k``.
THRESHOLDS_PX = (220.0, 70.0)
#: Relative margin around each threshold (see :func:`choose_level`).
HYSTERESIS = 0.15
#: Clusters with fewer triangles than this are kept as they are at every level.
MIN_TRIANGLES = 24


def simplify_cluster(positions: np.ndarray, triangles: np.ndarray,
                     keep: float) -> np.ndarray:
    """(T', 3) indices of a coarser version of ``triangles``, into the same ``positions``.

    Args:
        positions: (V, 3) float vertex positions the triangles index.
        triangles: (T, 3) int, one cluster.
        keep: fraction of the triangles to aim for, in (0, 1].

    Returns ``triangles`` itself when it is too small to simplify, when
    ``keep >= 1`` or when the simplification fails or empties it.
    """
    tri = np.asarray(triangles, np.int64).reshape(-1, 3)
    if keep >= 1.0 or len(tri) < MIN_TRIANGLES:
        return tri
    import fast_simplification  # type: ignore[import-untyped]

    used, local = np.unique(tri.reshape(-1), return_inverse=True)
    local = local.reshape(-1, 3)
    pts = np.asarray(positions, np.float64)[used]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, _, collapses = fast_simplification.simplify(
                pts, local.astype(np.int32), target_reduction=1.0 - keep, return_collapses=True)
            out_pts, out_tri, mapping = fast_simplification.replay_simplification(
                pts, local.astype(np.int32), collapses)
    except Exception:  # noqa: BLE001 - a cluster the library cannot take stays as it is
        return tri
    mapping = np.asarray(mapping, np.int64)
    out_tri = np.asarray(out_tri, np.int64).reshape(-1, 3)
    if not len(out_tri) or mapping.shape != (len(pts),):
        return tri
    # Each output vertex becomes the original vertex nearest to it.
    dist = np.linalg.norm(pts - np.asarray(out_pts, np.float64)[mapping], axis=1)
    order = np.lexsort((dist, mapping))
    first = np.ones(len(order), bool)
    first[1:] = mapping[order][1:] != mapping[order][:-1]
    representative = np.full(len(out_pts), -1, np.int64)
    representative[mapping[order][first]] = order[first]
    if np.any(representative[out_tri] < 0):
        return tri
    result = representative[out_tri]
    ok = ((result[:, 0] != result[:, 1]) & (result[:, 1] != result[:, 2])
          & (result[:, 0] != result[:, 2]))
    result = used[result[ok]]
    return result if len(result) else tri


def projected_height(radius: np.ndarray, distance: np.ndarray, fov_y_degrees: float,
                     viewport_height: int) -> np.ndarray:
    """(N,) float: the height in pixels a sphere of ``radius`` at ``distance`` covers."""
    t = math.tan(math.radians(fov_y_degrees) / 2.0)
    d = np.maximum(np.asarray(distance, np.float64), 1e-9)
    return 2.0 * np.asarray(radius, np.float64) / (d * t) * (viewport_height / 2.0)


def choose_level(size_px: np.ndarray, current: np.ndarray,
                 thresholds: tuple[float, ...] = THRESHOLDS_PX,
                 hysteresis: float = HYSTERESIS) -> np.ndarray:
    """(N,) int levels for instances of projected height ``size_px`` now at ``current``.

    Level ``k`` is right for sizes between ``thresholds[k]`` and ``thresholds[k-1]``
    (decreasing thresholds). An instance leaves its level only when the size is
    past the border by the margin: coarser once below ``threshold * (1 - h)``,
    finer once above ``threshold * (1 + h)``.
    """
    size = np.asarray(size_px, np.float64).reshape(-1, 1)
    cur = np.asarray(current, np.int64).reshape(-1)
    t = np.asarray(thresholds, np.float64).reshape(1, -1)
    if np.any(np.diff(t[0]) >= 0) or not 0.0 <= hysteresis < 1.0:
        raise ValueError(f"thresholds: must decrease, hysteresis in [0, 1); got "
                         f"{thresholds!r}, {hysteresis!r}")
    coarsest_needed = (size < t * (1.0 - hysteresis)).sum(axis=1)
    finest_allowed = (size < t * (1.0 + hysteresis)).sum(axis=1)
    return np.clip(cur, coarsest_needed, finest_allowed)
