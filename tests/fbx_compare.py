"""Posed FBX vertices, gpuskin's against three.js's FBXLoader (a stored reference).

A reference (``tests/data/fbx/NAME.three.npz``, made by ``tools/fbx_reference.py``
with ``tools/fbx_threejs.mjs``) holds, in three.js's frame (the file's unit):
``rest`` (N, 3), the world positions of every mesh vertex before any clip plays,
and for clip c ``frames_c`` (T, N, 3) at ``times_c`` (T,), plus ``clip_names`` and
``unit_scale`` (metres per three.js unit). three.js makes one vertex per polygon
corner, gpuskin one per distinct (point, normal, uv): they are paired by their
rest positions, then every pair must agree in every frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engine.asset import Asset, SkinnedMesh
from engine.asset.sample import sample, skin_matrices, world_matrices


def posed(asset: Asset, mesh: SkinnedMesh, clip_index: int | None, t: float,
          influences: int | None = None) -> np.ndarray:
    """(V, 3) float64 world positions of ``mesh`` at time ``t`` of clip ``clip_index``
    (None: the rest pose), morph targets applied, linear blend skinning; with
    ``influences``, only each vertex's largest that many, renormalised (three.js
    keeps 4)."""
    skeleton = asset.skeletons[0]
    pose = None if clip_index is None else sample(asset.clips[clip_index], skeleton, t)
    pal = skin_matrices(skeleton, mesh.skin_joints, mesh.inverse_bind, pose)
    p = mesh.model.positions.astype(np.float64)
    if mesh.morph is not None:
        w = mesh.morph.default_weights
        if pose is not None and 0 in pose.weights:
            w = pose.weights[0]
        p = p + np.einsum("t,tvc->vc", w, mesh.morph.positions.astype(np.float64))
    assert mesh.joints is not None and mesh.weights is not None
    joints, weights = mesh.joints, mesh.weights.astype(np.float64)
    if influences is not None:
        joints, weights = joints[:, :influences], weights[:, :influences]
        weights = weights / weights.sum(axis=1, keepdims=True)
    m = np.einsum("vk,vkij->vij", weights, pal[joints])
    return np.einsum("vij,vj->vi", m[:, :3, :3], p) + m[:, :3, 3]


def pair(ours: np.ndarray, theirs: np.ndarray, chunk: int = 512) -> tuple[np.ndarray, float]:
    """For each of ``theirs`` (N, 3), the index of the nearest of ``ours`` (V, 3), and
    the largest such distance."""
    index = np.empty(theirs.shape[0], np.int64)
    worst = 0.0
    for a in range(0, theirs.shape[0], chunk):
        d = ((theirs[a:a + chunk, None, :] - ours[None, :, :]) ** 2).sum(axis=2)
        k = d.argmin(axis=1)
        index[a:a + chunk] = k
        worst = max(worst, float(np.sqrt(d[np.arange(k.shape[0]), k].max())))
    return index, worst


@dataclass
class Report:
    size: float  # the diagonal of the model's rest bounds, metres
    rest_pairing: float  # the largest rest distance between paired vertices, metres
    reverse_pairing: float  # the largest distance from a gpuskin vertex to three.js's, metres
    errors: dict[str, np.ndarray]  # clip name -> (T,) largest error per frame, metres

    @property
    def worst(self) -> float:
        return max([self.rest_pairing, self.reverse_pairing]
                   + [float(e.max()) for e in self.errors.values()])

    def lines(self) -> list[str]:
        out = [f"size {self.size:.4g} m, rest pairing {self.rest_pairing / self.size:.2e}, "
               f"reverse {self.reverse_pairing / self.size:.2e}"]
        for name, e in self.errors.items():
            out.append(f"clip {name!r}: {e.size} times, worst {e.max() / self.size:.2e} "
                       f"of the size ({e.max():.3g} m)")
        return out


def compare(asset: Asset, ref: dict[str, np.ndarray], influences: int | None = 4) -> Report:
    """Every reference frame against gpuskin's pose of the same clip at the same time."""
    mesh = asset.meshes[0]
    scale = float(ref["unit_scale"])
    rest = posed(asset, mesh, None, 0.0, influences)
    theirs = ref["rest"] * scale
    index, worst = pair(rest, theirs)
    lo, hi = rest.min(axis=0), rest.max(axis=0)
    size = float(np.linalg.norm(hi - lo))
    names = [c.name for c in asset.clips]
    errors = {}
    for c, name in enumerate(ref["clip_names"].tolist()):
        ci = names.index(name)
        errs = []
        for t, frame in zip(ref[f"times_{c}"], ref[f"frames_{c}"], strict=True):
            ours = posed(asset, mesh, ci, float(t), influences)[index]
            errs.append(float(np.linalg.norm(ours - frame * scale, axis=1).max()))
        errors[name] = np.array(errs)
    return Report(size, worst, pair(theirs, rest)[1], errors)


def world_consistency(asset: Asset, node_to_world: np.ndarray) -> float:
    """The largest difference between the skeleton's rest world matrices and the
    ones ufbx computed (J, 4, 4), as a check on the TRS decomposition."""
    return float(np.abs(world_matrices(asset.skeletons[0]) - node_to_world).max())
