"""Scene-level smooth skinning: skin = rigid | smooth | dqs, glTF characters, --skin."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_autoweights import chain_motion, seamed_tube

from engine.cli import main
from engine.scene import CpuSceneSkinner, Placement, Scene
from engine.skinning.weighted import WeightedSkinner

DATA = Path(__file__).parent / "data" / "gltf"
FRAMES = np.array([[0, 0, 0], [20, -40, 35], [-30, 60, -50], [10, 90, 20]], float)


def tube_scene() -> Scene:
    scene = Scene()
    model, motion = seamed_tube(), chain_motion(FRAMES)
    scene.add_character(model, motion, Placement((0, 0, 0)), skin="rigid")
    scene.add_character(model, motion, Placement((0, 0, 3)), skin="smooth")
    scene.add_character(model, motion, Placement((0, 0, 6), scale=1.5), skin="dqs")
    scene.add_character(model, motion, Placement((0, 0, 9)), skin="smooth", phase=0.5)
    return scene


def test_skins_make_their_own_batches_sharing_weights():
    scene = tube_scene()
    batches = scene.batches()
    assert [b.method for b in batches] == [None, "lbs", "dqs"]
    assert [b.num_instances for b in batches] == [1, 2, 1]
    assert batches[1].layout.weights is batches[2].layout.weights  # one bone-heat solve
    with pytest.raises(ValueError, match="skin"):
        scene.add_character(seamed_tube(), chain_motion(FRAMES), skin="soft")


def test_cpu_scene_skinner_blends_weighted_batches_in_both_forms():
    scene = tube_scene()
    cpu = CpuSceneSkinner(scene)
    for _ in range(2):
        scene.next_frame()
    absolute = [r.positions.copy() for r in cpu.skin("absolute")]
    for b, batch in enumerate(scene.batches()[1:], start=1):
        ref = WeightedSkinner(batch.layout, batch.num_instances)
        ref.skin(batch.palettes())
        np.testing.assert_array_equal(absolute[b], ref.positions)
    # incremental playback leaves weighted batches on their absolute pose (no drift)
    scene.rewind()
    cpu.skin("incremental")
    for _ in range(2):
        scene.next_frame()
        out = cpu.skin("incremental")
    out = [r.positions.copy() for r in out]
    now = CpuSceneSkinner(scene).skin("absolute")
    for b in (1, 2):
        np.testing.assert_allclose(out[b], now[b].positions, atol=1e-6)


@pytest.mark.gl
@pytest.mark.parametrize("form", ["absolute", "incremental"])
def test_renderer_skins_mixed_batches_like_numpy(ctx, form):
    from engine.gpu.render import SceneRenderer

    scene = tube_scene()
    renderer = SceneRenderer(ctx, scene, (64, 48))
    try:
        assert renderer.skin.weighted
        scene.rewind()
        renderer.update(form)
        for _ in range(3):
            scene.next_frame()
            renderer.update(form)
        cpu = CpuSceneSkinner(scene).skin("absolute")
        extent = scene.extent()
        for b, r in enumerate(cpu):
            assert np.abs(renderer.skin.read_positions(b) - r.positions).max() <= 1e-5 * extent
        image = renderer.render_image()
        assert image.std() > 1.0  # something was drawn
    finally:
        renderer.release()


def test_scene_file_skin_key(tmp_path):
    from engine.formats.errors import ParseError
    from engine.scenefile import load_scene

    motion_text = """HIERARCHY
