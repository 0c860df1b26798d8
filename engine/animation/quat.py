"""Unit quaternions ``(w, x, y, z)`` for sampling between frames. float64, vectorised."""

from __future__ import annotations

import numpy as np


def axis_quaternions(axis: np.ndarray, degrees: np.ndarray) -> np.ndarray:
    """(..., 4) rotations by ``degrees`` about coordinate axis 0/1/2 (X/Y/Z)."""
    half = np.radians(degrees) * 0.5
    axis = np.broadcast_to(axis, half.shape)
    q = np.zeros(half.shape + (4,))
    q[..., 0] = np.cos(half)
    s = np.sin(half)
    for a in range(3):
        q[..., 1 + a] = np.where(axis == a, s, 0.0)
    return q


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., 4) Hamilton product ``a ⊗ b`` (the rotation ``R_a · R_b``)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


# [v]x as a gather of v's components with signs: [[0, -z, y], [z, 0, -x], [-y, x, 0]].
_CROSS_INDEX = np.array([[0, 2, 1], [2, 0, 0], [1, 0, 0]])
_CROSS_SIGN = np.array([[0.0, -1.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 1.0, 0.0]])


def to_matrices(q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """(..., 3, 3) rotation matrices of unit quaternions (..., 4).

    ``R = (w² - v·v) I + 2 v vᵀ + 2 w [v]×``, a handful of whole-array operations.
    """
    w = q[..., 0, None, None]
    v = q[..., 1:]
    r = 2.0 * (v[..., :, None] * v[..., None, :])
    r += (2.0 * w) * (v[..., _CROSS_INDEX] * _CROSS_SIGN)
    diag = r.reshape(r.shape[:-2] + (9,))[..., ::4]  # a view: r is fresh and contiguous
    diag += (w[..., 0] ** 2 - np.sum(v * v, axis=-1, keepdims=True))
    if out is None:
        return r
    out[...] = r
    return out


def slerp(q0: np.ndarray, q1: np.ndarray, t) -> np.ndarray:
    """(..., 4) spherical interpolation from ``q0`` (t = 0) to ``q1`` (t = 1), shortest arc.

    ``q0``, ``q1`` unit quaternions; ``t`` a scalar or broadcasting against
    ``q0[..., 0]``. The weights are computed on the (...,) angles; only the final
    blend touches the 4-vectors.
    """
    t = np.asarray(t, dtype=np.float64)[..., None]
    d = np.sum(q0 * q1, axis=-1, keepdims=True)
    sign = np.where(d < 0.0, -1.0, 1.0)  # q and -q are one rotation: take the short way
    theta = np.arccos(np.minimum(d * sign, 1.0))
    sin_theta = np.sin(theta)
    near = sin_theta < 1e-9  # (nearly) equal rotations: the weights tend to 1 - t, t
    inv = 1.0 / np.where(near, 1.0, sin_theta)
    w0 = np.where(near, 1.0 - t, np.sin((1.0 - t) * theta) * inv)
    w1 = np.where(near, t, np.sin(t * theta) * inv) * sign
    return w0 * q0 + w1 * q1
