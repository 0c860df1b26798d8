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
def test_the_renderer_morphs_on_the_gpu(ctx) -> None:
    from engine.gpu.render import SceneRenderer
    from engine.pipeline.bake import bake_gltf

    scene = cube_scene()
    baked = bake_gltf(str(CUBE), (0, 60, 1), 30.0)
    r = SceneRenderer(ctx, scene, (64, 64))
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
