"""Morph targets on the numpy path, and the per-frame list of the active ones.

A vertex's morphed rest pose is ``p + sum_t w_t dp_t`` and its normal
``normalize(n + sum_t w_t dn_t)`` (glTF's rule, three.js's ``morphTargetsRelative``);
skinning then poses that as it poses the rest. Only targets whose weight is not
zero cost anything: :func:`active_targets` lists them, and both the numpy path and
the compute pass blend that list alone.
"""

from __future__ import annotations

import dataclasses
from typing import TypeVar

import numpy as np

from engine.asset import MorphTargets
from engine.skinning.layout import SkinLayout

L = TypeVar("L", bound=SkinLayout)

#: Weights whose magnitude is at or below this are treated as 0 (not blended).
ZERO_WEIGHT = 0.0


def active_targets(weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """((A,) int32 indices, (A,) float32 weights) of the targets with a non-zero weight."""
    w = np.asarray(weights, np.float64).reshape(-1)
    idx = np.flatnonzero(np.abs(w) > ZERO_WEIGHT).astype(np.int32)
    return idx, w[idx].astype(np.float32)


def check_weights(morph: MorphTargets | None, weights: np.ndarray) -> np.ndarray:
    """``weights`` as (T,) float64, or ``ValueError`` naming it when it does not have one
    finite weight per target."""
    w = np.asarray(weights, np.float64).reshape(-1)
    count = 0 if morph is None else len(morph.names)
    if w.shape[0] != count:
        raise ValueError(f"weights: expected {count} morph weights, got {w.shape[0]}")
    if not np.all(np.isfinite(w)):
        raise ValueError("weights: not finite")
    return w


def apply_morph(positions: np.ndarray, normals: np.ndarray, morph: MorphTargets | None,
                weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The morphed rest pose.

    Args:
        positions: (V, 3) float rest positions.
        normals: (V, 3) float rest unit normals.
        morph: the targets ((T, V, 3) deltas), or None.
        weights: (T,) float weights.

    Returns:
        ((V, 3) float32 positions, (V, 3) float32 unit normals); copies of the inputs when
        no weight is active.
    """
    p = np.array(positions, np.float32)
    n = np.array(normals, np.float32)
    if morph is None:
        return p, n
    w = check_weights(morph, weights)
    idx, wa = active_targets(w)
    if idx.size == 0:
        return p, n
    # (A,) x (A, V, 3): one pass per active target, in float32 like the compute pass
    p += np.tensordot(wa, morph.positions[idx], axes=1).astype(np.float32)
    if morph.normals is not None:
        n += np.tensordot(wa, morph.normals[idx], axes=1).astype(np.float32)
        ln = np.linalg.norm(n, axis=1, keepdims=True)
        n = np.where(ln > 1e-12, n / np.where(ln > 1e-12, ln, 1.0), n).astype(np.float32)
    return p, n


def morphed_layout(layout: L, morph: MorphTargets | None, weights: np.ndarray) -> L:
    """``layout`` with its rest pose morphed by ``weights`` (T,) (the deltas follow the
    layout's ``vertex_source``); ``layout`` itself when no weight is active."""
    if morph is None or active_targets(check_weights(morph, weights))[0].size == 0:
        return layout
    src = layout.vertex_source
    sub = MorphTargets(names=morph.names, positions=morph.positions[:, src],
                       normals=None if morph.normals is None else morph.normals[:, src],
                       default_weights=morph.default_weights)
    p, n = apply_morph(layout.rest_positions, layout.rest_normals, sub, weights)
    return dataclasses.replace(layout, rest_positions=p, rest_normals=n)


def skin_morphed(layout: SkinLayout, morph: MorphTargets | None, weights: np.ndarray,
                 palettes: np.ndarray, positions: np.ndarray, normals: np.ndarray) -> None:
    """Overwrite the instances of ``positions``/``normals`` (N, V, 3) whose morph weights
    (N, T) have an active target with the numpy path's result for them: the morphed rest
    pose, skinned by their (N, S, 4, 4) absolute palettes as ``layout`` blends.

    For linear blend ``positions`` must already hold the unmorphed result: the morph is
    added as the blended 3x3 times the blended delta (``M (p + d) = M p + M3 d``), so an
    active target costs a pass over the vertices, not a rebuilt skinner. Dual
    quaternions (not linear in the rest pose) skin the morphed rest pose again."""
    if morph is None:
        return
    from engine.skinning.weighted import WeightedLayout, rigid_as_weighted, skin_weighted

    w = np.asarray(weights, np.float64).reshape(len(palettes), -1)
    wl = layout if isinstance(layout, WeightedLayout) else rigid_as_weighted(layout)
    src = layout.vertex_source
    joints = np.asarray(wl.joints, np.int64)
    infl = np.asarray(wl.weights, np.float32)
    for i in range(len(palettes)):
        idx, wa = active_targets(check_weights(morph, w[i]))
        if idx.size == 0:
            continue
        if getattr(wl, "method", "lbs") != "lbs":
            p, n = skin_weighted(morphed_layout(wl, morph, w[i]), palettes[i])
            positions[i], normals[i] = p, n
            continue
        pal = np.asarray(palettes[i], np.float32)[:, :3, :3]
        m3 = np.einsum("vk,vkij->vij", infl, pal[joints])  # (V, 3, 3)
        dp = np.tensordot(wa, morph.positions[idx][:, src], axes=1).astype(np.float32)
        positions[i] += np.einsum("vij,vj->vi", m3, dp)
        if morph.normals is not None:
            n0 = np.asarray(wl.rest_normals, np.float32) + np.tensordot(
                wa, morph.normals[idx][:, src], axes=1).astype(np.float32)
            n = np.einsum("vij,vj->vi", m3, n0)
            normals[i] = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
