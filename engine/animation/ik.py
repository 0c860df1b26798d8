"""Two-bone inverse kinematics and foot contacts, vectorised over frames.

:func:`two_bone` bends a hip-knee-ankle (or shoulder-elbow-wrist) chain so its end
reaches a goal, keeping the bones' lengths and the chain's bend plane (the knee
stays on the side it was on). :func:`contacts` finds the frames where a foot is
planted: low (within ``height`` of the lowest it gets) and slow (under ``speed``
per second), runs shorter than ``min_frames`` dropped and gaps of up to
``gap_frames`` closed.
"""

from __future__ import annotations

import numpy as np

__all__ = ["contacts", "min_rotation", "runs", "two_bone"]


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 1e-12, n, 1.0)


def min_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., 3, 3) the smallest rotation taking direction ``a`` (..., 3) to ``b``
    (Rodrigues); the half turn about an axis normal to ``a`` when they are opposite."""
    a, b = _unit(np.asarray(a, np.float64)), _unit(np.asarray(b, np.float64))
    v = np.cross(a, b)
    c = np.sum(a * b, axis=-1)
    k = np.zeros(v.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2] = -v[..., 2], v[..., 1]
    k[..., 1, 0], k[..., 1, 2] = v[..., 2], -v[..., 0]
    k[..., 2, 0], k[..., 2, 1] = -v[..., 1], v[..., 0]
    opposite = c < -1.0 + 1e-9
    factor = 1.0 / np.where(opposite, 1.0, 1.0 + c)
    r = np.eye(3) + k + (k @ k) * factor[..., None, None]
    if np.any(opposite):
        ax = np.cross(a[opposite], np.array([1.0, 0.0, 0.0]))
        small = np.linalg.norm(ax, axis=-1) < 1e-6
        ax[small] = np.cross(a[opposite][small], np.array([0.0, 1.0, 0.0]))
        ax = _unit(ax)
        r[opposite] = 2.0 * ax[..., :, None] * ax[..., None, :] - np.eye(3)
    return r


def two_bone(a: np.ndarray, b: np.ndarray, c: np.ndarray, goal: np.ndarray,
             pole: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bend the chain ``a -> b -> c`` so that ``c`` reaches ``goal``.

    Args:
        a, b, c: (F, 3) root (hip), middle (knee) and end (ankle) positions.
        goal: (F, 3) where the end should be; out of reach, the chain stretches
            straight towards it (lengths kept).
        pole: (F, 3) a direction the middle joint bends towards where the chain is
            straight (default: the current bend).

    Returns:
        ``(r_upper, r_lower, end)``: (F, 3, 3) world rotations to pre-multiply onto
        the upper and lower bones' world rotations, and (F, 3) the end's new place.
    """
    a, b, c, goal = (np.asarray(x, np.float64) for x in (a, b, c, goal))
    l1 = np.linalg.norm(b - a, axis=-1)
    l2 = np.linalg.norm(c - b, axis=-1)
    to_goal = goal - a
    dist = np.linalg.norm(to_goal, axis=-1)
    lo = np.abs(l1 - l2) + 1e-6
    hi = np.maximum(l1 + l2 - 1e-6, lo)
    d = np.clip(dist, lo, hi)
    g = _unit(to_goal)
    bend = (b - a) - np.sum((b - a) * g, axis=-1, keepdims=True) * g
    if pole is not None:
        pole_orth = np.asarray(pole, np.float64)
        pole_orth = pole_orth - np.sum(pole_orth * g, axis=-1, keepdims=True) * g
        weak = np.linalg.norm(bend, axis=-1) < 1e-3 * np.maximum(l1, 1e-12)
        bend = np.where(weak[:, None], pole_orth, bend)
    p = _unit(bend)
    cos_a = np.clip((l1 ** 2 + d ** 2 - l2 ** 2) / np.maximum(2.0 * l1 * d, 1e-12), -1.0, 1.0)
    sin_a = np.sqrt(1.0 - cos_a ** 2)
    knee = a + l1[:, None] * (cos_a[:, None] * g + sin_a[:, None] * p)
    end = a + d[:, None] * g
    r_upper = min_rotation(b - a, knee - a)
    moved = (r_upper @ (c - b)[..., None])[..., 0]
    r_lower = min_rotation(moved, end - knee) @ r_upper
    return r_upper, r_lower, end


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The ``[start, end)`` frame ranges where the (F,) bool ``mask`` holds."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [(int(s), int(e)) for s, e in zip(edges[::2], edges[1::2], strict=True)]


def contacts(points: np.ndarray, dt: float, height: float, speed: float,
             min_frames: int = 3, gap_frames: int = 2) -> np.ndarray:
    """(F,) bool, where the point (F, 3) (a foot, Y up) is planted.

    Planted: within ``height`` of the lowest the point gets over the clip and
    moving under ``speed`` (units per second, horizontally and vertically).
    """
    p = np.asarray(points, np.float64)
    f = len(p)
    if f == 0:
        return np.zeros(0, bool)
    v = np.zeros(f)
    if f > 1:
        step = np.linalg.norm(np.diff(p, axis=0), axis=1) / max(dt, 1e-12)
        v[1:-1] = 0.5 * (step[1:] + step[:-1])
        v[0], v[-1] = step[0], step[-1]
    low = p[:, 1] <= p[:, 1].min() + height
    mask = low & (v <= speed)
    out = np.zeros(f, bool)
    found = runs(mask)
    merged: list[tuple[int, int]] = []
    for s, e in found:
        if merged and s - merged[-1][1] <= gap_frames:
            merged[-1] = (merged[-1][0], e)
        else:
            merged.append((s, e))
    for s, e in merged:
        if e - s >= min_frames:
            out[s:e] = True
    return out
