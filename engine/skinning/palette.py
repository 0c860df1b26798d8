"""Bone palettes: the (S, 4, 4) float32 matrices both skinning paths apply.

Slot ``j < J`` is joint j, slot ``J`` the static slot (triangles bound to no
joint). Matrices act on column vectors.

* **absolute** (drift-free, the default), applied to the rest-pose vertices:
  ``S_j = G · W_j · W_rest_j^-1``, static slot ``G``;
* **incremental** (the seed's), applied to the previous frame's skinned
  vertices: ``M_L = W_j · W_{j-1}^-1`` per bone, ``M_G = G · M_L · G^-1``,
  static slot identity. Where the placement moves between the two frames the
  increment is ``G_j · M_L · G_{j-1}^-1`` (the seed's formula when G is fixed):
  :func:`increments`, the ratio of two frames' transforms ``[G · W_j ..., G]``.

Products are formed in float64 and rounded to float32 once, on the write into
the caller's preallocated palette.
"""

from __future__ import annotations

from typing import Literal, get_args

import numpy as np

#: How a palette is applied: ``'absolute'`` to the rest-pose vertices,
#: ``'incremental'`` to the previous frame's (the seed's form).
Form = Literal["absolute", "incremental"]
#: The members of :data:`Form`, for argument checks.
FORMS: tuple[Form, ...] = get_args(Form)


def _check_out(out: np.ndarray, num_joints: int, name: str = "out") -> None:
    if out.dtype != np.float32 or out.shape[-3:] != (num_joints + 1, 4, 4):
        raise ValueError(
            f"{name}: expected (..., {num_joints + 1}, 4, 4) float32, got {out.shape} {out.dtype}"
        )


def absolute_palette(
    G: np.ndarray, skin: np.ndarray, out: np.ndarray | None = None
) -> np.ndarray:
    """Absolute palette ``[G · W_j · W_rest_j^-1 ..., G]``.

    Args:
        G: (4, 4) float64 placement.
        skin: (J, 4, 4) float64 ``W_j · W_rest_j^-1`` (``Player.skin_matrices()``).
        out: optional (J + 1, 4, 4) float32 to write into.

    Returns:
        (J + 1, 4, 4) float32.
    """
    nj = skin.shape[-3]
    if out is None:
        out = np.empty((nj + 1, 4, 4), np.float32)
    _check_out(out, nj)
    out[:nj] = np.matmul(G, skin)
    out[nj] = G
    return out


def increments(
    current: np.ndarray, previous_inverse: np.ndarray, out: np.ndarray | None = None
) -> np.ndarray:
    """The incremental form's palette: ``current · previous_inverse`` slot by slot.

    With ``current = [G · W_j ..., G]`` the transforms of this frame and
    ``previous_inverse`` the inverses of the last frame's, this is the seed's
    ``G · W_j · W_{j-1}^-1 · G_{j-1}^-1`` and the static slot's ``G · G_{j-1}^-1``:
    the one place the increments are formed.

    Args:
        current: (..., S, 4, 4) float64.
        previous_inverse: (..., S, 4, 4) float64.
        out: optional (..., S, 4, 4) float32 to write into.
    """
    if out is None:
        out = np.empty(current.shape, np.float32)
    _check_out(out, current.shape[-3] - 1)
    out[...] = current @ previous_inverse
    return out


def incremental_palette(
    G: np.ndarray,
    world: np.ndarray,
    previous_inverse: np.ndarray,
    out: np.ndarray | None = None,
    G_previous: np.ndarray | None = None,
) -> np.ndarray:
    """The seed's per-frame increment ``[G · W_j · W_{j-1}^-1 · G^-1 ..., I]`` (:func:`increments`).

    Args:
        G: (..., 4, 4) float64 placement now.
        world: (..., J, 4, 4) float64 world matrices W_j of the new pose.
        previous_inverse: (..., J, 4, 4) float64 ``W_{j-1}^-1`` of the pose the
            vertices are in now (``W_rest^-1`` before the first increment).
        out: optional (..., J + 1, 4, 4) float32 to write into.
        G_previous: the placement the vertices are in now (default ``G``).

    Returns:
        (..., J + 1, 4, 4) float32.
    """
    G = np.asarray(G, dtype=np.float64)
    g_prev_inv = np.linalg.inv(G if G_previous is None else G_previous)
    current = np.concatenate([G[..., None, :, :] @ world, G[..., None, :, :]], axis=-3)
    prev_inv = np.concatenate([previous_inverse @ g_prev_inv[..., None, :, :],
                               g_prev_inv[..., None, :, :]], axis=-3)
    return increments(current, prev_inv, out)


def normal_matrices(palette: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """(..., 3, 3) float32 matrices that carry normals for (..., 4, 4) palettes.

    Palettes here are rigid times a uniform scale (BVH has no scale channels;
    ``Placement.scale`` is one number), so the rotation part divided by the
    cube root of its determinant is the rotation itself and normals stay unit
    length without a per-vertex renormalisation.
    """
    r = np.asarray(palette[..., :3, :3])
    # det by the triple product (elementwise: much cheaper than LU on small batches)
    det = (
        r[..., 0, 0] * (r[..., 1, 1] * r[..., 2, 2] - r[..., 1, 2] * r[..., 2, 1])
        - r[..., 0, 1] * (r[..., 1, 0] * r[..., 2, 2] - r[..., 1, 2] * r[..., 2, 0])
        + r[..., 0, 2] * (r[..., 1, 0] * r[..., 2, 1] - r[..., 1, 1] * r[..., 2, 0])
    )
    scale = np.cbrt(np.where(det == 0, 1.0, det))
    if out is None:
        out = np.empty(r.shape, np.float32)
    np.divide(r, scale[..., None, None], out=out, casting="unsafe")
    return out
