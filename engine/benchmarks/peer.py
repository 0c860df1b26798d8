"""The reference points the skinning paths are compared with.

* :func:`copy_floor`: numpy copying, once, the bytes the skin pass must read and
  write (rest positions + normals in, skinned positions + normals out, fp32 xyz:
  48 bytes a vertex). Nothing that reads and writes those bytes on this machine
  can be faster, so it is the floor both skinning paths are measured against.
* :func:`lbs_numpy` / :func:`lbs_torch`: linear blend skinning the way most
  Python code does it, following smplx's ``lbs()``: blend a 4x4 per vertex from
  a dense (V, J) weight matrix (``T = W @ A``), append a homogeneous 1, and do a
  batched (V, 4, 4) @ (V, 4, 1) matmul. With one-hot weights this is exactly a
  rigid, segmented skin, so it computes the same vertices as gpuskin; smplx
  skins positions only, these also skin normals (by T's 3x3 block) so that the
  peer produces what gpuskin's passes produce.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def copy_floor(
    rest_positions: np.ndarray,
    rest_normals: np.ndarray,
    out_positions: np.ndarray,
    out_normals: np.ndarray,
) -> None:
    """Copy rest positions and normals into the outputs: 48 bytes a vertex moved.

    Args:
        rest_positions, rest_normals: (V, 3) float32, read.
        out_positions, out_normals: (V, 3) float32, written.
    """
    np.copyto(out_positions, rest_positions)
    np.copyto(out_normals, rest_normals)


def floor_arrays(num_vertices: int, seed: int = 0) -> tuple[np.ndarray, ...]:
    """(rest_positions, rest_normals, out_positions, out_normals), (V, 3) float32 each.

    Filled with values (not zeros) and the outputs touched once, so no page
    is first-faulted inside a timed copy.
    """
    if num_vertices < 0:
        raise ValueError(f"num_vertices: must be >= 0, got {num_vertices}")
    rng = np.random.default_rng(seed)
    rp = rng.standard_normal((num_vertices, 3), dtype=np.float32)
    rn = rng.standard_normal((num_vertices, 3), dtype=np.float32)
    return rp, rn, np.ones_like(rp), np.ones_like(rn)


def one_hot_weights(bone_index: np.ndarray, num_joints: int) -> np.ndarray:
    """(V, J) float32 skinning weights, 1 at each vertex's bone and 0 elsewhere.

    Args:
        bone_index: (V,) int, each vertex's joint (palette slot) in ``[0, J)``.
        num_joints: J.
    """
    idx = np.asarray(bone_index, dtype=np.int64)
    if idx.ndim != 1:
        raise ValueError(f"bone_index: expected shape (V,), got {idx.shape}")
    if idx.size and (idx.min() < 0 or idx.max() >= num_joints):
        raise ValueError(f"bone_index: values must lie in [0, {num_joints})")
    w = np.zeros((idx.size, num_joints), dtype=np.float32)
    w[np.arange(idx.size), idx] = 1.0
    return w


def lbs_numpy(
    weights: np.ndarray,
    rest_positions: np.ndarray,
    rest_normals: np.ndarray,
    palettes: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """smplx-style linear blend skinning in numpy (allocates its outputs, as smplx does).

    Args:
        weights: (V, J) float32.
        rest_positions, rest_normals: (V, 3) float32.
        palettes: (B, J, 4, 4) float32, one palette per instance (column vectors).

    Returns:
        positions, normals: (B, V, 3) float32 each.
    """
    b, j = palettes.shape[0], palettes.shape[1]
    v = rest_positions.shape[0]
    # T = W @ A: a blended 4x4 for every vertex of every instance.
    t = np.matmul(weights, palettes.reshape(b, j, 16)).reshape(b, v, 4, 4)
    homo = np.concatenate([rest_positions, np.ones((v, 1), np.float32)], axis=1)
    pos = np.matmul(t, homo[None, :, :, None])[:, :, :3, 0]
    nrm = np.matmul(t[:, :, :3, :3], rest_normals[None, :, :, None])[:, :, :, 0]
    return pos, nrm


def torch_available() -> bool:
    try:
        import torch  # noqa: F401
    except ImportError:
        return False
    return True


def lbs_torch(weights: Any, rest_positions: Any, rest_normals: Any, palettes: Any):
    """:func:`lbs_numpy` with torch tensors (CPU), the line-by-line form of smplx's ``lbs``.

    Args:
        weights: (V, J) float32 tensor.
        rest_positions, rest_normals: (V, 3) float32 tensors.
        palettes: (B, J, 4, 4) float32 tensor.

    Returns:
        positions, normals: (B, V, 3) float32 tensors.
    """
    import torch

    b, j = palettes.shape[0], palettes.shape[1]
    v = rest_positions.shape[0]
    with torch.no_grad():
        w = weights.unsqueeze(0).expand(b, -1, -1)
        t = torch.matmul(w, palettes.reshape(b, j, 16)).reshape(b, v, 4, 4)
        homo = torch.cat([rest_positions, torch.ones((v, 1), dtype=rest_positions.dtype)], dim=1)
        homo = homo.unsqueeze(0).expand(b, -1, -1)
        pos = torch.matmul(t, homo.unsqueeze(-1))[:, :, :3, 0]
        nrm = torch.matmul(t[:, :, :3, :3], rest_normals.expand(b, -1, -1).unsqueeze(-1))[..., 0]
    return pos, nrm
