"""gpuskin's posed vertices against three.js's (r187: GLTFLoader, AnimationMixer with
LoopRepeat, setTime, Mesh.getVertexPosition with morph targets and
SkinnedMesh.applyBoneTransform, matrixWorld), stored in tests/data/threejs by
tools/threejs_reference.py, over three loops of every clip: the real glTF files of
tests/data/gltf and gpuskin's own exports (the exports are written again here, so the
writer is what is compared)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from test_gltf_corpus import Ref

from engine.formats.gltf import load_gltf
from engine.skinning.morph import apply_morph

DATA = Path(__file__).parent / "data"
THREE = DATA / "threejs"
REAL = ["RiggedSimple.gltf", "RiggedFigure.gltf", "SimpleSkin.gltf", "simple_skin_assimp.gltf",
        "RiggedFigure_q.glb", "morph/AnimatedMorphCube.gltf"]


def posed(asset, clip, t: float) -> np.ndarray:
    """(V, 3) float64 world positions at clip time ``t``: the spec's sum over the
    morphed rest pose."""
    m = asset.skin_matrices(clip, t)
    p, _ = apply_morph(asset.model.positions, asset.model.normals, asset.morph,
                       asset.morph_weights(clip, t))
    blend = np.einsum("vk,vkij->vij", asset.weights.astype(np.float64), m[asset.joints])
    return np.einsum("vij,vj->vi", blend[:, :3, :3], p.astype(np.float64)) + blend[:, :3, 3]


def key_norm_error(ref: Ref) -> float:
    """The largest |1 - |q|| of the file's rotation keys: three.js uses keys as they
    are (a non-unit key scales its matrix by |q|^2), gpuskin normalises them."""
    worst = 0.0
    for a in ref.doc.get("animations", []):
        for c in a["channels"]:
            if c["target"].get("path") == "rotation":
                q = ref.accessor(a["samplers"][c["sampler"]]["output"])
                worst = max(worst, float(np.abs(np.linalg.norm(q, axis=1) - 1).max()))
    return worst


def compare(path: Path, stored: Path) -> float:
    """The largest distance, relative to the model's size, between gpuskin and three.js
    over every stored run and time."""
    ref = Ref(path)
    d = np.load(stored)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        asset = load_gltf(path)
    keys = []
    for n, prim in ref.primitives():
        i = ref.doc["meshes"][ref.doc["nodes"][n]["mesh"]]["primitives"].index(prim)
        keys.append(f"n{n}_p{i}")
    runs = sorted({k.split("_")[0] for k in d.files if k.startswith("run")})
    assert runs
    worst = 0.0
    for r in runs:
        name, durations = str(d[f"{r}_name"]), d[f"{r}_durations"]
        if name == "*":  # every animation together: gpuskin's one merged clip
            [clip] = asset.clips
        else:
            [clip] = [c for c in asset.clips if c.name == name] or [asset.clips[int(r[3:])]]
        assert np.ptp(durations) == 0  # one period for every action
        three = np.concatenate([d[f"{r}_{k}"] for k in keys], axis=1)
        size = float(np.ptp(three[0], axis=0).max())
        times = d[f"{r}_times"]
        assert times.max() > 2 * durations.max()  # three loops
        for s, t in enumerate(times):
            local = float(t % durations.max())  # LoopRepeat: the clip's absolute time
            worst = max(worst, float(np.abs(posed(asset, clip, local) - three[s]).max()) / size)
    return worst


@pytest.mark.parametrize("name", REAL)
def test_real_files_pose_as_threejs_plays_them(name: str) -> None:
    path = DATA / "gltf" / name
    bound = 1e-5 + 2.5 * key_norm_error(Ref(path))
    assert compare(path, THREE / f"{Path(name).stem}.npz") <= bound


@pytest.mark.parametrize("args, stored", [
    (["gltf/RiggedFigure.gltf"], "RiggedFigure_export"),
    (["gltf/morph/AnimatedMorphCube.gltf"], "AnimatedMorphCube_export"),
    (["obj/spider/spider.obj", "bvh/mixamo_freebvh.bvh", "--unit-scale", "1", "--skin",
      "rigid"], "spider_rigid"),
])
def test_exports_pose_as_threejs_plays_them(tmp_path, args, stored) -> None:
    from engine.cli import main

    out = tmp_path / "export.glb"
    files = [str(DATA / a) if "/" in a else a for a in args]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["export", *files, "-o", str(out)]) == 0
    assert compare(out, THREE / f"{stored}.npz") <= 1e-5
