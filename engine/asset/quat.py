"""The one quaternion module: unit quaternions ``(w, x, y, z)``, float64, vectorised.

Every format converts to this order at load (glTF's and FBX's ``(x, y, z, w)``
through :func:`from_xyzw`); the asset model, the sampler and playback use it alone.
Rotations act on column vectors; ``multiply(a, b)`` is the rotation ``R_a · R_b``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "IDENTITY",
    "axis_quaternions",
    "euler_quaternions",
    "from_matrices",
    "from_xyzw",
    "multiply",
    "normalize",
    "rotations_into",
    "slerp",
    "slerp_rows",
    "to_matrices",
    "to_xyzw",
]

#: The identity rotation.
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
IDENTITY.flags.writeable = False


def from_xyzw(q: np.ndarray) -> np.ndarray:
    """(..., 4) ``(x, y, z, w)`` quaternions (glTF, FBX) in this module's ``(w, x, y, z)``."""
    q = np.asarray(q, np.float64)
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def to_xyzw(q: np.ndarray) -> np.ndarray:
    """(..., 4) ``(w, x, y, z)`` quaternions as ``(x, y, z, w)`` (for writing glTF)."""
    q = np.asarray(q, np.float64)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def normalize(q: np.ndarray) -> np.ndarray:
    """(..., 4) ``q`` scaled to unit length (a zero quaternion stays zero)."""
    q = np.asarray(q, np.float64)
    n = np.sqrt(np.sum(q * q, axis=-1, keepdims=True))
    return q / np.where(n > 0.0, n, 1.0)


def euler_quaternions(axes: np.ndarray, degrees: np.ndarray) -> np.ndarray:
    """(..., 4) the rotation ``R_axes[0](d0) · R_axes[1](d1) · ...`` of Euler angles.

    Args:
        axes: (..., k) int, 0 = X, 1 = Y, 2 = Z, the order the angles apply in
            (a BVH joint's channel order), broadcast against ``degrees``.
        degrees: (..., k) angles in degrees.
    """
    q = axis_quaternions(np.asarray(axes), np.asarray(degrees, np.float64))
    out = q[..., 0, :]
    for i in range(1, q.shape[-2]):
        out = multiply(out, q[..., i, :])
    return out


def from_matrices(r: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (w >= 0) of (..., 3, 3) rotation matrices.

    Shepperd's method: the largest of ``4w², 4x², 4y², 4z²`` (the diagonal's
    combinations) picks the stable formula, so the result is exact to rounding
    for every rotation, half-turns included.
    """
    r = np.asarray(r, np.float64)
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    cand = np.stack([1.0 + m00 + m11 + m22, 1.0 + m00 - m11 - m22,
                     1.0 - m00 + m11 - m22, 1.0 - m00 - m11 + m22], axis=-1)
    k = np.argmax(cand, axis=-1)
    s = np.sqrt(np.maximum(np.take_along_axis(cand, k[..., None], -1)[..., 0], 1e-300)) * 2.0
    a = r[..., 2, 1] - r[..., 1, 2]
    b = r[..., 0, 2] - r[..., 2, 0]
    c = r[..., 1, 0] - r[..., 0, 1]
    xy = r[..., 0, 1] + r[..., 1, 0]
    xz = r[..., 0, 2] + r[..., 2, 0]
    yz = r[..., 1, 2] + r[..., 2, 1]
    q = np.stack([
        np.choose(k, [s / 4.0, a / s, b / s, c / s]),
        np.choose(k, [a / s, s / 4.0, xy / s, xz / s]),
        np.choose(k, [b / s, xy / s, s / 4.0, yz / s]),
        np.choose(k, [c / s, xz / s, yz / s, s / 4.0]),
    ], axis=-1)
    q = np.where(q[..., :1] < 0.0, -q, q)
    return normalize(q)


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


# q ⊗ p ⊗ q̄ = L(q) R(q̄) p with p in (x, y, z, w) order: both 4x4 matrices are the same
# gather of q's components with different signs, and the rotation is the product's
# upper-left 3x3 (the rest of its last row and column vanish for unit q).
_LR_INDEX = np.array([[0, 3, 2, 1], [3, 0, 1, 2], [2, 1, 0, 3], [1, 2, 3, 0]])
_LR_SIGN = np.array([
    [[1, -1, 1, 1], [1, 1, -1, 1], [-1, 1, 1, 1], [-1, -1, -1, 1]],  # L(q)
    [[1, -1, 1, -1], [1, 1, -1, -1], [-1, 1, 1, -1], [1, 1, 1, 1]],  # R(q̄)
], dtype=np.float64)
_LR_FLAT_INDEX = np.tile(_LR_INDEX.ravel(), 2)
_LR_FLAT_SIGN = _LR_SIGN.ravel()


# slerp_rows' angle factors: (1, 1 - t, t) = _T_SCALE * t + _T_BIAS (exact in floating point)
_T_SCALE = np.array([0.0, -1.0, 1.0])
_T_BIAS = np.array([1.0, 1.0, 0.0])


def rotations_into(q: np.ndarray, out: np.ndarray) -> np.ndarray:
    """The rotation matrices of unit quaternions ``q`` (..., 4) written into ``out``
    (..., 3, 3), e.g. the rotation block of 4x4 matrices: the same matrices as
    :func:`to_matrices` in three whole-array operations (a gather, a product of signs
    and one batched 3x4 · 4x3 matmul), for small per-frame batches where the number
    of numpy calls is the cost."""
    lr = q.take(_LR_FLAT_INDEX, axis=-1)  # (..., 32): L and R(q̄) side by side
    lr *= _LR_FLAT_SIGN  # a contiguous last axis: much cheaper than a (2, 4, 4) broadcast
    lr = lr.reshape(lr.shape[:-1] + (2, 4, 4))
    return np.matmul(lr[..., 0, :3, :], lr[..., 1, :, :3], out=out)


def slerp_rows(q01: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(..., 4) ``slerp(q01[0], q01[1], t[..., None])`` in a dozen numpy calls.

    Args:
        q01: (2, ..., 4) unit quaternions, start and end.
        t: weights broadcasting against ``q01[0, ..., 0]`` (e.g. (n, 1) for n rows of J
            joints).

    Equal rotations (angle 0) take the limit of the weights, ``1 - t, t``, through a
    tiny angle floor instead of a branch: sin(k a) / sin(a) = k to rounding there.
    """
    d = np.vecdot(q01[0], q01[1])
    theta = np.maximum(np.arccos(np.minimum(np.abs(d), 1.0)), 1e-150)
    k = np.multiply.outer(_T_SCALE, t)
    k += _T_BIAS.reshape((3,) + (1,) * np.ndim(t))
    s = np.sin(theta * k)  # sin(theta), sin((1 - t) theta), sin(t theta)
    w = s[1:] / s[0]
    np.copysign(w[1], d, out=w[1])  # q and -q are one rotation: take the short way
    return np.add.reduce(w[..., None] * q01, axis=0)
