"""Morph targets in the scene path (what view, render and check play): a glTF
character's weights follow its clip on the numpy path and in the compute pass, both
as ``bake`` has them, and ``check`` compares the two paths on them (it fails when the
GPU leaves them out)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data" / "gltf" / "morph"
CUBE = DATA / "AnimatedMorphCube.gltf"


def cube_scene(fps: float = 30.0):
    from engine.formats.gltf import load_gltf
    from engine.scene import Scene

    scene = Scene()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene.add_gltf(load_gltf(CUBE), fps=fps)
    return scene


def test_the_numpy_scene_path_morphs_as_bake_does() -> None:
    from engine.pipeline.bake import bake_gltf
    from engine.scene import CpuSceneSkinner

    scene = cube_scene()
    baked = bake_gltf(str(CUBE), (0, 120, 1), 30.0)
    cpu = CpuSceneSkinner(scene)
    scene.rewind()
    moved = 0.0
    for f in range(0, 120):
        if f:
            scene.next_frame()
        if f % 13:
            continue
        got = cpu.skin("absolute")[0].positions[0]
        assert np.abs(got - baked["positions"][f]).max() <= 1e-5 * 2.0, f
        moved = max(moved, float(np.abs(got - baked["positions"][0]).max()))
    assert moved > 0.5


@pytest.mark.gl
@pytest.mark.parametrize("skinning", ["gpu", "cpu"])
def test_the_renderer_morphs_on_either_path(ctx, skinning) -> None:
    from engine.gpu.render import SceneRenderer
    from engine.pipeline.bake import bake_gltf

    scene = cube_scene()
    baked = bake_gltf(str(CUBE), (0, 60, 1), 30.0)
    r = SceneRenderer(ctx, scene, (64, 64))
    r.skinning = skinning
    try:
        scene.rewind()
        for f in range(60):
            if f:
                scene.next_frame()
            if f % 11:
                continue
            r.update("absolute")
            got = r.skin.read_positions(0)
            assert np.abs(got - baked["positions"][f]).max() <= 1e-5 * 2.0, f
    finally:
        r.release()


@pytest.mark.gl
def test_check_compares_both_paths_on_morph_targets(capsys, monkeypatch) -> None:
    from engine.cli import main
    from engine.gpu.skin import SkinPass

    assert main(["check", str(CUBE), "--frames", "30", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] is True
    # the same check with the GPU's weights left at 0 finds the difference
    monkeypatch.setattr(SkinPass, "set_morph_weights", lambda self, b, w: None)
    main(["check", str(CUBE), "--frames", "30", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] is False
    assert report["results"][0]["position_error"] > 0.1


@pytest.mark.parametrize("method", ["lbs", "dqs"])
def test_skin_morphed_equals_skinning_the_morphed_rest_pose(method) -> None:
    """The numpy path's shortcut (LBS: M p + M3 d) and its DQS route give what skinning
    the morphed rest pose gives, under rotations, scales and translations."""
    from test_gpu_morph import random_morph
    from test_gpu_weighted import random_weighted

    from engine.skinning.morph import morphed_layout, skin_morphed
    from engine.skinning.weighted import WeightedSkinner, skin_weighted

    rng = np.random.default_rng(9)
    lay = random_weighted(rng, 200, 6, 4).with_method(method)
    morph = random_morph(rng, lay.num_vertices, 4)
    n = 3
    pal = np.tile(np.eye(4, dtype=np.float32), (n, lay.num_slots, 1, 1))
    for i in range(n):
        for s in range(lay.num_slots):
            q = rng.normal(size=4)
            q /= np.linalg.norm(q)
            w, x, y, z = q
            r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                          [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                          [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
            pal[i, s, :3, :3] = r * (1.5 if method == "lbs" else 1.0)
            pal[i, s, :3, 3] = rng.uniform(-5, 5, 3)
    weights = np.array([[0.0, 0.7, 0.0, -0.4], [0.0] * 4, [1.0, 0.5, 0.25, 2.0]])
    sk = WeightedSkinner(lay, n, method)
    sk.skin(pal)
    skin_morphed(lay, morph, weights, pal, sk.positions, sk.normals)
    for i in range(n):
        p, nn = skin_weighted(morphed_layout(lay, morph, weights[i]), pal[i], method)
        extent = np.ptp(p, axis=0).max()
        assert np.abs(sk.positions[i] - p).max() <= 2e-6 * extent
        assert np.abs(sk.normals[i] - nn).max() <= 2e-5