ROOT A
{
  OFFSET 0 0 0
  CHANNELS 3 Zrotation Xrotation Yrotation
  JOINT B
  {
    OFFSET 1 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 1 0 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.1
0 0 0 0 0 0
0 0 0 40 0 0
"""
    (tmp_path / "arm.bvh").write_text(motion_text)
    obj = ["g A"]
    for x in (0.0, 0.5, 1.0, 1.5, 2.0):
        obj += [f"v {x} -0.1 0", f"v {x} 0.1 0"]
    obj += [f"f {2 * i + 1} {2 * i + 3} {2 * i + 4} {2 * i + 2}" for i in range(4)]
    (tmp_path / "arm.obj").write_text("\n".join(obj) + "\n")
    base = ('[models]\narm = "arm.obj"\n[motions]\nm = "arm.bvh"\n'
            '[[instance]]\nmodel = "arm"\nmotions = ["m"]\n')
    (tmp_path / "s.toml").write_text(base + 'skin = "dqs"\n')
    scene = load_scene(tmp_path / "s.toml")
    assert scene.batches()[0].method == "dqs"
    (tmp_path / "bad.toml").write_text(base + 'skin = "soft"\n')
    with pytest.raises(ParseError, match="skin must be one of") as info:
        load_scene(tmp_path / "bad.toml")
    assert info.value.line == 8
    # --skin is for files: a scene file says it per instance
    assert main(["bake", str(tmp_path / "s.toml"), "--skin", "smooth", "--frames", "0:2",
                 "-o", str(tmp_path / "x.npz")]) == 2
    assert main(["bake", str(tmp_path / "arm.obj"), str(tmp_path / "arm.bvh"), "--skin",
                 "smooth", "--frames", "0:2", "-o", str(tmp_path / "x.npz")]) == 0


@pytest.mark.gl
def test_gltf_character_plays_like_the_baked_clip(ctx, tmp_path):
    """The viewer's pose of a glTF character (its clip sampled at 30 fps) against
    ``gpuskin bake`` at the same times."""
    from engine.commands.render import _step_to
    from engine.formats.gltf import load_gltf
    from engine.gpu.render import SceneRenderer

    out = tmp_path / "g.npz"
    assert main(["bake", str(DATA / "SimpleSkin.gltf"), "--frames", "0:100:7", "-o",
                 str(out)]) == 0
    baked = np.load(out)
    scene = Scene()
    scene.add_gltf(load_gltf(DATA / "SimpleSkin.gltf"))
    renderer = SceneRenderer(ctx, scene, (32, 32))
    try:
        for f, frame in enumerate(range(0, 100, 7)):
            _step_to(scene, frame)
            renderer.update("absolute")
            got = renderer.skin.read_positions(0)[0]
            assert np.abs(got - baked["positions"][f]).max() <= 1e-5 * 2.0, frame
    finally:
        renderer.release()
    assert main(["render", str(DATA / "SimpleSkin.gltf"), "--frame", "30", "--size", "64x48",
                 "-o", str(tmp_path / "g.png")]) == 0
    assert (tmp_path / "g.png").stat().st_size > 0


def test_gltf_with_a_bvh_from_the_command_line(tmp_path):
    """``gpuskin bake skin.gltf walk.bvh``: the BVH retargeted onto the skin by name."""
    import json as _json

    from test_gltf import retarget_doc

    (tmp_path / "chain.gltf").write_text(_json.dumps(retarget_doc()))
    (tmp_path / "chain.bvh").write_text("""HIERARCHY
ROOT A
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT B
  {
    OFFSET 2 0 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    JOINT C
    {
      OFFSET 2 0 0
      CHANNELS 3 Zrotation Yrotation Xrotation
      End Site
      {
        OFFSET 1 0 0
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
0 0 0 0 0 0 0 0 0 0 0 0
0 0 0 0 0 0 90 0 0 0 0 0
""")
    out = tmp_path / "r.npz"
    assert main(["bake", str(tmp_path / "chain.gltf"), str(tmp_path / "chain.bvh"),
                 "--frames", "0:2", "-o", str(out)]) == 0
    d = np.load(out)
    np.testing.assert_allclose(d["times"], [0.0, 0.04])
    np.testing.assert_allclose(d["positions"][1, 2], (0.9, 1.5, 0), atol=1e-5)
    bad = tmp_path / "other.bvh"
    bad.write_text((tmp_path / "chain.bvh").read_text().replace("ROOT A", "ROOT X")
                   .replace("JOINT B", "JOINT Y").replace("JOINT C", "JOINT Z"))
    assert main(["bake", str(tmp_path / "chain.gltf"), str(bad), "--frames", "0:2", "-o",
                 str(out)]) == 2


def test_demo_instances_take_a_skin():
    from engine.demo import build_demo

    demo = build_demo(detail=0.3)
    for inst in demo.spec.instances:
        inst.skin = "dqs"
    scene = demo.scene()
    assert scene.batches() and all(b.method == "dqs" for b in scene.batches())
    out = CpuSceneSkinner(scene).skin()
    assert all(np.isfinite(r.positions).all() for r in out)
